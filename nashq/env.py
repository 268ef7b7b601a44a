"""The swarm game as a discrete-time, two-player environment (vectorized over a batch).

Derived from a :class:`swarmocp.SwarmGame`, never from a copy of its formulas:

* time: ``n_steps = ceil(T / dt)`` decisions at ``t_k = k h``, ``h = T / n_steps``
  (the grid :func:`swarmocp.simulate` uses for the same ``dt``);
* actions: the vertices of each player's control box, ``2^E`` per player,
  index ``a = sum_e bit_e 2^(E-1-e)`` (bit ``e`` set: edge ``e`` at ``u_max``),
  so for two regions ``0..3`` are ``(0,0), (0,1), (1,0), (1,1)`` as in the paper;
* transitions: each control is held over a step and integrated exactly, with
  transition matrices ``expm(h A(u_a))`` obtained once from
  :func:`swarmocp.propagate` (exact, mass-conserving);
* observation: ``(x1, x2, (T - t) / T)``, shape ``(..., 2M + 1)``;
* reward: zero until the last step, then the terminal payoffs
  ``game.payoffs(x1(T), x2(T))``.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from swarmocp import SwarmGame, propagate, sample_states

__all__ = ["DEFAULT_DT", "SwarmEnv", "control_vertices", "observation"]

#: Default decision step: 10 decisions over the paper's T = 2.5. The two-region
#: equilibrium control is constant in time, so a coarse step loses nothing there
#: and keeps credit assignment over the terminal reward short.
DEFAULT_DT = 0.25

#: Largest number of edges (actions per player ``2^E``) the environment accepts.
MAX_EDGES = 10


def control_vertices(game: SwarmGame) -> np.ndarray:
    """The ``2^E`` vertices of the control box, shape ``(2^E, E)``, in action-index order."""
    E = game.n_edges
    if E > MAX_EDGES:
        raise ValueError(f"the game has {E} edges, i.e. 2^{E} actions per player; the Nash DQN "
                         f"supports at most {MAX_EDGES} edges")
    lo, hi = game.graph.u_min_array, game.graph.u_max_array
    bits = np.array(list(itertools.product((0, 1), repeat=E)), dtype=bool)
    return np.where(bits, hi, lo)


def observation(game: SwarmGame, x1: np.ndarray, x2: np.ndarray,
                t: float | np.ndarray) -> np.ndarray:
    """Network input ``(x1, x2, (T - t) / T)``, shape ``(..., 2M + 1)``."""
    x1 = np.asarray(x1, dtype=float)
    x2 = np.asarray(x2, dtype=float)
    togo = (game.horizon - np.asarray(t, dtype=float)) / game.horizon
    togo = np.broadcast_to(togo, x1.shape[:-1])[..., None]
    return np.concatenate([x1, x2, togo], axis=-1)


class SwarmEnv:
    """``n_envs`` synchronous copies of the game; all episodes have ``n_steps`` steps.

    Parameters
    ----------
    game : SwarmGame
    dt : float
        Decision step (rounded down so that it divides ``T``).
    n_envs : int
        Batch size.
    sampler : str
        Initial-state sampler of :func:`swarmocp.sample_states`.
    """

    def __init__(self, game: SwarmGame, *, dt: float = DEFAULT_DT, n_envs: int = 1,
                 sampler: str = "dirichlet") -> None:
        if not isinstance(game, SwarmGame):
            raise TypeError(f"`game` must be a swarmocp.SwarmGame; got {type(game).__name__}")
        if not (isinstance(dt, int | float) and math.isfinite(dt) and 0 < dt <= game.horizon):
            raise ValueError(f"`dt` must be in (0, T={game.horizon}]; got {dt!r}")
        if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
            raise ValueError(f"`n_envs` must be a positive integer; got {n_envs!r}")
        self.game = game
        self.n_envs = n_envs
        self.sampler = sampler
        self.n_steps = max(1, math.ceil(game.horizon / dt - 1e-9))
        self.h = game.horizon / self.n_steps
        self.actions = control_vertices(game)
        M = game.n_vertices
        eye = np.eye(M)
        # P[a] = expm(h A(u_a)): column j is the exact flow of the unit density e_j.
        self.transitions = np.stack([
            propagate(game, eye, np.broadcast_to(u, (M, game.n_edges)), self.h).T
            for u in self.actions])
        self.x1 = np.zeros((n_envs, M))
        self.x2 = np.zeros((n_envs, M))
        self.k = 0

    @property
    def n_actions(self) -> int:
        return self.actions.shape[0]

    @property
    def obs_dim(self) -> int:
        return 2 * self.game.n_vertices + 1

    @property
    def t(self) -> float:
        return self.k * self.h

    def observe(self) -> np.ndarray:
        return observation(self.game, self.x1, self.x2, self.t)

    def reset(self, x1: np.ndarray | None = None, x2: np.ndarray | None = None, *,
              rng: np.random.Generator | int | None = None) -> np.ndarray:
        """Start new episodes from ``(x1, x2)`` (each ``(n_envs, M)``) or sampled states."""
        if x1 is None or x2 is None:
            if x1 is not None or x2 is not None:
                raise ValueError("give both `x1` and `x2`, or neither")
            x1, x2 = sample_states(self.game.n_vertices, self.n_envs,
                                   seed=0 if rng is None else rng, method=self.sampler)
        x1 = np.atleast_2d(self.game.validate_state(x1, "x1"))
        x2 = np.atleast_2d(self.game.validate_state(x2, "x2"))
        if x1.shape != (self.n_envs, self.game.n_vertices) or x2.shape != x1.shape:
            raise ValueError(f"`x1`, `x2` must have shape ({self.n_envs}, "
                             f"{self.game.n_vertices}); got {x1.shape} and {x2.shape}")
        self.x1, self.x2, self.k = x1.copy(), x2.copy(), 0
        return self.observe()

    def step(self, a1: np.ndarray, a2: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """Apply action indices ``a1``, ``a2`` (each ``(n_envs,)``) for one step.

        Returns
        -------
        obs : ndarray, shape (n_envs, 2M + 1)
        rewards : ndarray, shape (n_envs, 2)
            Zero except at the last step: the terminal payoffs ``(g_1, g_2)``.
        done : bool
            The episode ended (all copies end together).
        """
        if self.k >= self.n_steps:
            raise RuntimeError("episode is over; call reset() first")
        a1 = np.broadcast_to(np.asarray(a1, dtype=int), (self.n_envs,))
        a2 = np.broadcast_to(np.asarray(a2, dtype=int), (self.n_envs,))
        for name, a in (("a1", a1), ("a2", a2)):
            if np.any((a < 0) | (a >= self.n_actions)):
                raise ValueError(f"`{name}` must be action indices in [0, {self.n_actions - 1}]"
                                 f"; got {a!r}")
        self.x1 = np.clip(np.einsum("nij,nj->ni", self.transitions[a1], self.x1), 0.0, None)
        self.x2 = np.clip(np.einsum("nij,nj->ni", self.transitions[a2], self.x2), 0.0, None)
        self.k += 1
        done = self.k == self.n_steps
        rewards = (self.game.payoffs(self.x1, self.x2) if done
                   else np.zeros((self.n_envs, 2)))
        return self.observe(), rewards, done
