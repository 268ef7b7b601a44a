"""The default recipe: one command from a game to a validated PINN, sized by the graph.

:func:`default_recipe` derives every size from the graph (``M`` vertices)
by one rule (docs/pinn.md, "The default recipe", with the measurements
behind it); :func:`train_recipe` runs it:

1. **Ground truth**: two certified pools per game, each a cache entry
   (:func:`pinn._cache.ground_truth_pool`: the project's solver via
   :func:`swarmocp.dataset.generate_dataset`, parallel, resumable, cached by
   content, the solver options in the key):

   * the **evaluation pool**, ``n_test + n_validation`` states of seed
     ``pool_seed`` solved with the recipe's ``solver_options`` as given: the
     strongest certificate available (``proved`` where the solver proves, by
     default ``M <= 4`` and ``alpha <= 1``; ``searched`` elsewhere). Held-out
     states are its rows ``[0, n_test)``, validation states ``[n_test, n_test +
     n_validation)``;
   * the **training pool**, ``n_train`` states of seed :attr:`Recipe.train_pool_seed`
     solved with the same options and ``prove=False`` (``searched``
     certificates, about half the solve time of a proved one on four regions);
     ``train_prove=True`` keeps the options unchanged (proved training data).

   Which certificate each block actually holds is counted from the datasets,
   logged and recorded (:attr:`RecipeResult.pool`).
2. **Training**: the hybrid HJI + data loss (values, own costates and
   switching functions of the training trajectories), once per seed, seeds in
   parallel processes where there are cores.
3. **Selection**: the seed whose closed loop does best on the validation
   block (:func:`pinn.train_best_of`).
4. **Held-out accuracy**: the kept model's closed loop from every certified
   held-out state: ``mean(V̂_i - V_i)`` per player and its standard error.

Every stage's wall and CPU time is recorded (:attr:`RecipeResult.stages`).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._cache import _cpu, ground_truth_pool
from .config import PINNConfig
from .data import supervision_from_dataset
from .select import train_best_of, validation_score, validation_states
from .train import train

__all__ = ["RECIPES", "TRAIN_SEED_OFFSET", "Recipe", "RecipeResult", "default_recipe",
           "train_recipe"]

RECIPES = ("default",)
#: The training pool's seed is ``pool_seed + TRAIN_SEED_OFFSET``; ``pool_seed`` is below it,
#: so no recipe's evaluation seed is any recipe's training seed.
TRAIN_SEED_OFFSET = 2**31


@dataclass(frozen=True, kw_only=True)
class Recipe:
    """Everything a recipe run does: the PINN config, the pools and their blocks, the seeds.

    Attributes
    ----------
    config : PINNConfig
        The training settings (``seed`` is replaced by each of ``seeds``).
    n_train, n_validation, n_test : int
        Ground-truth blocks: training trajectories (0: HJI loss only, no
        training pool), validation states for the choice among seeds (0: no
        choice, the first seed is kept), held-out states for the final
        accuracy (>= 1).
    seeds : tuple of int
        Training seeds (distinct, >= 0).
    pool_seed : int
        Sampling seed of the evaluation pool's initial states, in ``[0, 2**31)``
        (the training pool's is :attr:`train_pool_seed`).
    grid_intervals : int
        Time grid of the stored trajectories.
    solver_options : dict
        Options of :func:`swarmocp.solve_open_loop` (default: its defaults), used
        as given for the held-out and validation blocks.
    train_prove : bool, default False
        Whether the training block's certificates are as strong as the
        evaluation blocks' (the same ``solver_options``). False: the training
        pool is solved with ``prove=False`` (``searched`` certificates, about
        half the solve time where the solver would prove).
    name : str
        Which recipe (``"default"``, or ``"custom"`` after changes).
    rule : str
        How the sizes followed from the graph (printed by the CLI).
    """

    config: PINNConfig
    n_train: int
    n_validation: int
    n_test: int
    seeds: tuple[int, ...] = (0, 1)
    pool_seed: int = 0
    grid_intervals: int = 100
    solver_options: dict[str, Any] = field(default_factory=dict)
    train_prove: bool = False
    name: str = "default"
    rule: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.config, PINNConfig):
            raise ValueError(f"`config` must be a PINNConfig; got {type(self.config).__name__}")
        for key, low in (("n_train", 0), ("n_validation", 0), ("n_test", 1), ("pool_seed", 0),
                         ("grid_intervals", 1)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ValueError(f"`{key}` must be an integer >= {low}; got {v!r}")
        seeds = self.seeds
        if (not isinstance(seeds, tuple) or not seeds or len(set(seeds)) != len(seeds)
                or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds)):
            raise ValueError(f"`seeds` must be a non-empty tuple of distinct integers >= 0; got "
                             f"{seeds!r}")
        if self.pool_seed >= TRAIN_SEED_OFFSET:
            raise ValueError(f"`pool_seed` must be below 2**31 (the training pool's seeds start "
                             f"there); got {self.pool_seed!r}")
        if not isinstance(self.solver_options, dict):
            raise ValueError(f"`solver_options` must be a dict; got {self.solver_options!r}")
        if not isinstance(self.train_prove, bool):
            raise ValueError(f"`train_prove` must be True or False; got {self.train_prove!r}")

    @property
    def n_pool(self) -> int:
        """Ground-truth states in all: held-out + validation + training."""
        return self.n_test + self.n_validation + self.n_train

    @property
    def n_evaluation(self) -> int:
        """States of the evaluation pool: held-out + validation."""
        return self.n_test + self.n_validation

    @property
    def test_samples(self) -> range:
        """Rows of the evaluation pool that are the held-out block."""
        return range(0, self.n_test)

    @property
    def validation_samples(self) -> range:
        """Rows of the evaluation pool that are the validation block."""
        return range(self.n_test, self.n_evaluation)

    @property
    def train_samples(self) -> range:
        """Rows of the training pool that are the training block (all of it).

        A single user-given dataset (``train_recipe(pool=PATH)``) holds the
        training block after the evaluation blocks instead:
        ``range(n_evaluation, n_pool)``.
        """
        return range(0, self.n_train)

    @property
    def train_pool_seed(self) -> int:
        """Sampling seed of the training pool: ``pool_seed + 2**31``.

        A derived seed rather than the evaluation seed's stream continued:
        :func:`swarmocp.dataset.generate_dataset` solves every state of a seed
        from sample 0, so a same-seed training pool would solve the
        ``n_evaluation`` evaluation states again (searched) just to skip them,
        1500 extra solves per game by default. Dirichlet states of different
        seeds are distinct (a continuous distribution; :func:`train_recipe`
        checks it), and since ``pool_seed < 2**31`` no recipe's evaluation pool
        is another recipe's training pool.
        """
        return self.pool_seed + TRAIN_SEED_OFFSET

    @property
    def train_solver_options(self) -> dict[str, Any]:
        """Solver options of the training pool: ``solver_options``, with ``prove=False``
        unless ``train_prove``."""
        return dict(self.solver_options) if self.train_prove else {**self.solver_options,
                                                                    "prove": False}

    def replace(self, **changes: Any) -> Recipe:
        """A copy with fields changed (``config`` may be a dict of config changes)."""
        if isinstance(changes.get("config"), dict):
            changes["config"] = self.config.replace(**changes["config"])
        if changes and "name" not in changes:
            changes["name"] = "custom"
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["config"] = self.config.to_dict()
        d["seeds"] = list(self.seeds)
        return d

    def describe(self) -> str:
        """One line: which recipe, the network and schedule, and the pools."""
        c = self.config
        train = (f"training pool of {self.n_train} states ("
                 f"{'proved where provable' if self.train_prove else 'searched'} certificates)"
                 if self.n_train else "no training pool")
        return (f"recipe {self.name!r}: {c.width}x{c.depth} tanh, {c.steps} Adam steps"
                f"{f' + {c.lbfgs_steps} L-BFGS' if c.lbfgs_steps else ''}, seeds "
                f"{','.join(map(str, self.seeds))}; ground truth {self.n_pool} states: "
                f"evaluation pool of {self.n_evaluation} (validation {self.n_validation}, "
                f"held-out {self.n_test}; proved where provable), {train}")


def default_recipe(game: Any) -> Recipe:
    """The default recipe for ``game``: every size a function of its vertex count ``M``.

    Two regimes, each calibrated by measurements (docs/pinn.md, "The default recipe"):

    * ``M <= 4`` (the paper's cases, held to 0.005): network 64 x 3 for ``M = 2``,
      else 128 x 4; Adam steps ``1000 round(120 / M)`` clamped to [12k, 30k] (30k
      is where four regions stopped improving); no training trajectories for
      ``M = 2`` (the HJI loss alone is exact there), else 8000; a 500-iteration
      L-BFGS polish on 8192 points for ``M >= 3``;
    * ``M >= 5`` (held to 0.01): network 128 x 5; 12k Adam steps (a step costs
      about the same on five, seven and nine regions, 33-35 ms on one thread
      without data, benchmarks/bench_pinn_step.py); training
      trajectories ``200 (10 / M)^1.6`` rounded to 100, at least 200 (through the
      measured 600 at five and 200 at ten regions); no L-BFGS polish;
    * for ``M > 2`` the quick preset's sampling (batch 512, boundary-biased and
      on-policy points) with the value, costate (weight 1) and switching-function
      (weight 100) terms of the trajectories;
    * two seeds, 500 validation states to choose between them, 1000 held-out states.
    """
    m = int(game.n_vertices)
    if m <= 4:
        steps = min(30_000, max(12_000, 1000 * round(120 / m)))
        n_train = 0 if m <= 2 else 8000
        width, depth, lbfgs = (64, 3, 0) if m <= 2 else (128, 4, 500)
        rule_steps = f"1000*round(120/M) in [12k, 30k] = {steps}"
        rule_train = "0 (M = 2)" if m <= 2 else "8000 (M = 3, 4)"
    else:
        steps = 12_000
        n_train = max(200, 100 * round(2 * (10 / m) ** 1.6))
        width, depth, lbfgs = 128, 5, 0
        rule_steps = "12k (M >= 5)"
        rule_train = f"200*(10/M)^1.6, at least 200 = {n_train}"
    if m <= 2:
        cfg = PINNConfig(width=width, depth=depth, steps=steps)
    else:
        cfg = PINNConfig(width=width, depth=depth, steps=steps, batch_size=512,
                         boundary_fraction=0.3, rollout_every=100, rollout_fraction=0.4,
                         costate_weight=1.0, switching_weight=100.0,
                         lbfgs_steps=lbfgs, lbfgs_batch=8192)
    rule = (f"M = {m} regions, {game.n_edges} edges: {cfg.width}x{cfg.depth}, "
            f"steps {rule_steps}, training trajectories {rule_train}")
    return Recipe(config=cfg, n_train=n_train, n_validation=500, n_test=1000, rule=rule)


@dataclass(frozen=True)
class RecipeResult:
    """What :func:`train_recipe` returns.

    Attributes
    ----------
    model : PINNModel
        The kept seed's model.
    recipe : Recipe
    seed : int
        The kept seed.
    heldout_gap, heldout_stderr : ndarray, shape (2,)
        ``mean(V̂_i - V_i)`` per player on the certified held-out states, and its
        standard error.
    n_heldout : int
        Certified held-out states used.
    scores : list of dict
        Each seed's validation score (empty without a choice).
    pool : dict
        The ground truth used: ``path`` (the evaluation pool's file: its first
        ``n_test`` rows are the held-out states), ``evaluation`` and
        ``training`` (each pool's file, ``seed``, solver ``options``, the
        ``blocks`` it serves as ``{name: [first_row, stop]}``, and what the
        cache did: ``key``, ``reused``, ``rebuilt``, ...; ``training`` is None
        without training trajectories), and ``certificates``: per block
        (``"held-out"``, ``"validation"``, ``"training"``) the count of each
        certificate kind stored for its solved samples, e.g. ``{"proved": 1000}``
        (``"none"``: no certified equilibrium; ``"unsolved"``: not yet solved, in
        an unfinished given pool).
    stages : dict
        Stage name -> ``{"wall_s", "cpu_s"}`` (CPU of this process and its workers).
    """

    model: Any
    recipe: Recipe
    seed: int
    heldout_gap: np.ndarray
    heldout_stderr: np.ndarray
    n_heldout: int
    scores: list[dict[str, Any]]
    pool: dict[str, Any]
    stages: dict[str, dict[str, float]]

    @property
    def wall_s(self) -> float:
        return float(sum(s["wall_s"] for s in self.stages.values()))

    @property
    def cpu_s(self) -> float:
        return float(sum(s["cpu_s"] for s in self.stages.values()))

    def accuracy_line(self) -> str:
        """The final line the CLI prints: the measured held-out accuracy."""
        g, se = self.heldout_gap, self.heldout_stderr
        return (f"held-out accuracy: mean V̂ - V = {g[0]:+.4f} / {g[1]:+.4f} per player "
                f"(standard error {max(se):.4f}) on {self.n_heldout} held-out certified states")

    def stage_table(self) -> str:
        rows = [f"{'stage':<14} {'wall s':>9} {'CPU s':>9}"]
        rows += [f"{k:<14} {v['wall_s']:>9.1f} {v['cpu_s']:>9.1f}" for k, v in self.stages.items()]
        rows.append(f"{'total':<14} {self.wall_s:>9.1f} {self.cpu_s:>9.1f}")
        return "\n".join(rows)

    def to_dict(self) -> dict[str, Any]:
        return {"recipe": self.recipe.to_dict(), "seed": self.seed,
                "heldout_mean_gap": self.heldout_gap.tolist(),
                "heldout_stderr": self.heldout_stderr.tolist(), "n_heldout": self.n_heldout,
                "scores": self.scores, "stages": self.stages, "wall_s": self.wall_s,
                "cpu_s": self.cpu_s, "pool": _plain(self.pool)}


def _plain(v: Any) -> Any:
    """``v`` with paths as strings, for JSON."""
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    return str(v) if isinstance(v, Path) else v


class _Stage:
    def __init__(self, stages: dict[str, dict[str, float]], name: str):
        self.stages, self.name = stages, name

    def __enter__(self) -> _Stage:
        self.t, self.c = time.perf_counter(), _cpu()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stages[self.name] = {"wall_s": time.perf_counter() - self.t,
                                  "cpu_s": _cpu() - self.c}


def _certificates(ds: Any, rows: range) -> dict[str, int]:
    """Count of each certificate kind stored for the samples ``rows`` of ``ds``."""
    rows = range(rows.start, min(rows.stop, ds.n))
    out: dict[str, int] = {}
    for i in rows:
        c = str(ds.certificate[i]) if ds.done[i] else "unsolved"
        out[c] = out.get(c, 0) + 1
    return dict(sorted(out.items()))


def _kinds(counts: dict[str, int]) -> str:
    return ", ".join(f"{v} {k}" for k, v in counts.items()) or "no samples"


def _state_keys(ds: Any, rows: range) -> set[bytes]:
    rows = range(rows.start, min(rows.stop, ds.n))
    return {ds.x1_0[i].tobytes() + ds.x2_0[i].tobytes() for i in rows}


def _given_pool(game: Any, path: str | Path, *, seed: int | None, role: str
                ) -> dict[str, Any]:
    """A user-given dataset of ``game`` (``seed``: the Dirichlet seed it must have)."""
    from swarmocp.dataset.format import read_meta

    meta = read_meta(path)
    if meta.get("game_toml") != game.to_toml() or (seed is not None and (
            int(meta.get("seed", -1)) != seed or meta.get("sampler") != "dirichlet")):
        want = "dataset" if seed is None else f"dirichlet dataset with seed {seed}"
        raise ValueError(f"{role} pool {str(path)!r} is not a {want} of game {game.name!r}")
    return {"path": Path(path), "reused": True, "external": True, "n": int(meta.get("n", 0)),
            "seed": meta.get("seed"), "sampler": meta.get("sampler"),
            "options": meta.get("options")}


def _ground_truth(game: Any, recipe: Recipe, pool: Any, *, cache_dir: Any, workers: int,
                  progress: bool | None, log: Any) -> tuple[dict[str, Any], dict[str, Any] | None,
                                                             range]:
    """The evaluation pool's info, the training pool's (None without one) and its rows."""
    n_eval, n_train = recipe.n_evaluation, recipe.n_train
    if pool is None:
        label = "evaluation pool: held-out + validation, the recipe's solver options"
        ev = ground_truth_pool(game, n_eval, seed=recipe.pool_seed,
                               grid_intervals=recipe.grid_intervals,
                               options=recipe.solver_options, cache_dir=cache_dir,
                               workers=workers, progress=progress, log=log,
                               label=label)
        ev.update(seed=recipe.pool_seed, options=dict(recipe.solver_options))
        tr = None
        if n_train:
            kind = ("the evaluation options" if recipe.train_prove
                    else "searched certificates, prove=False")
            tr = ground_truth_pool(game, n_train, seed=recipe.train_pool_seed,
                                   grid_intervals=recipe.grid_intervals,
                                   options=recipe.train_solver_options, cache_dir=cache_dir,
                                   workers=workers, progress=progress, log=log,
                                   label=f"training pool: {kind}")
            tr.update(seed=recipe.train_pool_seed, options=recipe.train_solver_options)
        return dict(ev), (dict(tr) if tr is not None else None), recipe.train_samples
    if isinstance(pool, str | Path):
        ev = _given_pool(game, pool, seed=recipe.pool_seed, role="the given")
        log(f"ground truth: using the given pool {pool} for every block (held-out, validation, "
            f"then training rows; its certificates as solved, train_prove does not apply)")
        rows = range(n_eval, recipe.n_pool)
        return ev, (dict(ev) if n_train else None), rows
    if isinstance(pool, tuple | list) and len(pool) == 2 and all(
            isinstance(p, str | Path) for p in pool):
        ev = _given_pool(game, pool[0], seed=recipe.pool_seed, role="the given evaluation")
        tr = _given_pool(game, pool[1], seed=None, role="the given training")
        log(f"ground truth: using the given pools {pool[0]} (held-out, validation) and "
            f"{pool[1]} (training; its certificates as solved)")
        return ev, (tr if n_train else None), recipe.train_samples
    raise ValueError(f"`pool` must be a dataset path or a pair of them (evaluation, training); "
                     f"got {pool!r}")


def train_recipe(game: Any, recipe: Recipe | None = None, *,
                 cache_dir: str | Path | None = None, workers: int | None = None,
                 checkpoint: str | Path | None = None, resume: bool = False,
                 progress: bool | None = None, log: Any = None,
                 pool: str | Path | tuple[str | Path, str | Path] | None = None
                 ) -> RecipeResult:
    """Run ``recipe`` (default: :func:`default_recipe`) on ``game``.

    Parameters
    ----------
    cache_dir : path, optional
        Ground-truth cache (default :func:`pinn._cache.default_cache_dir`).
    workers : int, optional
        Dataset worker processes and seeds trained at once (default: the usable cores).
    checkpoint : path, optional
        Base name of the per-seed checkpoints and models (``BASE.seedS``,
        ``BASE.seedS.pt``); with ``resume`` finished seeds are reused.
    log : callable, optional
        Receives one-line progress messages (default: stderr).
    pool : path or (path, path), optional
        Use given datasets of ``game`` instead of the cache (they may be
        unfinished: only the finished certified samples of each block count;
        their certificates are whatever they were solved with, counted in
        :attr:`RecipeResult.pool`, and ``train_prove`` does not apply).
        One path: a single dataset holds every block, as before the two pools:
        held-out rows ``[0, n_test)``, validation rows, then training rows
        ``[n_evaluation, n_pool)``; it must hold the recipe's ``pool_seed``
        states (``swarmocp dataset --seed POOL_SEED``). A pair: the evaluation
        pool (seed ``pool_seed``, held-out then validation rows) and the training
        pool (any dataset of the game; its first ``n_train`` rows), whose states
        must not be evaluation states.

    Raises
    ------
    ValueError
        Bad arguments, a given pool of another game or seed, or a training block
        that shares states with the evaluation blocks.
    """
    from swarmocp._torch import available_cores

    recipe = recipe or default_recipe(game)
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ValueError(f"`workers` must be a positive integer; got {workers!r}")
    cores = workers or available_cores()
    stages: dict[str, dict[str, float]] = {}
    from swarmocp.dataset import load_dataset

    with _Stage(stages, "ground truth"):
        ev, tr, train_rows = _ground_truth(game, recipe, pool, cache_dir=cache_dir,
                                           workers=cores, progress=progress, log=log)
    with _Stage(stages, "load"):
        ds = load_dataset(ev["path"])
        ds_train = None
        if tr is not None:
            ds_train = ds if Path(tr["path"]) == Path(ev["path"]) else load_dataset(tr["path"])
        ev["blocks"] = {"held-out": [0, recipe.n_test],
                        "validation": [recipe.n_test, recipe.n_evaluation]}
        certs = {"held-out": _certificates(ds, recipe.test_samples),
                 "validation": _certificates(ds, recipe.validation_samples)}
        if ds_train is not None and tr is not None:
            tr["blocks"] = {"training": [train_rows.start, train_rows.stop]}
            certs["training"] = _certificates(ds_train, train_rows)
            shared = _state_keys(ds_train, train_rows) & _state_keys(
                ds, range(0, recipe.n_evaluation))
            if shared:
                raise ValueError(f"the training pool {str(tr['path'])!r} shares {len(shared)} "
                                 f"states with the evaluation pool {str(ev['path'])!r}; the "
                                 "blocks must be disjoint")
        log(f"ground truth certificates: held-out {_kinds(certs['held-out'])}; validation "
            f"{_kinds(certs['validation'])}; training "
            f"{_kinds(certs['training']) if 'training' in certs else 'none (no trajectories)'}")
        data = (supervision_from_dataset(ds_train, game, samples=train_rows)
                if ds_train is not None else None)
        xt, yt, vt = validation_states(ds, game, samples=recipe.test_samples)
    info = {"path": ev["path"], "evaluation": ev, "training": tr, "certificates": certs}
    choose = recipe.n_validation > 0 and len(recipe.seeds) > 1
    scores: list[dict[str, Any]] = []
    if choose:
        with _Stage(stages, "train+select"):
            sel = train_best_of(game, recipe.config, list(recipe.seeds), validation=ds,
                                validation_samples=recipe.validation_samples, data=data,
                                checkpoint=checkpoint, resume=resume, progress=progress,
                                workers=min(cores, len(recipe.seeds)))
        model, seed = sel.model, sel.seed
        scores = sel.to_dict()["scores"]
        for sc in scores:
            log(f"seed {sc['seed']}: validation mean V̂ - V {sc['mean_gap'][0]:+.4f} / "
                f"{sc['mean_gap'][1]:+.4f}, trained in {sc['train_time_s']:.0f} s")
        log(f"kept seed {seed}")
    else:
        with _Stage(stages, "train"):
            seed = recipe.seeds[0]
            ckpt = None if checkpoint is None else f"{checkpoint}.seed{seed}"
            res = train(game, recipe.config.replace(seed=seed), data=data, checkpoint=ckpt,
                        resume=bool(resume and ckpt and Path(ckpt).exists()),
                        progress=progress)
            model = res.model()
    with _Stage(stages, "held-out"):
        gap, se = validation_score(model, game, xt, yt, vt)
    se = np.where(np.isfinite(se), se, math.nan)
    return RecipeResult(model=model, recipe=recipe, seed=int(seed), heldout_gap=np.asarray(gap),
                        heldout_stderr=np.asarray(se), n_heldout=int(xt.shape[0]),
                        scores=scores, pool=info, stages=stages)
