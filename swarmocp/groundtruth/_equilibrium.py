"""Certification of open-loop Nash equilibria: best-response iteration and double oracle.

A PMP point is only a candidate (the PMP conditions are necessary, not
sufficient). :func:`iterate_best_responses` alternates best responses
(:func:`swarmocp.best_response`) from a candidate until neither player can
gain more than ``tol``: the last round's best responses are the certificate.
It detects cycles (a visited strategy pair seen again without certification)
and stops at an iteration limit.

Beyond that, :func:`double_oracle` looks for a *mixed* equilibrium: pools of
each player's pure strategies (the schedules visited), the restricted
bimatrix game solved with nashpy (:func:`solve_bimatrix`), each player's best
response to the opponent's mixture added to its pool, until no best response
gains more than ``tol`` against the mixture.

Since payoffs depend only on the final densities, strategies are compared and
deduplicated by their final states.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..game import SwarmGame
from ._bestresponse import best_response
from ._strategy import Strategy

__all__ = ["BimatrixSolution", "Strategy", "double_oracle", "iterate_best_responses",
           "solve_bimatrix"]

#: Largest pool size solved by nashpy's support enumeration (7x7 takes ~2 s, 8x8 ~7 s);
#: larger restricted games use Lemke-Howson from every initial label.
_SUPPORT_ENUMERATION_MAX = 5

#: Final states closer than this (max norm) are the same strategy outcome.
SAME_STATE_ATOL = 1e-9


def _payoff(game: SwarmGame, y1: np.ndarray, y2: np.ndarray) -> np.ndarray:
    return np.asarray(game.payoffs(y1, y2), dtype=float)


def _index(pool: list[Strategy], s: Strategy) -> int:
    for k, p in enumerate(pool):
        if np.max(np.abs(p.final - s.final)) <= SAME_STATE_ATOL:
            return k
    return -1


@dataclass
class IterationOutcome:
    """Result of :func:`iterate_best_responses`.

    ``status``: ``"certified"``, ``"cycle"``, ``"limit"``, ``"known"`` or ``"error"``.
    """

    status: str
    s1: Strategy
    s2: Strategy
    gains: np.ndarray
    rounds: int
    pool1: list[Strategy] = field(default_factory=list)
    pool2: list[Strategy] = field(default_factory=list)
    message: str = ""
    n_best_responses: int = 0


def iterate_best_responses(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray,
                           s1: Strategy, s2: Strategy, *, tol: float = 1e-5,
                           move_tol: float | None = None, max_rounds: int = 30,
                           br_options: dict[str, Any] | None = None,
                           cheap_rounds: bool = True,
                           known: list[tuple[np.ndarray, np.ndarray]] | None = None,
                           known_atol: float = 5e-3) -> IterationOutcome:
    """Alternate best responses from ``(s1, s2)`` until neither player gains more than ``tol``.

    Each round computes player 1's best response to player 2's final state
    (from several starts, including ``s1``) and moves if it gains more than
    the round's threshold; then player 2 likewise against the (possibly new)
    player 1. Cheap rounds (below) move above ``move_tol`` (default ``tol /
    10``, so that the equilibrium returned is more precise than the
    certificate requires), full rounds above ``tol``.

    The certificate: a *full* round (best responses with local optimization)
    in which player 1 does not move, so that both best responses are computed
    against the same pair, and both gain at most ``tol``. The iteration stops
    when a full round moves nobody; if it later cycles or reaches
    ``max_rounds``, the last certified pair is returned.

    With ``cheap_rounds``, rounds use the cheap best response (starts and
    bang-bang polishing only) until nobody moves; then a full round is run. A
    full round in which someone moves returns to cheap rounds.

    ``known``: final-state pairs of equilibria certified before; reaching one
    (within ``known_atol``) stops the iteration with status ``"known"``.
    """
    move_tol = tol / 10 if move_tol is None else move_tol
    full_opts = dict(br_options or {})
    cheap_opts = {**full_opts, "max_iter": 0, "n_polished": 2}
    use_cheap = cheap_rounds and full_opts.get("max_iter", 1) != 0
    cheap = use_cheap
    pool1, pool2 = [s1], [s2]
    visited = [(s1.final, s2.final)]
    gains = np.full(2, np.inf)
    n_br = 0
    cert: tuple[Strategy, Strategy, np.ndarray, int] | None = None

    def finish(status: str, rnd: int, message: str) -> IterationOutcome:
        if status != "certified" and cert is not None:
            c1, c2, cg, crnd = cert
            return IterationOutcome("certified", c1, c2, cg, rnd, pool1, pool2,
                                    f"best responses gain at most {max(cg):.2e} in round "
                                    f"{crnd} ({message})", n_br)
        return IterationOutcome(status, s1, s2, gains.copy(), rnd, pool1, pool2, message, n_br)

    for rnd in range(1, max_rounds + 1):
        opts = cheap_opts if cheap else full_opts
        J = _payoff(game, s1.final, s2.final)
        r1 = best_response(game, 1, x1_0, s2.final, starts=[(s1.times, s1.u)], **opts)
        n_br += 1
        gains[0] = r1.payoff - J[0]
        if not np.isfinite(r1.payoff):
            return finish("error", rnd, "non-finite best-response payoff")
        # cheap rounds move above move_tol (precision); a full round moves only above tol
        threshold = move_tol if cheap else tol
        moved1 = gains[0] > threshold
        before = (s1, s2)
        if moved1:
            s1 = Strategy(r1.times, r1.controls, r1.final_state, f"BR1 round {rnd}")
            if _index(pool1, s1) < 0:
                pool1.append(s1)
        J = _payoff(game, s1.final, s2.final)
        r2 = best_response(game, 2, x2_0, s1.final, starts=[(s2.times, s2.u)], **opts)
        n_br += 1
        gains[1] = r2.payoff - J[1]
        if not np.isfinite(r2.payoff):
            return finish("error", rnd, "non-finite best-response payoff")
        moved2 = gains[1] > threshold
        if not cheap and not moved1 and max(gains) <= tol:
            cert = (before[0], before[1], gains.copy(), rnd)
        if moved2:
            s2 = Strategy(r2.times, r2.controls, r2.final_state, f"BR2 round {rnd}")
            if _index(pool2, s2) < 0:
                pool2.append(s2)
        if not (moved1 or moved2):
            if cheap:
                cheap = False
                continue
            return IterationOutcome("certified", s1, s2, gains.copy(), rnd, pool1, pool2,
                                    f"best responses gain at most {max(gains):.2e} after "
                                    f"{rnd} round(s)", n_br)
        cheap = use_cheap
        for a, b in known or []:
            if (np.max(np.abs(a - s1.final)) <= known_atol
                    and np.max(np.abs(b - s2.final)) <= known_atol):
                return IterationOutcome("known", s1, s2, gains.copy(), rnd, pool1, pool2,
                                        f"reached an equilibrium found before in round {rnd}",
                                        n_br)
        for k, (a, b) in enumerate(visited):
            if (np.max(np.abs(a - s1.final)) <= SAME_STATE_ATOL
                    and np.max(np.abs(b - s2.final)) <= SAME_STATE_ATOL):
                return finish("cycle", rnd, f"best responses returned in round {rnd} to the "
                              f"pair visited after round {k} (cycle of period "
                              f"{len(visited) - k})")
        visited.append((s1.final, s2.final))
    return finish("limit", max_rounds, f"no fixed point within {max_rounds} best-response "
                  f"rounds (last gains {gains[0]:.2e}, {gains[1]:.2e})")


# --------------------------------------------------------------------------- bimatrix games
@dataclass(frozen=True)
class BimatrixSolution:
    """A Nash equilibrium ``(p, q)`` of a bimatrix game and its expected payoffs."""

    p: np.ndarray
    q: np.ndarray
    values: np.ndarray
    n_found: int
    method: str


def _is_equilibrium(A: np.ndarray, B: np.ndarray, p: np.ndarray, q: np.ndarray,
                    atol: float = 1e-10) -> bool:
    v1, v2 = p @ A @ q, p @ B @ q
    return bool(np.max(A @ q) <= v1 + atol and np.max(p @ B) <= v2 + atol)


def _pivot(T: np.ndarray, basis: list[int], entering: int) -> int | None:
    """One complementary pivot: ``entering`` joins the basis; returns the leaving label."""
    col = T[:, entering]
    pos = col > 1e-13
    if not np.any(pos):
        return None
    ratios = np.full(col.shape, np.inf)
    ratios[pos] = T[pos, -1] / col[pos]
    row = int(np.argmin(ratios))
    T[row] /= T[row, entering]
    for r in range(T.shape[0]):
        if r != row and T[r, entering] != 0.0:
            T[r] -= T[r, entering] * T[row]
    leaving = basis[row]
    basis[row] = entering
    return leaving


def lemke_howson(A: np.ndarray, B: np.ndarray, label: int, *, max_pivots: int = 2000,
                 seed: int = 0) -> tuple[np.ndarray, np.ndarray] | None:
    """Lemke-Howson from ``label`` with a pivot limit (nashpy's may cycle on degenerate games).

    The payoffs are shifted positive and perturbed by ~1e-11 of their range
    (seeded) to break the ties that make degenerate games cycle; the result
    must be re-checked on the original game (:func:`solve_bimatrix` does).
    Returns ``None`` after ``max_pivots`` pivots or a failed ratio test.
    """
    m, n = A.shape
    rng = np.random.default_rng(seed)
    scale = max(float(np.ptp(A)), float(np.ptp(B)), 1e-12)
    Ap = (A - A.min()) / scale + 1.0 + 1e-11 * rng.random(A.shape)
    Bp = (B - B.min()) / scale + 1.0 + 1e-11 * rng.random(B.shape)
    # P = {x : B^T x <= 1}: variables x_i (label i), slacks s_j (label m + j)
    TP = np.zeros((n, m + n + 1))
    TP[:, :m] = Bp.T
    TP[:, m:m + n] = np.eye(n)
    TP[:, -1] = 1.0
    basis_p = [m + j for j in range(n)]
    # Q = {y : A y <= 1}: slacks r_i (label i), variables y_j (label m + j)
    TQ = np.zeros((m, m + n + 1))
    TQ[:, :m] = np.eye(m)
    TQ[:, m:m + n] = Ap
    TQ[:, -1] = 1.0
    basis_q = list(range(m))
    entering = label
    in_p = label < m
    for _ in range(max_pivots):
        leaving = _pivot(TP, basis_p, entering) if in_p else _pivot(TQ, basis_q, entering)
        if leaving is None:
            return None
        if leaving == label:
            x = np.zeros(m)
            y = np.zeros(n)
            for r, v in enumerate(basis_p):
                if v < m:
                    x[v] = TP[r, -1]
            for r, v in enumerate(basis_q):
                if v >= m:
                    y[v - m] = TQ[r, -1]
            if x.sum() <= 0 or y.sum() <= 0:
                return None
            return x / x.sum(), y / y.sum()
        entering = leaving
        in_p = not in_p
    return None


def solve_bimatrix(A: np.ndarray, B: np.ndarray) -> BimatrixSolution:
    """A Nash equilibrium of the bimatrix game ``(A, B)`` (row player maximizes ``A``).

    Selection rule: among the equilibria found, the one with the largest sum of
    expected payoffs (ties: the first found). nashpy's support enumeration is
    used for pools up to 5x5 (it is exponential in the pool size), otherwise
    Lemke-Howson from every initial label (:func:`lemke_howson`, with a pivot
    limit and a tie-breaking perturbation: nashpy's own Lemke-Howson can cycle
    forever on the degenerate restricted games met here).
    Degenerate games make nashpy warn and may hide equilibria; every candidate
    is therefore re-checked (no profitable pure deviation, to 1e-10) and
    warnings are silenced. A pure equilibrium is always looked for first by
    enumeration, so the result exists whenever one does. If nothing passes the
    check (which cannot happen for a nondegenerate game), the least exploitable
    candidate is returned with ``method = "unverified"``.
    """
    import nashpy

    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    m, n = A.shape
    found: list[tuple[np.ndarray, np.ndarray]] = []
    for i in range(m):  # pure equilibria
        for j in range(n):
            if A[i, j] >= A[:, j].max() - 1e-12 and B[i, j] >= B[i, :].max() - 1e-12:
                found.append((np.eye(m)[i], np.eye(n)[j]))
    method = "pure enumeration"
    cands: list[tuple[np.ndarray, np.ndarray]] = []
    if not found:
        game = nashpy.Game(A, B)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                if max(m, n) <= _SUPPORT_ENUMERATION_MAX:
                    cands = [(np.asarray(p, float), np.asarray(q, float))
                             for p, q in game.support_enumeration()]
                    method = "support enumeration"
                if not cands:
                    for label in range(m + n):
                        pq = lemke_howson(A, B, label)
                        if pq is not None:
                            cands.append(pq)
                    method = "lemke-howson"
            except Exception:  # pragma: no cover - defensive
                cands = []
        for p, q in cands:
            if p.shape == (m,) and q.shape == (n,) and np.all(np.isfinite(p)) and np.all(
                    np.isfinite(q)):
                p = np.clip(p, 0, None)
                q = np.clip(q, 0, None)
                if p.sum() > 0 and q.sum() > 0:
                    p, q = p / p.sum(), q / q.sum()
                    if _is_equilibrium(A, B, p, q, 1e-9 * max(1.0, float(np.ptp(A)),
                                                              float(np.ptp(B)))):
                        found.append((p, q))
    if not found:
        if not cands:
            cands = [(np.full(m, 1 / m), np.full(n, 1 / n))]

        def exploit(pq: tuple[np.ndarray, np.ndarray]) -> float:
            p, q = pq
            return max(np.max(A @ q) - p @ A @ q, np.max(p @ B) - p @ B @ q)

        p, q = min(cands, key=exploit)
        return BimatrixSolution(p, q, np.array([p @ A @ q, p @ B @ q]), 0, "unverified")
    sums = [p @ A @ q + p @ B @ q for p, q in found]
    k = int(np.argmax(np.round(sums, 12)))
    p, q = found[k]
    return BimatrixSolution(p, q, np.array([p @ A @ q, p @ B @ q]), len(found), method)


@dataclass
class DoubleOracleOutcome:
    certified: bool
    pool1: list[Strategy]
    pool2: list[Strategy]
    p: np.ndarray
    q: np.ndarray
    values: np.ndarray
    gains: np.ndarray
    iterations: int
    message: str
    n_best_responses: int = 0


def double_oracle(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray,
                  pool1: list[Strategy], pool2: list[Strategy], *, tol: float = 1e-5,
                  max_iter: int = 25, br_options: dict[str, Any] | None = None
                  ) -> DoubleOracleOutcome:
    """Double-oracle search for a (possibly mixed) equilibrium over open-loop strategies.

    The certificate: each player's best response to the opponent's mixture
    (the expected payoff over the mixture's final states, from several starts
    including every strategy of its own support) gains at most ``tol`` over the
    mixture's expected payoff.
    """
    opts = dict(br_options or {})
    pool1, pool2 = list(pool1), list(pool2)
    gains = np.full(2, np.inf)
    n_br = 0
    sol = None
    for it in range(1, max_iter + 1):
        Y1 = np.stack([s.final for s in pool1])
        Y2 = np.stack([s.final for s in pool2])
        A = np.array([[game.payoffs(a, b)[0] for b in Y2] for a in Y1])
        B = np.array([[game.payoffs(a, b)[1] for b in Y2] for a in Y1])
        sol = solve_bimatrix(A, B)
        sup1 = np.flatnonzero(sol.p > 1e-12)
        sup2 = np.flatnonzero(sol.q > 1e-12)
        r1 = best_response(game, 1, x1_0, Y2[sup2], weights=sol.q[sup2] / sol.q[sup2].sum(),
                           starts=[(pool1[k].times, pool1[k].u) for k in sup1], **opts)
        r2 = best_response(game, 2, x2_0, Y1[sup1], weights=sol.p[sup1] / sol.p[sup1].sum(),
                           starts=[(pool2[k].times, pool2[k].u) for k in sup2], **opts)
        n_br += 2
        gains = np.array([r1.payoff - sol.values[0], r2.payoff - sol.values[1]])
        if not np.all(np.isfinite(gains)):
            break
        if np.max(gains) <= tol and sol.method != "unverified":
            return DoubleOracleOutcome(True, pool1, pool2, sol.p, sol.q, sol.values, gains, it,
                                       f"double oracle: mixture over {len(sup1)}x{len(sup2)} "
                                       f"strategies, best responses gain at most "
                                       f"{np.max(gains):.2e} (pools {len(pool1)}x{len(pool2)}, "
                                       f"{it} iteration(s))", n_br)
        added = False
        for pool, r, gain, name in ((pool1, r1, gains[0], "DO1"), (pool2, r2, gains[1], "DO2")):
            s = Strategy(r.times, r.controls, r.final_state, f"{name} iteration {it}")
            if gain > tol and _index(pool, s) < 0:
                pool.append(s)
                added = True
        if not added:
            break
    assert sol is not None
    return DoubleOracleOutcome(False, pool1, pool2, sol.p, sol.q, sol.values, gains,
                               it if max_iter > 0 else 0,
                               f"double oracle did not certify a mixture (last gains "
                               f"{gains[0]:.2e}, {gains[1]:.2e}, pools {len(pool1)}x"
                               f"{len(pool2)})", n_br)
