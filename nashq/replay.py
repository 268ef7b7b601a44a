"""Uniform replay buffer of joint transitions ``(s, a1, a2, r1, r2, s', done)``."""

from __future__ import annotations

import numpy as np

__all__ = ["ReplayBuffer"]


class ReplayBuffer:
    """A ring buffer of numpy arrays; sampling uses the caller's generator (seeded runs)."""

    def __init__(self, capacity: int, obs_dim: int) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"`capacity` must be a positive integer; got {capacity!r}")
        self.capacity = capacity
        self.obs = np.zeros((capacity, obs_dim))
        self.next_obs = np.zeros((capacity, obs_dim))
        self.a1 = np.zeros(capacity, dtype=np.int64)
        self.a2 = np.zeros(capacity, dtype=np.int64)
        self.rewards = np.zeros((capacity, 2))
        self.done = np.zeros(capacity, dtype=bool)
        self.size = 0
        self.pos = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs: np.ndarray, a1: np.ndarray, a2: np.ndarray, rewards: np.ndarray,
            next_obs: np.ndarray, done: bool | np.ndarray) -> None:
        """Store a batch of ``n`` transitions (arrays with leading axis ``n``)."""
        n = obs.shape[0]
        idx = (self.pos + np.arange(n)) % self.capacity
        self.obs[idx], self.next_obs[idx] = obs, next_obs
        self.a1[idx], self.a2[idx] = a1, a2
        self.rewards[idx] = rewards
        self.done[idx] = done
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.capacity, self.size + n)

    def sample(self, rng: np.random.Generator, m: int) -> dict[str, np.ndarray]:
        idx = rng.integers(0, self.size, size=m)
        return {"obs": self.obs[idx], "a1": self.a1[idx], "a2": self.a2[idx],
                "rewards": self.rewards[idx], "next_obs": self.next_obs[idx],
                "done": self.done[idx]}

    def state_dict(self) -> dict[str, object]:
        n = self.size
        return {"obs": self.obs[:n].copy(), "next_obs": self.next_obs[:n].copy(),
                "a1": self.a1[:n].copy(), "a2": self.a2[:n].copy(),
                "rewards": self.rewards[:n].copy(), "done": self.done[:n].copy(),
                "pos": self.pos, "capacity": self.capacity}

    def load_state_dict(self, state: dict[str, object]) -> None:
        n = len(state["a1"])  # type: ignore[arg-type]
        if state["capacity"] != self.capacity or n > self.capacity:
            raise ValueError(f"checkpoint buffer capacity {state['capacity']} does not match the "
                             f"config's buffer_size {self.capacity}")
        for key in ("obs", "next_obs", "a1", "a2", "rewards", "done"):
            getattr(self, key)[:n] = np.asarray(state[key])
        self.size, self.pos = n, int(state["pos"])  # type: ignore[arg-type]
