"""One player's best response as a direct multiple-shooting NLP, solved by IPOPT (CasADi).

Player ``i`` steers its own density ``x`` by ``dx/dt = A(u) x`` with
``A(u) = sum_e u_e B_e`` (``game.graph.control_matrices``) and maximizes
``phi(x(T)) = sum_j w_j S_a(x(T) - y_j)`` against the opponent's fixed final
densities ``y_j`` (one row for a pure opponent, several with weights ``w``
for a mixed one). The NLP:

* decision variables: ``N`` piecewise-constant controls ``u_k`` (``E`` each,
  bounds ``[u_min, u_max]``), the states ``X_1 .. X_N`` at the interval ends
  (``X_0 = x0`` is a parameter) and, with ``free_times``, the interval lengths
  ``h_k in [0, stretch T / N]`` with ``sum_k h_k = T`` (so the switching times
  are free; otherwise the lengths are parameters, ``T / N`` in the audit);
* constraints: continuity ``X_{k+1} = F(X_k, u_k, h_k)``, where ``F`` is
  ``substeps`` steps of the matrix exponential's Taylor series truncated at
  ``order`` (order 4 is classical RK4 for this linear ODE). CasADi's ``expm``
  needs the SLICOT plugin, which the pip wheel does not ship. The order matters:
  with RK4 and free interval lengths IPOPT learnt to exploit the integrator's
  error on long intervals (a model gain of 1e-5 that the exact payoff did not
  have); at order 8 the error is ~1e-12 on the longest allowed interval. The
  integrator only guides IPOPT: every result is re-simulated exactly;
* objective: ``-phi(X_N)``, the Boltzmann payoff from :func:`swarmocp.symbolic`.

The built solver is cached per (game, grid, mixture size, IPOPT options), so
auditing many states of one game builds it once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..game import SwarmGame
from ..symbolic import symbolic

__all__ = ["ShootingNLP", "shooting_nlp"]

#: IPOPT return statuses counted as converged.
CONVERGED_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

_CACHE: dict[tuple[Any, ...], ShootingNLP] = {}
_CACHE_SIZE = 32
_LENGTH_PULL = 1e-9


@dataclass(frozen=True, kw_only=True, eq=False)
class ShootingNLP:
    """A built multiple-shooting best-response NLP (see the module docstring).

    Attributes
    ----------
    solver : casadi.Function
        ``ca.nlpsol`` IPOPT solver; variables ``z = [h (N, free_times only); vec(U) (N E);
        vec(X) (N M)]``, parameters ``p = [x0 (M); vec(Y) (n M); w (n); h (N, fixed times
        only)]``.
    rollout : casadi.Function
        ``(x0[M], U[E, N], h[N]) -> X[M, N]``: the NLP's own integrator, used to
        make every start feasible.
    n_intervals, n_mix : int
    free_times : bool
    h_max : float
        Upper bound of an interval's length (``free_times`` only).
    """

    solver: Any
    rollout: Any
    n_intervals: int
    n_mix: int
    free_times: bool
    h_max: float
    n_vertices: int
    n_edges: int

    @property
    def n_variables(self) -> int:
        N, M, E = self.n_intervals, self.n_vertices, self.n_edges
        return N * (E + M) + (N if self.free_times else 0)

    def bounds(self, game: SwarmGame) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(lbx, ubx, lbg, ubg)``: the box of the variables and the constraint bounds."""
        N, M = self.n_intervals, self.n_vertices
        lo_u = np.tile(game.graph.u_min_array, N)
        hi_u = np.tile(game.graph.u_max_array, N)
        lo_x, hi_x = np.full(N * M, -0.5), np.full(N * M, 1.5)  # densities stay in [0, 1]
        lbx, ubx = [lo_u, lo_x], [hi_u, hi_x]
        if self.free_times:
            lbx.insert(0, np.zeros(N))
            ubx.insert(0, np.full(N, self.h_max))
        n_g = N * M + (1 if self.free_times else 0)
        return np.concatenate(lbx), np.concatenate(ubx), np.zeros(n_g), np.zeros(n_g)

    def pack(self, h: np.ndarray, U: np.ndarray, X: np.ndarray) -> np.ndarray:
        """Variables from ``h`` (N,), controls ``U`` (N, E) and states ``X`` (N, M)."""
        parts = [np.ravel(U), np.ravel(X)]
        if self.free_times:
            parts.insert(0, np.asarray(h, float))
        return np.concatenate(parts)

    def unpack(self, z: np.ndarray, h_fixed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(h (N,), U (N, E))`` from the variables (``h_fixed`` unless ``free_times``)."""
        N, E = self.n_intervals, self.n_edges
        z = np.asarray(z, float).ravel()
        if self.free_times:
            h, z = z[:N].copy(), z[N:]
        else:
            h = np.asarray(h_fixed, float).copy()
        return h, z[:N * E].reshape(N, E).copy()

    def parameters(self, x0: np.ndarray, Y: np.ndarray, w: np.ndarray,
                   h_fixed: np.ndarray) -> np.ndarray:
        parts = [x0, np.ravel(Y), w]
        if not self.free_times:
            parts.append(h_fixed)
        return np.concatenate([np.asarray(a, float).ravel() for a in parts])


def _build(game: SwarmGame, n_intervals: int, n_mix: int, free_times: bool, substeps: int,
           order: int, stretch: float, max_iter: int, tol: float) -> ShootingNLP:
    """Build the NLP (uncached)."""
    M, E, N = game.n_vertices, game.n_edges, n_intervals
    T = game.horizon
    B = game.graph.control_matrices  # (E, M, M)
    g1 = symbolic(game)["payoffs"]  # (x1, x2) -> (S_a(x1 - x2), S_a(x2 - x1))

    x = ca.SX.sym("x", M)
    u = ca.SX.sym("u", E)
    h = ca.SX.sym("h")
    A = ca.SX(M, M)
    for e in range(E):
        A = A + u[e] * ca.DM(B[e])
    dt = h / substeps
    z = x
    for _ in range(substeps):  # z <- sum_j (dt A)^j z / j!, j <= order (Horner)
        y = z
        for j in range(order, 0, -1):
            y = z + (dt / j) * (A @ y)
        z = y
    step = ca.Function("audit_step", [x, u, h], [z])

    x0 = ca.SX.sym("x0", M)
    U = ca.SX.sym("U", E, N)
    X = ca.SX.sym("X", M, N)
    H = ca.SX.sym("h", N)
    Y = ca.SX.sym("Y", M, n_mix)
    wts = ca.SX.sym("w", n_mix)
    starts = ca.horzcat(x0, X[:, :-1])
    ends = step.map(N)(starts, U, H.T)
    cont = ca.vec(X - ends)
    phi = 0
    for j in range(n_mix):
        phi = phi + wts[j] * g1(X[:, -1], Y[:, j])[0]
    p = [x0, ca.vec(Y), wts]
    zvars = [ca.vec(U), ca.vec(X)]
    g = [cont]
    f = -phi
    if free_times:
        zvars.insert(0, H)
        g.append(ca.sum1(H) - T)
        # lengths are free where neighbouring controls agree: a tiny pull towards T / N
        # removes that flat direction (1e-7 already cost 1e-5 of exact payoff on a
        # four-region state; 1e-9 did not, and halves IPOPT's iterations against none)
        f = f + _LENGTH_PULL * ca.sumsqr(H * (N / T) - 1)
    else:
        p.append(H)
    nlp = {"x": ca.vertcat(*zvars), "p": ca.vertcat(*p), "f": f, "g": ca.vertcat(*g)}
    opts = {"error_on_fail": False, "print_time": False,
            "ipopt": {"print_level": 0, "sb": "yes", "max_iter": max_iter, "tol": tol,
                      "acceptable_tol": max(tol, 1e-8), "acceptable_iter": 10}}
    solver = ca.nlpsol("audit_best_response", "ipopt", nlp, opts)
    # the same integrator, unrolled, to make a start's states consistent with its controls
    xs = [x0]
    for k in range(N):
        xs.append(step(xs[-1], U[:, k], H[k]))
    rollout = ca.Function("audit_rollout", [x0, U, H], [ca.horzcat(*xs[1:])])
    return ShootingNLP(solver=solver, rollout=rollout, n_intervals=N, n_mix=n_mix,
                       free_times=free_times, h_max=min(T, stretch * T / N), n_vertices=M,
                       n_edges=E)


def shooting_nlp(game: SwarmGame, *, n_intervals: int, n_mix: int, free_times: bool,
                 substeps: int, order: int, stretch: float, max_iter: int, tol: float
                 ) -> ShootingNLP:
    """The cached NLP of ``game`` for these grid and solver settings (built on first use)."""
    key = (game, n_intervals, n_mix, free_times, substeps, order, stretch, max_iter, tol)
    hit = _CACHE.get(key)
    if hit is None:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        hit = _CACHE[key] = _build(game, n_intervals, n_mix, free_times, substeps, order,
                                   stretch, max_iter, tol)
    return hit


def clear_cache() -> None:
    """Forget every built solver."""
    _CACHE.clear()
