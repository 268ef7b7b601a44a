"""One configuration object for the Nash double-DQN, with presets and TOML overrides.

The paper (Algorithm 1) names its inputs (episodes ``B``, minibatch ``m``,
episode length ``N``, exploration ``epsilon``, discount ``beta``, soft-update
rate ``tau``) but not their values; the ``paper`` preset follows Algorithm 1
literally (one environment, one gradient step per environment step, support
enumeration) with common DQN values, and says so in ``docs/nashq.md``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarmocp.configfile import read_config_spec

from .env import DEFAULT_DT
from .stage import METHODS

__all__ = ["PRESETS", "NashQConfig", "epsilon_at", "load_config"]

ACTIVATIONS = ("relu", "tanh")


@dataclass(frozen=True, kw_only=True)
class NashQConfig:
    """Hyper-parameters of Algorithm 1 (all fields keyword-only, validated).

    Attributes
    ----------
    dt : float
        Decision step; episode length ``N = ceil(T / dt)``.
    episodes : int
        Episodes ``B`` per environment copy.
    n_envs : int
        Environment copies stepped together (1 is Algorithm 1 verbatim).
    updates_per_step : int
        Gradient steps per (vectorized) environment step.
    batch_size : int
        Minibatch size ``m``.
    buffer_size : int
        Replay buffer capacity in transitions.
    learning_starts : int
        Transitions stored before the first gradient step.
    hidden : tuple of int
        Hidden layer widths of each Q-network.
    activation : {"relu", "tanh"}
    lr : float
        Adam learning rate.
    beta : float
        Discount rate in ``(0, 1]``.
    tau : float
        Soft target update rate in ``(0, 1]``.
    eps_start, eps_end : float
        Exploration rate, linearly annealed ...
    eps_fraction : float
        ... over this fraction of all environment steps (:func:`epsilon_at`).
    double : bool
        Double DQN: the next-state equilibrium is selected with the online
        networks and evaluated with the target networks.
    grad_clip : float
        Gradient-norm clip (0: none).
    stage_method : {"auto", "support", "lemke-howson"}
        Stage-game solver (:mod:`nashq.stage`).
    sampler : str
        Initial states (:func:`swarmocp.sample_states`).
    seed : int
    checkpoint_every : int
        Episodes between checkpoints (0: only at the end).
    device, dtype : str
        torch device (``"cpu"``, ``"cuda"``, ``"cuda:N"`` or ``"auto"``: CUDA when
        available) and floating dtype.
    threads : int or "auto"
        torch intra-op CPU threads while training (``torch.set_num_threads``,
        restored when :func:`nashq.train` returns). ``"auto"``:
        ``$OMP_NUM_THREADS`` if set, else 1 on machines with at most 4 usable
        cores and ``min(cores // 2, 8)`` on larger ones
        (:func:`swarmocp._torch.auto_threads`); torch's own default, one thread
        per core, oversubscribes a small machine as soon as another process is
        busy, and the Q-networks are too small to gain from many threads. A run
        may resume with another thread count.
    """

    dt: float = DEFAULT_DT
    episodes: int = 400
    n_envs: int = 16
    updates_per_step: int = 1
    batch_size: int = 64
    buffer_size: int = 50_000
    learning_starts: int = 1_000
    hidden: tuple[int, ...] = (64, 64)
    activation: str = "relu"
    lr: float = 1e-3
    beta: float = 1.0
    tau: float = 0.01
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_fraction: float = 0.5
    double: bool = True
    grad_clip: float = 10.0
    stage_method: str = "auto"
    sampler: str = "dirichlet"
    seed: int = 0
    checkpoint_every: int = 50
    device: str = "cpu"
    dtype: str = "float32"
    threads: int | str = "auto"

    def __post_init__(self) -> None:
        ints = {"episodes": 1, "n_envs": 1, "updates_per_step": 1, "batch_size": 1,
                "buffer_size": 1, "learning_starts": 0, "seed": 0, "checkpoint_every": 0}
        for key, lo in ints.items():
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ValueError(f"`{key}` must be an integer >= {lo}; got {v!r}")
        for key, lo, hi, open_lo in (("dt", 0.0, math.inf, True), ("lr", 0.0, math.inf, True),
                                     ("beta", 0.0, 1.0, True), ("tau", 0.0, 1.0, True),
                                     ("eps_start", 0.0, 1.0, False),
                                     ("eps_end", 0.0, 1.0, False),
                                     ("eps_fraction", 0.0, 1.0, False),
                                     ("grad_clip", 0.0, math.inf, False)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ValueError(f"`{key}` must be a number; got {v!r}")
            bad = (v <= lo if open_lo else v < lo) or v > hi or not math.isfinite(v)
            if bad:
                raise ValueError(f"`{key}` must be in {'(' if open_lo else '['}{lo:g}, {hi:g}]; "
                                 f"got {v!r}")
            object.__setattr__(self, key, float(v))
        hidden = tuple(self.hidden)
        if not hidden or any(isinstance(h, bool) or not isinstance(h, int) or h < 1
                             for h in hidden):
            raise ValueError(f"`hidden` must be a non-empty list of positive integers; got "
                             f"{self.hidden!r}")
        object.__setattr__(self, "hidden", hidden)
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"`activation` must be one of {ACTIVATIONS}; got "
                             f"{self.activation!r}")
        if self.stage_method not in METHODS:
            raise ValueError(f"`stage_method` must be one of {METHODS}; got "
                             f"{self.stage_method!r}")
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"`dtype` must be 'float32' or 'float64'; got {self.dtype!r}")
        if self.threads != "auto" and (isinstance(self.threads, bool)
                                       or not isinstance(self.threads, int) or self.threads < 1):
            raise ValueError(f"`threads` must be a positive integer or 'auto'; got "
                             f"{self.threads!r}")
        if not isinstance(self.double, bool):
            raise ValueError(f"`double` must be true or false; got {self.double!r}")

    def replace(self, **changes: Any) -> NashQConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["hidden"] = list(self.hidden)
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, base: NashQConfig | None = None,
                  source: str = "<dict>") -> NashQConfig:
        """``base`` (default: the defaults) with the keys of ``data`` overridden."""
        known = {f.name for f in dataclasses.fields(cls)}
        extra = set(data) - known
        if extra:
            raise ValueError(f"{source}: unknown config key(s) {sorted(extra)}; expected some "
                             f"of {sorted(known)}")
        data = dict(data)
        if "hidden" in data and isinstance(data["hidden"], list):
            data["hidden"] = tuple(data["hidden"])
        try:
            return dataclasses.replace(base or cls(), **data)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None


def epsilon_at(step: int, total_steps: int, config: NashQConfig) -> float:
    """Exploration rate at environment step ``step``: linear from start to end, then flat."""
    horizon = max(1.0, config.eps_fraction * total_steps)
    frac = min(1.0, step / horizon)
    return config.eps_start + frac * (config.eps_end - config.eps_start)


#: Named presets. ``paper``: Algorithm 1 verbatim (1 environment, 1 update per
#: step, support enumeration for 4x4 stage games). ``quick``: a vectorized
#: short run for smoke tests and demos.
PRESETS: dict[str, NashQConfig] = {
    "paper": NashQConfig(dt=0.1, episodes=1000, n_envs=1, updates_per_step=1, batch_size=64,
                         buffer_size=50_000, learning_starts=500, hidden=(64, 64),
                         lr=1e-3, beta=0.99, tau=0.005, eps_start=1.0, eps_end=0.05,
                         eps_fraction=0.5, checkpoint_every=100),
    "quick": NashQConfig(dt=0.25, episodes=60, n_envs=16, updates_per_step=1, batch_size=64,
                         buffer_size=20_000, learning_starts=256, hidden=(64, 64), lr=2e-3,
                         beta=1.0, tau=0.02, eps_fraction=0.6, checkpoint_every=0),
}


def load_config(spec: str | Path | None = None) -> NashQConfig:
    """A preset name, or a TOML file (optional ``preset = "..."`` key, then overrides)."""
    if spec is None:
        return NashQConfig()
    base_name, data, source = read_config_spec(spec, tuple(PRESETS))
    base = PRESETS[base_name] if base_name else None
    if not data and base is not None:
        return base
    return NashQConfig.from_dict(data, base=base, source=source)
