"""Train several seeds and keep the one whose closed loop does best on validation states.

Four-region trainings that differ only in their seed end 0.001-0.004 apart in
closed-loop payoff (docs/pinn.md), more than any loss weight moved the mean.
:func:`train_best_of` trains each seed, plays each policy from the certified
states of a *validation* dataset (``swarmocp dataset``, disjoint from the
states the result will be judged on) and keeps the seed with the smallest
``max_i |mean(V̂_i - V_i)|``. The time is that of all the trainings.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmocp._torch import use_threads

from .config import PINNConfig
from .data import Supervision
from .policy import load_model
from .train import TrainResult, train

__all__ = [
    "Selection",
    "ValidationScore",
    "train_best_of",
    "validation_score",
    "validation_states",
]


@dataclass(frozen=True)
class ValidationScore:
    """One seed's closed loop on the validation states.

    Attributes
    ----------
    seed : int
    mean_gap, stderr : ndarray, shape (2,)
        ``mean(V̂_i - V_i)`` per player and its standard error over the states.
    score : float
        ``max_i |mean_gap_i|`` (smaller is better).
    train_time_s : float
    """

    seed: int
    mean_gap: np.ndarray
    stderr: np.ndarray
    score: float
    train_time_s: float


@dataclass(frozen=True)
class Selection:
    """What :func:`train_best_of` returns: the chosen model and every seed's score.

    ``result`` is the chosen seed's :class:`TrainResult` (``None`` if that seed
    was finished in an earlier, interrupted selection and loaded from its file).
    """

    model: Any
    result: TrainResult | None
    seed: int
    scores: tuple[ValidationScore, ...]
    wall_time_s: float

    def to_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "wall_time_s": self.wall_time_s,
                "scores": [{"seed": s.seed, "mean_gap": s.mean_gap.tolist(),
                            "stderr": s.stderr.tolist(), "score": s.score,
                            "train_time_s": s.train_time_s} for s in self.scores]}


def validation_states(dataset: Any, game: Any, n: int | None = None, *,
                      samples: range | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Initial states and certified values ``(x1, x2, V)`` of a dataset (path or loaded).

    ``samples`` (a ``range`` of sample indices) keeps only those rows, e.g. the
    validation block of a recipe pool; ``n`` then counts within it.

    Raises
    ------
    ValueError
        If the dataset holds another game, has no certified sample, or ``n < 1``.
    """
    label = "validation dataset"
    if isinstance(dataset, str | Path):
        from swarmocp.dataset import load_dataset

        label, dataset = f"validation dataset {str(dataset)!r}", load_dataset(dataset)
    if dataset.game.to_toml() != game.to_toml():
        raise ValueError(f"{label} holds game {dataset.game.name!r}, not the training game "
                         f"{game.name!r} (graph, horizon and alpha must be equal)")
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
        raise ValueError(f"`n` (validation states) must be a positive integer; got {n!r}")
    ok = dataset.done & dataset.certified
    if samples is not None:
        rows = np.arange(ok.size)
        ok = ok & (rows >= samples.start) & (rows < samples.stop)
    keep = np.flatnonzero(ok)[:n]
    if keep.size == 0:
        where = "" if samples is None else f" among samples {samples.start}..{samples.stop - 1}"
        raise ValueError(f"{label} has no certified samples{where}")
    return dataset.x1_0[keep], dataset.x2_0[keep], dataset.payoffs[keep]


def validation_score(model: Any, game: Any, x1: np.ndarray, x2: np.ndarray, V: np.ndarray, *,
                     dt: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """``mean(V̂ - V)`` per player of ``model``'s closed loop and its standard error."""
    from swarmocp.evaluate import evaluate_policy

    ev = evaluate_policy(game, model, x1, x2, dt=dt, nash_gaps=False)
    diff = ev.payoffs - V
    k = diff.shape[0]
    se = diff.std(0, ddof=1) / np.sqrt(k) if k > 1 else np.full(2, np.nan)
    return diff.mean(0), se


def train_best_of(game: Any, config: PINNConfig, seeds: Sequence[int], *,
                  validation: Any, n_validation: int | None = None,
                  data: Supervision | None = None, dt: float = 0.01,
                  checkpoint: str | Path | None = None, resume: bool = False,
                  progress: bool | None = None, validation_samples: range | None = None,
                  workers: int = 1) -> Selection:
    """Train ``config`` once per seed and keep the best closed loop on ``validation``.

    Parameters
    ----------
    game, config, data
        As for :func:`pinn.train`; ``config.seed`` is replaced by each seed.
    seeds : sequence of int
        Distinct non-negative training seeds (at least one).
    validation : path or GroundTruthDataset
        Certified states of the same game; use states disjoint from those
        the chosen model will be evaluated on.
    n_validation : int, optional
        Use only the first ``n_validation`` certified states.
    validation_samples : range, optional
        Use only these rows of ``validation`` (:func:`validation_states`).
    workers : int
        Train up to this many seeds at once, each in its own process on one
        torch thread (``spawn``; the chosen seed's ``result`` is then ``None``).
        On a 2-core machine two seeds take about the time of one.
    dt : float
        Closed-loop simulator step.
    checkpoint : path, optional
        Base name of the per-seed files: ``BASE.seedS`` (training checkpoint)
        and ``BASE.seedS.pt`` (the finished seed's model). With ``resume``,
        finished seeds are loaded from their model files and an interrupted
        one continues from its checkpoint.

    ``config.threads`` applies to the trainings and the validation roll-outs
    (the previous count is restored on return).
    """
    seeds = list(seeds)
    if not seeds or any(isinstance(s, bool) or not isinstance(s, int | np.integer) or s < 0
                        for s in seeds) or len(set(seeds)) != len(seeds):
        raise ValueError(f"`seeds` must be distinct non-negative integers (at least one); got "
                         f"{seeds!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"`workers` must be a positive integer; got {workers!r}")
    x1, x2, V = validation_states(validation, game, n_validation, samples=validation_samples)
    t0 = time.perf_counter()
    best: tuple[float, Any, TrainResult | None, int] | None = None
    scores = []
    parallel = _train_parallel(game, config, seeds, data, checkpoint, resume, workers,
                               progress) if workers > 1 and len(seeds) > 1 else {}
    with use_threads(config.threads):  # the closed-loop scoring too
        for s in seeds:
            cfg = config.replace(seed=int(s))
            ckpt = done = None
            if checkpoint is not None:
                base = f"{checkpoint}.seed{int(s)}"
                ckpt, done = Path(base), Path(f"{base}.pt")
            res: TrainResult | None = None
            if int(s) in parallel:
                model, train_time = load_model(parallel[int(s)][0]), parallel[int(s)][1]
            elif resume and done is not None and done.exists():
                model = load_model(done)
                if (model.config.training_json() != cfg.training_json()
                        or model.game.to_toml() != game.to_toml()):
                    raise ValueError(f"{str(done)!r} belongs to another game or config")
                train_time = float("nan")
            else:
                res = train(game, cfg, data=data, checkpoint=ckpt,
                            resume=bool(resume and ckpt is not None and ckpt.exists()),
                            progress=progress)
                model, train_time = res.model(), res.wall_time_s
                if done is not None:
                    model.save(done)
            mean, se = validation_score(model, game, x1, x2, V, dt=dt)
            score = float(np.max(np.abs(mean)))
            scores.append(ValidationScore(seed=int(s), mean_gap=mean, stderr=se, score=score,
                                          train_time_s=train_time))
            if best is None or score < best[0]:
                best = (score, model, res, int(s))
    assert best is not None
    for path, _, tmp in parallel.values():
        if tmp:
            Path(path).unlink(missing_ok=True)
    return Selection(model=best[1], result=best[2], seed=best[3], scores=tuple(scores),
                     wall_time_s=time.perf_counter() - t0)


def _train_one(game_toml: str, config_json: str, data: Supervision | None, ckpt: str | None,
               resume: bool, out: str) -> float:
    """One seed's training in a worker process: writes the model to ``out``, returns seconds."""
    import json

    from swarmocp.game import SwarmGame

    game = SwarmGame.from_toml_string(game_toml)
    cfg = PINNConfig.from_dict(json.loads(config_json))
    res = train(game, cfg, data=data, checkpoint=ckpt, resume=resume, progress=False)
    res.model().save(out)
    return res.wall_time_s


def _train_parallel(game: Any, config: PINNConfig, seeds: Sequence[int],
                    data: Supervision | None, checkpoint: str | Path | None, resume: bool,
                    workers: int, progress: bool | None) -> dict[int, tuple[str, float, bool]]:
    """Train the seeds not finished yet in ``workers`` processes (one torch thread each).

    Returns seed -> (model file, train seconds, whether the file is temporary).
    """
    import tempfile
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    from swarmocp._workers import stop_pool

    todo, out = [], {}
    tmpdir = None
    for s in seeds:
        cfg = config.replace(seed=int(s), threads=1)
        if checkpoint is not None:
            base = f"{checkpoint}.seed{int(s)}"
            if resume and Path(f"{base}.pt").exists():
                continue  # loaded (and checked) by the caller
            ckpt, done, tmp = base, f"{base}.pt", False
            res_ckpt = bool(resume and Path(base).exists())
        else:
            tmpdir = tmpdir or tempfile.mkdtemp(prefix="pinn-seeds-")
            ckpt, done, tmp, res_ckpt = None, str(Path(tmpdir) / f"seed{int(s)}.pt"), True, False
        todo.append((int(s), cfg, ckpt, done, tmp, res_ckpt))
    if not todo:
        return {}
    data_cpu = data.to(_cpu_device(), _dtype(config)) if data is not None else None
    with ProcessPoolExecutor(max_workers=min(workers, len(todo)),
                             mp_context=get_context("spawn")) as pool:
        futs = {s: (pool.submit(_train_one, game.to_toml(), cfg.to_json(), data_cpu, ckpt,
                                res_ckpt, done), done, tmp)
                for s, cfg, ckpt, done, tmp, res_ckpt in todo}
        try:
            for s, (fut, done, tmp) in futs.items():
                out[s] = (done, float(fut.result()), tmp)
        except BaseException:  # an interrupt (SIGTERM too) stops the trainings, not waits
            stop_pool(pool)
            raise
    return out


def _cpu_device() -> Any:
    import torch

    return torch.device("cpu")


def _dtype(config: PINNConfig) -> Any:
    from swarmocp._torch import resolve_dtype

    return resolve_dtype(config.dtype)
