"""Result objects of the open-loop Nash solvers (status codes as data, never exceptions)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np

from ..policy import OpenLoopSchedule

__all__ = ["STATUS_MESSAGES", "OpenLoopResult", "Status"]


class Status(IntEnum):
    """Outcome of :func:`swarmocp.solve_open_loop`; ``success`` iff certified.

    The codes are stored by number in datasets. Code 2 (formerly
    ``PMP_NOT_CONVERGED``) is retired and never reused: a PMP stage that does not
    converge does not stop certification (best responses are iterated from its last
    iterate, an admissible strategy pair), so a failed solve always fails at
    certification, and its status says how.
    """

    CERTIFIED_PURE = 0
    CERTIFIED_MIXED = 1
    ITERATION_LIMIT = 3
    BEST_RESPONSE_CYCLE = 4
    NOT_CERTIFIED = 5
    NUMERICAL_ERROR = 6


STATUS_MESSAGES: dict[Status, str] = {
    Status.CERTIFIED_PURE: "certified pure open-loop Nash equilibrium (Nash gap below tolerance)",
    Status.CERTIFIED_MIXED: "certified mixed open-loop Nash equilibrium (double oracle; "
    "Nash gap of the mixture below tolerance)",
    Status.ITERATION_LIMIT: "iteration limit reached before the Nash gap fell below tolerance",
    Status.BEST_RESPONSE_CYCLE: "best responses cycle: no pure equilibrium found, and no mixed "
    "one certified (double oracle)",
    Status.NOT_CERTIFIED: "a candidate was found but its Nash gap is above tolerance",
    Status.NUMERICAL_ERROR: "a numerical error occurred (NaN/inf or a solver exception)",
}


_EQUILIBRIA = ("pure", "mixed", "none")
_CERTIFICATES = ("proved", "searched", "none")


@dataclass(frozen=True, kw_only=True, eq=False)
class OpenLoopResult:
    """An open-loop Nash solve from one initial state.

    Attributes
    ----------
    success : bool
        True iff ``status`` is certified (pure or mixed).
    status : Status
    message : str
        Human-readable reason, starting with ``STATUS_MESSAGES[status]``.
    equilibrium : {"pure", "mixed", "none"}
    payoffs : ndarray, shape (2,)
        ``(J1, J2)`` of the returned equilibrium (expected payoffs if mixed;
        the best candidate's if not certified; NaN if none).
    nash_gap : float
        ``max_i (BR_i - J_i)`` of the returned strategies (NaN if not computed): the best
        deviation the best-response search found, a lower bound on the true gap.
    nash_gap_bound : float
        A proved upper bound on the Nash gap (NaN when none).
    certificate : {"proved", "searched", "none"}
        ``"searched"``: certified because the best deviation the search found
        (``nash_gap``, a lower bound) is at most ``tol``; ``"proved"``:
        ``nash_gap_bound <= tol`` proves it; ``"none"``: not certified.
    schedule : OpenLoopSchedule or None
        The pure equilibrium's controls (``t`` length K+1, ``u1``, ``u2`` K x E),
        one interval per bang-bang arc; re-simulating it with
        :func:`swarmocp.simulate` reproduces ``payoffs`` to 1e-8.
    times, x1, x2, lam1, lam2, u1, u2 : ndarray or None
        Trajectory of the (pure) equilibrium on ``times`` (the schedule's
        boundaries merged with ``output_points`` uniform points; controls per
        interval, K rows; costates exact for the piecewise-constant controls).
    switching_times : list of list of ndarray
        ``switching_times[i][e]``: times where player ``i+1``'s control on edge ``e`` switches.
    strategies1, strategies2 : list of ndarray
        Mixed equilibrium support: control arrays (K x E) on ``schedule.times``
        (``schedule`` then holds the most probable pure pair).
    probabilities1, probabilities2 : ndarray
        Mixed equilibrium probabilities.
    alternatives : list of OpenLoopResult
        Other distinct certified equilibria found (not selected).
    diagnostics : dict
        Iterations, residuals, guesses, selection rule, timings.
    wall_time : float
        Seconds spent in the solve.
    """

    success: bool
    status: Status
    message: str
    equilibrium: str = "none"
    payoffs: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    nash_gap: float = float("nan")
    nash_gap_bound: float = float("nan")
    certificate: str = "none"
    schedule: OpenLoopSchedule | None = None
    times: np.ndarray | None = None
    x1: np.ndarray | None = None
    x2: np.ndarray | None = None
    lam1: np.ndarray | None = None
    lam2: np.ndarray | None = None
    u1: np.ndarray | None = None
    u2: np.ndarray | None = None
    switching_times: list[list[np.ndarray]] = field(default_factory=list)
    strategies1: list[np.ndarray] = field(default_factory=list)
    strategies2: list[np.ndarray] = field(default_factory=list)
    probabilities1: np.ndarray | None = None
    probabilities2: np.ndarray | None = None
    alternatives: list[OpenLoopResult] = field(default_factory=list)
    diagnostics: dict[str, Any] = field(default_factory=dict)
    wall_time: float = 0.0

    def __post_init__(self) -> None:
        if self.equilibrium not in _EQUILIBRIA:
            raise ValueError(f"`equilibrium` must be one of {_EQUILIBRIA}; got "
                             f"{self.equilibrium!r}")
        if self.certificate not in _CERTIFICATES:
            raise ValueError(f"`certificate` must be one of {_CERTIFICATES}; got "
                             f"{self.certificate!r}")

    @property
    def certified(self) -> bool:
        return self.status in (Status.CERTIFIED_PURE, Status.CERTIFIED_MIXED)
