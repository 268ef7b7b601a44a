"""The paper's baseline: ``scipy.integrate.solve_bvp`` on the smoothed PMP boundary-value problem.

Unknowns ``y = (x1, x2, lam1, lam2)`` on a mesh; right-hand side and
Jacobian are the CasADi functions ``pmp_rhs`` / ``pmp_rhs_jac`` of
:func:`swarmocp.symbolic` (smoothed law ``u = u_min + (u_max - u_min)(1 +
tanh(k sigma))/2``); boundary conditions ``x_i(0) = x_i0`` and ``lam_i(T) =
grad_{x_i} g_i(x(T))``. The sharpness ``k`` is continued through a schedule,
each stage warm-started from the previous one.

Status 0 of ``solve_bvp`` is never success by itself: the smoothed solution
may be soft, or the spurious singular extremal ``x1(T) = x2(T)``. The
converged terminal costates are therefore turned into exact bang-bang
controls by the hard-law sweep (:func:`swarmocp.sweep.extremal_control`),
and :func:`swarmocp.solve_open_loop` certifies the result like any other
candidate. ``residual`` is the distance between the smoothed solution's final
states and those of its exact bang-bang version.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import solve_bvp

from .._pwc import merge_times, resample
from ..game import SwarmGame
from ..policy import OpenLoopSchedule
from ..simulate import costates, simulate
from ..symbolic import symbolic
from ._candidate import Candidate, CandidateStatus, bvp_status
from ._checks import check_bool, check_int, check_positive, check_sharpness, coerce_record
from ._strategy import Strategy
from ._sweep import extremal_control

__all__ = ["DEFAULT_SHARPNESS", "Collocation", "CollocationOptions", "bvp_candidate", "collocate",
           "exact_pair", "guess_mesh"]

#: Continuation schedule of the smoothed law's sharpness (times the inverse switching scale).
DEFAULT_SHARPNESS = (10.0, 30.0, 100.0, 300.0, 1000.0)

@dataclass(frozen=True, kw_only=True)
class CollocationOptions:
    """Settings of scipy collocation on the smoothed BVP (method ``"solve_bvp"``).

    Attributes
    ----------
    sharpness : tuple of float, default :data:`DEFAULT_SHARPNESS`
        Continuation stages of ``k``.
    scale_sharpness : bool, default True
        Divide each ``k`` by the guess's typical ``|sigma|`` (ten-region's are ~1e-3,
        so a fixed ``k`` would stay soft there).
    n_nodes : int, default 101
        Initial mesh points (at least 2).
    tol : float, default 1e-6
        ``tol`` of :func:`scipy.integrate.solve_bvp`.
    max_nodes : int, default 3000
        ``max_nodes`` of :func:`scipy.integrate.solve_bvp`.
    """

    sharpness: tuple[float, ...] = DEFAULT_SHARPNESS
    scale_sharpness: bool = True
    n_nodes: int = 101
    tol: float = 1e-6
    max_nodes: int = 3000

    def __post_init__(self) -> None:
        object.__setattr__(self, "sharpness", check_sharpness("sharpness", self.sharpness))
        check_bool("scale_sharpness", self.scale_sharpness)
        check_int("n_nodes", self.n_nodes, 2)
        check_positive("tol", self.tol)
        check_int("max_nodes", self.max_nodes, 2)

    @classmethod
    def coerce(cls, value: CollocationOptions | dict[str, Any] | None) -> CollocationOptions:
        """``value`` as options: an instance, a dict of fields, or None (the defaults)."""
        return coerce_record(cls, value, "bvp_options")

    def replace(self, **changes: Any) -> CollocationOptions:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


_MAPS: dict[tuple[Any, str, int], Any] = {}


def _mapped(game: SwarmGame, name: str, n: int) -> Any:
    key = (game, name, n)
    f = _MAPS.get(key)
    if f is None:
        if len(_MAPS) > 512:
            _MAPS.clear()
        f = symbolic(game)[name].map(n)
        _MAPS[key] = f
    return f


@dataclass(frozen=True, kw_only=True, eq=False)
class Collocation:
    """The smoothed PMP BVP solved by collocation (:func:`collocate`): the paper's method.

    Attributes
    ----------
    status : CandidateStatus
        ``solve_bvp``'s code of the last stage run (0-3), SOLVER_ERROR if it raised on
        numerical trouble, NOT_CONVERGED for a non-finite solution.
    message : str
    converged : bool
        Every continuation stage converged.
    iterations : int
        ``solve_bvp`` iterations over all stages.
    sharpness : float
        The last stage's (scaled) sharpness.
    mesh : ndarray, shape (n,)
        The last converged stage's mesh (the guess mesh if none converged).
    y : ndarray, shape (4 M, n)
        The joint state ``(x1, x2, lam1, lam2)`` on ``mesh``.
    """

    status: CandidateStatus
    message: str
    converged: bool
    iterations: int
    sharpness: float
    mesh: np.ndarray
    y: np.ndarray


def collocate(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray, s1: Strategy,
              s2: Strategy, *, options: CollocationOptions | dict[str, Any] | None = None,
              **fields: Any) -> Collocation:
    """Solve the smoothed PMP BVP by collocation from the guess ``(s1, s2)``: scipy's
    ``solve_bvp`` through the sharpness continuation, and nothing else (the paper's
    method alone: no rounding to exact controls, no best response).

    Parameters are those of :func:`bvp_candidate`.
    """
    opts = CollocationOptions.coerce(options)
    if fields:
        opts = CollocationOptions.coerce({**dataclasses.asdict(opts), **fields})
    sharpness, n_nodes, tol, max_nodes = opts.sharpness, opts.n_nodes, opts.tol, opts.max_nodes
    scale_sharpness = opts.scale_sharpness
    M = game.n_vertices
    sym = symbolic(game)
    t = np.linspace(0.0, game.horizon, n_nodes)
    y, sig_scale = guess_mesh(game, x1_0, x2_0, s1, s2, t, scale_sharpness)
    term = sym["terminal_costates"]

    def bc(ya: np.ndarray, yb: np.ndarray) -> np.ndarray:
        c1, c2 = term(yb[:M], yb[M:2 * M])
        return np.concatenate([ya[:M] - x1_0, ya[M:2 * M] - x2_0,
                               yb[2 * M:3 * M] - np.asarray(c1).ravel(),
                               yb[3 * M:] - np.asarray(c2).ravel()])

    status, message, iterations, k = CandidateStatus.CONVERGED, "not run", 0, float("nan")
    converged = False
    mesh = t
    for stage, k0 in enumerate(sharpness):
        k = float(k0) / sig_scale

        def fun(_t: np.ndarray, yy: np.ndarray, k: float = k) -> np.ndarray:
            return np.asarray(_mapped(game, "pmp_rhs", yy.shape[1])(yy, k))

        def jac(_t: np.ndarray, yy: np.ndarray, k: float = k) -> np.ndarray:
            n = yy.shape[1]
            J = np.asarray(_mapped(game, "pmp_rhs_jac", n)(yy, k))
            return J.reshape(4 * M, n, 4 * M).transpose(0, 2, 1)

        try:
            sol = solve_bvp(fun, lambda a, b: bc(a, b), mesh, y, fun_jac=jac, tol=tol,
                            max_nodes=max_nodes)
        except (ValueError, np.linalg.LinAlgError, FloatingPointError) as exc:
            status = CandidateStatus.SOLVER_ERROR
            message = f"solve_bvp raised {type(exc).__name__}: {exc}"
            break
        iterations += int(getattr(sol, "niter", 0))
        status, message = bvp_status(sol.status), str(sol.message)
        if status != CandidateStatus.CONVERGED:
            break
        if not np.all(np.isfinite(sol.y)):
            status = CandidateStatus.NOT_CONVERGED
            message = f"stage {stage + 1} (k = {k:.3g}): non-finite solution"
            break
        mesh, y = sol.x, sol.y
        converged = stage == len(sharpness) - 1
    return Collocation(status=status, message=message, converged=converged,
                       iterations=iterations, sharpness=k, mesh=mesh, y=y)


def bvp_candidate(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray, s1: Strategy,
                  s2: Strategy, *, options: CollocationOptions | dict[str, Any] | None = None,
                  **fields: Any) -> Candidate:
    """Solve the smoothed PMP BVP by collocation from the guess ``(s1, s2)`` (:func:`collocate`)
    and make it exact: the bang-bang extremals of its terminal costates.

    Parameters
    ----------
    game : SwarmGame
    x1_0, x2_0 : ndarray, shape (M,)
        Initial densities.
    s1, s2 : Strategy
        The guess pair (its exact rollout and costates are the initial mesh values).
    options : CollocationOptions or dict, optional
        Sharpness continuation, initial mesh, ``solve_bvp``'s ``tol`` and ``max_nodes``.
    **fields
        Individual fields of :class:`CollocationOptions`, applied on top of ``options``.

    Returns
    -------
    Candidate
        ``converged`` only if every continuation stage converged; ``status`` is
        ``solve_bvp``'s code (:class:`CandidateStatus` 0-3), SOLVER_ERROR if it raised on
        numerical trouble, NOT_CONVERGED for a non-finite solution. The strategies are
        the exact bang-bang controls of the last converged stage's terminal costates.
    """
    col = collocate(game, x1_0, x2_0, s1, s2, options=options, **fields)
    n1, n2, residual = exact_pair(game, x1_0, x2_0, col.y[:, -1], "solve_bvp")
    return Candidate(s1=n1, s2=n2, converged=col.converged, iterations=col.iterations,
                     residual=residual, status=col.status, message=col.message,
                     method="solve_bvp", sharpness=col.sharpness, n_nodes=int(col.mesh.size))


def guess_mesh(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray, s1: Strategy,
               s2: Strategy, t: np.ndarray, scale_sharpness: bool = True
               ) -> tuple[np.ndarray, float]:
    """The guess pair's joint state ``(x1, x2, lam1, lam2)`` at the times ``t``, shape
    ``(4 M, t.size)`` (exact rollout and costates), and the sharpness scale: the 90th
    percentile of its ``|sigma|`` (1 without ``scale_sharpness``)."""
    grid = merge_times(s1.times, s2.times, t)
    sched = OpenLoopSchedule(times=grid, u1=resample(s1.times, s1.u, grid),
                             u2=resample(s2.times, s2.u, grid))
    traj = simulate(game, sched, x1_0, x2_0)
    l1, l2 = costates(game, traj)
    idx = np.searchsorted(grid, t).clip(0, grid.size - 1)
    y = np.vstack([traj.x1[idx].T, traj.x2[idx].T, l1[idx].T, l2[idx].T])
    sig = np.abs(np.concatenate([game.algebra.switching(traj.x1, l1).ravel(),
                                 game.algebra.switching(traj.x2, l2).ravel()]))
    sig_scale = float(np.percentile(sig, 90)) if scale_sharpness and sig.size else 1.0
    return y, (sig_scale if sig_scale > 1e-12 else 1.0)


def exact_pair(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray, yT: np.ndarray,
               origin: str) -> tuple[Strategy, Strategy, float]:
    """The exact bang-bang strategies for the terminal costates of a smoothed solution's
    final joint state ``yT``, and how far their final states are from ``yT``'s."""
    M = game.n_vertices
    c1, c2 = symbolic(game)["terminal_costates"](yT[:M], yT[M:2 * M])
    n1 = Strategy.of(game, x1_0, *extremal_control(game, np.asarray(c1).ravel()), origin)
    n2 = Strategy.of(game, x2_0, *extremal_control(game, np.asarray(c2).ravel()), origin)
    residual = float(max(np.max(np.abs(n1.final - yT[:M])),
                         np.max(np.abs(n2.final - yT[M:2 * M]))))
    return n1, n2, residual
