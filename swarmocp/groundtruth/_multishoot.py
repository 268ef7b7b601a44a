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
  :data:`~swarmocp.groundtruth._options.DEFAULT_SHARPNESS`, scaled by the guess's switching
  functions), each stage warm-started from the last.

As for ``solve_bvp``, a converged smoothed solution is never trusted as it
stands: its terminal costates are turned into exact bang-bang controls
(:func:`swarmocp.bvp.exact_pair`), :func:`swarmocp.solve_open_loop` then
makes the pair an exact PMP point of the hard law (:func:`swarmocp.shooting.shoot`)
and certifies it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from ..game import SwarmGame
from ..symbolic import symbolic
from ._candidate import Candidate, CandidateStatus
from ._checks import check_bool, check_int, check_positive, check_sharpness, coerce_record
from ._collocation import DEFAULT_SHARPNESS, exact_pair, guess_mesh
from ._strategy import Strategy

__all__ = ["CasadiOptions", "multiple_shooting_candidate"]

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


@lru_cache(maxsize=16)
def _has_rootfinder(solver: str) -> bool:
    return bool(ca.has_rootfinder(solver))


@dataclass(frozen=True, kw_only=True)
class CasadiOptions:
    """Settings of CasADi multiple shooting (method ``"casadi"``; docs/ground_truth.md).

    Attributes
    ----------
    sharpness : tuple of float, default :data:`DEFAULT_SHARPNESS`
        Continuation stages of the smoothed law's sharpness ``k``.
    scale_sharpness : bool, default True
        Divide each ``k`` by the guess's typical ``|sigma|`` (90th percentile).
    n_intervals : int, default 25
        Shooting intervals (uniform on ``[0, T]``).
    substeps : int, default 4
        RK4 steps per interval.
    solver : str, default "newton"
        CasADi rootfinder plugin (``"newton"``, ``"kinsol"``, ...).
    tol : float, default 1e-8
        A stage converged when the largest equation residual is at most ``tol``.
    """

    sharpness: tuple[float, ...] = DEFAULT_SHARPNESS
    scale_sharpness: bool = True
    n_intervals: int = 25
    substeps: int = 4
    solver: str = "newton"
    tol: float = 1e-8

    def __post_init__(self) -> None:
        check_int("n_intervals", self.n_intervals, 1)
        check_int("substeps", self.substeps, 1)
        if not isinstance(self.solver, str) or not _has_rootfinder(self.solver):
            raise ValueError(f"`solver` must name a CasADi rootfinder plugin (e.g. 'newton'); "
                             f"got {self.solver!r}")
        object.__setattr__(self, "sharpness", check_sharpness("sharpness", self.sharpness))
        check_positive("tol", self.tol)
        check_bool("scale_sharpness", self.scale_sharpness)

    @classmethod
    def coerce(cls, value: CasadiOptions | dict[str, Any] | None) -> CasadiOptions:
        """``value`` as options: an instance, a dict of fields, or None (the defaults)."""
        return coerce_record(cls, value, "casadi_options")

    def replace(self, **changes: Any) -> CasadiOptions:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def multiple_shooting_candidate(
    game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray, s1: Strategy, s2: Strategy, *,
    options: CasadiOptions | dict[str, Any] | None = None, **fields: Any,
) -> Candidate:
    """Solve the smoothed PMP BVP by CasADi multiple shooting from the guess ``(s1, s2)``.

    Parameters
    ----------
    game : SwarmGame
    x1_0, x2_0 : ndarray, shape (M,)
        Initial densities.
    s1, s2 : Strategy
        The guess pair (its exact rollout and costates start the nodes).
    options : CasadiOptions or dict, optional
        Sharpness continuation (``sharpness``, ``scale_sharpness``, as in
        :func:`~swarmocp.groundtruth._collocation.bvp_candidate`), the grid
        (``n_intervals`` uniform intervals of ``substeps`` RK4 steps), the rootfinder
        plugin ``solver`` and the stage tolerance ``tol`` on the largest equation residual.
    **fields
        Individual fields of :class:`CasadiOptions`, applied on top of ``options``.

    Returns
    -------
    Candidate
        ``converged`` only if every continuation stage converged (status CONVERGED;
        NOT_CONVERGED when a stage's residual stayed above ``tol``, SOLVER_ERROR when the
        rootfinder raised); the strategies are the exact bang-bang controls of the last
        converged stage's terminal costates (of the guess when none converged).
    """
    opts = CasadiOptions.coerce(options)
    if fields:
        opts = CasadiOptions.coerce({**dataclasses.asdict(opts), **fields})
    sharpness, scale_sharpness = opts.sharpness, opts.scale_sharpness
    n_intervals, substeps, solver, tol = opts.n_intervals, opts.substeps, opts.solver, opts.tol
    M = game.n_vertices
    t = np.linspace(0.0, game.horizon, n_intervals + 1)
    y, sig_scale = guess_mesh(game, x1_0, x2_0, s1, s2, t, scale_sharpness)
    rf, G = _rootfinder(game, n_intervals, substeps, solver)
    w = y.T.ravel()  # node-major, as ca.reshape(w, 4M, N+1) reads it
    status, message, iterations, k = CandidateStatus.CONVERGED, "not run", 0, float("nan")
    converged = False
    for stage, k0 in enumerate(sharpness):
        k = float(k0) / sig_scale
        p = np.concatenate([x1_0, x2_0, [k]])
        try:
            w_new = np.asarray(rf(w, p)).ravel()
            stats = rf.stats()
            res = float(np.max(np.abs(np.asarray(G(w_new, p)))))
        except RuntimeError as exc:
            status, message = CandidateStatus.SOLVER_ERROR, f"CasADi rootfinder raised: {exc}"
            break
        iterations += int(stats.get("iter_count", stats.get("n_iter", 0)) or 0)
        if not (np.all(np.isfinite(w_new)) and res <= tol):
            status = CandidateStatus.NOT_CONVERGED
            message = (f"stage {stage + 1} (k = {k:.3g}) did not converge: residual {res:.2e}, "
                       f"rootfinder: {stats.get('return_status', 'unknown')}")
            break
        w = w_new
        status = CandidateStatus.CONVERGED
        message = f"converged at k = {k:.3g} (residual {res:.2e})"
        converged = stage == len(sharpness) - 1
    yT = w.reshape(n_intervals + 1, 4 * M)[-1]
    n1, n2, residual = exact_pair(game, x1_0, x2_0, yT, "casadi")
    return Candidate(s1=n1, s2=n2, converged=converged, iterations=iterations,
                     residual=residual, status=status, message=message, method="casadi",
                     sharpness=k, n_nodes=n_intervals + 1)
