"""Rollouts of any policy: exact for open-loop schedules, fixed-step for feedback.

For a fixed control ``u`` the dynamics are linear, ``dx/dt = A(u) x`` with
``A(u) = sum_e u_e B_e``, so a piecewise-constant control integrates exactly:
``x(t_{k+1}) = expm((t_{k+1} - t_k) A(u_k)) x(t_k)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._compiled.flows import chain_backward, chain_forward
from ._pwc import expm_batch as expm
from .game import SwarmGame
from .policy import OpenLoopSchedule, Policy

__all__ = ["DEFAULT_DT", "Trajectory", "costates", "propagate", "simulate"]

#: Default feedback step: 250 steps over the paper's T = 2.5.
DEFAULT_DT = 0.01

FEEDBACK_METHODS = ("zoh", "rk4")


@dataclass(frozen=True, kw_only=True, eq=False)
class Trajectory:
    """A rollout of both swarms; leading axes ``...`` are the batch (absent for one state).

    Attributes
    ----------
    times : ndarray, shape (K+1,)
        Time grid.
    x1, x2 : ndarray, shape (..., K+1, M)
        Densities on the grid.
    u1, u2 : ndarray, shape (..., K, E)
        Controls applied on ``[t_k, t_{k+1})`` (for ``rk4`` rollouts: the
        control at the start of each step).
    payoffs : ndarray, shape (..., 2)
        Terminal payoffs ``(g_1, g_2)`` of the final state.
    method : str
        ``"exact"``, ``"zoh"`` or ``"rk4"``.
    """

    times: np.ndarray
    x1: np.ndarray
    x2: np.ndarray
    u1: np.ndarray
    u2: np.ndarray
    payoffs: np.ndarray
    method: str

    @property
    def final_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.x1[..., -1, :], self.x2[..., -1, :]

    def schedule(self) -> OpenLoopSchedule:
        """The realized controls as an open-loop schedule (single rollouts only)."""
        if self.u1.ndim != 2:
            raise ValueError("schedule() needs a single rollout; index the batch first")
        return OpenLoopSchedule(times=self.times, u1=self.u1, u2=self.u2)

    def __getitem__(self, i: int) -> Trajectory:
        """The ``i``-th rollout of a batch."""
        if self.x1.ndim < 3:
            raise IndexError("not a batch of trajectories")
        return Trajectory(times=self.times, x1=self.x1[i], x2=self.x2[i], u1=self.u1[i],
                          u2=self.u2[i], payoffs=self.payoffs[i], method=self.method)


def propagate(game: SwarmGame, x: np.ndarray, u: np.ndarray, h: float | np.ndarray) -> np.ndarray:
    """Exact flow ``expm(h A(u)) x`` for densities ``(..., M)`` and controls ``(..., E)``."""
    A = game.graph.generator(u) * np.asarray(h, dtype=float)[..., None, None]
    out = np.einsum("...mn,...n->...m", expm(A), x)
    return np.clip(out, 0.0, None)


def _check_controls(game: SwarmGame, u: np.ndarray, name: str) -> np.ndarray:
    u = np.asarray(u, dtype=float)
    lo, hi = game.graph.u_min_array, game.graph.u_max_array
    if u.shape[-1] != game.n_edges:
        raise ValueError(f"`{name}` must have {game.n_edges} entries per step (one per edge); "
                         f"got shape {u.shape}")
    if not np.all(np.isfinite(u)):
        raise ValueError(f"`{name}` contains NaN or inf")
    tol = 1e-9
    if np.any(u < lo - tol) or np.any(u > hi + tol):
        raise ValueError(f"`{name}` leaves the control box [u_min, u_max]: range "
                         f"[{u.min():.6g}, {u.max():.6g}]")
    return np.clip(u, lo, hi)


def _simulate_schedule(game: SwarmGame, sched: OpenLoopSchedule, x1: np.ndarray,
                       x2: np.ndarray, substeps: int) -> Trajectory:
    u1 = _check_controls(game, sched.u1, "u1")
    u2 = _check_controls(game, sched.u2, "u2")
    if not math.isclose(sched.times[0], 0.0, abs_tol=1e-12) or not math.isclose(
            sched.times[-1], game.horizon, rel_tol=1e-12, abs_tol=1e-12):
        raise ValueError(f"schedule must span [0, T] = [0, {game.horizon}]; got "
                         f"[{sched.times[0]}, {sched.times[-1]}]")
    t = sched.times
    if substeps > 1:
        frac = np.arange(substeps) / substeps
        t = np.concatenate([(t[:-1, None] + np.diff(t)[:, None] * frac).ravel(), t[-1:]])
        u1 = np.repeat(u1, substeps, axis=0)
        u2 = np.repeat(u2, substeps, axis=0)
    h = np.diff(t)
    # One matrix exponential per interval and player, shared by the whole batch.
    P1 = expm(game.graph.generator(u1) * h[:, None, None])
    P2 = expm(game.graph.generator(u2) * h[:, None, None])
    # x_{k+1} = P_k x_k, clipped at zero (rounding), for every state of the batch
    batch = x1.shape[:-1]
    M = x1.shape[-1]
    X1 = chain_forward(P1, np.ascontiguousarray(x1.reshape(-1, M)), True).reshape(
        (*batch, h.size + 1, M))
    X2 = chain_forward(P2, np.ascontiguousarray(x2.reshape(-1, M)), True).reshape(
        (*batch, h.size + 1, M))
    U1 = np.broadcast_to(u1, (*batch, *u1.shape)).copy()
    U2 = np.broadcast_to(u2, (*batch, *u2.shape)).copy()
    return Trajectory(times=t, x1=X1, x2=X2, u1=U1, u2=U2,
                      payoffs=game.payoffs(X1[..., -1, :], X2[..., -1, :]), method="exact")


def _simulate_feedback(game: SwarmGame, policy: Policy, x1: np.ndarray, x2: np.ndarray,
                       dt: float, method: str) -> Trajectory:
    n = max(1, math.ceil(game.horizon / dt - 1e-9))
    t = np.linspace(0.0, game.horizon, n + 1)
    h = game.horizon / n
    f = game.algebra.dynamics

    def ctrl(tk: float, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ua, ub = policy.control(tk, a, b)
        shape = (*a.shape[:-1], game.n_edges)
        return (game.clip_control(np.broadcast_to(np.asarray(ua, float), shape)),
                game.clip_control(np.broadcast_to(np.asarray(ub, float), shape)))

    xs1, xs2, us1, us2 = [x1], [x2], [], []
    for k in range(n):
        a, b = xs1[-1], xs2[-1]
        ua, ub = ctrl(t[k], a, b)
        if method == "zoh":
            a_next, b_next = propagate(game, a, ua, h), propagate(game, b, ub, h)
        else:
            k1a, k1b = f(a, ua), f(b, ub)
            ua2, ub2 = ctrl(t[k] + h / 2, a + h / 2 * k1a, b + h / 2 * k1b)
            k2a, k2b = f(a + h / 2 * k1a, ua2), f(b + h / 2 * k1b, ub2)
            ua3, ub3 = ctrl(t[k] + h / 2, a + h / 2 * k2a, b + h / 2 * k2b)
            k3a, k3b = f(a + h / 2 * k2a, ua3), f(b + h / 2 * k2b, ub3)
            ua4, ub4 = ctrl(t[k] + h, a + h * k3a, b + h * k3b)
            k4a, k4b = f(a + h * k3a, ua4), f(b + h * k3b, ub4)
            a_next = a + h / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)
            b_next = b + h / 6 * (k1b + 2 * k2b + 2 * k3b + k4b)
        xs1.append(a_next)
        xs2.append(b_next)
        us1.append(ua)
        us2.append(ub)
    X1 = np.stack(xs1, axis=-2)
    X2 = np.stack(xs2, axis=-2)
    return Trajectory(times=t, x1=X1, x2=X2, u1=np.stack(us1, axis=-2),
                      u2=np.stack(us2, axis=-2),
                      payoffs=game.payoffs(X1[..., -1, :], X2[..., -1, :]), method=method)


def simulate(game: SwarmGame, policy: Policy, x1_0: np.ndarray, x2_0: np.ndarray, *,
             dt: float = DEFAULT_DT, method: str = "auto", substeps: int = 1) -> Trajectory:
    """Roll out ``policy`` from ``(x1_0, x2_0)`` over ``[0, T]``.

    Parameters
    ----------
    game : SwarmGame
    policy : Policy
        An :class:`~swarmocp.policy.OpenLoopSchedule` (integrated exactly)
        or any feedback policy with ``control(t, x1, x2)``.
    x1_0, x2_0 : ndarray, shape (M,) or (N, M)
        Initial densities; a 2-D array rolls out ``N`` states at once.
    dt : float
        Step of feedback rollouts (rounded down so that it divides ``T``).
    method : {"auto", "exact", "zoh", "rk4"}
        ``"auto"``: exact for schedules, ``"zoh"`` for feedback. ``"zoh"``
        holds the control over each step and integrates exactly (keeps mass
        and positivity to rounding; first order in ``dt`` for a feedback law);
        ``"rk4"`` evaluates the policy at the Runge-Kutta stages (fourth order
        for smooth feedback laws).
    substeps : int
        Exact schedules only: output points per schedule interval.
    """
    x1 = game.validate_state(x1_0, "x1_0")
    x2 = game.validate_state(x2_0, "x2_0")
    if x1.shape != x2.shape:
        raise ValueError(f"`x1_0` and `x2_0` must have the same shape; got {x1.shape} and "
                         f"{x2.shape}")
    if method not in ("auto", "exact", *FEEDBACK_METHODS):
        raise ValueError(f"`method` must be one of auto, exact, zoh, rk4; got {method!r}")
    if isinstance(policy, OpenLoopSchedule) and method in ("auto", "exact"):
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"`substeps` must be a positive integer; got {substeps!r}")
        return _simulate_schedule(game, policy, x1, x2, substeps)
    if method == "exact":
        raise ValueError("method='exact' needs an OpenLoopSchedule policy")
    if not hasattr(policy, "control"):
        raise TypeError(f"`policy` must have a control(t, x1, x2) method; got "
                        f"{type(policy).__name__}")
    if not (isinstance(dt, int | float) and math.isfinite(dt) and 0 < dt <= game.horizon):
        raise ValueError(f"`dt` must be in (0, T={game.horizon}]; got {dt!r}")
    return _simulate_feedback(game, policy, x1, x2, float(dt),
                              "zoh" if method == "auto" else method)


def costates(game: SwarmGame, trajectory: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Each player's PMP costate along a rollout, exact for its piecewise-constant controls.

    ``lam_i(T) = grad_{x_i} g_i(z(T))`` and ``dlam_i/dt = -A(u_i)^T lam_i``, so
    ``lam_i(t_k) = expm(h_k A(u_{i,k})^T) lam_i(t_{k+1})`` backwards over the grid.

    Returns
    -------
    lam1, lam2 : ndarray, shape (..., K+1, M)
        On ``trajectory.times``.
    """
    x1T, x2T = trajectory.final_state
    l1T, l2T = game.algebra.own_payoff_gradients(x1T, x2T)
    h = np.diff(trajectory.times)
    out = []
    M = game.n_vertices
    for lT, u in ((l1T, trajectory.u1), (l2T, trajectory.u2)):
        A = game.graph.generator(u) * h[:, None, None]  # (..., K, M, M)
        P = expm(np.swapaxes(A, -1, -2))
        batch = P.shape[:-3]
        L = chain_backward(np.ascontiguousarray(P.reshape(-1, h.size, M, M)),
                           np.ascontiguousarray(np.broadcast_to(lT, (*batch, M)).reshape(-1, M)))
        out.append(L.reshape((*batch, h.size + 1, M)))
    return out[0], out[1]
