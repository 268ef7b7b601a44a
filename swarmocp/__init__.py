"""swarmocp: two-player general-sum differential games between swarms on a graph.

The model (:class:`Graph`, :class:`SwarmGame`, presets via :func:`get_case`),
its CasADi symbolic layer (:func:`symbolic`), policies and exact simulation
(:func:`simulate`). This package never imports torch; the PINN lives in
:mod:`pinn` and the Nash double-DQN in :mod:`nashq`.
"""

from importlib.metadata import PackageNotFoundError, version

from .bestresponse import BestResponse, NashGap, best_response, nash_gap
from .cases import CASES, get_case, load_game
from .game import SwarmGame
from .graph import Graph
from .model import GameAlgebra, NumpyOps
from .policy import CombinedPolicy, FeedbackPolicy, OpenLoopSchedule, Policy
from .result import OpenLoopResult, Status
from .simulate import Trajectory, costates, propagate, simulate
from .solve import solve_open_loop
from .states import sample_states, validate_density
from .symbolic import SymbolicModel, symbolic

try:
    __version__ = version("swarmocp")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0+unknown"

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
