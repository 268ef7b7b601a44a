"""The exact bang-bang costate sweep and exact final states (docs/model.md, "Bang-bang law").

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

import math

import numpy as np

from .._pwc import compress, expm_batch, flows, forward
from ..game import SwarmGame

__all__ = ["clear_memo", "extremal_control", "final_state"]

_ROOT_ORDER = 12

#: Step flows tabulated per pattern, ``Q^1 .. Q^L``; longer arcs are scanned ``L`` steps at
#: a time from the arc's start (so a result never depends on what the cache holds). ``L``
#: is fixed per game and step: the whole horizon where its table takes at most
#: ``BLOCK_BYTES``, else at least ``BLOCK``. A new pattern of a large graph then costs
#: ``BLOCK`` products instead of one per step of the horizon (most of its patterns are met
#: once, on an arc of a few steps); a small graph scans a whole arc in one product.
BLOCK = 16
BLOCK_BYTES = 128 * 2 ** 10

#: Up to this many vertices a pattern also tabulates ``(A^T)^k / k!`` (one product per
#: series); above, a series takes 12 matrix-vector products (patterns are met a few times).
TERMS_MAX_M = 12

#: Memory cap of the pattern tables (bytes, all games together; the tables are emptied
#: when it is reached: a recomputed entry is identical).
PATTERN_BYTES = 256 * 2 ** 20

_PATTERN_USED = [0]
_ORDERS = np.arange(_ROOT_ORDER + 1)


class _Pattern:
    """One bang-bang pattern's cached data (see :func:`_pattern_data`)."""

    __slots__ = ("AT", "P", "PD", "terms")

    def __init__(self, AT: np.ndarray, delta: float, src: np.ndarray, dst: np.ndarray,
                 block: int):
        self.AT = AT
        Q = expm_batch(AT * delta)
        P = np.empty((block, *AT.shape))
        P[0] = Q
        for j in range(1, block):
            P[j] = P[j - 1] @ Q
        self.P = P
        self.PD = (P[:, dst, :] - P[:, src, :]).reshape(-1, AT.shape[0])
        self.terms: np.ndarray | None = None
        if AT.shape[0] <= TERMS_MAX_M:  # small graphs reuse patterns: tabulate the series
            terms = np.empty((_ROOT_ORDER + 1, *AT.shape))
            terms[0] = np.eye(AT.shape[0])
            for k in range(1, _ROOT_ORDER + 1):
                terms[k] = terms[k - 1] @ AT / k
            self.terms = terms
        _PATTERN_USED[0] += AT.nbytes + P.nbytes + self.PD.nbytes + (
            0 if self.terms is None else self.terms.nbytes)


_PATTERNS: dict[SwarmGame, dict[tuple, _Pattern]] = {}


def _pattern_table(game: SwarmGame) -> dict[tuple, _Pattern]:
    """The per-game cache of :func:`_pattern_data` (look it up once per sweep)."""
    per_game = _PATTERNS.get(game)
    if per_game is None:
        if len(_PATTERNS) >= 64:
            _PATTERNS.clear()
            _PATTERN_USED[0] = 0
        per_game = _PATTERNS[game] = {}
    return per_game


def _pattern_data(game: SwarmGame, pat: np.ndarray, delta: float,
                  per_game: dict[tuple, _Pattern] | None = None) -> _Pattern:
    """For one bang-bang pattern (cached per game): ``AT = A(u)^T``, the step flows
    ``P[j] = expm((j+1) delta A^T)`` for ``j < L`` (see :data:`BLOCK`), and the stacked
    rows ``PD = D^T P[j]`` (shape ``(L E, M)``: the switching-function
    differences ``lam_t - lam_s`` after ``j+1`` steps in one matrix-vector product,
    gathered as rows ``P[j][t] - P[j][s]``)."""
    if per_game is None:
        per_game = _pattern_table(game)
    key = (pat.tobytes(), delta)
    out = per_game.get(key)
    if out is None:
        if _PATTERN_USED[0] > PATTERN_BYTES:
            for table in _PATTERNS.values():
                table.clear()
            _PATTERN_USED[0] = 0
        g = game.graph
        AT = g.generator(np.where(pat, g.u_max_array, g.u_min_array)).T
        M, E = g.n_vertices, g.n_edges
        n = max(1, math.ceil(game.horizon / delta - 1e-9))
        block = min(n, max(BLOCK, BLOCK_BYTES // (8 * M * (M + E))))
        out = per_game[key] = _Pattern(AT, delta, g.sources, g.targets, block)
    return out


def _power_apply(entry: _Pattern, j: int, v: np.ndarray) -> np.ndarray:
    """``v Q^j`` (i.e. ``expm(j delta A) v`` for a state row ``v``), a block at a time."""
    while j > 0:
        b = min(j, entry.P.shape[0])
        v = v @ entry.P[b - 1]
        j -= b
    return v


_STEPS: dict[tuple, int] = {}


def _n_steps(game: SwarmGame, n_steps: int) -> int:
    """Steps short enough for the root polynomials: ``delta |A(u)|_1 <= 1/4`` (cached)."""
    key = (game, n_steps)
    out = _STEPS.get(key)
    if out is None:
        g = game.graph
        rate = float(np.max(np.abs(g.generator(g.u_max_array)).sum(axis=0)))
        out = max(n_steps, int(np.ceil(game.horizon * rate / 0.25)))
        _STEPS[key] = out
    return out


def _taylor(entry: _Pattern, v: np.ndarray, left: bool = False) -> np.ndarray:
    """Rows ``V_k = (A^T)^k v / k!`` (``left``: ``v (A^T)^k / k!``), ``k = 0..12``, shape
    (13, M), for the pattern ``entry`` of :func:`_pattern_data`: ``expm(s A^T) v =
    sum_k s^k V_k`` (exact to rounding for ``s |A| <= 1/4``): one product with the
    tabulated terms (small graphs), else twelve matrix-vector products."""
    T = entry.terms
    if T is not None:
        return v @ T if left else (T.reshape(-1, T.shape[-1]) @ v).reshape(T.shape[:2])
    AT = entry.AT
    V = np.empty((_ROOT_ORDER + 1, v.shape[0]))
    V[0] = v
    for k in range(1, _ROOT_ORDER + 1):
        V[k] = (V[k - 1] @ AT if left else AT @ V[k - 1]) / k
    return V


#: Memo of exact results (:func:`final_state`, :func:`extremal_control`) keyed by the
#: game and the bytes of the inputs. Both functions are deterministic, so a hit returns
#: exactly what a recomputation would (results do not depend on the cache's state).
_MEMO: dict[tuple, tuple[np.ndarray, ...]] = {}
_MEMO_MAX = 20000


def clear_memo() -> None:
    """Forget the memoized exact results (e.g. between timed runs of a benchmark).

    Results never depend on the memo; only the time of a repeated computation does.
    """
    _MEMO.clear()


def _memo_put(key: tuple, value: tuple[np.ndarray, ...]) -> None:
    if len(_MEMO) >= _MEMO_MAX:
        _MEMO.clear()
    for v in value:
        v.setflags(write=False)
    _MEMO[key] = value


def final_state(game: SwarmGame, times: np.ndarray, u: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """``x(T)`` under a piecewise-constant control, exactly (a fresh array; memoized).

    Bang-bang arcs (every rate at a bound) reuse the cached step flows of their
    pattern plus the series for the remainder; other arcs use :func:`flows`.
    """
    times = np.ascontiguousarray(times, dtype=float)
    u = np.ascontiguousarray(u, dtype=float)
    x0 = np.ascontiguousarray(x0, dtype=float)
    key = ("final", game, u.shape, times.tobytes(), u.tobytes(), x0.tobytes())
    hit = _MEMO.get(key)
    if hit is None:
        hit = (np.asarray(_final_state(game, times, u, x0), dtype=float),)
        _memo_put(key, hit)
    return hit[0].copy()


def _final_state(game: SwarmGame, times: np.ndarray, u: np.ndarray, x0: np.ndarray
                 ) -> np.ndarray:
    g = game.graph
    lo, hi = g.u_min_array, g.u_max_array
    u = np.asarray(u, dtype=float)
    at_hi = u == hi
    if not np.all(at_hi | (u == lo)):
        return forward(flows(game, times, u), x0)[-1]
    T = game.horizon
    n_steps = _n_steps(game, 128)
    delta = T / n_steps
    x = np.asarray(x0, dtype=float)
    active = hi > lo
    table = _pattern_table(game)
    for k, h in enumerate(np.diff(np.asarray(times, dtype=float))):
        entry = _pattern_data(game, at_hi[k] & active, delta, table)
        j = min(int(h / delta), n_steps)
        x = _power_apply(entry, j, x)  # expm(j delta A) x = x expm(j delta A^T)
        r = h - j * delta
        if r > 0:
            x = (r ** _ORDERS) @ _taylor(entry, x, left=True)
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
    """The bang-bang control maximizing ``c . x(T)`` (memoized; see :func:`_extremal_control`).

    Returns fresh arrays ``(times (K+1,), u (K, E))``.
    """
    c = np.ascontiguousarray(c, dtype=float)
    key = ("extremal", game, c.tobytes(), n_steps, max_switches)
    hit = _MEMO.get(key)
    if hit is None:
        hit = _extremal_control(game, c, n_steps=n_steps, max_switches=max_switches)
        _memo_put(key, hit)
    return hit[0].copy(), hit[1].copy()


def _extremal_control(game: SwarmGame, c: np.ndarray, *, n_steps: int = 128,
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
    n_steps = _n_steps(game, n_steps)
    delta = T / n_steps
    E = D.shape[1]
    max_switches = 20 * g.n_edges + 50 if max_switches is None else max_switches

    def generator_T(pat: np.ndarray) -> np.ndarray:
        return g.generator(np.where(pat, hi, lo)).T

    table = _pattern_table(game)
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
        n_rem = math.ceil(t / delta - 1e-9)
        entry = _pattern_data(game, pat, delta, table)
        m = n_rem - 1
        j = -1
        # full steps first, a block of tabulated flows at a time; the last, partial step
        # only if nothing switched
        done, lam_c = 0, lam
        P = entry.P
        while done < m:
            nb = min(P.shape[0], m - done)
            if n_sw < max_switches:
                dl = (entry.PD[:nb * E] @ lam_c).reshape(nb, E)
                newpat = np.where(np.abs(dl) <= tie, pat, dl > tie) & active
                changed = np.flatnonzero((newpat != pat).any(axis=1))
                if changed.size:
                    i = int(changed[0])
                    j = done + i
                    newpat_j = newpat[i]
                    lam_a = lam_c if i == 0 else P[i - 1] @ lam_c
                    lam_b = P[i] @ lam_c
                    break
            lam_c = P[nb - 1] @ lam_c
            done += nb
        if j < 0:
            base = lam_c
            lam_end = (t - m * delta) ** _ORDERS @ _taylor(entry, base)
            if n_sw >= max_switches:
                lam, t = lam_end, 0.0
                break
            dl_end = lam_end @ D
            newpat_j = np.where(np.abs(dl_end) <= tie, pat, dl_end > tie) & active
            if np.array_equal(newpat_j, pat):
                lam, t = lam_end, 0.0
                break
            j = m
            lam_a, lam_b = base, lam_end
        t_a = t - j * delta
        step = min(delta, t_a)
        flipped = np.flatnonzero(newpat_j != pat)
        dl_a = lam_a @ D
        # Within one step lam(s) = sum_k s^k AT^k lam_a / k! (s |AT| <= 1/4: the series to
        # order 12 is exact to rounding), so the differences are polynomials in s.
        V = _taylor(entry, lam_a)
        Pd = V @ D  # (order+1, E)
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
        lam = best ** _ORDERS @ V if best < step else lam_b
        t = t_a - best
        arcs_u.append(np.where(pat, hi, lo))
        arcs_t.append(t)
        dl = lam @ D
        pat = pat.copy()
        for e in flipped:
            # the edges whose difference crossed (or sits on) zero at the switch flip
            if abs(dl[e]) <= max(tie, 1e-12 * scale) or np.sign(dl[e]) != np.sign(dl_a[e]):
                pat[e] = newpat_j[e]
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
