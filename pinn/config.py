"""All PINN settings in one object, with named presets and TOML overrides.

``PINNConfig`` is a frozen, validated dataclass. Presets
(:func:`preset`): ``"quick"`` — the fastest CPU setting that meets the
project's two-region accuracy target — and ``"paper"`` — the paper's network
sizes and schedule (3 x 64 tanh, Adam with step size decaying from 2e-5 to
1e-6, 10k pretraining + 110k curriculum steps on two regions, 20k + 180k on
four or more, 5 x 128 from ten regions on). A TOML file overrides any field,
optionally starting from a preset::

    preset = "quick"      # optional, default "quick"
    steps = 6000
    width = 48
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from swarmocp.configfile import read_config_spec

__all__ = ["PRESETS", "PINNConfig", "load_config", "preset"]

PRESETS = ("quick", "paper")


@dataclass(frozen=True, kw_only=True)
class PINNConfig:
    """Network, loss, schedule and run settings of one PINN training.

    Attributes
    ----------
    width, depth : int
        Hidden layer size and count of the tanh MLP.
    terminal : {"exact", "soft"}
        ``"exact"``: ``V = g + (tau/T) N`` (terminal condition by construction);
        ``"soft"``: the paper's boundary loss weighted by ``terminal_weight``.
    share_players : bool
        One network for both players through ``V_2(x1, x2) = V_1(x2, x1)``.
    steps : int
        Adam steps after pretraining.
    pretrain_steps : int
        Steps at the terminal time only (``tau = 0``) before the curriculum.
    curriculum_steps : int
        Steps over which the sampled time-to-go range grows linearly from 0 to
        ``T`` (:func:`pinn.train.horizon_schedule`); 0 samples the full range at once.
    batch_size : int
        Fresh collocation points per step.
    terminal_fraction : float
        Share of each batch placed at ``tau = 0``.
    boundary_fraction, boundary_sharpness : float
        Share of each batch drawn towards the simplex faces and vertices, and
        how strongly (:func:`pinn.train.sample_points`; sharpness 1 = uniform).
    lr, lr_final : float
        Adam step size, decaying exponentially from ``lr`` to ``lr_final``.
    residual_weight, terminal_weight : float
        Weights of the mean squared HJI residual and the boundary loss.
    value_weight, costate_weight : float
        Weights of the supervised losses (only with a dataset).
    switching_weight : float
        Weight of a supervised loss on the switching functions ``sigma_e =
        x_s(e) (lam_t(e) - lam_s(e))`` of the network's own gradient against
        those of the dataset's costates: the quantity the bang-bang law reads,
        weighted by the mass on each edge's source (0 = off).
    data_equilibria : {"selected", "nearest"}
        Which equilibrium the data terms fit where a dataset holds several
        certified equilibria of one sample (format version 2 stores the
        non-selected ones): ``"selected"`` only the dataset's selected one (the
        ground truth); ``"nearest"`` per point whichever of them the network
        fits best at that step (a multiple-hypothesis loss: the network may
        follow any one equilibrium consistently instead of blurring the
        selection rule's jumps). Without alternatives in the data both are the
        same loss.
    data_batch : int
        Supervised samples per step.
    resample_every : int
        Residual-based adaptive resampling period in steps (0 = off).
    resample_pool, resample_keep : int
        Candidates scored by ``|residual|`` and the hardest kept.
    resample_fraction : float
        Share of each batch drawn from the kept hard points.
    rollout_every : int
        On-policy sampling period in steps (0 = off): the current policy is
        played from ``rollout_states`` fresh states over ``rollout_steps`` Euler
        steps and the visited points form a pool.
    rollout_states, rollout_steps : int
    rollout_fraction : float
        Share of each batch drawn from that pool.
    lbfgs_steps, lbfgs_batch : int
        Optional L-BFGS polish after Adam (0 = off) on a fixed batch.
    seed : int
    dtype : {"float32", "float64"}
    device : {"auto", "cpu", "cuda", ...}
        ``"auto"``: CUDA when available, else CPU.
    threads : int or "auto"
        torch intra-op CPU threads while training (``torch.set_num_threads``,
        restored when :func:`pinn.train` returns). ``"auto"``:
        ``$OMP_NUM_THREADS`` if set, else 1 on machines with at most 4 usable
        cores and ``min(cores // 2, 8)`` on larger ones
        (:func:`swarmocp._torch.auto_threads`). torch's own default, one thread
        per core, oversubscribes a small machine as soon as another process is
        busy: 50 steps of the four-region preset took seconds instead of a
        fraction of one on 2 shared cores (``benchmarks/bench_threads.py``).
        The networks are small, so more threads gain little. A run may resume
        with another thread count; trained numbers are bitwise reproducible at
        the same count.
    log_every, checkpoint_every : int
        CSV log and checkpoint periods (steps).
    """

    width: int = 64
    depth: int = 3
    terminal: str = "exact"
    share_players: bool = True
    steps: int = 10000
    pretrain_steps: int = 0
    curriculum_steps: int = 0
    batch_size: int = 256
    terminal_fraction: float = 0.0
    boundary_fraction: float = 0.0
    boundary_sharpness: float = 3.0
    lr: float = 3e-3
    lr_final: float = 1e-4
    residual_weight: float = 1.0
    terminal_weight: float = 10.0
    value_weight: float = 1.0
    costate_weight: float = 0.1
    switching_weight: float = 0.0
    data_equilibria: str = "selected"
    data_batch: int = 256
    resample_every: int = 0
    resample_pool: int = 8192
    resample_keep: int = 1024
    resample_fraction: float = 0.25
    rollout_every: int = 0
    rollout_states: int = 256
    rollout_steps: int = 50
    rollout_fraction: float = 0.25
    lbfgs_steps: int = 0
    lbfgs_batch: int = 4096
    seed: int = 0
    dtype: str = "float32"
    device: str = "auto"
    threads: int | str = "auto"
    log_every: int = 50
    checkpoint_every: int = 1000

    def __post_init__(self) -> None:
        ints_pos = ("width", "depth", "batch_size", "data_batch", "resample_pool",
                    "resample_keep", "lbfgs_batch", "rollout_states", "rollout_steps",
                    "log_every", "checkpoint_every")
        ints_nonneg = ("steps", "pretrain_steps", "curriculum_steps", "resample_every",
                       "rollout_every",
                       "lbfgs_steps", "seed")
        for key in ints_pos + ints_nonneg:
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int):
                raise ValueError(f"`{key}` must be an integer; got {v!r}")
            if v < (1 if key in ints_pos else 0):
                raise ValueError(f"`{key}` must be >= {1 if key in ints_pos else 0}; got {v}")
        for key in ("lr", "lr_final"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (
                    math.isfinite(v) and v > 0):
                raise ValueError(f"`{key}` must be a number > 0; got {v!r}")
        for key in ("residual_weight", "terminal_weight", "value_weight", "costate_weight",
                    "switching_weight"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (
                    math.isfinite(v) and v >= 0):
                raise ValueError(f"`{key}` must be a number >= 0; got {v!r}")
        v = self.boundary_sharpness
        if isinstance(v, bool) or not isinstance(v, int | float) or not (
                math.isfinite(v) and v >= 1):
            raise ValueError(f"`boundary_sharpness` must be a number >= 1; got {v!r}")
        for key in ("terminal_fraction", "resample_fraction", "boundary_fraction",
                    "rollout_fraction"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0 <= v < 1:
                raise ValueError(f"`{key}` must be in [0, 1); got {v!r}")
        if self.data_equilibria not in ("selected", "nearest"):
            raise ValueError(f"`data_equilibria` must be 'selected' or 'nearest'; got "
                             f"{self.data_equilibria!r}")
        if self.terminal not in ("exact", "soft"):
            raise ValueError(f"`terminal` must be 'exact' or 'soft'; got {self.terminal!r}")
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"`dtype` must be 'float32' or 'float64'; got {self.dtype!r}")
        if not isinstance(self.share_players, bool):
            raise ValueError(f"`share_players` must be true or false; got {self.share_players!r}")
        if not isinstance(self.device, str) or not self.device:
            raise ValueError(f"`device` must be 'auto', 'cpu', 'cuda' or 'cuda:N'; got "
                             f"{self.device!r}")
        if self.threads != "auto" and (isinstance(self.threads, bool)
                                       or not isinstance(self.threads, int) or self.threads < 1):
            raise ValueError(f"`threads` must be a positive integer or 'auto'; got "
                             f"{self.threads!r}")
        if self.resample_fraction + self.rollout_fraction >= 1:
            raise ValueError(f"`resample_fraction` + `rollout_fraction` must be < 1; got "
                             f"{self.resample_fraction} + {self.rollout_fraction}")
        if self.resample_keep > self.resample_pool:
            raise ValueError(f"`resample_keep` ({self.resample_keep}) must not exceed "
                             f"`resample_pool` ({self.resample_pool})")

    @property
    def total_steps(self) -> int:
        """Pretraining plus Adam steps (L-BFGS iterations not included)."""
        return self.pretrain_steps + self.steps

    def replace(self, **changes: Any) -> PINNConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    def training_json(self) -> str:
        """:meth:`to_json` without the run-only ``threads``: what a resumed run must match."""
        d = self.to_dict()
        d.pop("threads")
        return json.dumps(d, sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str = "<dict>") -> PINNConfig:
        known = {f.name for f in fields(cls)}
        extra = set(data) - known
        if extra:
            raise ValueError(f"{source}: unknown PINN config key(s) {sorted(extra)}; "
                             f"known keys: {sorted(known)}")
        try:
            return cls(**data)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None


def preset(name: str, game: Any = None) -> PINNConfig:
    """A named preset; ``game`` (optional) scales ``"paper"``'s schedule and size by case.

    ``"quick"`` grows with the game too: wider networks beyond four regions.
    """
    if name not in PRESETS:
        raise ValueError(f"unknown PINN preset {name!r}; expected one of {list(PRESETS)}")
    m = 2 if game is None else int(game.n_vertices)
    if name == "paper":
        big = m >= 10
        return PINNConfig(
            width=128 if big else 64, depth=5 if big else 3, terminal="soft",
            share_players=False, pretrain_steps=10_000 if m <= 2 else 20_000,
            steps=110_000 if m <= 2 else 180_000, curriculum_steps=100_000 if m <= 2 else 160_000,
            batch_size=65_000 if m <= 2 else 30_000, terminal_fraction=0.15, lr=2e-5,
            lr_final=1e-6, terminal_weight=1.0, checkpoint_every=5000, log_every=500)
    if m <= 2:
        return PINNConfig(steps=30_000)
    # Beyond two regions equilibrium play gathers the swarms in a few regions, which
    # uniform samples barely cover: add boundary-biased and on-policy points.
    # The costate term (used only with a dataset) weighs like the value term: it is what
    # makes the feedback controls match the certified ones
    # (benchmarks/RESULTS.md, "PINN hybrid runs").
    # Step counts are the measured runs of benchmarks/RESULTS.md: ten regions meet the 0.01
    # target with a dataset; four regions come to about -0.0045 (the 0.005 target, not
    # robustly: 3 of 5 seeds on 1500 held-out states) with
    # examples/pinn-four-region-hybrid.toml (128 x 4, switching loss, L-BFGS) and 8000
    # trajectories.
    spread = dict(batch_size=512, boundary_fraction=0.3, rollout_every=100, rollout_fraction=0.4,
                  costate_weight=1.0)
    if m <= 4:
        return PINNConfig(width=64, depth=3, steps=60_000, **spread)
    return PINNConfig(width=128, depth=5, steps=12_000, **spread)


def load_config(spec: str | Path | None, game: Any = None) -> PINNConfig:
    """A preset name or a TOML file path (with optional ``preset = "..."`` base)."""
    if spec is None:
        return preset("quick", game)
    base_name, data, source = read_config_spec(spec, PRESETS)
    base = preset(base_name or "quick", game)
    if not data:
        return base
    return PINNConfig.from_dict({**base.to_dict(), **data}, source=source)
