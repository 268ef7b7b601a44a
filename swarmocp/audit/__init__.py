"""An independent best-response audit of open-loop equilibria (docs/audit.md).

Direct multiple shooting of one player's best response, solved by IPOPT
(CasADi) from many starts; every candidate is judged only by its exact payoff,
re-simulated with :func:`swarmocp.simulate`. It shares no search code with
:mod:`swarmocp.groundtruth` (the project's own best response and certificate),
so it can catch what that search misses.

:func:`grid_best_response` is the exact best response of a two-region game
against any feedback policy, by dynamic programming on a grid of the joint
state (the reference for :mod:`swarmocp.exploit`, with which it shares no code).
"""

from ._audit import (
    AuditOptions,
    AuditResult,
    AuditStatus,
    EquilibriumAudit,
    audit_best_response,
    audit_equilibrium,
)
from ._dp import (
    GreedyDeviation,
    GridBestResponse,
    GridDPOptions,
    GridDPStatus,
    grid_best_response,
)
from ._nlp import clear_cache

__all__ = ["AuditOptions", "AuditResult", "AuditStatus", "EquilibriumAudit", "GreedyDeviation",
           "GridBestResponse", "GridDPOptions", "GridDPStatus", "audit_best_response",
           "audit_equilibrium", "clear_cache", "grid_best_response"]
