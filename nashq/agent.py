"""Two Q-networks over the joint action space and the Nash double-DQN update (Algorithm 1).

Network ``i`` maps an observation to player ``i``'s Q-values on the joint
action grid, ``Q_i(s) in R^{|A1| x |A2|}``. The stage game at ``s`` is the
bimatrix ``(Q_1(s), Q_2(s))`` (player 1 picks rows); both players use the
same game and the same selected equilibrium (:mod:`nashq.stage`). The target
for a transition ``(s, a1, a2, r, s')`` is

    ``y_i = r_i + beta (1 - done) sigma_1(s')^T Q'_i(s') sigma_2(s')``,

with ``(sigma_1, sigma_2)`` the selected equilibrium of the online networks'
stage game at ``s'`` and ``Q'_i`` the target networks (double DQN); with
``double = False`` the target networks' own stage game is solved instead.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from swarmocp._torch import resolve_device, resolve_dtype

from .config import NashQConfig
from .stage import StageSolution, solve_stage_batch

__all__ = ["NashDQNAgent", "QNetwork"]


class QNetwork(nn.Module):
    """MLP ``obs (..., D) -> Q (..., n1, n2)``."""

    def __init__(self, obs_dim: int, n1: int, n2: int, hidden: tuple[int, ...],
                 activation: str = "relu") -> None:
        super().__init__()
        act = {"relu": nn.ReLU, "tanh": nn.Tanh}[activation]
        layers: list[nn.Module] = []
        width = obs_dim
        for h in hidden:
            layers += [nn.Linear(width, h), act()]
            width = h
        layers.append(nn.Linear(width, n1 * n2))
        self.net = nn.Sequential(*layers)
        self.n1, self.n2 = n1, n2

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs).reshape(*obs.shape[:-1], self.n1, self.n2)


class NashDQNAgent:
    """Online and target Q-networks of both players, their optimizers, acting and learning.

    Parameters
    ----------
    obs_dim : int
        Observation size ``2M + 1``.
    n_actions : int
        Actions per player (``2^E``).
    config : NashQConfig
    """

    def __init__(self, obs_dim: int, n_actions: int, config: NashQConfig) -> None:
        self.config = config
        self.device = resolve_device(config.device)
        self.dtype = resolve_dtype(config.dtype)
        self.n_actions = n_actions
        gen_state = torch.random.get_rng_state()
        torch.manual_seed(config.seed)
        try:
            self.q = [QNetwork(obs_dim, n_actions, n_actions, config.hidden, config.activation)
                      for _ in range(2)]
        finally:
            torch.random.set_rng_state(gen_state)
        self.q = [q.to(self.device, self.dtype) for q in self.q]
        self.target = [QNetwork(obs_dim, n_actions, n_actions, config.hidden,
                                config.activation).to(self.device, self.dtype) for _ in range(2)]
        for q, t in zip(self.q, self.target, strict=True):
            t.load_state_dict(q.state_dict())
            t.requires_grad_(False)
        self.optim = [torch.optim.Adam(q.parameters(), lr=config.lr) for q in self.q]

    # ------------------------------------------------------------------ acting
    def _tensor(self, a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(a), device=self.device, dtype=self.dtype)

    @torch.no_grad()
    def q_values(self, obs: np.ndarray, *, target: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Stage game ``(Q_1(s), Q_2(s))`` as float64 numpy arrays ``(N, n1, n2)``."""
        nets = self.target if target else self.q
        o = self._tensor(obs)
        return (nets[0](o).double().cpu().numpy(), nets[1](o).double().cpu().numpy())

    def stage(self, obs: np.ndarray) -> StageSolution:
        """The selected stage-game equilibrium at each observation ``(N, D)``."""
        A, B = self.q_values(obs)
        return solve_stage_batch(A, B, method=self.config.stage_method)

    def act(self, obs: np.ndarray, epsilon: float, rng: np.random.Generator
            ) -> tuple[np.ndarray, np.ndarray, StageSolution]:
        """Epsilon-greedy joint action: each player plays uniformly at random with
        probability ``epsilon``, else samples its equilibrium mixed strategy."""
        sol = self.stage(obs)
        N = obs.shape[0]
        acts = []
        for sigma in (sol.sigma1, sol.sigma2):
            p = np.clip(sigma, 0.0, None)
            cdf = np.cumsum(p / p.sum(axis=1, keepdims=True), axis=1)
            greedy = np.minimum((cdf < rng.random((N, 1))).sum(axis=1), self.n_actions - 1)
            explore = rng.random(N) < epsilon
            acts.append(np.where(explore, rng.integers(0, self.n_actions, size=N), greedy))
        return acts[0], acts[1], sol

    # ------------------------------------------------------------------ learning
    def update(self, batch: dict[str, np.ndarray]) -> tuple[float, float]:
        """One gradient step of each network on a minibatch; returns the two MSE losses."""
        cfg = self.config
        next_obs = batch["next_obs"]
        if cfg.double:
            sol = self.stage(next_obs)
            T1, T2 = self.q_values(next_obs, target=True)
        else:
            T1, T2 = self.q_values(next_obs, target=True)
            sol = solve_stage_batch(T1, T2, method=cfg.stage_method)
        nash1 = np.einsum("bi,bij,bj->b", sol.sigma1, T1, sol.sigma2)
        nash2 = np.einsum("bi,bij,bj->b", sol.sigma1, T2, sol.sigma2)
        notdone = 1.0 - batch["done"].astype(float)
        y = batch["rewards"] + cfg.beta * notdone[:, None] * np.stack([nash1, nash2], axis=1)
        obs = self._tensor(batch["obs"])
        a1 = torch.as_tensor(batch["a1"], device=self.device)
        a2 = torch.as_tensor(batch["a2"], device=self.device)
        ar = torch.arange(obs.shape[0], device=self.device)
        losses = []
        for i in range(2):
            pred = self.q[i](obs)[ar, a1, a2]
            loss = torch.mean((pred - self._tensor(y[:, i])) ** 2)
            self.optim[i].zero_grad(set_to_none=True)
            loss.backward()
            if cfg.grad_clip > 0:
                nn.utils.clip_grad_norm_(self.q[i].parameters(), cfg.grad_clip)
            self.optim[i].step()
            losses.append(float(loss.detach()))
        return losses[0], losses[1]

    @torch.no_grad()
    def soft_update(self) -> None:
        """``theta' <- tau theta + (1 - tau) theta'`` for both players."""
        tau = self.config.tau
        for q, t in zip(self.q, self.target, strict=True):
            for p, pt in zip(q.parameters(), t.parameters(), strict=True):
                pt.mul_(1.0 - tau).add_(p, alpha=tau)

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        return {"q1": self.q[0].state_dict(), "q2": self.q[1].state_dict(),
                "target1": self.target[0].state_dict(), "target2": self.target[1].state_dict(),
                "optim1": self.optim[0].state_dict(), "optim2": self.optim[1].state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for i in range(2):
            self.q[i].load_state_dict(state[f"q{i + 1}"])
            self.target[i].load_state_dict(state[f"target{i + 1}"])
            self.optim[i].load_state_dict(state[f"optim{i + 1}"])
