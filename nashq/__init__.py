"""nashq: the paper's Nash double-DQN baseline (torch, nashpy).

The swarm game as a discrete-time environment (:class:`SwarmEnv`), the
stage-game Nash adapter around nashpy and its batched twin
(:func:`solve_stage`, :func:`solve_stage_batch`), Algorithm 1 of the paper
(:func:`train`, :class:`NashQConfig`), and saved models that load as a
swarmocp policy (:func:`load_policy`). See ``docs/nashq.md``.
"""

from .agent import NashDQNAgent, QNetwork
from .config import PRESETS, NashQConfig, epsilon_at, load_config
from .env import DEFAULT_DT, SwarmEnv, control_vertices, observation
from .policy import NashQPolicy, load_policy, save_model
from .stage import STAGE_STATUS, StageSolution, is_equilibrium, solve_stage, solve_stage_batch
from .train import TrainResult, train

__all__ = [
    "DEFAULT_DT",
    "PRESETS",
    "STAGE_STATUS",
    "NashDQNAgent",
    "NashQConfig",
    "NashQPolicy",
    "QNetwork",
    "StageSolution",
    "SwarmEnv",
    "TrainResult",
    "control_vertices",
    "epsilon_at",
    "is_equilibrium",
    "load_config",
    "load_policy",
    "observation",
    "save_model",
    "solve_stage",
    "solve_stage_batch",
    "train",
]
