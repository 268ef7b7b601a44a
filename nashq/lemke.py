"""Batched Lemke-Howson for bimatrix games, in numpy (von Stengel's labelled tableaux).

nashpy's ``Game.lemke_howson`` pivots with integer arithmetic on float data;
on random 16x16 float games (nashpy 0.0.43) it returned strategy vectors of
the wrong length and, on one game, did not terminate in a minute. This is a
float-tableau implementation with normalized pivots, a pivot cap and an
explicit ``ok`` flag, vectorized over a batch of games; every result is
checked as a mutual best response by the caller (:mod:`nashq.stage`).

Formulation (von Stengel 2002, "Computing equilibria for two-person games"):
with positive payoffs, ``Q = {y >= 0 : A y <= 1}`` (column player, slacks
``r``) and ``P = {x >= 0 : B^T x <= 1}`` (row player, slacks ``s``). Labels
``0..n-1`` are the row strategies (``x_i`` and ``r_i``), ``n..n+m-1`` the
column strategies (``y_j`` and ``s_j``). Both tableaux store their columns in
label order, so "let label ``l`` enter" is "pivot on column ``l``".
"""

from __future__ import annotations

import numpy as np

__all__ = ["lemke_howson_batch"]

#: Entries below this are treated as zero in the ratio test.
PIVOT_EPS = 1e-12


def _pivot(T: np.ndarray, basis: np.ndarray, col: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One pivot per game: column ``col[b]`` enters ``T[b]``; returns (leaving label, ok)."""
    ar = np.arange(T.shape[0])
    c = T[ar, :, col]  # (N, rows)
    rhs = T[:, :, -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(c > PIVOT_EPS, rhs / c, np.inf)
    ok = np.isfinite(ratio).any(axis=1)
    # Ties (degenerate vertices) go to the smallest row within a relative tolerance.
    rmin = ratio.min(axis=1, keepdims=True)
    tie = ratio <= rmin + 1e-12 * (1.0 + np.abs(np.where(np.isfinite(rmin), rmin, 0.0)))
    r = np.argmax(tie, axis=1)
    piv = c[ar, r]
    piv = np.where(ok, piv, 1.0)
    row = T[ar, r, :] / piv[:, None]
    T -= c[:, :, None] * row[:, None, :]
    T[ar, r, :] = row
    leaving = basis[ar, r].copy()
    basis[ar, r] = col
    return leaving, ok


def lemke_howson_batch(A: np.ndarray, B: np.ndarray, label: int | np.ndarray = 0, *,
                       max_pivots: int | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lemke-Howson from the artificial equilibrium, dropping ``label``, for a batch of games.

    Parameters
    ----------
    A, B : ndarray, shape (N, n, m)
        Payoffs of the row and the column player.
    label : int or ndarray of int, shape (N,)
        Initially dropped label in ``0..n+m-1`` (row strategies first).
    max_pivots : int, optional
        Pivot cap (default ``20 (n + m)``); games that hit it come back with
        ``ok = False`` (possible in degenerate games, where ties may cycle).

    Returns
    -------
    sigma1 : ndarray, shape (N, n)
    sigma2 : ndarray, shape (N, m)
    ok : ndarray of bool, shape (N,)
        The path ended at a fully labelled vertex. Callers still verify the
        pair is an equilibrium (rounding in degenerate games).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    N, n, m = A.shape
    L = n + m
    lab = np.broadcast_to(np.asarray(label, dtype=int), (N,)).copy()
    if np.any((lab < 0) | (lab >= L)):
        raise ValueError(f"`label` must be in [0, {L - 1}]; got {label!r}")
    if max_pivots is None:
        max_pivots = 20 * L
    # Shift payoffs to be positive (equilibria are invariant to adding a constant).
    A1 = A - A.min(axis=(1, 2), keepdims=True) + 1.0
    B1 = B - B.min(axis=(1, 2), keepdims=True) + 1.0
    T1 = np.zeros((N, n, L + 1))  # Q: [I_n | A] [r; y] = 1
    T1[:, :, :n] = np.eye(n)
    T1[:, :, n:L] = A1
    T1[:, :, L] = 1.0
    T2 = np.zeros((N, m, L + 1))  # P: [B^T | I_m] [x; s] = 1
    T2[:, :, :n] = np.swapaxes(B1, 1, 2)
    T2[:, :, n:L] = np.eye(m)
    T2[:, :, L] = 1.0
    basis1 = np.broadcast_to(np.arange(n), (N, n)).copy()
    basis2 = np.broadcast_to(np.arange(n, L), (N, m)).copy()
    entering = lab.copy()
    in_p = lab < n  # a row label enters the row player's tableau P first
    active = np.ones(N, dtype=bool)
    ok = np.ones(N, dtype=bool)
    for _ in range(max_pivots):
        if not active.any():
            break
        for use_p in (True, False):
            idx = np.nonzero(active & (in_p == use_p))[0]
            if idx.size == 0:
                continue
            T, basis = (T2, basis2) if use_p else (T1, basis1)
            Tsub, bsub = T[idx], basis[idx]
            leaving, good = _pivot(Tsub, bsub, entering[idx])
            T[idx], basis[idx] = Tsub, bsub
            ok[idx] &= good
            finished = (leaving == lab[idx]) | ~good
            entering[idx] = leaving
            active[idx[finished]] = False
        in_p = ~in_p
    ok &= ~active
    ar = np.arange(N)[:, None]
    x = np.zeros((N, L))
    y = np.zeros((N, L))
    x[ar, basis2] = T2[:, :, L]
    y[ar, basis1] = T1[:, :, L]
    x, y = np.clip(x[:, :n], 0.0, None), np.clip(y[:, n:], 0.0, None)
    sx, sy = x.sum(1, keepdims=True), y.sum(1, keepdims=True)
    ok &= (sx[:, 0] > 0) & (sy[:, 0] > 0)
    sx[sx <= 0] = 1.0
    sy[sy <= 0] = 1.0
    return x / sx, y / sy, ok
