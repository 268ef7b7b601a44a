"""Exact feedback best response of two-region games by dynamic programming on a grid.

The deviating player ``i`` plays any control sequence on the simulator's own
step grid ``t_k = k h`` (``h = T / ceil(T / dt)``, zero-order hold) while the
opponent ``j`` keeps reacting with a feedback ``policy``. With two regions the
joint state is ``(p, q) = (x1[0], x2[0])`` in ``[0, 1]^2``, so the problem the
simulator judges is a two-dimensional discrete-time optimal control problem,
solved here backwards on a uniform ``G x G`` grid:

    V^K(p, q) = g_i(p, q)
    V^k(p, q) = max_{u in U} V^{k+1}(P_h(x_i, u), P_h(x_j, pi_j(t_k, x1, x2)))

``P_h`` is the exact flow over one step (the closed form of the two-state
matrix exponential, equal to :func:`swarmocp.propagate` to rounding), the
opponent's control ``pi_j`` is the policy's at every node (one batched call per
step), and ``V^{k+1}`` between nodes is bilinear. Bilinear interpolation is a
convex combination of node values: the scheme keeps a discrete maximum
principle and never overshoots at the kinks and jumps that a bang-bang
opponent puts into ``V`` (a higher-order interpolant would oscillate there);
its error is second order in the node spacing where ``V`` is smooth, which the
grid-convergence study measures.

``U`` is the product over edges of ``n_levels`` equally spaced levels in
``[u_min_e, u_max_e]``: ``n_levels = 2`` are the bang-bang corners. Against an
open-loop opponent the corners are exact (the best response reaches an
extreme ``x_i(T)``); against a feedback opponent an interior hold can pay, and
``n_levels`` measures that (docs/audit.md, "Grid DP for feedback best responses").

Nothing here is shared with :mod:`swarmocp.exploit`; only the model layer
(game, payoffs, :func:`swarmocp.propagate`, :func:`swarmocp.simulate`) is used.
"""

from __future__ import annotations

import enum
import itertools
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..game import SwarmGame
from ..policy import CombinedPolicy, OpenLoopSchedule, Policy
from ..simulate import Trajectory, propagate, simulate

__all__ = [
    "GreedyDeviation",
    "GridBestResponse",
    "GridDPOptions",
    "GridDPStatus",
    "grid_best_response",
]


class GridDPStatus(enum.IntEnum):
    """Outcome of :func:`grid_best_response`."""

    SUCCESS = 0
    NONFINITE_CONTROL = 1


_MESSAGES = {
    GridDPStatus.SUCCESS: "value function computed on the whole grid",
    GridDPStatus.NONFINITE_CONTROL: "the policy returned NaN or inf controls at some grid nodes",
}


def _positive_int(name: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"`{name}` must be an integer >= {minimum}; got {value!r}")


@dataclass(frozen=True, kw_only=True)
class GridDPOptions:
    """Settings of :func:`grid_best_response`.

    Parameters
    ----------
    n_grid : int
        Nodes per axis of the ``(p, q)`` grid (``>= 3``).
    dt : float
        Simulator step (rounded down to divide ``T``, as :func:`swarmocp.simulate` does).
    n_levels : int
        Control levels per edge, equally spaced in ``[u_min_e, u_max_e]``; 2 = the
        bang-bang corners. The deviating player's control set has ``n_levels ** E``
        elements.
    store_history : bool
        Keep ``V^k`` at every step (float32, ``(K+1) G^2`` numbers) so that greedy
        deviations can be extracted; without it only ``V^0`` is kept.
    progress : bool
        Show a tqdm bar over the backward sweep.
    """

    n_grid: int = 201
    dt: float = 0.005
    n_levels: int = 2
    store_history: bool = True
    progress: bool = False

    def __post_init__(self) -> None:
        _positive_int("n_grid", self.n_grid, 3)
        _positive_int("n_levels", self.n_levels, 2)
        if isinstance(self.dt, bool) or not isinstance(self.dt, int | float) or not (
                math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"`dt` must be a finite number > 0; got {self.dt!r}")
        for key in ("store_history", "progress"):
            if not isinstance(getattr(self, key), bool):
                raise ValueError(f"`{key}` must be a bool; got {getattr(self, key)!r}")


@dataclass(frozen=True, kw_only=True, eq=False)
class GreedyDeviation:
    """Greedy deviations of the DP from a batch of states, re-simulated exactly.

    Attributes
    ----------
    schedules : list of OpenLoopSchedule, length S
        The deviator's controls in its slot; the other slot holds the opponent's
        realized (reacting) controls along the same rollout.
    predicted : ndarray, shape (S,)
        The DP value ``V^0`` interpolated at the initial states.
    payoff : ndarray, shape (S,)
        The deviator's payoff re-simulated with :func:`swarmocp.simulate` (the
        opponent reacting with the policy, same ``dt``): exact and achievable.
    trajectory : Trajectory
        That re-simulation, batch ``S``.
    """

    schedules: list[OpenLoopSchedule]
    predicted: np.ndarray
    payoff: np.ndarray
    trajectory: Trajectory


@dataclass(frozen=True, kw_only=True, eq=False)
class GridBestResponse:
    """Value function of player ``player``'s best response to a feedback policy.

    Attributes
    ----------
    game : SwarmGame
    player : int
        The deviating player (1 or 2); the other keeps playing ``policy``.
    policy : Policy
    status : GridDPStatus
    message : str
    success : bool
    grid : ndarray, shape (G,)
        Nodes of each axis, ``linspace(0, 1, G)``.
    times : ndarray, shape (K+1,)
        The simulator's step grid.
    controls : ndarray, shape (C, E)
        The deviating player's control set.
    value0 : ndarray, shape (G, G)
        ``V^0[a, b]`` at ``x1[0] = grid[a]``, ``x2[0] = grid[b]``.
    history : ndarray, shape (K+1, G, G), float32, or None
        ``V^k`` in the deviator's orientation ``[own, opponent]`` (``None`` unless
        ``options.store_history``).
    seconds : float
        Wall time of the backward sweep.
    options : GridDPOptions
    """

    game: SwarmGame
    player: int
    policy: Policy
    status: GridDPStatus
    message: str
    grid: np.ndarray
    times: np.ndarray
    controls: np.ndarray
    value0: np.ndarray
    history: np.ndarray | None
    seconds: float
    options: GridDPOptions

    @property
    def success(self) -> bool:
        return self.status == GridDPStatus.SUCCESS

    @property
    def n_grid(self) -> int:
        return int(self.grid.size)

    @property
    def n_steps(self) -> int:
        return int(self.times.size - 1)

    def _states(self, x1: Any, x2: Any) -> tuple[np.ndarray, np.ndarray]:
        a = np.atleast_2d(self.game.validate_state(x1, "x1"))
        b = np.atleast_2d(self.game.validate_state(x2, "x2"))
        if a.shape != b.shape:
            raise ValueError(f"`x1` and `x2` must have the same shape; got {a.shape} and "
                             f"{b.shape}")
        return a, b

    def value(self, x1: Any, x2: Any) -> np.ndarray:
        """The best-response value ``V^0`` (bilinear) at states ``x1, x2`` of shape (S, 2) or (2,).

        Returns
        -------
        ndarray, shape (S,)
        """
        a, b = self._states(x1, x2)
        return _bilinear(self.value0, a[:, 0], b[:, 0])

    def greedy(self, x1: Any, x2: Any) -> GreedyDeviation:
        """Greedy deviations from states (S, 2) w.r.t. ``V^{k+1}``, re-simulated with ``simulate``.

        Along the exact rollout (opponent reacting at the true state), step ``k``
        picks the control of the set that maximizes the interpolated ``V^{k+1}``
        at the exact next state. Needs ``history``.
        """
        if self.history is None:
            raise ValueError("greedy() needs the value history; solve with "
                             "GridDPOptions(store_history=True)")
        a, b = self._states(x1, x2)
        game, h = self.game, float(self.times[1] - self.times[0])
        own, opp = (a, b) if self.player == 1 else (b, a)
        j = 1 if self.player == 1 else 0  # opponent's slot in policy.control
        S, C = own.shape[0], self.controls.shape[0]
        u_dev = np.empty((S, self.n_steps, game.n_edges))
        u_opp = np.empty_like(u_dev)
        for k in range(self.n_steps):
            x1k, x2k = (own, opp) if self.player == 1 else (opp, own)
            uj = _opponent_control(game, self.policy, float(self.times[k]), x1k, x2k, j)
            opp_next = propagate(game, opp, uj, h)
            cand = propagate(game, np.repeat(own[:, None, :], C, axis=1),
                             np.broadcast_to(self.controls, (S, C, game.n_edges)), h)
            v = _bilinear(self.history[k + 1].astype(float), cand[..., 0].ravel(),
                          np.repeat(opp_next[:, 0], C)).reshape(S, C)
            best = np.argmax(v, axis=1)
            u_dev[:, k] = self.controls[best]
            u_opp[:, k] = uj
            own, opp = cand[np.arange(S), best], opp_next
        schedules = []
        for s in range(S):
            pair = (u_dev[s], u_opp[s]) if self.player == 1 else (u_opp[s], u_dev[s])
            schedules.append(OpenLoopSchedule(times=self.times, u1=pair[0], u2=pair[1]))
        payoff, traj = _resimulate(game, self.player, self.policy, schedules, a, b,
                                   self.options.dt)
        return GreedyDeviation(schedules=schedules, predicted=self.value(a, b), payoff=payoff,
                               trajectory=traj)


class _Bank:
    """Row ``s`` of a batch plays ``schedules[s]`` (all on the same time grid)."""

    def __init__(self, schedules: list[OpenLoopSchedule]) -> None:
        self.times = schedules[0].times
        self.u1 = np.stack([s.u1 for s in schedules])
        self.u2 = np.stack([s.u2 for s in schedules])

    def control(self, t: float, x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = min(max(int(np.searchsorted(self.times, t, side="right")) - 1, 0),
                self.u1.shape[1] - 1)
        return self.u1[:, k], self.u2[:, k]


def _resimulate(game: SwarmGame, player: int, policy: Policy,
                schedules: list[OpenLoopSchedule], x1: np.ndarray, x2: np.ndarray,
                dt: float) -> tuple[np.ndarray, Trajectory]:
    bank = _Bank(schedules)
    pol = CombinedPolicy(bank, policy) if player == 1 else CombinedPolicy(policy, bank)
    traj = simulate(game, pol, x1, x2, dt=dt)
    return traj.payoffs[:, player - 1], traj


def _weights(x: np.ndarray, G: int) -> tuple[np.ndarray, np.ndarray]:
    """Cell ``i`` (0..G-2) of points ``x`` on ``linspace(0, 1, G)`` and the weight of node i+1."""
    s = np.clip(x, 0.0, 1.0) * (G - 1)
    i = np.minimum(s.astype(np.int64), G - 2)
    return i, s - i


def _bilinear(V: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``V`` (G, G) on ``linspace(0, 1, G)^2``, bilinear at points ``p, q`` (N,)."""
    G = V.shape[0]
    i, ws = _weights(p, G)
    j, wr = _weights(q, G)
    return _gather(V.ravel(), i * G + j, ws, wr, G)


def _gather(Vf: np.ndarray, idx: np.ndarray, ws: np.ndarray, wr: np.ndarray,
            G: int) -> np.ndarray:
    """Bilinear combination of the cell whose lower corner is flat index ``idx``."""
    lo = (1 - wr) * Vf.take(idx) + wr * Vf.take(idx + 1)
    hi = (1 - wr) * Vf.take(idx + G) + wr * Vf.take(idx + G + 1)
    return lo + ws * (hi - lo)


class _Flow:
    """Exact one-step flow of two-region densities: ``x_0' = (expm(h A(u)) x)_0``.

    With ``A(u) = [[-a, b], [a, -b]]`` (``a``, ``b`` linear in ``u``, read off
    :meth:`swarmocp.Graph.generator`) the flow is
    ``x_0' = x_0 + (b - (a + b) x_0) (1 - exp(-(a + b) h)) / (a + b)``; it agrees
    with :func:`swarmocp.propagate` to rounding and costs a few vector operations.
    """

    def __init__(self, game: SwarmGame, h: float) -> None:
        A = game.graph.generator(np.eye(game.n_edges))  # (E, 2, 2): A(e_e)
        self.ca = -A[:, 0, 0]
        self.cb = A[:, 0, 1]
        self.h = h

    def __call__(self, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
        a, b = u @ self.ca, u @ self.cb
        rate = a + b
        small = rate * self.h < 1e-12
        phi = np.where(small, self.h, -np.expm1(-rate * self.h) / np.where(small, 1.0, rate))
        return np.clip(x0 + (b - rate * x0) * phi, 0.0, 1.0)


def _opponent_control(game: SwarmGame, policy: Policy, t: float, x1: np.ndarray,
                      x2: np.ndarray, slot: int) -> np.ndarray:
    """The opponent's control as :func:`swarmocp.simulate` applies it (broadcast, clipped)."""
    u = policy.control(t, x1, x2)[slot]
    return game.clip_control(np.broadcast_to(np.asarray(u, float), (x1.shape[0], game.n_edges)))


def _control_set(game: SwarmGame, n_levels: int) -> np.ndarray:
    lo, hi = game.graph.u_min_array, game.graph.u_max_array
    levels = [np.unique(np.linspace(lo[e], hi[e], n_levels)) for e in range(game.n_edges)]
    return np.array(list(itertools.product(*levels)), dtype=float).reshape(-1, game.n_edges)


def grid_best_response(game: SwarmGame, player: int, policy: Policy, *,
                       options: GridDPOptions | None = None) -> GridBestResponse:
    """Player ``player``'s best response to the feedback ``policy`` of a two-region game.

    Parameters
    ----------
    game : SwarmGame
        Two vertices (any edges, bounds and alpha).
    player : {1, 2}
        The deviating player; the other plays ``policy`` in feedback.
    policy : Policy
        ``control(t, x1, x2)``, batched over ``(N, 2)`` states.
    options : GridDPOptions, optional

    Returns
    -------
    GridBestResponse
        ``value0`` on the grid at ``t = 0``; ``status`` reports non-finite controls.
    """
    if not isinstance(game, SwarmGame):
        raise ValueError(f"`game` must be a SwarmGame; got {type(game).__name__}")
    if game.n_vertices != 2:
        raise ValueError(f"the grid DP needs a two-region game; got {game.n_vertices} regions")
    if player not in (1, 2):
        raise ValueError(f"`player` must be 1 or 2; got {player!r}")
    if not hasattr(policy, "control"):
        raise ValueError(f"`policy` must have a control(t, x1, x2) method; got "
                         f"{type(policy).__name__}")
    opts = GridDPOptions() if options is None else options
    if not isinstance(opts, GridDPOptions):
        raise ValueError(f"`options` must be GridDPOptions; got {type(opts).__name__}")
    if opts.dt > game.horizon:
        raise ValueError(f"`dt` must be in (0, T={game.horizon}]; got {opts.dt!r}")
    t0 = time.perf_counter()
    G = opts.n_grid
    n = max(1, math.ceil(game.horizon / opts.dt - 1e-9))  # as swarmocp.simulate
    times = np.linspace(0.0, game.horizon, n + 1)
    h = game.horizon / n
    grid = np.linspace(0.0, 1.0, G)
    controls = _control_set(game, opts.n_levels)
    C = controls.shape[0]
    # Deviator's orientation: axis 0 = own x_i[0], axis 1 = opponent's x_j[0].
    own_1d = np.stack([grid, 1.0 - grid], axis=-1)  # (G, 2)
    own = np.repeat(own_1d, G, axis=0)  # node (a, b) -> row a * G + b
    opp = np.tile(own_1d, (G, 1))
    x1, x2 = (own, opp) if player == 1 else (opp, own)
    slot = 1 if player == 1 else 0
    # The deviator's next own coordinate does not depend on time or the opponent.
    flow = _Flow(game, h)
    own_next = np.stack([flow(grid, np.broadcast_to(c, (G, game.n_edges))) for c in controls])
    ci, cw = _weights(own_next, G)  # (C, G)
    ci = np.repeat(ci * G, G, axis=1)  # (C, G*G), flat row offset of node (a, b)
    cw = np.repeat(cw, G, axis=1)
    V = game.payoffs(x1, x2)[:, player - 1].copy()
    history = np.empty((n + 1, G, G), dtype=np.float32) if opts.store_history else None
    if history is not None:
        history[n] = V.reshape(G, G)
    status = GridDPStatus.SUCCESS
    steps = range(n - 1, -1, -1)
    if opts.progress:
        from tqdm.auto import tqdm

        steps = tqdm(steps, desc=f"grid DP G={G} player {player}", total=n)
    for k in steps:
        uj = _opponent_control(game, policy, float(times[k]), x1, x2, slot)
        if not np.all(np.isfinite(uj)):
            status = GridDPStatus.NONFINITE_CONTROL
            break
        j, wr = _weights(flow(opp[:, 0], uj), G)
        Vn = V
        V = _gather(Vn, ci[0] + j, cw[0], wr, G)
        for c in range(1, C):
            np.maximum(V, _gather(Vn, ci[c] + j, cw[c], wr, G), out=V)
        if history is not None:
            history[k] = V.reshape(G, G)
    V0 = V.reshape(G, G) if status == GridDPStatus.SUCCESS else np.full((G, G), np.nan)
    value0 = V0 if player == 1 else V0.T.copy()
    return GridBestResponse(game=game, player=player, policy=policy, status=status,
                            message=_MESSAGES[status], grid=grid, times=times, controls=controls,
                            value0=value0, history=history, seconds=time.perf_counter() - t0,
                            options=opts)
