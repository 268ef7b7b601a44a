"""One player's open-loop strategy: a piecewise-constant control and its exact final density."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..game import SwarmGame
from ._sweep import final_state

__all__ = ["Strategy"]


@dataclass(frozen=True, eq=False)
class Strategy:
    """One player's open-loop control ``u`` (K, E) on ``times`` (K+1,) and its final density."""

    times: np.ndarray
    u: np.ndarray
    final: np.ndarray
    origin: str = ""

    @classmethod
    def of(cls, game: SwarmGame, x0: np.ndarray, times: np.ndarray, u: np.ndarray,
           origin: str = "") -> Strategy:
        times = np.asarray(times, dtype=float)
        u = np.asarray(u, dtype=float)
        return cls(times, u, final_state(game, times, u, x0), origin)
