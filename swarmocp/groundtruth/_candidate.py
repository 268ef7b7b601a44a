"""A PMP candidate of one candidate method, and its diagnostics record.

Every candidate method (:func:`~swarmocp.groundtruth._shooting.shoot`, CasADi
multiple shooting, scipy collocation) returns a :class:`Candidate`: an exact
bang-bang strategy pair and how the method ended (:class:`CandidateStatus`, one
table for all three). :func:`swarmocp.solve_open_loop` records each candidate it
computed as a :class:`CandidateRecord`; ``OpenLoopResult.diagnostics["candidates"]``
holds their :meth:`CandidateRecord.to_dict`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

from ._strategy import Strategy

__all__ = ["CANDIDATE_MESSAGES", "Candidate", "CandidateRecord", "CandidateStatus",
           "bvp_status"]


class CandidateStatus(IntEnum):
    """How a candidate method ended.

    Codes 0-3 are those of :func:`scipy.integrate.solve_bvp` (method ``"solve_bvp"``
    reports them as they come); the others are ours.
    """

    SOLVER_ERROR = -1
    CONVERGED = 0
    MAX_NODES = 1
    SINGULAR_JACOBIAN = 2
    BC_TOLERANCE = 3
    NOT_CONVERGED = 4


CANDIDATE_MESSAGES: dict[CandidateStatus, str] = {
    CandidateStatus.SOLVER_ERROR: "the solver raised on numerical trouble",
    CandidateStatus.CONVERGED: "converged",
    CandidateStatus.MAX_NODES: "solve_bvp: the maximum number of mesh nodes was exceeded",
    CandidateStatus.SINGULAR_JACOBIAN: "solve_bvp: a singular Jacobian was encountered",
    CandidateStatus.BC_TOLERANCE: "solve_bvp: the boundary conditions could not be met to "
    "the tolerance",
    CandidateStatus.NOT_CONVERGED: "the iteration limit was reached, a continuation stage did "
    "not converge or the solution was not finite",
}


def bvp_status(code: int) -> CandidateStatus:
    """The :class:`CandidateStatus` of :func:`scipy.integrate.solve_bvp`'s ``status`` code."""
    return CandidateStatus(int(code)) if 0 <= int(code) <= 3 else CandidateStatus.NOT_CONVERGED


@dataclass(frozen=True, kw_only=True, eq=False)
class Candidate:
    """A candidate strategy pair from one candidate method.

    Attributes
    ----------
    s1, s2 : Strategy
        Exact bang-bang strategies (controls ``(K, E)`` on times ``(K+1,)``).
    converged : bool
        Whether the method converged (every continuation stage, for the smoothed methods).
    iterations : int
        Iterations spent (shooting steps; summed solver iterations over the stages).
    residual : float
        Shooting: the PMP residual ``max |x_i(T) - y_i|``; smoothed methods: the distance
        between the smoothed solution's final states and those of its exact bang-bang
        version.
    status : CandidateStatus
    message : str
        The method's own account (e.g. solve_bvp's message, the failing stage).
    method : {"shooting", "casadi", "solve_bvp"}
    sharpness : float
        Sharpness ``k`` of the last stage tried (NaN for shooting).
    n_nodes : int
        Mesh or shooting-grid nodes of the last stage (0 for shooting).
    """

    s1: Strategy
    s2: Strategy
    converged: bool
    iterations: int
    residual: float
    status: CandidateStatus
    message: str
    method: str
    sharpness: float = float("nan")
    n_nodes: int = 0


@dataclass(frozen=True, kw_only=True)
class CandidateRecord:
    """What :func:`swarmocp.solve_open_loop` records of one candidate (diagnostics).

    Attributes
    ----------
    guess : str
        The initial guess's label (``"gradient"``, ``"schedule 0"``, ``"restart 3"``).
    method : str
    pmp_converged : bool
        Whether the exact PMP stage converged (for ``"solve_bvp"``: the collocation).
    pmp_iterations : int
    pmp_residual : float
    pmp_payoffs : tuple of float
        ``(J1, J2)`` of the candidate.
    smoothed : Candidate or None
        The smoothed solve (methods ``"casadi"``, ``"solve_bvp"``).
    duplicate : bool
        The candidate repeats an earlier one (same final states) and was not iterated.
    screen_gap : float or None
        A restart's cheap Nash gap (None if not screened).
    """

    guess: str
    method: str
    pmp_converged: bool
    pmp_iterations: int
    pmp_residual: float
    pmp_payoffs: tuple[float, ...]
    smoothed: Candidate | None = None
    duplicate: bool = False
    screen_gap: float | None = None

    def replace(self, **changes: Any) -> CandidateRecord:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain values, with the keys of ``diagnostics["candidates"]`` entries."""
        out: dict[str, Any] = {"guess": self.guess}
        sm = self.smoothed
        if self.method == "casadi" and sm is not None:
            out.update(casadi_converged=sm.converged, casadi_iterations=sm.iterations,
                       casadi_residual=sm.residual, casadi_status=int(sm.status),
                       casadi_message=sm.message)
        out.update(pmp_converged=self.pmp_converged, pmp_iterations=self.pmp_iterations,
                   pmp_residual=self.pmp_residual)
        if self.method == "solve_bvp" and sm is not None:
            out.update(bvp_status=int(sm.status), bvp_message=sm.message)
        out["pmp_payoffs"] = list(self.pmp_payoffs)
        if self.duplicate:
            out["duplicate"] = True
        if self.screen_gap is not None:
            out["screen_gap"] = self.screen_gap
        return out
