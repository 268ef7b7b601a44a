"""Certified open-loop Nash ground truth (docs/model.md, docs/ground_truth.md).

The pipeline, one concept per private module, bottom to top:

- ``_checks``: argument checks shared by the options records;
- ``_sweep``: the exact bang-bang costate sweep (the linear maximization
  oracle over a player's reachable set) and exact final states;
- ``_strategy``: one player's open-loop strategy and its final density;
- ``_candidate``: a candidate method's result (:class:`Candidate`, one status
  table for all methods) and its diagnostics record;
- ``_shooting``, ``_collocation``, ``_multishoot``: the candidate methods
  (exact hard-law shooting, the paper's collocation with
  :class:`CollocationOptions`, CasADi multiple shooting with :class:`CasadiOptions`);
- ``_bestresponse``: best responses and the Nash gap (:class:`BestResponseOptions`);
- ``_options``: :class:`SolveOptions`, the pipeline's settings;
- ``_iteration``: best-response iteration (:class:`IterationStatus`);
- ``_oracle``: the double oracle over strategy pools (restricted bimatrix games
  solved by :func:`swarmocp.bimatrix.solve_bimatrix`);
- ``_result``: the result record and its status table;
- ``_solve``: :func:`solve_open_loop`, candidates -> certification -> selection.

The public surface is re-exported here and from :mod:`swarmocp`.
"""

from ._bestresponse import BestResponse, BestResponseOptions, NashGap, best_response, nash_gap
from ._bound import BoundResult, best_response_bound
from ._candidate import CANDIDATE_MESSAGES, Candidate, CandidateStatus
from ._iteration import ITERATION_MESSAGES, IterationStatus
from ._options import CasadiOptions, CollocationOptions, SolveOptions
from ._result import STATUS_MESSAGES, OpenLoopResult, Status
from ._solve import METHODS, restart_guesses, solve_open_loop

__all__ = [
    "CANDIDATE_MESSAGES",
    "ITERATION_MESSAGES",
    "METHODS",
    "STATUS_MESSAGES",
    "BestResponse",
    "BestResponseOptions",
    "BoundResult",
    "Candidate",
    "CandidateStatus",
    "CasadiOptions",
    "CollocationOptions",
    "IterationStatus",
    "NashGap",
    "OpenLoopResult",
    "SolveOptions",
    "Status",
    "best_response",
    "best_response_bound",
    "nash_gap",
    "restart_guesses",
    "solve_open_loop",
]
