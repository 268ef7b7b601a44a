"""Saved Nash-DQN models and the swarmocp policy they load into.

A model is a directory::

    MODEL/
      model.json    format tag, version, sizes, decision step
      game.toml     the game (swarmocp's TOML format)
      config.json   the NashQConfig it was trained with
      weights.pt    {"q1": state_dict, "q2": state_dict}, tensors only

``weights.pt`` is read with ``torch.load(..., weights_only=True)``, which
refuses any pickle that would construct arbitrary objects or run code; such
a file is reported as a ``ValueError`` naming it. Metadata is JSON/TOML.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from swarmocp import SwarmGame
from swarmocp._io import atomic_write_text
from swarmocp._torch import atomic_save, blockwise, resolve_device, resolve_dtype
from swarmocp._torch import safe_load as safe_torch_load

from .agent import NashDQNAgent, QNetwork
from .config import NashQConfig
from .env import SwarmEnv, control_vertices, observation
from .stage import solve_stage_batch

__all__ = ["MODEL_FORMAT", "NashQPolicy", "load_policy", "safe_torch_load", "save_model"]

MODEL_FORMAT = "nashq-model"
MODEL_VERSION = 1
MIXED = ("mean", "mode")


class NashQPolicy:
    """Acts by the selected stage-game Nash equilibrium of its two Q-networks.

    Batch-aware: ``control(t, x1, x2)`` takes densities ``(..., M)`` and
    returns controls ``(..., E)``. A mixed equilibrium is played as its mean
    control ``sum_a sigma_a u_a`` (``mixed="mean"``, a feasible point of the
    control box; for a swarm it is the mean-field effect of its agents mixing)
    or by its most likely action (``mixed="mode"``).

    Attributes
    ----------
    game : SwarmGame
    config : NashQConfig
    dt : float
        The decision step it was trained with; roll it out with
        ``swarmocp.simulate(game, policy, x1, x2, dt=policy.dt)``.
    """

    def __init__(self, game: SwarmGame, config: NashQConfig, q1: QNetwork, q2: QNetwork, *,
                 mixed: str = "mean", stage_method: str | None = None) -> None:
        if mixed not in MIXED:
            raise ValueError(f"`mixed` must be one of {MIXED}; got {mixed!r}")
        self.game = game
        self.config = config
        self.q = (q1.eval(), q2.eval())
        self.mixed = mixed
        self.stage_method = stage_method or config.stage_method
        self.actions = control_vertices(game)
        self.dt = SwarmEnv(game, dt=config.dt).h
        p = next(q1.parameters())
        self._device, self._dtype = p.device, p.dtype
        self.name = "nashq"

    @classmethod
    def from_agent(cls, agent: NashDQNAgent, game: SwarmGame, **kwargs: Any) -> NashQPolicy:
        return cls(game, agent.config, agent.q[0], agent.q[1], **kwargs)

    @torch.no_grad()
    def q_values(self, t: float, x1: np.ndarray, x2: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Stage game ``(Q_1, Q_2)``, each ``(..., |A1|, |A2|)``."""
        obs = torch.as_tensor(observation(self.game, x1, x2, t), device=self._device,
                              dtype=self._dtype)
        lead = obs.shape[:-1]
        flat = obs.reshape(-1, obs.shape[-1])
        # block-wise: a row's Q-values (and so its stage-game choice) do not depend on the
        # rest of the batch
        q1, q2 = blockwise(lambda o: (self.q[0](o), self.q[1](o)), flat)
        return (q1.double().cpu().numpy().reshape(*lead, *q1.shape[1:]),
                q2.double().cpu().numpy().reshape(*lead, *q2.shape[1:]))

    def control(self, t: float, x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x1 = np.asarray(x1, dtype=float)
        x2 = np.asarray(x2, dtype=float)
        batch = x1.shape[:-1]
        A, B = self.q_values(t, x1.reshape(-1, x1.shape[-1]), x2.reshape(-1, x2.shape[-1]))
        sol = solve_stage_batch(A, B, method=self.stage_method)
        out = []
        for sigma in (sol.sigma1, sol.sigma2):
            if self.mixed == "mode":
                sigma = np.eye(sigma.shape[-1])[np.argmax(sigma, axis=-1)]
            u = self.game.clip_control(sigma @ self.actions)
            out.append(u.reshape(*batch, self.game.n_edges))
        return out[0], out[1]


def save_model(path: str | Path, agent: NashDQNAgent, game: SwarmGame) -> Path:
    """Write the model directory ``path`` (see the module docstring); return it.

    Each file is written atomically (:mod:`swarmocp._io`), ``model.json`` last.
    """
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    n = agent.n_actions
    meta = {"format": MODEL_FORMAT, "version": MODEL_VERSION, "n_actions": n,
            "obs_dim": 2 * game.n_vertices + 1, "dt": agent.config.dt,
            "actions": control_vertices(game).tolist()}
    weights = {"q1": agent.q[0].state_dict(), "q2": agent.q[1].state_dict()}
    atomic_save(weights, path / "weights.pt")
    atomic_write_text(path / "game.toml", game.to_toml())
    atomic_write_text(path / "config.json", agent.config.to_json())
    atomic_write_text(path / "model.json", json.dumps(meta, indent=2))
    return path


def load_policy(path: str | Path, *, mixed: str = "mean", device: str = "cpu",
                stage_method: str | None = None) -> NashQPolicy:
    """Load a model directory written by :func:`save_model` (or ``swarmocp train-nashq``)."""
    path = Path(path)
    if not path.is_dir():
        raise ValueError(f"model {str(path)!r} is not a directory written by save_model / "
                         f"`swarmocp train-nashq`")
    try:
        meta = json.loads((path / "model.json").read_text(encoding="utf-8"))
        cfg_data = json.loads((path / "config.json").read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise ValueError(f"model {str(path)!r} is missing {Path(exc.filename).name}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"model {str(path)!r}: malformed JSON metadata: {exc}") from None
    if meta.get("format") != MODEL_FORMAT or meta.get("version") != MODEL_VERSION:
        raise ValueError(f"model {str(path)!r} has format {meta.get('format')!r} version "
                         f"{meta.get('version')!r}; expected {MODEL_FORMAT!r} version "
                         f"{MODEL_VERSION}")
    game = SwarmGame.from_toml(path / "game.toml")
    config = NashQConfig.from_dict(cfg_data, source=str(path / "config.json")).replace(
        device=device)
    weights = safe_torch_load(path / "weights.pt", map_location=device)
    n = control_vertices(game).shape[0]
    if not isinstance(weights, dict) or set(weights) != {"q1", "q2"} or meta["n_actions"] != n:
        raise ValueError(f"model {str(path)!r}: weights.pt must hold {{'q1', 'q2'}} state dicts "
                         f"for {n} actions per player")
    nets = []
    for key in ("q1", "q2"):
        q = QNetwork(2 * game.n_vertices + 1, n, n, config.hidden, config.activation)
        q = q.to(resolve_device(device), resolve_dtype(config.dtype))
        try:
            q.load_state_dict(weights[key])
        except RuntimeError as exc:
            raise ValueError(f"model {str(path)!r}: {key} does not match the config's network: "
                             f"{str(exc).splitlines()[0]}") from None
        nets.append(q)
    return NashQPolicy(game, config, nets[0], nets[1], mixed=mixed, stage_method=stage_method)
