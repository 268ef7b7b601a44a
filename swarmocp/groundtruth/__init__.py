"""Certified open-loop Nash ground truth (docs/model.md, docs/ground_truth.md).

The pipeline, one concept per private module, bottom to top:

- ``_sweep``: the exact bang-bang costate sweep (the linear maximization
  oracle over a player's reachable set) and exact final states;
- ``_strategy``: one player's open-loop strategy and its final density;
- ``_shooting``, ``_multishoot``, ``_collocation``: the candidate methods
  (exact hard-law shooting, CasADi multiple shooting, the paper's collocation);
- ``_bestresponse``: best responses and the Nash gap;
- ``_equilibrium``: best-response iteration, the double oracle and the
  restricted bimatrix games;
- ``_result``: the result record and its status table;
- ``_solve``: :func:`solve_open_loop`, candidates -> certification -> selection.

The public surface is re-exported here and from :mod:`swarmocp`.
"""

from ._bestresponse import BestResponse, BestResponseOptions, NashGap, best_response, nash_gap
from ._result import STATUS_MESSAGES, OpenLoopResult, Status
from ._solve import METHODS, restart_guesses, solve_open_loop

__all__ = [
    "METHODS",
    "STATUS_MESSAGES",
    "BestResponse",
    "BestResponseOptions",
    "NashGap",
    "OpenLoopResult",
    "Status",
    "best_response",
    "nash_gap",
    "restart_guesses",
    "solve_open_loop",
]
