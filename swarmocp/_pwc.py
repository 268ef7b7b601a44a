"""Piecewise-constant controls: exact flows and grid operations (docs/model.md, "Dynamics").

For a fixed control the dynamics are linear, ``dx/dt = A(u) x``, and the
costates obey ``dlam/dt = -A(u)^T lam``. On a piecewise-constant schedule both
integrate exactly with matrix exponentials (:func:`flows`, :func:`forward`,
:func:`backward`). The grid helpers merge, resample and compress schedules.
"""

from __future__ import annotations

import numpy as np

from ._compiled import flows as _flows
from .game import SwarmGame
from .policy import OpenLoopSchedule

__all__ = [
    "backward",
    "compress",
    "expm_batch",
    "flows",
    "forward",
    "merge_times",
    "pair_schedule",
    "resample",
    "switching_times",
]


def expm_batch(A: np.ndarray) -> np.ndarray:
    """Matrix exponential of a batch ``(..., M, M)`` by scaling and squaring a Taylor series.

    The compiled kernel :func:`swarmocp._compiled.flows.expm_batch`: the batch is scaled
    by its largest 1-norm to at most 1/4 and summed to order 12, so the truncation
    error is below 1e-17 relative; generators of this game are small and dense, where
    this is faster than :func:`scipy.linalg.expm` and as accurate.
    """
    A = np.asarray(A, dtype=float)
    M = A.shape[-1]
    if A.size == 0:
        return np.broadcast_to(np.eye(M), A.shape).copy()
    flat = np.ascontiguousarray(A.reshape(-1, M, M))
    return _flows.expm_batch(flat).reshape(A.shape)


def flows(game: SwarmGame, times: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Transition matrices ``P_k = expm((t_{k+1} - t_k) A(u_k))``, shape ``(K, M, M)``."""
    h = np.diff(np.asarray(times, dtype=float))
    return expm_batch(game.graph.generator(u) * h[:, None, None])


def forward(P: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """States on the grid, ``x_{k+1} = P_k x_k``, shape ``(K+1, M)`` (compiled:
    :func:`swarmocp._compiled.flows.chain_forward`)."""
    P = np.ascontiguousarray(P, dtype=float)
    x0 = np.ascontiguousarray(np.asarray(x0, dtype=float)[None, :])
    return _flows.chain_forward(P, x0, False)[0]


def backward(P: np.ndarray, lam_T: np.ndarray) -> np.ndarray:
    """Costates on the grid, ``lam_k = P_k^T lam_{k+1}``, shape ``(K+1, M)`` (compiled:
    :func:`swarmocp._compiled.flows.chain_backward`)."""
    PT = np.ascontiguousarray(np.swapaxes(np.asarray(P, dtype=float), -1, -2)[None])
    return _flows.chain_backward(PT, np.ascontiguousarray(np.asarray(lam_T, float)[None, :]))[0]


def merge_times(*grids: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """Union of interval boundaries (boundaries closer than ``tol`` are merged)."""
    t = np.unique(np.concatenate([np.asarray(g, dtype=float) for g in grids]))
    keep = np.concatenate([[True], np.diff(t) > tol])
    t = t[keep]
    t[-1] = max(float(g[-1]) for g in grids)
    return t


def resample(times: np.ndarray, u: np.ndarray, new_times: np.ndarray) -> np.ndarray:
    """Piecewise-constant controls ``u`` (K, E) on ``times`` re-expressed on a finer grid."""
    mids = 0.5 * (new_times[:-1] + new_times[1:])
    k = np.clip(np.searchsorted(times, mids, side="right") - 1, 0, len(times) - 2)
    return np.asarray(u, dtype=float)[k]


def pair_schedule(times_a: np.ndarray, u_a: np.ndarray, times_b: np.ndarray,
                  u_b: np.ndarray) -> OpenLoopSchedule:
    """Two players' piecewise-constant controls as one schedule on their merged grid.

    Parameters
    ----------
    times_a, times_b : ndarray, shapes (Ka+1,), (Kb+1,)
        Interval boundaries of player 1's and player 2's controls.
    u_a, u_b : ndarray, shapes (Ka, E), (Kb, E)
        The controls, one row per interval.

    Returns
    -------
    OpenLoopSchedule
        ``times`` = :func:`merge_times` of both grids, ``u1``, ``u2`` resampled onto it.
    """
    grid = merge_times(times_a, times_b)
    return OpenLoopSchedule(times=grid, u1=resample(times_a, u_a, grid),
                            u2=resample(times_b, u_b, grid))


def switching_times(times: np.ndarray, u: np.ndarray, tol: float = 1e-12) -> list[np.ndarray]:
    """Per edge, the interior boundaries where the control changes value."""
    u = np.asarray(u, dtype=float)
    change = np.abs(np.diff(u, axis=0)) > tol  # (K-1, E)
    return [np.asarray(times[1:-1][change[:, e]], dtype=float) for e in range(u.shape[1])]


def compress(times: np.ndarray, u: np.ndarray, tol: float = 1e-14) -> tuple[np.ndarray, np.ndarray]:
    """Merge neighbouring intervals with equal controls."""
    if u.shape[0] < 2 or bool(np.all(np.abs(np.diff(u, axis=0)).max(axis=1) > tol)):
        return np.array(times, dtype=float), np.array(u, dtype=float)  # nothing to merge
    keep = [0]
    for k in range(1, u.shape[0]):
        if np.max(np.abs(u[k] - u[keep[-1]])) > tol:
            keep.append(k)
    new_t = np.concatenate([times[keep], times[-1:]])
    return new_t, u[keep]
