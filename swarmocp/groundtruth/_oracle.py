"""The double oracle: a (possibly mixed) open-loop Nash equilibrium over strategy pools.

:func:`double_oracle` keeps pools of each player's pure strategies (the
schedules visited by a best-response iteration that cycled), solves the
restricted bimatrix game (:func:`restricted_equilibrium`), adds each player's best
response to the opponent's mixture to its pool, and stops when no best
response gains more than ``tol`` against the mixture.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..bimatrix import BimatrixSolution, solve_bimatrix
from ..game import SwarmGame
from ._bestresponse import BestResponseOptions, best_response
from ._checks import check_int
from ._iteration import pool_index
from ._strategy import Strategy

__all__ = ["DoubleOracleOutcome", "double_oracle", "restricted_equilibrium"]

#: Largest pool size solved by nashpy's support enumeration (7x7 takes ~2 s, 8x8 ~7 s);
#: larger restricted games use Lemke-Howson from every initial label.
SUPPORT_ENUMERATION_MAX = 5


def restricted_equilibrium(A: np.ndarray, B: np.ndarray) -> BimatrixSolution:
    """An equilibrium of the restricted game ``(A, B)`` (pools ``n x m``).

    :func:`swarmocp.bimatrix.solve_bimatrix` with support enumeration up to
    :data:`SUPPORT_ENUMERATION_MAX` strategies a side (the method the double oracle has
    always used there), Lemke-Howson beyond. Selection: the largest welfare.
    """
    small = max(np.shape(A)) <= SUPPORT_ENUMERATION_MAX
    return solve_bimatrix(A, B, method="support" if small else "auto")


@dataclass(frozen=True, eq=False)
class DoubleOracleOutcome:
    """Result of :func:`double_oracle`.

    Attributes
    ----------
    certified : bool
        Whether the mixture's certificate holds (no best response gains more than ``tol``).
    pool1, pool2 : list of Strategy
        The final pools.
    p, q : ndarray, shapes (len(pool1),), (len(pool2),)
        The last restricted game's equilibrium mixtures.
    values : ndarray, shape (2,)
        Its expected payoffs.
    gains : ndarray, shape (2,)
        The best responses' gains against the mixture.
    iterations : int
    message : str
    n_best_responses : int
    """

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
                  max_iter: int = 25,
                  br_options: BestResponseOptions | dict[str, Any] | None = None
                  ) -> DoubleOracleOutcome:
    """Double-oracle search for a (possibly mixed) equilibrium over open-loop strategies.

    The certificate: each player's best response to the opponent's mixture
    (the expected payoff over the mixture's final states, from several starts
    including every strategy of its own support) gains at most ``tol`` over the
    mixture's expected payoff.

    Parameters
    ----------
    game : SwarmGame
    x1_0, x2_0 : ndarray, shape (M,)
        Initial densities.
    pool1, pool2 : list of Strategy
        Starting pools (not modified).
    tol : float
        Gain tolerance of the certificate.
    max_iter : int
        Iterations (>= 1).
    br_options : BestResponseOptions or dict, optional
        Best-response settings.

    Returns
    -------
    DoubleOracleOutcome
    """
    check_int("max_iter", max_iter, 1)
    opts = BestResponseOptions.coerce(br_options)
    pool1, pool2 = list(pool1), list(pool2)
    gains = np.full(2, np.inf)
    n_br = 0
    sol: BimatrixSolution | None = None
    for it in range(1, max_iter + 1):
        Y1 = np.stack([s.final for s in pool1])
        Y2 = np.stack([s.final for s in pool2])
        P = game.payoffs(Y1[:, None, :], Y2[None, :, :])  # (n1, n2, 2), every pair at once
        A, B = P[..., 0], P[..., 1]
        sol = restricted_equilibrium(A, B)
        sup1 = np.flatnonzero(sol.p > 1e-12)
        sup2 = np.flatnonzero(sol.q > 1e-12)
        r1 = best_response(game, 1, x1_0, Y2[sup2], weights=sol.q[sup2] / sol.q[sup2].sum(),
                           starts=[(pool1[k].times, pool1[k].u) for k in sup1], options=opts)
        r2 = best_response(game, 2, x2_0, Y1[sup1], weights=sol.p[sup1] / sol.p[sup1].sum(),
                           starts=[(pool2[k].times, pool2[k].u) for k in sup2], options=opts)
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
            if gain > tol and pool_index(pool, s) < 0:
                pool.append(s)
                added = True
        if not added:
            break
    return DoubleOracleOutcome(False, pool1, pool2, sol.p, sol.q, sol.values, gains, it,
                               f"double oracle did not certify a mixture (last gains "
                               f"{gains[0]:.2e}, {gains[1]:.2e}, pools {len(pool1)}x"
                               f"{len(pool2)})", n_br)
