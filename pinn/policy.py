"""A trained PINN as a swarmocp policy, and its safe model file.

A model file is one ``torch.save`` archive holding only tensors and strings:
the network weights, the game as TOML and the config as JSON. It is read with
``torch.load(..., weights_only=True)``, which refuses anything that would run
code when unpickled; such a file is reported as a ``ValueError``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from swarmocp._torch import atomic_save, blockwise, resolve_device, resolve_dtype, safe_load
from swarmocp.game import SwarmGame

from .casadi_model import casadi_policy, casadi_value
from .config import PINNConfig
from .network import ValueNetwork
from .ops import torch_algebra
from .residual import hji_residual, nash_controls

__all__ = ["MODEL_FORMAT", "PINNModel", "load_model"]

MODEL_FORMAT = "swarmocp-pinn/1"


class PINNModel:
    """Feedback strategies of both players from a trained value network.

    ``control(t, x1, x2)`` gives each player the bang-bang law of its own value
    gradient (docs/model.md, "Bang-bang law"), batched: ``x1, x2`` ``(..., M)`` -> ``(..., E)``.

    Parameters
    ----------
    network : ValueNetwork
    game : SwarmGame
    config : PINNConfig
    """

    def __init__(self, network: ValueNetwork, game: SwarmGame, config: PINNConfig) -> None:
        self.network = network.eval()
        self.game = game
        self.config = config
        p = next(network.parameters())
        self.device, self.dtype = p.device, p.dtype

    # ----------------------------------------------------------------- batching
    def _batch(self, t: Any, x1: Any, x2: Any) -> tuple[torch.Tensor, ...]:
        a = np.asarray(x1, dtype=float)
        b = np.asarray(x2, dtype=float)
        m = self.game.n_vertices
        if a.shape[-1] != m or b.shape != a.shape:
            raise ValueError(f"`x1` and `x2` must have the same shape (..., {m}); got "
                             f"{a.shape} and {b.shape}")
        lead = a.shape[:-1]
        tt = np.broadcast_to(np.asarray(t, dtype=float), lead).reshape(-1, 1)
        tau = np.clip(self.game.horizon - tt, 0.0, self.game.horizon)
        as_t = lambda v: torch.as_tensor(v, dtype=self.dtype, device=self.device)  # noqa: E731
        return as_t(a.reshape(-1, m)), as_t(b.reshape(-1, m)), as_t(tau), lead

    # ----------------------------------------------------------------- API
    def value(self, t: Any, x1: Any, x2: Any) -> np.ndarray:
        """``(V1, V2)`` at time ``t``, shape ``(..., 2)``."""
        a, b, tau, lead = self._batch(t, x1, x2)
        with torch.no_grad():
            v = blockwise(self.network, a, b, tau)
        return v.cpu().numpy().astype(float).reshape(*lead, 2)

    def value_and_grad(self, t: Any, x1: Any, x2: Any) -> dict[str, np.ndarray]:
        """Values (..., 2), ``grad_x1 V``, ``grad_x2 V`` (..., 2, M) and ``dV/dt`` (..., 2).

        Gradients are full costates with last entry 0 (:mod:`pinn.coords`).
        """
        a, b, tau, lead = self._batch(t, x1, x2)
        with torch.no_grad():
            ev = blockwise(self.network.evaluate, a, b, tau)
        m = self.game.n_vertices
        f = lambda v: v.cpu().numpy().astype(float)  # noqa: E731
        return {"value": f(ev.value).reshape(*lead, 2),
                "grad_x1": f(ev.lam1).reshape(*lead, 2, m),
                "grad_x2": f(ev.lam2).reshape(*lead, 2, m),
                "dV_dt": -f(ev.dtau).reshape(*lead, 2)}

    def residual(self, t: Any, x1: Any, x2: Any) -> np.ndarray:
        """HJI residual of both players, shape ``(..., 2)``."""
        a, b, tau, lead = self._batch(t, x1, x2)
        with torch.no_grad():
            r = hji_residual(self.network, self.game, a, b, tau).residual
        return r.cpu().numpy().astype(float).reshape(*lead, 2)

    def control(self, t: float, x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, b, tau, lead = self._batch(t, x1, x2)
        with torch.no_grad():
            # block-wise: a row's control does not depend on the rest of the batch
            u1, u2 = blockwise(self._controls, a, b, tau)
        e = self.game.n_edges
        return (u1.cpu().numpy().astype(float).reshape(*lead, e),
                u2.cpu().numpy().astype(float).reshape(*lead, e))

    def _controls(self, a: torch.Tensor, b: torch.Tensor, tau: torch.Tensor
                  ) -> tuple[torch.Tensor, torch.Tensor]:
        return nash_controls(self.game, self.network.evaluate(a, b, tau), a, b)

    # ----------------------------------------------------------------- CasADi
    def casadi_law(self) -> Any:
        """The smoothed feedback law as ``casadi.Function`` ``law(t, x1, x2, k) -> (u1, u2)``.

        :func:`pinn.casadi_model.casadi_policy` with ``smooth=True``, built once (from
        the weights at the first call) and cached on the model. Having this method is
        what marks a policy as CasADi-expressible (the exploitability solver checks
        ``hasattr(policy, "casadi_law")``).
        """
        law = self.__dict__.get("_casadi_law")
        if law is None:
            law = self._casadi_law = casadi_policy(self, smooth=True)
        return law

    def casadi_value(self) -> Any:
        """``pinn_value(t, x1, x2) -> V`` (2 x 1) as a ``casadi.Function`` (cached)."""
        fn = self.__dict__.get("_casadi_value")
        if fn is None:
            fn = self._casadi_value = casadi_value(self)
        return fn

    def payoffs(self, x1: Any, x2: Any) -> np.ndarray:
        """The game's terminal payoffs via the torch algebra (a consistency hook)."""
        a, b, _, lead = self._batch(self.game.horizon, x1, x2)
        alg = torch_algebra(self.game, self.device, self.dtype)
        g1, g2 = alg.payoffs(a, b)
        return torch.cat([g1, g2], -1).cpu().numpy().reshape(*lead, 2)

    # ----------------------------------------------------------------- files
    def save(self, path: str | Path) -> Path:
        """Write weights, game TOML and config JSON to one safe file, atomically."""
        state = {k: v.detach().cpu() for k, v in self.network.state_dict().items()}
        return atomic_save({"format": MODEL_FORMAT, "game_toml": self.game.to_toml(),
                            "config_json": self.config.to_json(), "state_dict": state}, path)

    @classmethod
    def load(cls, path: str | Path, *, device: str | torch.device = "cpu") -> PINNModel:
        return load_model(path, device=device)


def load_model(path: str | Path, *, device: str | torch.device = "cpu") -> PINNModel:
    """Load a model file written by :meth:`PINNModel.save` without executing any code.

    Raises
    ------
    ValueError
        If the file is missing, is not a swarmocp PINN model, or contains
        anything but tensors and plain data (e.g. a pickle that would run code).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"model file {str(path)!r} does not exist")
    blob = safe_load(path, map_location="cpu")
    if not isinstance(blob, dict) or blob.get("format") != MODEL_FORMAT:
        raise ValueError(f"{str(path)!r} is not a swarmocp PINN model (expected format "
                         f"{MODEL_FORMAT!r})")
    game = SwarmGame.from_toml_string(blob["game_toml"], source=f"{path}:game")
    config = PINNConfig.from_dict(json.loads(blob["config_json"]), source=f"{path}:config")
    dtype = resolve_dtype(config.dtype)
    net = ValueNetwork(game, width=config.width, depth=config.depth, terminal=config.terminal,
                       share_players=config.share_players)
    net.load_state_dict(blob["state_dict"])
    return PINNModel(net.to(device=resolve_device(device), dtype=dtype), game, config)
