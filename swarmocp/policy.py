"""Policies: anything with ``control(t, x1, x2) -> (u1, u2)`` (docs/model.md, "Contracts").

Policies are batch-aware: ``x1``, ``x2`` have shape ``(..., M)`` and the
controls returned have shape ``(..., E)``. Open-loop schedules, the PINN and
the DQN all satisfy :class:`Policy`, so one rollout and one report serve
every method.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["CombinedPolicy", "FeedbackPolicy", "OpenLoopSchedule", "Policy", "ScheduleBank"]


@runtime_checkable
class Policy(Protocol):
    """A strategy pair: controls of both players at time ``t`` in joint state ``(x1, x2)``."""

    def control(self, t: float, x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ...


@dataclass(frozen=True, kw_only=True, eq=False)
class OpenLoopSchedule:
    """Piecewise-constant open-loop controls of both players.

    Parameters
    ----------
    times : ndarray, shape (K+1,)
        Interval boundaries ``0 = t_0 < t_1 < ... < t_K = T``.
    u1, u2 : ndarray, shape (K, E)
        Controls, constant on ``[t_k, t_{k+1})``.
    """

    times: np.ndarray
    u1: np.ndarray
    u2: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        u1 = np.atleast_2d(np.asarray(self.u1, dtype=float))
        u2 = np.atleast_2d(np.asarray(self.u2, dtype=float))
        if t.ndim != 1 or t.size < 2:
            raise ValueError(f"`times` must be a 1-D array of at least 2 boundaries; got shape "
                             f"{t.shape}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ValueError("`times` must be finite and strictly increasing")
        for name, u in (("u1", u1), ("u2", u2)):
            if u.ndim != 2:
                raise ValueError(f"`{name}` must be a 2-D array (one row of edge controls per "
                                 f"interval); got shape {u.shape}")
            if u.shape[0] != t.size - 1:
                raise ValueError(f"`{name}` must have one row per interval ({t.size - 1}); got "
                                 f"shape {u.shape}")
            if not np.all(np.isfinite(u)):
                raise ValueError(f"`{name}` must be finite")
        if u1.shape != u2.shape:
            raise ValueError(f"`u1` and `u2` must have the same shape; got {u1.shape} and "
                             f"{u2.shape}")
        for name, arr in (("times", t), ("u1", u1), ("u2", u2)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def n_intervals(self) -> int:
        return self.times.size - 1

    def interval(self, t: float) -> int:
        """Index ``k`` with ``t_k <= t < t_{k+1}`` (the last interval for ``t >= t_K``)."""
        k = int(np.searchsorted(self.times, t, side="right")) - 1
        return min(max(k, 0), self.n_intervals - 1)

    def control(self, t: float, x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = self.interval(t)
        shape = (*np.shape(x1)[:-1], self.u1.shape[1])
        return np.broadcast_to(self.u1[k], shape), np.broadcast_to(self.u2[k], shape)

    def with_player(self, player: int, u: np.ndarray) -> OpenLoopSchedule:
        """The schedule with player ``player``'s (1 or 2) controls replaced by ``u``."""
        if player == 1:
            return OpenLoopSchedule(times=self.times, u1=u, u2=self.u2)
        if player == 2:
            return OpenLoopSchedule(times=self.times, u1=self.u1, u2=u)
        raise ValueError(f"`player` must be 1 or 2; got {player!r}")


class FeedbackPolicy:
    """Wrap a function ``fn(t, x1, x2) -> (u1, u2)`` as a :class:`Policy`."""

    def __init__(self, fn: Callable[[float, np.ndarray, np.ndarray],
                                    tuple[np.ndarray, np.ndarray]], name: str = "feedback"):
        self._fn = fn
        self.name = name

    def control(self, t: float, x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._fn(t, x1, x2)


class CombinedPolicy:
    """Player 1 plays ``policy1``'s control, player 2 plays ``policy2``'s.

    Used to judge deviations: e.g. player 1 switches to an open-loop schedule
    while player 2 keeps its feedback policy (and keeps reacting).
    """

    def __init__(self, policy1: Policy, policy2: Policy) -> None:
        self.policy1 = policy1
        self.policy2 = policy2

    def control(self, t: float, x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.policy1.control(t, x1, x2)[0], self.policy2.control(t, x1, x2)[1]


class ScheduleBank:
    """One open-loop schedule per initial state, for batched rollouts.

    Row ``k`` of a batch ``x1`` of shape ``(n, M)`` plays ``schedules[k]``
    (e.g. the certified equilibria of a dataset replayed through the feedback
    simulator). Rows without a schedule (``None``) hold ``u_min``.
    """

    def __init__(self, schedules: list[OpenLoopSchedule | None], u_min: np.ndarray) -> None:
        self.schedules = list(schedules)
        self.u_min = np.asarray(u_min, dtype=float)

    def control(self, t: float, x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x1 = np.asarray(x1)
        if x1.ndim != 2 or x1.shape[0] != len(self.schedules):
            raise ValueError(f"ScheduleBank needs a batch of {len(self.schedules)} states; got "
                             f"shape {x1.shape}")
        u1 = np.tile(self.u_min, (len(self.schedules), 1))
        u2 = u1.copy()
        for k, s in enumerate(self.schedules):
            if s is not None:
                i = s.interval(t)
                u1[k], u2[k] = s.u1[i], s.u2[i]
        return u1, u2
