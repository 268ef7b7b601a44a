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
    """

    x1: torch.Tensor
    x2: torch.Tensor
    tau: torch.Tensor
    value: torch.Tensor
    lam1: torch.Tensor
    lam2: torch.Tensor

    def to(self, device: torch.device, dtype: torch.dtype) -> Supervision:
        return Supervision(*(t.to(device=device, dtype=dtype) for t in self))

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


def supervision_from_dataset(dataset: Any, game: Any | None = None) -> Supervision:
    """Supervision from ground-truth datasets (paths or loaded ``GroundTruthDataset`` objects).

    ``dataset`` is one dataset or a list/tuple of them (e.g. several seeds of
    the same game generated separately): their points are concatenated in the
    order given. Every dataset must hold the same game (and ``game``, if given).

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
        parts.append(supervision_from_points(item.points))
    sup = parts[0] if len(parts) == 1 else Supervision(
        *(torch.cat(cols, dim=0) for cols in zip(*parts, strict=True)))
    if len(sup) == 0:
        raise ValueError("dataset has no certified pure-equilibrium samples to supervise with")
    return sup
