"""pinn: physics-informed networks for the feedback Nash values (HJI) of a swarm game.

Train with the default recipe (:func:`train_recipe`: certified ground truth,
hybrid loss, validation, held-out accuracy, sized by :func:`default_recipe`) or
with :func:`train` (settings in :class:`PINNConfig`, presets via
:func:`preset`), load a saved model with :func:`load_model` and use it as a
swarmocp policy (``model.control(t, x1, x2)``) or as CasADi functions
(:func:`casadi_value`, :func:`casadi_policy`, ``model.casadi_law()``). The HJI residual
(:func:`hji_residual`) is built from the game's single
:class:`swarmocp.algebra.GameAlgebra` over :class:`TorchOps`. See ``docs/pinn.md``.
"""

from .casadi_model import casadi_policy, casadi_value, casadi_value_and_grad
from .config import PRESETS, PINNConfig, load_config, preset
from .data import Supervision, supervision_from_dataset
from .network import FunctionValue, ValueEval, ValueNetwork
from .ops import TorchOps, torch_algebra
from .policy import PINNModel, load_model
from .recipe import RECIPES, Recipe, RecipeResult, default_recipe, train_recipe
from .residual import HJIResidual, hji_residual, nash_controls
from .select import Selection, ValidationScore, train_best_of
from .train import TrainResult, horizon_schedule, lr_schedule, sample_points, train

__all__ = [
    "PRESETS",
    "RECIPES",
    "FunctionValue",
    "HJIResidual",
    "PINNConfig",
    "PINNModel",
    "Recipe",
    "RecipeResult",
    "Selection",
    "Supervision",
    "TorchOps",
    "TrainResult",
    "ValidationScore",
    "ValueEval",
    "ValueNetwork",
    "casadi_policy",
    "casadi_value",
    "casadi_value_and_grad",
    "default_recipe",
    "hji_residual",
    "horizon_schedule",
    "load_config",
    "load_model",
    "lr_schedule",
    "nash_controls",
    "preset",
    "sample_points",
    "supervision_from_dataset",
    "torch_algebra",
    "train",
    "train_best_of",
    "train_recipe",
]
