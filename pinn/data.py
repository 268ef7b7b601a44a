"""Supervised targets for the hybrid loss, e.g. from a swarmocp ground-truth dataset.

A certified open-loop equilibrium trajectory gives, at every grid point, the
value (its terminal payoff: there is no running payoff) and each player's own
costate. The dataset file stores exactly that as its flat ``points`` table
(``docs/dataset.md``); :func:`supervision_from_dataset` turns it into tensors.
Open-loop and feedback Nash coincide on these states only where the game makes
them (e.g. two regions); elsewhere the data term is a prior, which is why it
is weighted and optional.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

__all__ = ["Supervision", "supervision_from_dataset", "supervision_from_points"]


class Supervision(NamedTuple):
    """Supervised targets (e.g. points of certified equilibrium trajectories).

    Attributes
    ----------
    x1, x2 : Tensor (N, M)
    tau : Tensor (N, 1)
        Time-to-go.
    value : Tensor (N, 2)
        ``(V1, V2)`` targets (NaN where unknown).
    lam1, lam2 : Tensor (N, M)
        Own costates ``grad_{x1} V_1`` and ``grad_{x2} V_2`` (any representative;
        compared in reduced coordinates; NaN where unknown).
    alt_x1, alt_x2, alt_value, alt_lam1, alt_lam2 : Tensor (N, K, ...) or None
        The same targets on up to ``K`` other certified equilibria of the same
        sample at the same time (NaN where a point has fewer): what
        ``data_equilibria = "nearest"`` chooses from. ``None`` (or ``K = 0``)
        when the data has none.
    """

    x1: torch.Tensor
    x2: torch.Tensor
    tau: torch.Tensor
    value: torch.Tensor
    lam1: torch.Tensor
    lam2: torch.Tensor
    alt_x1: torch.Tensor | None = None
    alt_x2: torch.Tensor | None = None
    alt_value: torch.Tensor | None = None
    alt_lam1: torch.Tensor | None = None
    alt_lam2: torch.Tensor | None = None

    def to(self, device: torch.device, dtype: torch.dtype) -> Supervision:
        return Supervision(*(None if t is None else t.to(device=device, dtype=dtype)
                             for t in self))

    def take(self, idx: torch.Tensor) -> Supervision:
        """The rows ``idx`` (alternatives included)."""
        return Supervision(*(None if t is None else t[idx] for t in self))

    def replace(self, **fields: torch.Tensor | None) -> Supervision:
        """A copy with some fields replaced (``_replace`` cannot be used: ``len`` counts rows)."""
        return Supervision(**{**self._asdict(), **fields})

    @property
    def n_alternatives(self) -> int:
        """``K``: alternatives stored per point (0 without any)."""
        return 0 if self.alt_x1 is None else int(self.alt_x1.shape[1])

    def __len__(self) -> int:
        return int(self.x1.shape[0])



def supervision_from_points(points: dict[str, np.ndarray]) -> Supervision:
    """Build from a table with keys x1, x2, tau, V1, V2, lam1, lam2 (a dataset's points)."""
    missing = [k for k in ("x1", "x2", "tau", "V1", "V2", "lam1", "lam2") if k not in points]
    if missing:
        raise ValueError(f"supervision table lacks column(s) {missing}")
    f = lambda v: torch.as_tensor(np.asarray(v, dtype=float))  # noqa: E731
    tau = np.asarray(points["tau"], dtype=float).reshape(-1, 1)
    value = np.stack([np.asarray(points["V1"], float), np.asarray(points["V2"], float)], -1)
    return Supervision(x1=f(points["x1"]), x2=f(points["x2"]), tau=f(tau), value=f(value),
                       lam1=f(points["lam1"]), lam2=f(points["lam2"]))


def _with_alternatives(sup: Supervision, points: dict[str, np.ndarray],
                       alternatives: dict[str, np.ndarray]) -> Supervision:
    """Attach a dataset's non-selected equilibria to the points of the same sample and time.

    The points table holds each certified pure sample's grid points in grid
    order, so alternative ``j`` of sample ``s`` lines up row by row with the
    points whose ``sample`` is ``s``.
    """
    n, M = len(sup), sup.x1.shape[1]
    owner = np.asarray(alternatives.get("sample", np.zeros(0)), np.int64)
    sample = np.asarray(points.get("sample", np.zeros(0)), np.int64)
    slot = np.zeros(owner.size, np.int64)  # k-th alternative of its sample
    seen: dict[int, int] = {}
    for j, s in enumerate(owner.tolist()):
        slot[j] = seen.get(s, 0)
        seen[s] = slot[j] + 1
    K = int(slot.max()) + 1 if owner.size else 0
    # each certified sample's grid points are one contiguous block of the points table
    first, start, count = np.unique(sample, return_index=True, return_counts=True)
    ax1, ax2 = np.full((n, K, M), np.nan), np.full((n, K, M), np.nan)
    al1, al2 = np.full((n, K, M), np.nan), np.full((n, K, M), np.nan)
    av = np.full((n, K, 2), np.nan)
    for j, s in enumerate(owner):
        pos = int(np.searchsorted(first, s))
        if pos == first.size or first[pos] != s:
            continue
        rows = np.arange(start[pos], start[pos] + count[pos])
        if rows.size != alternatives["x1"].shape[1]:
            raise ValueError(f"alternative {j} of sample {s}: {alternatives['x1'].shape[1]} grid "
                             f"points against {rows.size} in the points table")
        k = slot[j]
        ax1[rows, k], ax2[rows, k] = alternatives["x1"][j], alternatives["x2"][j]
        al1[rows, k], al2[rows, k] = alternatives["lam1"][j], alternatives["lam2"][j]
        av[rows, k] = alternatives["payoffs"][j]
    f = lambda v: torch.as_tensor(v)  # noqa: E731
    return sup.replace(alt_x1=f(ax1), alt_x2=f(ax2), alt_value=f(av), alt_lam1=f(al1),
                       alt_lam2=f(al2))


def _concat(parts: list[Supervision]) -> Supervision:
    """Concatenate supervision sets, padding the alternatives to the largest ``K``."""
    K = max(p.n_alternatives for p in parts)
    cols = []
    for name in Supervision._fields:
        ts = [getattr(p, name) for p in parts]
        if name.startswith("alt_") and K == 0:
            cols.append(None)
            continue
        if name.startswith("alt_"):
            ts = [_pad_alt(getattr(p, name), getattr(p, "x1" if name != "alt_value" else
                                                                "value"), K) for p in parts]
        cols.append(torch.cat(ts, dim=0))
    return Supervision(*cols)


def _pad_alt(t: torch.Tensor | None, like: torch.Tensor, K: int) -> torch.Tensor:
    n, w = like.shape
    out = torch.full((n, K, w), float("nan"), dtype=like.dtype)
    if t is not None and t.shape[1]:
        out[:, :t.shape[1]] = t
    return out


def _restrict(points: dict[str, np.ndarray], alternatives: dict[str, np.ndarray],
              samples: range) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The points (and alternatives) of the samples ``samples.start <= i < samples.stop``."""
    def keep(owner: Any) -> np.ndarray:
        owner = np.asarray(owner, np.int64)
        return (owner >= samples.start) & (owner < samples.stop)

    m = keep(points.get("sample", np.zeros(0)))
    pts = {k: np.asarray(v)[m] for k, v in points.items()}
    alts: dict[str, np.ndarray] = {}
    if alternatives.get("sample") is not None and np.asarray(alternatives["sample"]).size:
        am = keep(alternatives["sample"])
        alts = {k: np.asarray(alternatives[k])[am]
                for k in ("sample", "x1", "x2", "lam1", "lam2", "payoffs")}
    return pts, alts


def supervision_from_dataset(dataset: Any, game: Any | None = None, *,
                             samples: range | None = None) -> Supervision:
    """Supervision from ground-truth datasets (paths or loaded ``GroundTruthDataset`` objects).

    ``dataset`` is one dataset or a list/tuple of them (e.g. several seeds of
    the same game generated separately): their points are concatenated in the
    order given. Every dataset must hold the same game (and ``game``, if given).
    Non-selected certified equilibria stored in a dataset (format version 2)
    come along as the ``alt_*`` targets of the points of their sample.
    ``samples`` (a ``range`` of sample indices, step 1) keeps only the points of
    those samples of every dataset: how :mod:`pinn.recipe` trains on one block of
    a pool whose other blocks are its validation and held-out states.

    Raises
    ------
    ValueError
        If a dataset's game differs from ``game`` or from the first dataset's,
        or if none of them has certified samples.
    """
    items = list(dataset) if isinstance(dataset, list | tuple) else [dataset]
    if not items:
        raise ValueError("no dataset given")
    parts: list[Supervision] = []
    first_toml = None
    for item in items:
        label = "dataset"
        if isinstance(item, str | Path):
            from swarmocp.dataset import load_dataset

            label, item = str(item), load_dataset(item)
        toml = item.game.to_toml()
        if game is not None and toml != game.to_toml():
            raise ValueError(f"{label}: dataset game {item.game.name!r} does not match the "
                             f"training game {game.name!r} (graph, horizon and alpha must be "
                             f"equal)")
        if first_toml is not None and toml != first_toml:
            raise ValueError(f"{label}: its game differs from the first dataset's (graph, "
                             f"horizon and alpha must be equal)")
        first_toml = toml
        points, alts = item.points, getattr(item, "alternatives", None) or {}
        if samples is not None:
            points, alts = _restrict(points, alts, samples)
        part = supervision_from_points(points)
        if alts.get("sample") is not None and alts["sample"].size:
            part = _with_alternatives(part, points, alts)
        parts.append(part)
    sup = parts[0] if len(parts) == 1 else _concat(parts)
    if len(sup) == 0:
        where = "" if samples is None else f" among samples {samples.start}..{samples.stop - 1}"
        raise ValueError(f"dataset has no certified pure-equilibrium samples to supervise "
                         f"with{where}")
    return sup
