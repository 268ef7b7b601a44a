"""swarmocp: two-player general-sum differential games between swarms on a graph.

The model (:class:`Graph`, :class:`SwarmGame`, presets via :func:`get_case`),
its CasADi symbolic layer (:func:`symbolic`), policies and exact simulation
(:func:`simulate`). This package never imports torch; the PINN lives in
:mod:`pinn` and the Nash double-DQN in :mod:`nashq`.
"""

from ._version import __version__
from .algebra import GameAlgebra, NumpyOps
from .cases import CASES, get_case, load_game
from .game import SwarmGame
from .graph import Graph
from .groundtruth import (
    BestResponse,
    NashGap,
    OpenLoopResult,
    Status,
    best_response,
    nash_gap,
    solve_open_loop,
)
from .policy import CombinedPolicy, FeedbackPolicy, OpenLoopSchedule, Policy
from .simulate import Trajectory, costates, propagate, simulate
from .states import sample_states, validate_density
from .symbolic import SymbolicModel, symbolic

__all__ = [
    "CASES",
    "BestResponse",
    "CombinedPolicy",
    "FeedbackPolicy",
    "GameAlgebra",
    "Graph",
    "NashGap",
    "NumpyOps",
    "OpenLoopResult",
    "OpenLoopSchedule",
    "Policy",
    "Status",
    "SwarmGame",
    "SymbolicModel",
    "Trajectory",
    "__version__",
    "best_response",
    "costates",
    "get_case",
    "load_game",
    "nash_gap",
    "propagate",
    "sample_states",
    "simulate",
    "solve_open_loop",
    "symbolic",
    "validate_density",
]
