"""Best-response iteration: certify a candidate as a pure open-loop Nash equilibrium.

A PMP point is only a candidate (the PMP conditions are necessary, not
sufficient). :func:`iterate_best_responses` alternates best responses
(:func:`swarmocp.best_response`) from a candidate until neither player can
gain more than ``tol``: the last round's best responses are the certificate.
It detects cycles (a visited strategy pair seen again without certification)
and stops at an iteration limit; :class:`IterationStatus` says which.

Since payoffs depend only on the final densities, strategies are compared and
deduplicated by their final states.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

from ..game import SwarmGame
from ._bestresponse import BestResponseOptions, _best_response
from ._costate import _plain
from ._strategy import Strategy

__all__ = ["ITERATION_MESSAGES", "SAME_STATE_ATOL", "IterationOutcome", "IterationStatus",
           "iterate_best_responses", "pool_index"]

#: Final states closer than this (max norm) are the same strategy outcome.
SAME_STATE_ATOL = 1e-9


class IterationStatus(Enum):
    """How :func:`iterate_best_responses` ended (values: the diagnostics' strings)."""

    CERTIFIED = "certified"
    CYCLE = "cycle"
    LIMIT = "limit"
    KNOWN = "known"
    ERROR = "error"


ITERATION_MESSAGES: dict[IterationStatus, str] = {
    IterationStatus.CERTIFIED: "a full round of best responses, or a proved bound, gains at "
    "most tol for both players",
    IterationStatus.CYCLE: "best responses returned to a strategy pair visited before",
    IterationStatus.LIMIT: "no fixed point within the round limit",
    IterationStatus.KNOWN: "the iteration reached an equilibrium certified before",
    IterationStatus.ERROR: "a best response had a non-finite payoff",
}


def _payoff(game: SwarmGame, y1: np.ndarray, y2: np.ndarray) -> np.ndarray:
    return np.asarray(game.payoffs(y1, y2), dtype=float)


def pool_index(pool: list[Strategy], s: Strategy) -> int:
    """The index of the strategy of ``pool`` with ``s``'s final state (-1: none)."""
    for k, p in enumerate(pool):
        if np.max(np.abs(p.final - s.final)) <= SAME_STATE_ATOL:
            return k
    return -1


@dataclass(frozen=True, eq=False)
class IterationOutcome:
    """Result of :func:`iterate_best_responses`.

    Attributes
    ----------
    status : IterationStatus
    s1, s2 : Strategy
        The certified pair, or the last pair visited.
    gains : ndarray, shape (2,)
        Each player's best-response gain against the pair.
    rounds : int
        Rounds run.
    pool1, pool2 : list of Strategy
        Each player's distinct strategies visited (the double oracle's start).
    message : str
        What happened, in words.
    n_best_responses : int
        Best responses computed.
    """

    status: IterationStatus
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
                           br_options: BestResponseOptions | dict[str, Any] | None = None,
                           cheap_rounds: bool = True,
                           known: list[tuple[np.ndarray, np.ndarray]] | None = None,
                           known_atol: float = 5e-3,
                           verify: Callable[[Strategy, Strategy],
                                            tuple[np.ndarray, float] | None] | None = None
                           ) -> IterationOutcome:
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
    (within ``known_atol``) stops the iteration with status ``KNOWN``.

    ``verify``: a proof in place of the full round. Called on the pair a cheap round left
    unchanged, it returns ``(gains, bound)`` when it *proves* that neither player gains
    more than ``tol`` (``bound <= tol``, the largest proved gain; ``gains``, each player's
    largest gain it reached, a lower bound), and None otherwise. A proved pair is certified
    without the full round (whose search could only confirm it: a full round moves only
    above ``tol``); otherwise the full round runs as without ``verify``.
    """
    move_tol = tol / 10 if move_tol is None else move_tol
    x1_0 = _plain(game.validate_state(x1_0, "x1_0"))  # once: the rounds use them as they are
    x2_0 = _plain(game.validate_state(x2_0, "x2_0"))
    if x1_0.ndim != 1 or x2_0.ndim != 1:
        raise ValueError(f"`x1_0` and `x2_0` must be single densities of shape (M,); got shapes "
                         f"{x1_0.shape} and {x2_0.shape}")
    one = np.ones(1)
    full_opts = BestResponseOptions.coerce(br_options)
    cheap_opts = full_opts.replace(max_iter=0, n_polished=2)
    use_cheap = cheap_rounds and full_opts.max_iter != 0
    cheap = use_cheap
    pool1, pool2 = [s1], [s2]
    visited = [(s1.final, s2.final)]
    gains = np.full(2, np.inf)
    n_br = 0
    cert: tuple[Strategy, Strategy, np.ndarray, int] | None = None

    def finish(status: IterationStatus, rnd: int, message: str) -> IterationOutcome:
        if status != IterationStatus.CERTIFIED and cert is not None:
            c1, c2, cg, crnd = cert
            return IterationOutcome(IterationStatus.CERTIFIED, c1, c2, cg, rnd, pool1, pool2,
                                    f"best responses gain at most {max(cg):.2e} in round "
                                    f"{crnd} ({message})", n_br)
        return IterationOutcome(status, s1, s2, gains.copy(), rnd, pool1, pool2, message, n_br)

    for rnd in range(1, max_rounds + 1):
        opts = cheap_opts if cheap else full_opts
        J = _payoff(game, s1.final, s2.final)
        r1 = _best_response(game, 1, x1_0, _plain(s2.final[None, :]), one, [(s1.times, s1.u)],
                            opts)
        n_br += 1
        gains[0] = r1.payoff - J[0]
        if not np.isfinite(r1.payoff):
            return finish(IterationStatus.ERROR, rnd, "non-finite best-response payoff")
        # cheap rounds move above move_tol (precision); a full round moves only above tol
        threshold = move_tol if cheap else tol
        moved1 = gains[0] > threshold
        before = (s1, s2)
        if moved1:
            s1 = Strategy(r1.times, r1.controls, r1.final_state, f"BR1 round {rnd}")
            if pool_index(pool1, s1) < 0:
                pool1.append(s1)
        J = _payoff(game, s1.final, s2.final)
        r2 = _best_response(game, 2, x2_0, _plain(s1.final[None, :]), one, [(s2.times, s2.u)],
                            opts)
        n_br += 1
        gains[1] = r2.payoff - J[1]
        if not np.isfinite(r2.payoff):
            return finish(IterationStatus.ERROR, rnd, "non-finite best-response payoff")
        moved2 = gains[1] > threshold
        if not cheap and not moved1 and max(gains) <= tol:
            cert = (before[0], before[1], gains.copy(), rnd)
        if moved2:
            s2 = Strategy(r2.times, r2.controls, r2.final_state, f"BR2 round {rnd}")
            if pool_index(pool2, s2) < 0:
                pool2.append(s2)
        if not (moved1 or moved2):
            if cheap:
                proof = verify(s1, s2) if verify is not None else None
                if proof is not None:
                    found, bound = proof
                    gains = np.maximum(gains, found)
                    return IterationOutcome(IterationStatus.CERTIFIED, s1, s2, gains.copy(), rnd,
                                            pool1, pool2, f"the proved bound gains at most "
                                            f"{bound:.2e} after {rnd} round(s) of cheap best "
                                            f"responses", n_br)
                cheap = False
                continue
            return IterationOutcome(IterationStatus.CERTIFIED, s1, s2, gains.copy(), rnd,
                                    pool1, pool2, f"best responses gain at most "
                                    f"{max(gains):.2e} after {rnd} round(s)", n_br)
        cheap = use_cheap
        for a, b in known or []:
            if (np.max(np.abs(a - s1.final)) <= known_atol
                    and np.max(np.abs(b - s2.final)) <= known_atol):
                return IterationOutcome(IterationStatus.KNOWN, s1, s2, gains.copy(), rnd,
                                        pool1, pool2, f"reached an equilibrium found before "
                                        f"in round {rnd}", n_br)
        for k, (a, b) in enumerate(visited):
            if (np.max(np.abs(a - s1.final)) <= SAME_STATE_ATOL
                    and np.max(np.abs(b - s2.final)) <= SAME_STATE_ATOL):
                return finish(IterationStatus.CYCLE, rnd, f"best responses returned in round "
                              f"{rnd} to the pair visited after round {k} (cycle of period "
                              f"{len(visited) - k})")
        visited.append((s1.final, s2.final))
    return finish(IterationStatus.LIMIT, max_rounds, f"no fixed point within {max_rounds} "
                  f"best-response rounds (last gains {gains[0]:.2e}, {gains[1]:.2e})")
