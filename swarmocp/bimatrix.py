"""Bimatrix games in numpy: Lemke-Howson (one game or a batch), one equilibrium check, a solver.

The double oracle of the ground truth (:mod:`swarmocp.groundtruth`) and the
Nash-Q stage games (:mod:`nashq.stage`) both solve bimatrix games ``(A, B)``:
the row player (player 1) receives ``A``, the column player (player 2)
``B``, both maximize. This module is their one solver and their one check.

- :func:`is_equilibrium`, :func:`regret`, :func:`expected_payoffs` (and
  :func:`values_and_regrets`, both at once): the mutual-best-response test,
  with a tolerance relative to :func:`payoff_scale`.
- :func:`lemke_howson`, :func:`lemke_howson_batch`: the Lemke-Howson path
  from the artificial equilibrium, dropping one label, in float tableaux
  (von Stengel 2002, "Computing equilibria for two-person games"),
  vectorized over a batch of games (formerly ``nashq/lemke.py``; the same
  arithmetic, so identical results on nondegenerate games). Degenerate games
  are handled explicitly: ratio-test ties are broken lexicographically, a
  pivot limit ends the path with a status, and every outcome carries an
  :class:`LHStatus`.
- :func:`solve_bimatrix`: one selected equilibrium (pure equilibria, else
  Lemke-Howson from every label; nashpy's support enumeration on request).

Formulation of the tableaux: with payoffs shifted positive,
``Q = {y >= 0 : A y <= 1}`` (column player, slacks ``r``) and
``P = {x >= 0 : B^T x <= 1}`` (row player, slacks ``s``). Labels
``0..n-1`` are the row strategies (``x_i`` and ``r_i``), ``n..n+m-1`` the
column strategies (``y_j`` and ``s_j``). Both tableaux store their columns in
label order, so "let label ``l`` enter" is "pivot on column ``l``"; the
columns of the initial slack basis hold the basis inverse, which the
lexicographic ratio test reads.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

__all__ = [
    "EQUILIBRIUM_TOL",
    "LH_STATUS_MESSAGES",
    "METHODS",
    "BimatrixSolution",
    "LHStatus",
    "LemkeHowsonResult",
    "expected_payoffs",
    "is_equilibrium",
    "lemke_howson",
    "lemke_howson_batch",
    "payoff_scale",
    "regret",
    "solve_bimatrix",
    "values_and_regrets",
]

#: Default tolerance of :func:`is_equilibrium`, relative to :func:`payoff_scale`.
EQUILIBRIUM_TOL = 1e-9
#: Tableau entries at most this are not pivot candidates in the ratio test.
PIVOT_EPS = 1e-12
#: Relative tolerance under which two ratios of the ratio test are a tie.
TIE_RTOL = 1e-12
#: Relative tolerance (to :func:`payoff_scale`) of welfare ties in :func:`solve_bimatrix`.
WELFARE_TIE = 1e-9
#: Two equilibria closer than this (max norm of both strategies) are the same one.
SAME_EQUILIBRIUM_ATOL = 1e-9
#: Methods of :func:`solve_bimatrix`.
METHODS = ("auto", "lemke-howson", "support")


class LHStatus(IntEnum):
    """Outcome of one Lemke-Howson path (:func:`lemke_howson`, :func:`lemke_howson_batch`).

    ``CONVERGED`` and ``DEGENERATE`` are successes (``status <= DEGENERATE``):
    the returned pair passed :func:`is_equilibrium` on the original game.
    """

    CONVERGED = 0
    DEGENERATE = 1
    PIVOT_LIMIT = 2
    NO_PIVOT = 3
    UNVERIFIED = 4

    @property
    def message(self) -> str:
        return LH_STATUS_MESSAGES[self]


#: One line per :class:`LHStatus`.
LH_STATUS_MESSAGES = {
    LHStatus.CONVERGED: "path ended at a completely labelled vertex; the pair is a mutual "
                        "best response",
    LHStatus.DEGENERATE: "path ended at a completely labelled vertex after ratio-test ties "
                         "(a degenerate game) were broken lexicographically; the pair is a "
                         "mutual best response",
    LHStatus.PIVOT_LIMIT: "pivot limit reached before the path ended; no pair (NaN)",
    LHStatus.NO_PIVOT: "ratio test found no positive pivot (numerically lost path); no pair "
                       "(NaN)",
    LHStatus.UNVERIFIED: "path ended but the pair fails the mutual-best-response check "
                         "(rounding); the pair is returned unverified",
}


# --------------------------------------------------------------------------- checks
def _check_games(A: np.ndarray, B: np.ndarray, ndim: int | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Float payoff arrays of one shape ``(..., n, m)`` (exactly ``ndim`` axes if given)."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    if A.shape != B.shape or A.ndim < 2 or (ndim is not None and A.ndim != ndim):
        want = {2: "(n, m)", 3: "(N, n, m)"}.get(ndim or 0, "(..., n, m)")
        raise ValueError(f"`A` and `B` must be payoff matrices of the same shape {want}; "
                         f"got {A.shape} and {B.shape}")
    if A.shape[-1] == 0 or A.shape[-2] == 0:
        raise ValueError(f"`A` and `B` need at least one row and one column; got {A.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise ValueError("`A` and `B` must be finite")
    return A, B


def _check_strategies(A: np.ndarray, p: np.ndarray, q: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    n, m = A.shape[-2:]
    if p.ndim < 1 or p.shape[-1] != n:
        raise ValueError(f"`p` must have {n} entries (the rows of `A`) on its last axis; "
                         f"got shape {p.shape}")
    if q.ndim < 1 or q.shape[-1] != m:
        raise ValueError(f"`q` must have {m} entries (the columns of `A`) on its last axis; "
                         f"got shape {q.shape}")
    return p, q


def payoff_scale(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """The scale of a game's payoffs, ``1 + max(|A|, |B|)``, shape ``(...)``.

    Rounding in ``p A q`` grows with the payoffs' magnitude, so tolerances
    are relative to it; the ``1 +`` makes them absolute for tiny payoffs.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    return 1.0 + np.maximum(np.abs(A).max(axis=(-2, -1)), np.abs(B).max(axis=(-2, -1)))


def values_and_regrets(A: np.ndarray, B: np.ndarray, p: np.ndarray, q: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`expected_payoffs` and :func:`regret` in one pass.

    Parameters
    ----------
    A, B : ndarray, shape (..., n, m)
    p : ndarray, shape (..., n)
    q : ndarray, shape (..., m)

    Returns
    -------
    values : ndarray, shape (..., 2)
    regrets : ndarray, shape (..., 2)
    """
    A, B = _check_games(A, B)
    p, q = _check_strategies(A, p, q)
    return _values_and_regrets(A, B, p, q)


def _values_and_regrets(A: np.ndarray, B: np.ndarray, p: np.ndarray, q: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    r1 = np.einsum("...ij,...j->...i", A, q)  # payoff of each row against q
    r2 = np.einsum("...ij,...i->...j", B, p)  # payoff of each column against p
    v1 = np.einsum("...i,...i->...", p, r1)
    v2 = np.einsum("...j,...j->...", q, r2)
    values = np.stack([v1, v2], axis=-1)
    regrets = np.stack([r1.max(-1) - v1, r2.max(-1) - v2], axis=-1)
    return values, np.maximum(regrets, 0.0)


def expected_payoffs(A: np.ndarray, B: np.ndarray, p: np.ndarray, q: np.ndarray
                     ) -> np.ndarray:
    """``(p A q, p B q)`` for strategy pairs of games ``(..., n, m)``.

    Parameters
    ----------
    A, B : ndarray, shape (..., n, m)
        Payoffs of the row and the column player.
    p : ndarray, shape (..., n)
    q : ndarray, shape (..., m)

    Returns
    -------
    ndarray, shape (..., 2)
    """
    A, B = _check_games(A, B)
    p, q = _check_strategies(A, p, q)
    return _values_and_regrets(A, B, p, q)[0]


def regret(A: np.ndarray, B: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Each player's gain from its best pure deviation, ``max_i (A q)_i - p A q`` and
    ``max_j (p B)_j - p B q``, clipped at 0.

    Parameters
    ----------
    A, B : ndarray, shape (..., n, m)
        Payoffs of the row and the column player.
    p : ndarray, shape (..., n)
        Row player's mixed strategy.
    q : ndarray, shape (..., m)
        Column player's mixed strategy.

    Returns
    -------
    ndarray, shape (..., 2)
        Regrets of player 1 and player 2 (NaN where ``p`` or ``q`` is not finite).
    """
    A, B = _check_games(A, B)
    p, q = _check_strategies(A, p, q)
    return _values_and_regrets(A, B, p, q)[1]


def is_equilibrium(A: np.ndarray, B: np.ndarray, p: np.ndarray, q: np.ndarray, *,
                   tol: float = EQUILIBRIUM_TOL) -> np.ndarray:
    """Whether ``(p, q)`` are mutual best responses in ``(A, B)``, up to ``tol`` (batched).

    ``p`` and ``q`` must be probability vectors (entries ``>= -tol``, sums
    within ``tol`` of 1) and each player's :func:`regret` at most
    ``tol * payoff_scale(A, B)``. Non-finite strategies are not equilibria.

    Parameters
    ----------
    A, B : ndarray, shape (..., n, m)
    p : ndarray, shape (..., n)
    q : ndarray, shape (..., m)
    tol : float
        Relative tolerance (default :data:`EQUILIBRIUM_TOL`).

    Returns
    -------
    ndarray of bool, shape (...)
        (a numpy bool for a single game).
    """
    if not (np.isfinite(tol) and tol >= 0):
        raise ValueError(f"`tol` must be a finite number >= 0; got {tol!r}")
    A, B = _check_games(A, B)
    p, q = _check_strategies(A, p, q)
    _, reg = _values_and_regrets(A, B, p, q)
    with np.errstate(invalid="ignore"):
        ok = np.all(reg <= tol * payoff_scale(A, B)[..., None], axis=-1)
        for s in (p, q):
            ok = ok & np.all(s >= -tol, axis=-1) & (np.abs(s.sum(axis=-1) - 1.0) <= tol)
    return ok


# --------------------------------------------------------------------------- Lemke-Howson
@dataclass(frozen=True, eq=False)
class LemkeHowsonResult:
    """Outcome of Lemke-Howson paths (leading axes ``...``: none for one game, ``(N,)``
    for a batch).

    Attributes
    ----------
    p : ndarray, shape (..., n)
        Row player's strategy; NaN where the path did not end (``PIVOT_LIMIT``,
        ``NO_PIVOT``).
    q : ndarray, shape (..., m)
        Column player's strategy, likewise.
    status : LHStatus or ndarray of int8, shape (N,)
        An :class:`LHStatus` (its value for a batch).
    n_pivots : int or ndarray of int, shape (N,)
        Pivots made on the path.
    """

    p: np.ndarray
    q: np.ndarray
    status: LHStatus | np.ndarray
    n_pivots: int | np.ndarray

    @property
    def ok(self) -> bool | np.ndarray:
        """``status`` is ``CONVERGED`` or ``DEGENERATE``: ``(p, q)`` is a verified equilibrium."""
        ok = np.asarray(self.status) <= LHStatus.DEGENERATE
        return bool(ok) if ok.ndim == 0 else ok

    @property
    def message(self) -> str | list[str]:
        if np.ndim(self.status) == 0:
            return LH_STATUS_MESSAGES[LHStatus(int(self.status))]
        return [LH_STATUS_MESSAGES[LHStatus(int(s))] for s in np.ravel(self.status)]


def _pivot(T: np.ndarray, basis: np.ndarray, col: np.ndarray, inv: slice
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """One pivot per game: column ``col[b]`` enters ``T[b]``.

    Ratio test: the smallest ``rhs / c`` over rows with ``c > PIVOT_EPS``;
    ties (within :data:`TIE_RTOL`) are broken lexicographically by the rows
    of the basis inverse ``T[:, :, inv]`` divided by ``c`` (column by column,
    smallest first), which equals perturbing the right-hand side by
    ``(eps, eps^2, ...)``: no vertex is visited twice, the path cannot cycle.
    Returns ``(leaving label, ok, tied)``: ``ok`` False where no entry was
    positive, ``tied`` True where the ratio test was tied (``None``: nowhere).
    """
    ar = np.arange(T.shape[0])
    c = T[ar, :, col]  # (N, rows)
    rhs = T[:, :, -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(c > PIVOT_EPS, rhs / c, np.inf)
    ok = np.isfinite(ratio).any(axis=1)
    rmin = ratio.min(axis=1, keepdims=True)
    tie = ratio <= rmin + TIE_RTOL * (1.0 + np.abs(np.where(np.isfinite(rmin), rmin, 0.0)))
    tied = None
    n_ok = np.count_nonzero(ok)  # games without a pivot have every row "tied" (inf <= inf)
    if np.count_nonzero(tie) > n_ok + tie.shape[1] * (tie.shape[0] - n_ok):
        tied = ok & (np.count_nonzero(tie, axis=1) > 1)  # some game has a tied ratio test
        g = np.nonzero(tied)[0]
        t, cg, Binv = tie[g], c[g], T[g][:, :, inv]
        for k in range(Binv.shape[2]):
            if not np.any(t.sum(axis=1) > 1):
                break
            with np.errstate(divide="ignore", invalid="ignore"):
                v = np.where(t, Binv[:, :, k] / cg, np.inf)
            vmin = v.min(axis=1, keepdims=True)
            t &= v <= vmin + TIE_RTOL * (1.0 + np.abs(vmin))
        tie[g] = t
    r = np.argmax(tie, axis=1)  # the (lexicographically) smallest row; the first if still tied
    piv = c[ar, r]
    piv = np.where(ok, piv, 1.0)
    row = T[ar, r, :] / piv[:, None]
    T -= c[:, :, None] * row[:, None, :]
    T[ar, r, :] = row
    leaving = basis[ar, r].copy()
    basis[ar, r] = col
    return leaving, ok, tied  # tied None: no tie in any game


def lemke_howson_batch(A: np.ndarray, B: np.ndarray, label: int | np.ndarray = 0, *,
                       max_pivots: int | None = None, tol: float = EQUILIBRIUM_TOL
                       ) -> LemkeHowsonResult:
    """Lemke-Howson from the artificial equilibrium, dropping ``label``, for a batch of games.

    Every game of the batch follows its own path, pivots of all games in the
    same tableau being one numpy operation. Ratio-test ties (degenerate
    games) are broken lexicographically by the rows of the basis inverse
    divided by the pivot column, which is the perturbation ``1 + (eps,
    eps^2, ...)`` of the right-hand side: no basis is visited twice and the
    path cannot cycle (ties are judged within :data:`TIE_RTOL`, so in floats
    the pivot limit remains as a second guard). Nondegenerate ratio tests
    have no ties and pivot as without the rule. Each pair where a path
    ended is checked with :func:`is_equilibrium` on the original game.

    Parameters
    ----------
    A, B : ndarray, shape (N, n, m)
        Payoffs of the row and the column player.
    label : int or ndarray of int, shape (N,)
        Initially dropped label in ``0..n+m-1`` (row strategies first).
    max_pivots : int, optional
        Pivots per path (default ``20 (n + m)``); a path that reaches it ends
        with ``PIVOT_LIMIT``.
    tol : float
        Tolerance of the final :func:`is_equilibrium` check.

    Returns
    -------
    LemkeHowsonResult
        ``p (N, n)``, ``q (N, m)``, ``status (N,)`` (int8 values of
        :class:`LHStatus`) and ``n_pivots (N,)``.
    """
    A, B = _check_games(A, B, ndim=3)
    N, n, m = A.shape
    L = n + m
    try:
        lab = np.broadcast_to(np.asarray(label), (N,))
    except ValueError:
        raise ValueError(f"`label` must be an int or {N} ints; got shape "
                         f"{np.shape(label)}") from None
    if lab.dtype.kind not in "iu" or np.any((lab < 0) | (lab >= L)):
        raise ValueError(f"`label` must be integers in [0, {L - 1}]; got {label!r}")
    lab = lab.astype(int)
    if max_pivots is None:
        max_pivots = 20 * L
    if isinstance(max_pivots, bool) or not isinstance(max_pivots, int | np.integer) or (
            max_pivots < 1):
        raise ValueError(f"`max_pivots` must be a positive integer; got {max_pivots!r}")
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
    inv1, inv2 = slice(0, n), slice(n, L)  # columns of the initial (slack) bases
    basis1 = np.broadcast_to(np.arange(n), (N, n)).copy()
    basis2 = np.broadcast_to(np.arange(n, L), (N, m)).copy()
    entering = lab.copy()
    in_p = lab < n  # a row label enters the row player's tableau P first
    active = np.ones(N, dtype=bool)
    good = np.ones(N, dtype=bool)
    degenerate = np.zeros(N, dtype=bool)
    n_piv = np.full(N, max_pivots, dtype=int)  # pivots made; set where a path ends
    for it in range(max_pivots):
        if not active.any():
            break
        for use_p in (True, False):
            idx = np.nonzero(active & (in_p == use_p))[0]
            if idx.size == 0:
                continue
            T, basis, inv = (T2, basis2, inv2) if use_p else (T1, basis1, inv1)
            Tsub, bsub = T[idx], basis[idx]
            leaving, ok, tied = _pivot(Tsub, bsub, entering[idx], inv)
            T[idx], basis[idx] = Tsub, bsub
            good[idx] &= ok
            if tied is not None:
                degenerate[idx] |= tied
            finished = (leaving == lab[idx]) | ~ok
            entering[idx] = leaving
            active[idx[finished]] = False
            n_piv[idx[finished]] = it + ok[finished]
        in_p = ~in_p
    ar = np.arange(N)[:, None]
    x = np.zeros((N, L))
    y = np.zeros((N, L))
    x[ar, basis2] = T2[:, :, L]
    y[ar, basis1] = T1[:, :, L]
    x, y = np.clip(x[:, :n], 0.0, None), np.clip(y[:, n:], 0.0, None)
    sx, sy = x.sum(1, keepdims=True), y.sum(1, keepdims=True)
    ended = good & ~active
    positive = (sx[:, 0] > 0) & (sy[:, 0] > 0)
    sx[sx <= 0] = 1.0
    sy[sy <= 0] = 1.0
    p, q = x / sx, y / sy
    status = np.full(N, LHStatus.UNVERIFIED, dtype=np.int8)
    status[active] = LHStatus.PIVOT_LIMIT
    status[~good] = LHStatus.NO_PIVOT
    check = np.nonzero(ended & positive)[0]
    if check.size:
        verified = is_equilibrium(A[check], B[check], p[check], q[check], tol=tol)
        status[check[verified]] = np.where(degenerate[check[verified]], LHStatus.DEGENERATE,
                                           LHStatus.CONVERGED)
    lost = ~ended
    p[lost] = np.nan
    q[lost] = np.nan
    return LemkeHowsonResult(p=p, q=q, status=status, n_pivots=n_piv)


def lemke_howson(A: np.ndarray, B: np.ndarray, label: int, *, max_pivots: int | None = None,
                 tol: float = EQUILIBRIUM_TOL) -> LemkeHowsonResult:
    """Lemke-Howson for one game: :func:`lemke_howson_batch` on a batch of one.

    Parameters
    ----------
    A, B : ndarray, shape (n, m)
    label : int
        Initially dropped label in ``0..n+m-1`` (row strategies first).
    max_pivots : int, optional
        Default ``20 (n + m)``.
    tol : float
        Tolerance of the final :func:`is_equilibrium` check.

    Returns
    -------
    LemkeHowsonResult
        ``p (n,)``, ``q (m,)``, ``status`` an :class:`LHStatus`, ``n_pivots`` an int.
    """
    A, B = _check_games(A, B, ndim=2)
    if np.ndim(label) != 0:
        raise ValueError(f"`label` must be one integer; got shape {np.shape(label)}")
    res = lemke_howson_batch(A[None], B[None], label, max_pivots=max_pivots, tol=tol)
    return LemkeHowsonResult(p=res.p[0], q=res.q[0], status=LHStatus(int(res.status[0])),
                             n_pivots=int(res.n_pivots[0]))


# --------------------------------------------------------------------------- the solver
@dataclass(frozen=True)
class BimatrixSolution:
    """A Nash equilibrium ``(p, q)`` of a bimatrix game and its expected payoffs.

    Attributes
    ----------
    p : ndarray, shape (n,)
        Row player's mixed strategy.
    q : ndarray, shape (m,)
        Column player's mixed strategy.
    values : ndarray, shape (2,)
        ``(p A q, p B q)``.
    n_found : int
        Distinct verified equilibria found (0 for ``method="unverified"``).
    method : str
        What found it: ``"pure enumeration"``, ``"lemke-howson"``,
        ``"support enumeration"``, or ``"unverified"`` (nothing passed the
        check; the least exploitable candidate).
    """

    p: np.ndarray
    q: np.ndarray
    values: np.ndarray
    n_found: int
    method: str


def _support_candidates(A: np.ndarray, B: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """nashpy's support enumeration (the paper's solver), its output as float pairs."""
    import nashpy

    n, m = A.shape
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the even-count (degenerate game) warning
        for p, q in nashpy.Game(A, B).support_enumeration():
            p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
            if p.shape == (n,) and q.shape == (m,):
                out.append((p, q))
    return out


def _lemke_candidates(A: np.ndarray, B: np.ndarray, max_pivots: int | None, tol: float
                      ) -> tuple[list[tuple[np.ndarray, np.ndarray]],
                                 list[tuple[np.ndarray, np.ndarray]]]:
    """Lemke-Howson from every label as one batch: (verified, unverified) pairs, label order."""
    n, m = A.shape
    L = n + m
    res = lemke_howson_batch(np.broadcast_to(A, (L, n, m)), np.broadcast_to(B, (L, n, m)),
                             np.arange(L), max_pivots=max_pivots, tol=tol)
    ok = res.ok
    verified = [(res.p[k], res.q[k]) for k in range(L) if ok[k]]
    other = [(res.p[k], res.q[k]) for k in range(L)
             if res.status[k] == LHStatus.UNVERIFIED]
    return verified, other


def solve_bimatrix(A: np.ndarray, B: np.ndarray, *, method: str = "auto",
                   tol: float = EQUILIBRIUM_TOL, max_pivots: int | None = None
                   ) -> BimatrixSolution:
    """A Nash equilibrium of the bimatrix game ``(A, B)`` (the row player maximizes ``A``).

    Candidates, in this order:

    1. pure equilibria (pure profiles passing :func:`is_equilibrium`),
       row-major; if there is one, nothing else is computed
       (``method = "pure enumeration"``);
    2. else, ``method="auto"`` or ``"lemke-howson"``: Lemke-Howson from
       every label ``0..n+m-1`` (:func:`lemke_howson_batch`, one batch), in
       label order; ``method="support"``: nashpy's support enumeration (the
       paper's solver; exponential in the size, nashpy imported here), then
       Lemke-Howson if it yields no verified equilibrium.

    Every candidate is verified with :func:`is_equilibrium` (``tol``) and
    duplicates (within :data:`SAME_EQUILIBRIUM_ATOL`) are dropped.

    Selection rule: the largest welfare ``p A q + p B q``; welfare ties
    (within :data:`WELFARE_TIE` times :func:`payoff_scale`) go to the first
    found. If no candidate passes the check (not expected: the lexicographic
    Lemke-Howson path ends at an equilibrium), the candidate with the
    smallest largest regret among the unverified path ends, the pure profiles
    and the uniform pair is returned with ``method = "unverified"`` and
    ``n_found = 0``.

    Parameters
    ----------
    A, B : ndarray, shape (n, m)
        Payoffs of the row and the column player.
    method : {"auto", "lemke-howson", "support"}
        ``"auto"`` is ``"lemke-howson"`` (numpy only).
    tol : float
        Tolerance of :func:`is_equilibrium`.
    max_pivots : int, optional
        Pivot limit of each Lemke-Howson path (default ``20 (n + m)``).

    Returns
    -------
    BimatrixSolution
    """
    if method not in METHODS:
        raise ValueError(f"`method` must be one of {METHODS}; got {method!r}")
    if not (np.isfinite(tol) and tol >= 0):
        raise ValueError(f"`tol` must be a finite number >= 0; got {tol!r}")
    A, B = _check_games(A, B, ndim=2)
    n, m = A.shape
    scale = float(payoff_scale(A, B))
    pure_regret = np.maximum(A.max(axis=0, keepdims=True) - A, B.max(axis=1, keepdims=True) - B)
    eye_n, eye_m = np.eye(n), np.eye(m)
    cands = [(eye_n[i], eye_m[j]) for i, j in zip(*np.nonzero(pure_regret <= tol * scale),
                                                  strict=True)]
    found_by = "pure enumeration"
    unverified: list[tuple[np.ndarray, np.ndarray]] = []
    if not cands:
        if method == "support":
            sup = _support_candidates(A, B)
            ok = [bool(is_equilibrium(A, B, p, q, tol=tol)) for p, q in sup]
            cands = [pq for pq, good in zip(sup, ok, strict=True) if good]
            unverified = [pq for pq, good in zip(sup, ok, strict=True) if not good]
            found_by = "support enumeration"
        if not cands:
            cands, more = _lemke_candidates(A, B, max_pivots, tol)
            unverified += more
            found_by = "lemke-howson"
    found: list[tuple[np.ndarray, np.ndarray]] = []
    for p, q in cands:
        if not any(np.max(np.abs(p - a)) <= SAME_EQUILIBRIUM_ATOL
                   and np.max(np.abs(q - b)) <= SAME_EQUILIBRIUM_ATOL for a, b in found):
            found.append((p, q))
    if not found:
        k = int(np.argmin(pure_regret))
        pool = [*unverified, (eye_n[k // m], eye_m[k % m]),
                (np.full(n, 1.0 / n), np.full(m, 1.0 / m))]
        worst = [float(np.max(_values_and_regrets(A, B, p, q)[1])) for p, q in pool]
        p, q = pool[int(np.argmin(worst))]
        return BimatrixSolution(p, q, _values_and_regrets(A, B, p, q)[0], 0, "unverified")
    values = [_values_and_regrets(A, B, p, q)[0] for p, q in found]
    welfare = np.array([v.sum() for v in values])
    k = int(np.argmax(welfare >= welfare.max() - WELFARE_TIE * scale))
    p, q = found[k]
    return BimatrixSolution(p, q, values[k], len(found), found_by)
