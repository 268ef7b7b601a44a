"""Exact piecewise-constant flows and the exact bang-bang costate sweep (DESIGN.md §1).

For a fixed control the dynamics are linear, ``dx/dt = A(u) x``, and the
costates obey ``dlam/dt = -A(u)^T lam``. On a piecewise-constant schedule both
integrate exactly with matrix exponentials (:func:`flows`, :func:`forward`,
:func:`backward`).

The key structural fact used by the best response and the shooting solver:
with the bang-bang law ``u_e = u_max`` if ``lam_t > lam_s`` else ``u_min``
(the sign of ``sigma_e = x_s (lam_t - lam_s)`` does not depend on ``x_s >
0``), the costate equation no longer involves the state. Given a terminal
costate ``c``, :func:`extremal_control` integrates it backward *exactly*,
locating every switching time by root finding on the exact flow. The result
is the control that maximizes the linear terminal payoff ``c . x(T)`` over all
admissible controls, from every initial density at once (it is the dynamic
programming solution of the controlled Markov chain whose generator is
``A(u)``). This is the "linear maximization oracle" over a player's
reachable set.
"""

from __future__ import annotations

import numpy as np

from .game import SwarmGame

__all__ = [
    "backward",
    "compress",
    "expm_batch",
    "extremal_control",
    "final_state",
    "flows",
    "forward",
    "merge_times",
    "resample",
    "switching_times",
]

_TAYLOR_ORDER = 12
_ROOT_ORDER = 12


def expm_batch(A: np.ndarray) -> np.ndarray:
    """Matrix exponential of a batch ``(..., M, M)`` by scaling and squaring a Taylor series.

    Scaled to 1-norm <= 1/4 and summed to order 12, so the truncation error is
    below 1e-17 relative; generators of this game are small and dense, where
    this is faster than :func:`scipy.linalg.expm` and as accurate.
    """
    A = np.asarray(A, dtype=float)
    M = A.shape[-1]
    if A.size == 0:
        return np.broadcast_to(np.eye(M), A.shape).copy()
    nrm = float(np.abs(A).sum(axis=-2).max())
    s = int(np.ceil(np.log2(nrm / 0.25))) if nrm > 0.25 else 0
    X = A / (2.0 ** s)
    eye = np.eye(M)
    out = eye + X / _TAYLOR_ORDER
    for k in range(_TAYLOR_ORDER - 1, 0, -1):
        out = eye + (X @ out) / k
    for _ in range(s):
        out = out @ out
    return out


def flows(game: SwarmGame, times: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Transition matrices ``P_k = expm((t_{k+1} - t_k) A(u_k))``, shape ``(K, M, M)``."""
    h = np.diff(np.asarray(times, dtype=float))
    return expm_batch(game.graph.generator(u) * h[:, None, None])


def forward(P: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """States on the grid, ``x_{k+1} = P_k x_k``, shape ``(K+1, M)``."""
    xs = [np.asarray(x0, dtype=float)]
    for Pk in P:
        xs.append(Pk @ xs[-1])
    return np.stack(xs)


def backward(P: np.ndarray, lam_T: np.ndarray) -> np.ndarray:
    """Costates on the grid, ``lam_k = P_k^T lam_{k+1}``, shape ``(K+1, M)``."""
    lams = [np.asarray(lam_T, dtype=float)]
    for Pk in P[::-1]:
        lams.append(Pk.T @ lams[-1])
    return np.stack(lams[::-1])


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


def switching_times(times: np.ndarray, u: np.ndarray, tol: float = 1e-12) -> list[np.ndarray]:
    """Per edge, the interior boundaries where the control changes value."""
    u = np.asarray(u, dtype=float)
    change = np.abs(np.diff(u, axis=0)) > tol  # (K-1, E)
    return [np.asarray(times[1:-1][change[:, e]], dtype=float) for e in range(u.shape[1])]


def compress(times: np.ndarray, u: np.ndarray, tol: float = 1e-14) -> tuple[np.ndarray, np.ndarray]:
    """Merge neighbouring intervals with equal controls."""
    keep = [0]
    for k in range(1, u.shape[0]):
        if np.max(np.abs(u[k] - u[keep[-1]])) > tol:
            keep.append(k)
    new_t = np.concatenate([times[keep], times[-1:]])
    return new_t, u[keep]


_PATTERNS: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
_PATTERNS_MAX = 4096
_ORDERS = np.arange(12 + 1)


def _pattern_data(game: SwarmGame, pat: np.ndarray, delta: float, n: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For one bang-bang pattern (cached per game): ``A(u)^T``, the step flows
    ``expm(j delta A^T)`` for ``j = 1..n`` and the Taylor terms ``(A^T)^k / k!``."""
    key = (game, pat.tobytes(), delta, n)
    out = _PATTERNS.get(key)
    if out is None:
        g = game.graph
        AT = g.generator(np.where(pat, g.u_max_array, g.u_min_array)).T
        Q = expm_batch(AT * delta)
        P = np.empty((n, *Q.shape))
        P[0] = Q
        for j in range(1, n):
            P[j] = P[j - 1] @ Q
        terms = np.empty((_ROOT_ORDER + 1, *AT.shape))
        terms[0] = np.eye(AT.shape[0])
        for k in range(1, _ROOT_ORDER + 1):
            terms[k] = terms[k - 1] @ AT / k
        if len(_PATTERNS) >= _PATTERNS_MAX:
            _PATTERNS.clear()
        out = (AT, P, terms)
        _PATTERNS[key] = out
    return out


class _series:
    """``s -> expm(s A) v`` by its Taylor series (exact to rounding for ``s |A| <= 1/4``)."""

    def __init__(self, terms: np.ndarray, v: np.ndarray):
        self.V = terms @ v  # (order + 1, M)

    def __call__(self, s: float) -> np.ndarray:
        return (s ** _ORDERS) @ self.V


def final_state(game: SwarmGame, times: np.ndarray, u: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """``x(T)`` under a piecewise-constant control, exactly.

    Bang-bang arcs (every rate at a bound) reuse the cached step flows of their
    pattern plus the series for the remainder; other arcs use :func:`flows`.
    """
    g = game.graph
    lo, hi = g.u_min_array, g.u_max_array
    u = np.asarray(u, dtype=float)
    at_hi = u == hi
    if not np.all(at_hi | (u == lo)):
        return forward(flows(game, times, u), x0)[-1]
    T = game.horizon
    rate = float(np.max(np.abs(g.generator(hi)).sum(axis=0)))
    n_steps = max(128, int(np.ceil(T * rate / 0.25)))
    delta = T / n_steps
    x = np.asarray(x0, dtype=float)
    active = hi > lo
    for k, h in enumerate(np.diff(np.asarray(times, dtype=float))):
        _, P, terms = _pattern_data(game, at_hi[k] & active, delta, n_steps)
        j = min(int(h / delta), n_steps)
        if j > 0:
            x = x @ P[j - 1]  # expm(j delta A) x = (expm(j delta A^T))^T x
        r = h - j * delta
        if r > 0:
            x = (r ** _ORDERS) @ (x @ terms)
    return x


def _horner(coef: list[float], s: float) -> float:
    out = 0.0
    for c in coef:
        out = out * s + c
    return out


def _bracketed_root(coef: list[float], a: float, b: float, fa: float, fb: float,
                    xtol: float) -> float:
    """Root of a polynomial with a sign change on ``[a, b]`` (Illinois regula falsi)."""
    side = 0
    for _ in range(200):
        if b - a <= xtol:
            break
        m = (a * fb - b * fa) / (fb - fa)
        if not a < m < b:
            m = 0.5 * (a + b)
        fm = _horner(coef, m)
        if fm == 0.0:
            return m
        if (fm > 0) == (fb > 0):
            b, fb = m, fm
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = m, fm
            if side == 1:
                fb *= 0.5
            side = 1
    return 0.5 * (a + b) if abs(fa) > 0 and abs(fb) > 0 else (a if fa == 0 else b)


def extremal_control(game: SwarmGame, c: np.ndarray, *, n_steps: int = 128,
                     max_switches: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The bang-bang control maximizing ``c . x(T)``, with exact switching times.

    Integrates ``dlam/dt = -A(u(lam))^T lam``, ``lam(T) = c``, backward with
    the hard law ``u_e = u_max_e`` if ``lam_t(e) > lam_s(e)`` else ``u_min_e``
    (ties: the backward derivative decides, then the current arc is kept).
    Sign changes of ``lam_t - lam_s`` are detected on steps of ``T / n_steps``
    (evaluated at once from cached powers of the step's exact flow); each
    switching time is then located by regula falsi on the exact flow (to
    ~1e-15 T). Two switches of one edge within a single step would be missed;
    the control returned is admissible regardless, and callers evaluate it
    exactly.

    Parameters
    ----------
    game : SwarmGame
    c : ndarray, shape (M,)
        Terminal costate (payoff gradient).

    Returns
    -------
    times : ndarray, shape (K+1,)
    u : ndarray, shape (K, E)
        Piecewise-constant bang-bang control, one row per arc.
    """
    g = game.graph
    T = game.horizon
    D = g.incidence
    lo, hi = g.u_min_array, g.u_max_array
    active = hi > lo
    lam = np.asarray(c, dtype=float).copy()
    scale = max(float(np.max(np.abs(lam @ D))), 1e-300)
    tie = 1e-13 * scale
    # steps short enough for the root polynomials: delta |A(u)|_1 <= 1/4
    rate = float(np.max(np.abs(g.generator(hi)).sum(axis=0)))
    n_steps = max(n_steps, int(np.ceil(T * rate / 0.25)))
    delta = T / n_steps
    max_switches = 20 * g.n_edges + 50 if max_switches is None else max_switches

    def generator_T(pat: np.ndarray) -> np.ndarray:
        return g.generator(np.where(pat, hi, lo)).T

    dl0 = lam @ D
    pat = (dl0 > tie) & active
    if np.any((np.abs(dl0) <= tie) & active):  # ties at T: the backward derivative decides
        probe = expm_batch(generator_T(active & (dl0 >= -tie)) * 1e-7) @ lam
        pat = np.where(np.abs(dl0) <= tie, (probe @ D - dl0) > 0, pat) & active
    t = T
    arcs_t: list[float] = [T]
    arcs_u: list[np.ndarray] = []
    n_sw = 0
    while t > 1e-15 * T:
        n_rem = int(np.ceil(t / delta - 1e-9))
        _, P, terms = _pattern_data(game, pat, delta, n_steps)
        # full steps first (cached flows); the last, partial step only if nothing switched
        L = P[:n_rem - 1] @ lam if n_rem > 1 else np.empty((0, lam.size))
        dl = L @ D
        newpat = np.where(np.abs(dl) <= tie, pat[None, :], dl > tie) & active
        changed = np.flatnonzero(np.any(newpat != pat[None, :], axis=1))
        if changed.size == 0 or n_sw >= max_switches:
            base = L[-1] if n_rem > 1 else lam
            lam_end = _series(terms, base)(t - (n_rem - 1) * delta)
            L = np.concatenate([L, lam_end[None]])
            dl_end = lam_end @ D
            np_end = np.where(np.abs(dl_end) <= tie, pat, dl_end > tie) & active
            newpat = np.concatenate([newpat, np_end[None]])
            if n_sw >= max_switches or np.array_equal(np_end, pat):
                lam, t = lam_end, 0.0
                break
            changed = np.array([n_rem - 1])
        j = int(changed[0])
        lam_a = lam if j == 0 else L[j - 1]
        t_a = t - j * delta
        step = min(delta, t_a)
        lam_b = L[j]
        flipped = np.flatnonzero(newpat[j] != pat)
        dl_a = lam_a @ D
        # Within one step lam(s) = sum_k s^k AT^k lam_a / k! (s |AT| <= 1/4: the series to
        # order 12 is exact to rounding), so the differences are polynomials in s.
        ser = _series(terms, lam_a)
        Pd = ser.V @ D  # (order+1, E)
        best = step
        for e in flipped:
            coef = [float(v) for v in Pd[::-1, e]]
            fa, fb = float(dl_a[e]), _horner(coef, step)
            if fa == 0.0:
                root = 0.0
            elif (fa > 0) == (fb > 0):
                continue
            else:
                root = _bracketed_root(coef, 0.0, step, fa, fb, 1e-15 * T)
            best = min(best, root)
        lam = ser(best) if best < step else lam_b
        t = t_a - best
        arcs_u.append(np.where(pat, hi, lo))
        arcs_t.append(t)
        dl = lam @ D
        pat = pat.copy()
        for e in flipped:
            # the edges whose difference crossed (or sits on) zero at the switch flip
            if abs(dl[e]) <= max(tie, 1e-12 * scale) or np.sign(dl[e]) != np.sign(dl_a[e]):
                pat[e] = newpat[j][e]
        n_sw += 1
    arcs_u.append(np.where(pat, hi, lo))
    arcs_t.append(0.0)
    times = np.array(arcs_t[::-1])
    u = np.array(arcs_u[::-1])
    # drop zero-length arcs created by switches exactly at a step boundary
    keep = np.diff(times) > 1e-14 * T
    times = np.concatenate([times[:-1][keep], times[-1:]])
    u = u[keep]
    times[0], times[-1] = 0.0, T
    return compress(times, u)
