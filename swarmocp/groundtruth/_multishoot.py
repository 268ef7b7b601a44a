"""Indirect multiple shooting of the smoothed PMP boundary-value problem with a CasADi rootfinder.

The construction the ground-truth issue names for its default method, kept as
method ``"casadi"`` of :func:`swarmocp.solve_open_loop` (the default,
``"shooting"``, is faster; docs/ground_truth.md compares them):

* unknowns: the joint state ``y = (x1, x2, lam1, lam2)`` (``4 M`` numbers) at
  the ``N + 1`` nodes of a uniform shooting grid;
* on each interval ``y`` is integrated by ``substeps`` classical RK4 steps of
  the CasADi function ``pmp_rhs`` (the smoothed law ``u = u_min + (u_max -
  u_min)(1 + tanh(k sigma))/2``), built once per game and grid as one CasADi
  expression graph;
* equations: ``x_i(0) = x_i0``, continuity at the ``N`` inner nodes and
  ``lam_i(T) = grad_{x_i} g_i(x(T))`` (CasADi ``terminal_costates``), square
  in the ``4 M (N + 1)`` unknowns, solved by a CasADi ``rootfinder``
  (Newton, exact sparse Jacobian by algorithmic differentiation);
* continuation in the sharpness ``k`` (the schedule of
  :data:`swarmocp.bvp.DEFAULT_SHARPNESS`, scaled by the guess's switching
  functions), each stage warm-started from the last.

As for ``solve_bvp``, a converged smoothed solution is never trusted as it
stands: its terminal costates are turned into exact bang-bang controls
(:func:`swarmocp.bvp.exact_pair`), :func:`swarmocp.solve_open_loop` then
makes the pair an exact PMP point of the hard law (:func:`swarmocp.shooting.shoot`)
and certifies it.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..game import SwarmGame
from ..symbolic import symbolic
from ._collocation import DEFAULT_SHARPNESS, BVPOutcome, exact_pair, guess_mesh
from ._strategy import Strategy

__all__ = ["OPTIONS", "check_options", "multiple_shooting_candidate"]

_SOLVERS: dict[tuple[Any, int, int, str], Any] = {}


def _rootfinder(game: SwarmGame, n_intervals: int, substeps: int, solver: str
                ) -> tuple[Any, Any]:
    """The rootfinder ``(w0, p) -> w`` of the shooting equations ``G(w, p) = 0`` and ``G``,
    parameters ``p = (x1_0, x2_0, k)`` (cached per game and grid)."""
    key = (game, n_intervals, substeps, solver)
    hit = _SOLVERS.get(key)
    if hit is not None:
        return hit
    M = game.n_vertices
    sym = symbolic(game)
    rhs, term = sym["pmp_rhs"], sym["terminal_costates"]
    n = 4 * M
    h = game.horizon / (n_intervals * substeps)
    y = ca.SX.sym("y", n)
    k = ca.SX.sym("k")
    z = y
    for _ in range(substeps):
        k1 = rhs(z, k)
        k2 = rhs(z + h / 2 * k1, k)
        k3 = rhs(z + h / 2 * k2, k)
        k4 = rhs(z + h * k3, k)
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    step = ca.Function("pmp_interval", [y, k], [z])
    w = ca.SX.sym("w", n * (n_intervals + 1))
    p = ca.SX.sym("p", 2 * M + 1)
    Y = ca.reshape(w, n, n_intervals + 1)
    ends = step.map(n_intervals)(Y[:, :-1], ca.repmat(p[-1], 1, n_intervals))
    yT = Y[:, -1]
    c1, c2 = term(yT[:M], yT[M:2 * M])
    eqs = ca.vertcat(Y[:2 * M, 0] - p[:2 * M],
                     ca.vec(Y[:, 1:] - ends),
                     yT[2 * M:3 * M] - c1, yT[3 * M:] - c2)
    G = ca.Function("pmp_shooting_equations", [w, p], [eqs])
    opts: dict[str, Any] = {"error_on_fail": False}
    if solver == "newton":
        opts.update(abstol=1e-10, max_iter=30)
    rf = ca.rootfinder("pmp_multiple_shooting", solver, G, opts)
    if len(_SOLVERS) >= 64:
        _SOLVERS.clear()
    _SOLVERS[key] = (rf, G)
    return rf, G


OPTIONS = ("sharpness", "scale_sharpness", "n_intervals", "substeps", "solver", "tol")


def check_options(options: dict[str, Any]) -> None:
    """Raise a ValueError naming the first bad entry of ``casadi_options``."""
    unknown = set(options) - set(OPTIONS)
    if unknown:
        raise ValueError(f"unknown casadi_options {sorted(unknown)}; expected some of "
                         f"{list(OPTIONS)}")
    for key in ("n_intervals", "substeps"):
        v = options.get(key, 1)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"`{key}` must be a positive integer; got {v!r}")
    solver = options.get("solver", "newton")
    if not isinstance(solver, str) or not ca.has_rootfinder(solver):
        raise ValueError(f"`solver` must name a CasADi rootfinder plugin (e.g. 'newton'); "
                         f"got {solver!r}")
    sharp = options.get("sharpness", DEFAULT_SHARPNESS)
    try:
        ok = len(sharp) > 0 and all(float(k) > 0 and np.isfinite(float(k)) for k in sharp)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"`sharpness` must be a non-empty sequence of positive numbers; "
                         f"got {sharp!r}")
    tol = options.get("tol", 1.0)
    if isinstance(tol, bool) or not isinstance(tol, int | float) or not tol > 0:
        raise ValueError(f"`tol` must be a positive number; got {tol!r}")
    if not isinstance(options.get("scale_sharpness", True), bool):
        raise ValueError(f"`scale_sharpness` must be true or false; got "
                         f"{options['scale_sharpness']!r}")


def multiple_shooting_candidate(
    game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray, s1: Strategy, s2: Strategy, *,
    sharpness: tuple[float, ...] = DEFAULT_SHARPNESS, scale_sharpness: bool = True,
    n_intervals: int = 25, substeps: int = 4, solver: str = "newton", tol: float = 1e-8,
) -> BVPOutcome:
    """Solve the smoothed PMP BVP by CasADi multiple shooting from the guess ``(s1, s2)``.

    Parameters
    ----------
    sharpness, scale_sharpness
        Continuation stages of ``k``, divided by the guess's typical switching
        function when ``scale_sharpness`` (as in :func:`swarmocp.bvp.bvp_candidate`).
    n_intervals : int
        Shooting intervals (uniform on ``[0, T]``).
    substeps : int
        RK4 steps per interval.
    solver : str
        CasADi rootfinder plugin (``"newton"``, ``"kinsol"``, ...).
    tol : float
        A stage counts as converged when the largest equation residual is below ``tol``.

    Returns
    -------
    BVPOutcome
        ``converged`` only if every continuation stage converged; the strategies
        are the exact bang-bang controls of the last converged stage's terminal
        costates (of the guess when none converged). Never raises for numerical
        trouble.
    """
    check_options(dict(sharpness=sharpness, scale_sharpness=scale_sharpness,
                       n_intervals=n_intervals, substeps=substeps, solver=solver, tol=tol))
    M = game.n_vertices
    t = np.linspace(0.0, game.horizon, n_intervals + 1)
    y, sig_scale = guess_mesh(game, x1_0, x2_0, s1, s2, t, scale_sharpness)
    rf, G = _rootfinder(game, n_intervals, substeps, solver)
    w = y.T.ravel()  # node-major, as ca.reshape(w, 4M, N+1) reads it
    status, message, iterations, k = 0, "not run", 0, float("nan")
    converged = False
    for stage, k0 in enumerate(sharpness):
        k = float(k0) / sig_scale
        p = np.concatenate([x1_0, x2_0, [k]])
        try:
            w_new = np.asarray(rf(w, p)).ravel()
            stats = rf.stats()
            res = float(np.max(np.abs(np.asarray(G(w_new, p)))))
        except RuntimeError as exc:
            status, message = -1, f"CasADi rootfinder raised: {exc}"
            break
        iterations += int(stats.get("iter_count", stats.get("n_iter", 0)) or 0)
        if not (np.all(np.isfinite(w_new)) and res <= tol):
            status = 1
            message = (f"stage {stage + 1} (k = {k:.3g}) did not converge: residual {res:.2e}, "
                       f"rootfinder: {stats.get('return_status', 'unknown')}")
            break
        w = w_new
        status, message = 0, f"converged at k = {k:.3g} (residual {res:.2e})"
        converged = stage == len(sharpness) - 1
    yT = w.reshape(n_intervals + 1, 4 * M)[-1]
    n1, n2, residual = exact_pair(game, x1_0, x2_0, yT, "casadi")
    return BVPOutcome(converged, n1, n2, iterations, residual, status, message, k,
                      n_intervals + 1)
