"""Judge any policy on a set of initial states: closed-loop payoffs and Nash gaps.

One function serves the PINN, the Nash-DQN, open-loop schedules and reports,
so every method is played with the same simulator and judged by the same best
response.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._pwc import compress, merge_times, resample
from .game import SwarmGame
from .policy import OpenLoopSchedule, Policy
from .simulate import DEFAULT_DT, Trajectory, simulate

__all__ = ["PolicyEvaluation", "evaluate_policy"]


@dataclass(frozen=True, kw_only=True, eq=False)
class PolicyEvaluation:
    """Closed-loop outcome of a policy from ``n`` initial states.

    Attributes
    ----------
    payoffs : ndarray, shape (n, 2)
        Realized payoffs ``(V̂1, V̂2)``.
    nash_gap : ndarray, shape (n,)
        ``max_i (BR_i - J_i)`` of the realized controls judged as open-loop
        strategies (NaN where not computed). A lower bound on the true
        exploitability (see :mod:`swarmocp.bestresponse`).
    gains : ndarray, shape (n, 2)
        ``BR_i - J_i`` per player.
    trajectory : Trajectory
        The batch of rollouts (``x1`` is ``(n, K+1, M)``).
    dt, method : float, str
        The simulator's step and scheme.
    rollout_s, gap_s : float
        Wall time of the rollouts and of the Nash gaps.
    """

    payoffs: np.ndarray
    nash_gap: np.ndarray
    gains: np.ndarray
    trajectory: Trajectory
    dt: float
    method: str
    rollout_s: float
    gap_s: float


def evaluate_policy(game: SwarmGame, policy: Policy, x1_0: np.ndarray, x2_0: np.ndarray, *,
                    dt: float = DEFAULT_DT, method: str = "auto", nash_gaps: bool = True,
                    gap_indices: np.ndarray | None = None,
                    gap_options: dict[str, Any] | None = None,
                    progress: bool | None = None) -> PolicyEvaluation:
    """Roll ``policy`` out from every state and (optionally) compute each outcome's Nash gap.

    Parameters
    ----------
    x1_0, x2_0 : ndarray, shape (n, M)
    dt, method
        Passed to :func:`swarmocp.simulate` (feedback policies use ``dt``;
        open-loop schedules are exact).
    nash_gaps : bool
        Compute the Nash gap of each realized schedule (the costly part).
    gap_indices : array of int, optional
        Only these states get a Nash gap (default: all); the others hold NaN.
    gap_options : dict
        Options of :func:`swarmocp.nash_gap`.
    progress : bool, optional
        Progress bar over the Nash gaps (default: when stderr is a terminal).
    """
    from .groundtruth import nash_gap

    x1 = np.atleast_2d(game.validate_state(x1_0, "x1_0"))
    x2 = np.atleast_2d(game.validate_state(x2_0, "x2_0"))
    t0 = time.perf_counter()
    traj = simulate(game, policy, x1, x2, dt=dt, method=method)
    rollout_s = time.perf_counter() - t0
    n = x1.shape[0]
    gaps = np.full(n, np.nan)
    gains = np.full((n, 2), np.nan)
    t1 = time.perf_counter()
    if nash_gaps:
        from tqdm.auto import tqdm

        todo = range(n) if gap_indices is None else np.asarray(gap_indices, dtype=int)
        it = tqdm(todo, desc="Nash gaps", unit="state", file=sys.stderr,
                  disable=not (sys.stderr.isatty() if progress is None else progress))
        for i in it:
            tr = traj[i]
            # The realized controls on the union of both players' switching times: a
            # bang-bang rollout of 250 steps usually has only a few switches.
            grid = merge_times(compress(tr.times, tr.u1)[0], compress(tr.times, tr.u2)[0])
            sched = OpenLoopSchedule(times=grid, u1=resample(tr.times, tr.u1, grid),
                                     u2=resample(tr.times, tr.u2, grid))
            ng = nash_gap(game, x1[i], x2[i], sched, **(gap_options or {}))
            gaps[i] = ng.gap
            gains[i] = ng.gains
    return PolicyEvaluation(payoffs=np.asarray(traj.payoffs), nash_gap=gaps, gains=gains,
                            trajectory=traj, dt=float(dt), method=traj.method,
                            rollout_s=rollout_s, gap_s=time.perf_counter() - t1)
