"""Stage-game Nash equilibria: one adapter around ``nashpy.Game`` and a batched solver.

The equilibrium check (:func:`is_equilibrium`) and the batched Lemke-Howson
solver are the project's shared ones, from :mod:`swarmocp.bimatrix`.

The Nash-Q target needs, at every sampled next state, a Nash equilibrium of
the bimatrix stage game ``(Q_1(s'), Q_2(s'))`` (paper, Section "Multi-Agent
RL using Nash Q-Learning"). This module fixes what "the" equilibrium is.

Methods
-------
``"support"``
    nashpy's support enumeration, as in the paper: every pair of supports of
    equal size (nashpy also visits unequal sizes; their indifference systems
    are not square and are rejected). All equilibria it finds are candidates.
``"lemke-howson"``
    For games where support enumeration is intractable (``sum_k C(n,k)
    C(m,k)`` support pairs: 69 for 4x4, about 6e8 for 16x16): pure equilibria
    first, else the Lemke-Howson path dropping label 0, 1, ... until a
    verified equilibrium (:func:`swarmocp.bimatrix.lemke_howson_batch`, the
    project's one batched solver, lexicographic ratio test; nashpy's own
    Lemke-Howson pivots with integer arithmetic on float data and returned
    wrong-length vectors, or did not terminate, on float 16x16 games).
``"auto"``
    ``"support"`` when there are at most :data:`MAX_SUPPORT_PAIRS` support
    pairs (games up to 6x6), else ``"lemke-howson"``.

Selection rule (several equilibria)
-----------------------------------
Among the candidates, the one with the largest welfare ``v_1 + v_2``; ties
(within :data:`WELFARE_TIE` relative to the payoff scale) go to the first in
enumeration order (support enumeration: supports by size, then
lexicographically, row support first; pure equilibria: row-major order).

Degenerate games
----------------
nashpy warns when it finds an even number of equilibria (the game is
degenerate); the warning becomes ``status = DEGENERATE`` and the rule above
still selects one. The count is also even when rounding hides an
equilibrium: nashpy rejects an indifference solution with an off-support
probability of ``-1e-17`` (``all(prob >= 0)``), which happens in about a
quarter of random 4x4 games. Every returned pair is still a genuine
equilibrium; the batched solver reproduces nashpy's candidate set exactly,
this behaviour included, so that it selects the same equilibrium.
When support enumeration finds none (a degenerate game whose equilibria
need supports of unequal size, or all its equilibria hidden by rounding as
above: about one random 4x4 game in ten) the solver falls back to the
Lemke-Howson method (``FALLBACK``); if that also fails, it returns the pure
profile with the smallest regret (``APPROXIMATE``, with its ``epsilon``).
"""

from __future__ import annotations

import functools
import itertools
import math
import warnings
from dataclasses import dataclass

import numpy as np

from swarmocp.bimatrix import (
    EQUILIBRIUM_TOL,
    is_equilibrium,
    lemke_howson_batch,
    payoff_scale,
    values_and_regrets,
)

__all__ = [
    "MAX_SUPPORT_PAIRS",
    "METHODS",
    "STAGE_STATUS",
    "StageSolution",
    "is_equilibrium",
    "n_support_pairs",
    "solve_stage",
    "solve_stage_batch",
]

METHODS = ("auto", "support", "lemke-howson")

#: ``status`` codes of :class:`StageSolution`.
UNIQUE, MULTIPLE, DEGENERATE, FALLBACK, APPROXIMATE = range(5)
STAGE_STATUS = {
    UNIQUE: "unique equilibrium",
    MULTIPLE: "several equilibria (odd count); selected by the welfare rule",
    DEGENERATE: "even number of equilibria found (nashpy's degeneracy warning: a degenerate "
                "game, or rounding hid an equilibrium); selected by the welfare rule",
    FALLBACK: "no equilibrium from the first method; found by Lemke-Howson",
    APPROXIMATE: "no verified equilibrium; pure profile with the smallest regret (epsilon-Nash)",
}

#: Largest number of support pairs solved by enumeration under ``method="auto"``.
MAX_SUPPORT_PAIRS = 5000
#: nashpy's ``tol`` for "this probability is on the support".
SUPPORT_TOL = 1e-12
#: Relative tolerance for welfare ties in the selection rule.
WELFARE_TIE = 1e-9
#: Relative tolerance of the mutual-best-response check (verification, Lemke-Howson):
#: :func:`swarmocp.bimatrix.is_equilibrium`'s default.
BR_TOL = EQUILIBRIUM_TOL


@dataclass(frozen=True, kw_only=True, eq=False)
class StageSolution:
    """Selected equilibria of a batch of bimatrix games (leading axes ``...``).

    Attributes
    ----------
    sigma1 : ndarray, shape (..., n)
        Row player's (player 1's) mixed strategy.
    sigma2 : ndarray, shape (..., m)
        Column player's mixed strategy.
    values : ndarray, shape (..., 2)
        ``(sigma1 A sigma2, sigma1 B sigma2)``.
    status : ndarray of int, shape (...)
        A key of :data:`STAGE_STATUS`.
    n_equilibria : ndarray of int, shape (...)
        Number of candidate equilibria the method found.
    epsilon : ndarray, shape (...)
        Largest regret ``max_i (BR_i - v_i)`` of the returned pair (0 up to
        rounding except for ``APPROXIMATE``).
    method : str
        The method that ran (``"support"`` or ``"lemke-howson"``).
    """

    sigma1: np.ndarray
    sigma2: np.ndarray
    values: np.ndarray
    status: np.ndarray
    n_equilibria: np.ndarray
    epsilon: np.ndarray
    method: str

    @property
    def message(self) -> list[str] | str:
        if np.ndim(self.status) == 0:
            return STAGE_STATUS[int(self.status)]
        return [STAGE_STATUS[int(s)] for s in np.ravel(self.status)]


def n_support_pairs(n: int, m: int) -> int:
    """Support pairs of equal size, ``sum_k C(n, k) C(m, k)``."""
    return sum(math.comb(n, k) * math.comb(m, k) for k in range(1, min(n, m) + 1))


def _check_games(A: np.ndarray, B: np.ndarray, batched: bool) -> tuple[np.ndarray, np.ndarray]:
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    want = 3 if batched else 2
    if A.ndim != want or A.shape != B.shape:
        raise ValueError(f"`A` and `B` must be payoff matrices of the same shape "
                         f"({'(N, n, m)' if batched else '(n, m)'}); got {A.shape} and {B.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise ValueError("`A` and `B` must be finite")
    return A, B


def _resolve(method: str, n: int, m: int) -> str:
    if method not in METHODS:
        raise ValueError(f"`method` must be one of {METHODS}; got {method!r}")
    if method == "auto":
        return "support" if n_support_pairs(n, m) <= MAX_SUPPORT_PAIRS else "lemke-howson"
    return method


def _regret(A: np.ndarray, B: np.ndarray, s1: np.ndarray, s2: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """Values ``(..., 2)`` and largest regret ``(...)`` of strategy pairs
    (:func:`swarmocp.bimatrix.values_and_regrets`)."""
    values, regrets = values_and_regrets(A, B, s1, s2)
    return values, regrets.max(axis=-1)


def _select(values: np.ndarray, found: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Index (axis 0, enumeration order) selected by the welfare rule; ``found`` (K, N)."""
    w = np.where(found, values[..., 0] + values[..., 1], -np.inf)
    best = w.max(axis=0)
    cand = found & (w >= best - WELFARE_TIE * scale)
    return np.argmax(cand, axis=0)


# ---------------------------------------------------------------- support enumeration
@dataclass(frozen=True, eq=False)
class _SupportTables:
    """nashpy's indifference systems for every support pair, as constant tables.

    Pair ``p`` (nashpy's order: sizes ascending, then lexicographic, row support
    first; only square, i.e. solvable, systems) gives the row player's system
    ``D1[p] @ B^T + U1[p]`` and the column player's ``D2[p] @ A + U2[p]``:
    ``D`` holds the rows ``P[I_r] - P[I_{r-1}]`` of ``solve_indifference``
    (entries +-1, so the products round exactly like nashpy's subtraction),
    ``U`` its unit rows for the columns off the support and its row of ones.
    """

    D1: np.ndarray  # (K, n, m)
    U1: np.ndarray  # (K, n, n)
    D2: np.ndarray  # (K, m, n)
    U2: np.ndarray  # (K, m, m)
    on1: np.ndarray  # (K, n) row support masks
    on2: np.ndarray  # (K, m)


def _system_tables(rows: tuple[int, ...], cols: tuple[int, ...], r: int, c: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``solve_indifference(P (r, c), rows, cols)`` as ``M = D @ P + U``."""
    k = len(rows)
    D = np.zeros((c, r))
    for q in range(k - 1):  # (P[rows] - roll(P[rows], 1))[:-1]: row q minus row q-1
        D[q, rows[q]] += 1.0
        D[q, rows[q - 1]] -= 1.0
    U = np.zeros((c, c))
    zero = sorted(set(range(c)) - set(cols))  # ascending, as nashpy's set iteration
    for q, j in enumerate(zero):
        U[k - 1 + q, j] = 1.0
    U[-1, :] = 1.0
    return D, U


@functools.lru_cache(maxsize=32)
def _support_tables(n: int, m: int) -> _SupportTables:
    pairs = [(I, J) for k in range(1, min(n, m) + 1) for I in itertools.combinations(range(n), k)
             for J in itertools.combinations(range(m), k)]
    D1, U1, D2, U2 = [], [], [], []
    on1, on2 = np.zeros((len(pairs), n), dtype=bool), np.zeros((len(pairs), m), dtype=bool)
    for p, (I, J) in enumerate(pairs):
        d, u = _system_tables(J, I, m, n)  # s1 = solve_indifference(B.T, J, I)
        D1.append(d)
        U1.append(u)
        d, u = _system_tables(I, J, n, m)  # s2 = solve_indifference(A, I, J)
        D2.append(d)
        U2.append(u)
        on1[p, list(I)] = True
        on2[p, list(J)] = True
    return _SupportTables(np.array(D1), np.array(U1), np.array(D2), np.array(U2), on1, on2)


def _solve_many(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``M x = e_last`` for a stack ``(..., c, c)``; singular systems come back
    ``ok = False`` (where nashpy catches ``LinAlgError``)."""
    b = np.zeros(M.shape[:-1])
    b[..., -1] = 1.0
    try:
        return np.linalg.solve(M, b[..., None])[..., 0], np.ones(M.shape[:-2], dtype=bool)
    except np.linalg.LinAlgError:
        # LAPACK's LU (getrf) backs both det and solve: an exactly zero pivot, which
        # makes solve raise, makes det exactly 0. Solve the others as one stack.
        ok = np.linalg.det(M) != 0.0
        M = M.copy()
        M[~ok] = np.eye(M.shape[-1])
        out = np.linalg.solve(M, b[..., None])[..., 0]
        out[~ok] = 0.0
        return out, ok


def _support_batch(A: np.ndarray, B: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All candidate equilibria in enumeration order: ``S1 (K, N, n)``, ``S2 (K, N, m)``,
    ``found (K, N)`` and their values ``(K, N, 2)``."""
    tab = _support_tables(*A.shape[1:])
    BT = np.swapaxes(B, 1, 2)
    s1, ok1 = _solve_many(np.matmul(tab.D1[None], BT[:, None]) + tab.U1)  # (N, K, n)
    s2, ok2 = _solve_many(np.matmul(tab.D2[None], A[:, None]) + tab.U2)  # (N, K, m)
    on1, on2 = tab.on1, tab.on2
    ok = ok1 & ok2 & np.all(s1 >= 0, axis=-1) & np.all(s2 >= 0, axis=-1)
    ok &= np.all(np.where(on1, s1 > SUPPORT_TOL, s1 <= SUPPORT_TOL), axis=-1)
    ok &= np.all(np.where(on2, s2 > SUPPORT_TOL, s2 <= SUPPORT_TOL), axis=-1)
    # nashpy's best-response test: the best pure payoff is attained on the support, compared
    # exactly. Clear margins decide here; near-ties (degenerate games, where the last bit of
    # the payoffs decides) are handed to nashpy's own test so the outcome is nashpy's.
    rp = np.matmul(s2, np.swapaxes(A, 1, 2))  # (N, K, n): payoff of each row
    cp = np.matmul(s1, B)  # (N, K, m)
    margin = BR_TOL * payoff_scale(A, B)[:, None]
    gaps = []
    for pay, on in ((rp, on1), (cp, on2)):
        gaps.append(np.where(on, -np.inf, pay).max(-1) - np.where(on, pay, -np.inf).max(-1))
    clear = (gaps[0] < -margin) & (gaps[1] < -margin)
    near = ok & ~clear & (gaps[0] <= margin) & (gaps[1] <= margin)
    ok &= clear
    if near.any():
        from nashpy.algorithms.support_enumeration import is_ne

        for b, k in zip(*np.nonzero(near), strict=True):
            sup = (tuple(np.flatnonzero(on1[k])), tuple(np.flatnonzero(on2[k])))
            ok[b, k] = is_ne((s1[b, k], s2[b, k]), sup, (A[b], B[b]))
    values = np.stack([np.sum(s1 * rp, axis=-1), np.sum(s2 * cp, axis=-1)], axis=-1)
    return np.swapaxes(s1, 0, 1), np.swapaxes(s2, 0, 1), ok.T, np.swapaxes(values, 0, 1)


def _pure_batch(A: np.ndarray, B: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pure equilibria in row-major order: ``found (n*m, N)``, values, indices."""
    N, n, m = A.shape
    ne = (A >= A.max(axis=1, keepdims=True)) & (B >= B.max(axis=2, keepdims=True))
    found = ne.reshape(N, n * m).T
    values = np.stack([A.reshape(N, -1).T, B.reshape(N, -1).T], axis=-1)
    return found, values, np.arange(n * m) // m, np.arange(n * m) % m


def _lemke_batch(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lemke-Howson over labels 0, 1, ... until a verified equilibrium; (s1, s2, ok)."""
    N, n, m = A.shape
    s1, s2 = np.full((N, n), 1.0 / n), np.full((N, m), 1.0 / m)
    ok = np.zeros(N, dtype=bool)
    for label in range(n + m):
        todo = np.nonzero(~ok)[0]
        if todo.size == 0:
            break
        res = lemke_howson_batch(A[todo], B[todo], label)  # verified: is_equilibrium
        good = res.ok
        s1[todo[good]], s2[todo[good]] = res.p[good], res.q[good]
        ok[todo[good]] = True
    return s1, s2, ok


def _approximate(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pure profile with the smallest largest regret (an epsilon-equilibrium)."""
    N, n, m = A.shape
    reg = np.maximum(A.max(axis=1, keepdims=True) - A, B.max(axis=2, keepdims=True) - B)
    k = np.argmin(reg.reshape(N, -1), axis=1)
    s1, s2 = np.zeros((N, n)), np.zeros((N, m))
    s1[np.arange(N), k // m] = 1.0
    s2[np.arange(N), k % m] = 1.0
    return s1, s2


def _finish(A: np.ndarray, B: np.ndarray, s1: np.ndarray, s2: np.ndarray, status: np.ndarray,
            count: np.ndarray, method: str) -> StageSolution:
    """Fill games without a candidate (fallback chain) and package the result."""
    missing = np.nonzero(count == 0)[0]
    if missing.size:
        a, b, ok = (_lemke_batch(A[missing], B[missing]) if method == "support"
                    else (None, None, np.zeros(missing.size, dtype=bool)))
        if ok.any():
            s1[missing[ok]], s2[missing[ok]] = a[ok], b[ok]
            status[missing[ok]] = FALLBACK
        bad = missing[~ok]
        if bad.size:
            s1[bad], s2[bad] = _approximate(A[bad], B[bad])
            status[bad] = APPROXIMATE
    values, eps = _regret(A, B, s1, s2)
    return StageSolution(sigma1=s1, sigma2=s2, values=values, status=status,
                         n_equilibria=count, epsilon=eps, method=method)


def solve_stage_batch(A: np.ndarray, B: np.ndarray, *, method: str = "auto") -> StageSolution:
    """Selected Nash equilibria of ``N`` bimatrix games at once (numpy, no Python loop per game).

    Returns the same equilibrium as :func:`solve_stage` (nashpy) under the
    module's selection rule: the same candidate systems in the same order,
    solved as stacks of linear systems.

    Parameters
    ----------
    A, B : ndarray, shape (N, n, m)
        Payoffs of player 1 (rows) and player 2 (columns).
    method : {"auto", "support", "lemke-howson"}
    """
    A, B = _check_games(A, B, batched=True)
    N, n, m = A.shape
    method = _resolve(method, n, m)
    status = np.full(N, UNIQUE, dtype=np.int8)
    if method == "support":
        S1, S2, found, values = _support_batch(A, B)
        count = found.sum(axis=0)
        k = _select(values, found, payoff_scale(A, B))
        s1, s2 = S1[k, np.arange(N)].copy(), S2[k, np.arange(N)].copy()
        status[(count > 1) & (count % 2 == 1)] = MULTIPLE
        status[(count > 0) & (count % 2 == 0)] = DEGENERATE
        return _finish(A, B, s1, s2, status, count, method)
    found, values, ii, jj = _pure_batch(A, B)
    count = found.sum(axis=0)
    k = _select(values, found, payoff_scale(A, B))
    s1, s2 = np.zeros((N, n)), np.zeros((N, m))
    s1[np.arange(N), ii[k]] = 1.0
    s2[np.arange(N), jj[k]] = 1.0
    status[count > 1] = MULTIPLE
    mixed = np.nonzero(count == 0)[0]
    if mixed.size:
        a, b, ok = _lemke_batch(A[mixed], B[mixed])
        s1[mixed[ok]], s2[mixed[ok]] = a[ok], b[ok]
        count[mixed[ok]] = 1
    return _finish(A, B, s1, s2, status, count, method)


def solve_stage(A: np.ndarray, B: np.ndarray, *, method: str = "auto") -> StageSolution:
    """The selected Nash equilibrium of one bimatrix game, through ``nashpy.Game``.

    ``method="support"`` calls ``nashpy.Game(A, B).support_enumeration()``
    and applies the selection rule to everything it yields; nashpy's
    degenerate-game warning becomes ``status = DEGENERATE`` instead of a
    warning. See the module docstring for the methods and the fallback chain.

    Parameters
    ----------
    A, B : ndarray, shape (n, m)
        Payoffs of player 1 (rows) and player 2 (columns).
    method : {"auto", "support", "lemke-howson"}

    Returns
    -------
    StageSolution
        With scalar ``status``, ``n_equilibria`` and ``epsilon``.
    """
    A, B = _check_games(A, B, batched=False)
    n, m = A.shape
    method = _resolve(method, n, m)
    if method == "lemke-howson":
        sol = solve_stage_batch(A[None], B[None], method=method)
    else:
        import nashpy

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # the even-count warning -> status
            eqs = list(nashpy.Game(A, B).support_enumeration(tol=SUPPORT_TOL))
        count = np.array([len(eqs)])
        status = np.array([UNIQUE], dtype=np.int8)
        if eqs:
            S1 = np.array([e[0] for e in eqs])[:, None, :]
            S2 = np.array([e[1] for e in eqs])[:, None, :]
            values, _ = _regret(A[None, None], B[None, None], S1, S2)
            k = int(_select(values, np.ones((len(eqs), 1), dtype=bool),
                            payoff_scale(A, B)[None])[0])
            s1, s2 = S1[k].copy(), S2[k].copy()
            status[0] = DEGENERATE if len(eqs) % 2 == 0 else (MULTIPLE if len(eqs) > 1
                                                              else UNIQUE)
        else:
            s1, s2 = np.zeros((1, n)), np.zeros((1, m))
        sol = _finish(A[None], B[None], s1, s2, status, count, method)
    return StageSolution(sigma1=sol.sigma1[0], sigma2=sol.sigma2[0], values=sol.values[0],
                         status=sol.status[0], n_equilibria=sol.n_equilibria[0],
                         epsilon=sol.epsilon[0], method=sol.method)
