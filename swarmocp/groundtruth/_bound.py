"""A proved upper bound on a best response where the payoff is convex (docs/certificates.md).

Player ``i``'s best response to the opponent's final density ``y`` (or a mixture:
rows ``Y``, weights ``w``) is

.. math::

    BR = \\sup_{u(\\cdot)} \\phi(x(T)), \\qquad \\phi(x) = \\sum_j w_j S_a(x - y_j),

over the reachable set ``R`` of the player's bilinear dynamics from ``x0``.

Convexity. With ``p = softmax(a w)``, ``S = S_a(w)`` and ``d_k = w_k - S`` the
Hessian of ``S_a`` satisfies, for every ``v`` and ``m = E_p[v]``,
``v^T H v = a E_p[(2 + a d_k) (v_k - m)^2]`` (:func:`boltzmann_quadratic_form`).
Since ``d_k >= min(w) - max(w)``, ``S_a`` is convex wherever
``a (max(w) - min(w)) <= 2``; for ``w = x - y`` with ``x, y`` in the simplex the
range is at most 2, so ``phi`` is convex on the whole simplex for ``a <= 1``. For
``a > 1`` the same condition is checked exactly on the final outer polytope (the
range of ``x - y_j`` is linear in ``x``, so its maximum over a polytope is attained at
a vertex).

Bound. ``conv(R)`` is contained in every outer polytope
``P = simplex ∩ {x : c_k . x <= h(c_k)}`` with ``h`` an upper bound of the support
function of ``R``; a convex function's maximum over ``P`` is attained at a vertex, so
``BR <= max_{v in vertices(P)} phi(v)``. Cuts are added at the maximizing vertex until
the bound meets the lower bound (every cut's maximizer ``X(c)`` is reachable).

Support values are *verified*, not trusted: along the extremal control's arcs the
exact costate ``lam(t)`` gives ``d/dt (lam . x) = sum_e (u_e - u_arc,e) x_s
(lam_t(e) - lam_s(e))`` for any admissible ``u``, which is ``<= 0`` wherever the arc's
control has the sign of ``lam_t - lam_s``. The violations of that sign condition are
bounded by adaptive bisection with Taylor models of the exact costate and added to
``lam(0) . x0``
(:func:`verified_support`), so ``h(c)`` is an upper bound of the true support value up
to floating-point rounding, even where the sweep missed switches.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import HalfspaceIntersection, QhullError

from .._compiled import support as _support
from .._compiled.bound import arc_violation
from ..game import SwarmGame
from ._bestresponse import response_objective
from ._checks import sums_to_one
from ._costate import mixture_objective
from ._sweep import _max_switches, _n_steps

__all__ = ["BoundResult", "SupportValue", "best_response_bound", "boltzmann_quadratic_form",
           "convexity_certified", "verified_support"]

#: Relative rounding margin added to every support value (times ``|c|_1``).
ROUNDING_MARGIN = 1e-12
#: Assumed l1 accuracy of the vertices returned by Qhull (added through ``phi``'s Lipschitz
#: constant ``1 + 2 a`` to the bound; see docs/certificates.md, "Soundness").
VERTEX_ACCURACY = 1e-9


#: Smallest inscribed radius at which the mean of the cut points serves as Qhull's interior
#: point (else the Chebyshev center is solved for; benchmarks/RESULTS.md, 2026-12-21,
#: second session, says how far inside the mean lay on four-region proofs).
INTERIOR_RADIUS = 1e-2

# --------------------------------------------------------------------------- convexity
def boltzmann_quadratic_form(alpha: float, w: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``v^T H v`` for the Hessian ``H`` of ``S_a`` at ``w``, by the identity of the module.

    Parameters
    ----------
    alpha : float
        Temperature ``a > 0``.
    w : ndarray, shape (..., M)
        Points (density differences).
    v : ndarray, shape (..., M)
        Directions (broadcast against ``w``).

    Returns
    -------
    ndarray, shape (...)
        ``a E_p[(2 + a d_k) (v_k - m)^2]`` with ``p = softmax(a w)``, ``d = w - S_a(w)``,
        ``m = E_p[v]``.
    """
    w = np.asarray(w, dtype=float)
    v = np.asarray(v, dtype=float)
    z = np.exp(alpha * (w - w.max(axis=-1, keepdims=True)))
    p = z / z.sum(axis=-1, keepdims=True)
    s = (p * w).sum(axis=-1, keepdims=True)
    m = (p * v).sum(axis=-1, keepdims=True)
    return alpha * (p * (2.0 + alpha * (w - s)) * (v - m) ** 2).sum(axis=-1)


def convexity_certified(alpha: float, X: np.ndarray, Y: np.ndarray) -> tuple[bool, float]:
    """Whether ``phi`` is proved convex on ``conv(X)`` (the polytope with vertices ``X``).

    Sufficient condition: ``alpha * (max_k w_k - min_k w_k) <= 2`` for ``w = x - y_j``
    at every vertex ``x`` and every opponent row ``y_j`` (then ``2 + a d_k >= 0`` on the
    whole polytope, as the range is a maximum of linear functions). Always true on the
    simplex for ``alpha <= 1``.

    Parameters
    ----------
    alpha : float
    X : ndarray, shape (n, M)
        Vertices of the polytope.
    Y : ndarray, shape (J, M)
        Opponent final states.

    Returns
    -------
    ok : bool
    worst : float
        ``alpha`` times the largest range seen (``<= 2`` when ``ok``).
    """
    if alpha <= 1.0:
        return True, 2.0 * alpha
    W = np.asarray(X, dtype=float)[:, None, :] - np.asarray(Y, dtype=float)[None, :, :]
    worst = float(alpha * np.max(W.max(axis=-1) - W.min(axis=-1)))
    return worst <= 2.0, worst


# --------------------------------------------------------------------------- support values
@dataclass(frozen=True, kw_only=True, eq=False)
class SupportValue:
    """A verified upper bound of the support function ``h(c) = max_{x in R} c . x``.

    Attributes
    ----------
    upper : float
        Proved upper bound of ``h(c)`` (``lam(0) . x0`` plus the verification margin plus
        the rounding margin).
    value : float
        ``c . X(c)``, the exact value of the extremal control (a lower bound of ``h(c)``).
    state : ndarray, shape (M,)
        ``X(c)``, the reachable final state of the extremal control.
    margin : float
        Verification margin: bound of the HJB sign-condition violations (0 when the
        extremal control is verified optimal up to the bisection's leaf tolerance).
    n_arcs : int
        Arcs of the extremal control.
    """

    upper: float
    value: float
    state: np.ndarray
    margin: float
    n_arcs: int


def _support_value(out: tuple[float, float, np.ndarray, float, int]) -> SupportValue:
    upper, value, state, margin, n_arcs = out
    return SupportValue(upper=upper, value=value, state=state, margin=margin, n_arcs=n_arcs)


def _arc_arrays(game: SwarmGame, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The arcs' transposed generators ``A(u_k)^T`` (K, M, M) and the largest total out-rate
    of a vertex (K,) (:func:`swarmocp._compiled.support.arc_arrays`)."""
    g = game.graph
    return _support.arc_arrays(g.sources, g.targets, np.ascontiguousarray(u, dtype=float),
                               g.n_vertices)


def _arc_violation(game: SwarmGame, times: np.ndarray, u: np.ndarray, lam_end: np.ndarray,
                   crange: float, *, AT: np.ndarray | None = None,
                   rates: np.ndarray | None = None) -> float:
    """Bound of ``sum_e span_e int max(0, -f_e) dt`` over all arcs (the HJB sign check).

    On arc ``k``, with ``tau = t_{k+1} - t``, ``lam(tau) = expm(tau A_k^T) lam_{k+1}``
    exactly and ``f_e = s_e (lam_t(e) - lam_s(e))`` (``s_e = +1`` at ``u_max``, ``-1`` at
    ``u_min``) must be ``>= 0``. On ``[tau_a, tau_a + delta]`` ``f_e`` is its Taylor
    polynomial of order 12 at ``tau_a`` plus a remainder below
    ``(2 r delta)^13 range(c) / 13!`` (``|f^(k)| <= (2 r)^k range(c)``, ``r`` the largest
    total out-rate of the arc; ``2 r delta <= 1/4``), so
    ``min f_e >= f_e(tau_a) + sum_k min(0, f_k) delta^k - remainder`` rigorously. Intervals
    whose bound allows a violation above rounding level are bisected, unless the violation
    is certain (then its bound is accumulated as it is). The compiled kernel
    :func:`swarmocp._compiled.bound.arc_violation` does the work (docs/certificates.md, §3);
    ``AT`` and ``rates`` (:func:`_arc_arrays`) may be passed where already built.
    """
    g = game.graph
    lo, hi = g.u_min_array, g.u_max_array
    span = np.where(hi > lo, hi - lo, 0.0)
    if not np.any(span > 0):
        return 0.0
    u = np.asarray(u, dtype=float)
    if AT is None or rates is None:
        AT, rates = _arc_arrays(game, u)
    sign = np.where(u >= hi, 1.0, -1.0)  # (K, E)
    return float(arc_violation(AT, sign, rates, np.ascontiguousarray(lam_end, dtype=float),
                               g.incidence, span, np.diff(np.asarray(times, dtype=float)),
                               float(crange)))


def _certify_control(game: SwarmGame, c: np.ndarray, x0: np.ndarray, times: np.ndarray,
                     u: np.ndarray) -> SupportValue:
    """The support bound certified by one piecewise-constant control (any control).

    ``lam(0) . x0 + margin`` bounds ``c . x(T)`` over all admissible controls; the margin
    is small only when ``u`` is (nearly) the extremal control for ``c``. ``u`` must be
    bang-bang (each rate at ``u_min`` or ``u_max``); otherwise the bound is ``inf``.
    The costates at the arcs' ends are exact products of matrix exponentials; the margin
    is :func:`_arc_violation`'s (one compiled call:
    :func:`swarmocp._compiled.support.certify_control`).
    """
    g = game.graph
    return _support_value(_support.certify_control(
        g.sources, g.targets, g.u_min_array, g.u_max_array, g.incidence,
        np.ascontiguousarray(c, dtype=float), np.ascontiguousarray(x0, dtype=float),
        np.ascontiguousarray(times, dtype=float), np.ascontiguousarray(u, dtype=float),
        ROUNDING_MARGIN))


def verified_support(game: SwarmGame, c: np.ndarray, x0: np.ndarray, *,
                     n_steps: int = 128) -> SupportValue:
    """A proved upper bound of ``max_{x in R(x0)} c . x`` from the exact extremal control.

    The extremal control of :func:`swarmocp.groundtruth._sweep.extremal_control` is
    re-verified: its costate ``lam`` along the arcs (exact matrix exponentials) satisfies
    ``c . x(T) <= lam(0) . x0 + sum_e span_e int viol_e dt`` for *every* admissible control,
    where ``viol_e`` is the part of ``lam_t(e) - lam_s(e)`` whose sign disagrees with the
    arc's control (``x_s <= 1``). The violation integral is bounded rigorously
    (:func:`_arc_violation`); where it is not negligible the sweep is retried with 8 times
    finer steps and the better bound kept.

    Parameters
    ----------
    game : SwarmGame
    c : ndarray, shape (M,)
        Direction (any constant shift only shifts ``h``).
    x0 : ndarray, shape (M,)
        Initial density.
    n_steps : int
        Detection steps of the sweep.

    Returns
    -------
    SupportValue
    """
    g = game.graph
    return _support_value(_support.verified_support(
        g.sources, g.targets, g.u_min_array, g.u_max_array, g.incidence,
        np.ascontiguousarray(c, dtype=float), np.ascontiguousarray(x0, dtype=float),
        float(game.horizon), _n_steps(game, n_steps), _n_steps(game, 8 * n_steps),
        _max_switches(game), ROUNDING_MARGIN))


# --------------------------------------------------------------------------- polytope
def _chebyshev(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray | None, float]:
    """Chebyshev center and radius of ``{z : A z <= b}`` (``None`` if the LP fails)."""
    d = A.shape[1]
    norms = np.linalg.norm(A, axis=1)
    if d == 1:  # an interval [dn, up]: its midpoint and half-length, in closed form
        a = A[:, 0]
        if np.any(a == 0) and np.any(b[a == 0] < 0):
            return None, 0.0
        up = float(np.min(b[a > 0] / a[a > 0])) if np.any(a > 0) else math.inf
        dn = float(np.max(b[a < 0] / a[a < 0])) if np.any(a < 0) else -math.inf
        if not (math.isfinite(up) and math.isfinite(dn)) or up < dn:
            return None, 0.0
        return np.array([0.5 * (up + dn)]), 0.5 * (up - dn)
    res = linprog(np.r_[np.zeros(d), -1.0], A_ub=np.c_[A, norms], b_ub=b,
                  bounds=[(None, None)] * d + [(0, None)], method="highs")
    if res.status != 0:
        return None, 0.0
    return res.x[:d], float(res.x[d])


def _interior(A: np.ndarray, b: np.ndarray, Z: np.ndarray) -> tuple[np.ndarray | None, float]:
    """A point deep inside ``{z : A z <= b}`` and the radius of a ball around it inside.

    The mean of the cut points ``Z`` (reachable states, so inside every outer polytope)
    where its ball has radius at least :data:`INTERIOR_RADIUS`, else the Chebyshev center
    (an LP, :func:`_chebyshev`). Qhull needs a strictly interior point, and one far from
    every facet keeps its dual transform well conditioned.
    """
    if Z.shape[0] > 0 and A.shape[1] > 1:
        z = Z.mean(axis=0)
        radius = float(np.min((b - A @ z) / np.linalg.norm(A, axis=1)))
        if radius >= INTERIOR_RADIUS:
            return z, radius
    return _chebyshev(A, b)


def _vertices(A: np.ndarray, b: np.ndarray, interior: np.ndarray) -> np.ndarray:
    """Vertices of the bounded polytope ``{z : A z <= b}`` (``interior`` strictly inside)."""
    if A.shape[1] == 1:
        a = A[:, 0]
        up = np.min(b[a > 0] / a[a > 0])
        dn = np.max(b[a < 0] / a[a < 0])
        return np.array([[dn], [up]])
    hs = HalfspaceIntersection(np.c_[A, -b], interior)
    V = hs.intersections
    return V[np.all(np.isfinite(V), axis=1)]


def _phi_batch(game: SwarmGame, X: np.ndarray, Y: np.ndarray, w: np.ndarray) -> np.ndarray:
    return mixture_objective(game, X, Y, w)[0]


# --------------------------------------------------------------------------- the bound
@dataclass(frozen=True, kw_only=True, eq=False)
class BoundResult:
    """A proved upper bound on one player's best response (:func:`best_response_bound`).

    Attributes
    ----------
    upper : float
        ``>= BR`` when ``convex`` (the vertex maximum of ``phi`` over the final outer
        polytope plus the vertex-accuracy margin); ``inf`` when convexity is not proved.
    lower : float
        Best exact payoff ``phi(X(c))`` among the cut points (each ``X(c)`` is reachable,
        so ``lower <= BR``; it may beat the caller's ``lower``).
    proved : bool
        ``convex`` and ``upper - reference <= tol``.
    n_cuts : int
        Support cuts used (structured, random and refinement cuts).
    n_vertices : int
        Vertices of the final polytope.
    seconds : float
    reason : str
        Why the loop stopped (one line).
    reference : float
        The value the bound is compared with: the caller's ``lower`` if given, else
        :attr:`lower`.
    convex : bool
        Whether ``phi`` is proved convex on the final polytope (``alpha <= 1``, or the
        vertex range test of :func:`convexity_certified`).
    lower_state : ndarray, shape (M,)
        The reachable final state achieving :attr:`lower`.
    max_margin : float
        Largest verification margin added to a support value (0 when every extremal
        control passed the sign check).
    history : list of (int, float, float)
        ``(n_cuts, upper, lower)`` after each polytope evaluation.
    """

    upper: float
    lower: float
    proved: bool
    n_cuts: int
    n_vertices: int
    seconds: float
    reason: str
    reference: float
    convex: bool
    lower_state: np.ndarray
    max_margin: float = 0.0
    history: list[tuple[int, float, float]] = field(default_factory=list)

    @property
    def gap(self) -> float:
        """``upper - reference``: a proved bound on the player's gain from deviating."""
        return self.upper - self.reference


@lru_cache(maxsize=32)
def _affine_basis(M: int) -> np.ndarray:
    """``V`` (M, M-1): an orthonormal basis of the simplex's tangent space (read-only)."""
    V = np.linalg.svd(np.eye(M) - 1.0 / M)[0][:, : M - 1]
    V.setflags(write=False)
    return V


@lru_cache(maxsize=32)
def _random_directions(seed: int, n: int, M: int) -> np.ndarray:
    """The bound's ``n`` random initial directions (M,), seeded (read-only)."""
    R = np.random.default_rng(seed).normal(size=(n, M))
    R.setflags(write=False)
    return R


def _check_int(value: object, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"`{name}` must be an integer >= {minimum}; got {value!r}")
    return int(value)


def _check_positive(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
        raise ValueError(f"`{name}` must be a number > 0; got {value!r}")
    if not math.isfinite(float(value)) or float(value) <= 0:
        raise ValueError(f"`{name}` must be a finite number > 0; got {value!r}")
    return float(value)


def best_response_bound(game: SwarmGame, x_own_0: np.ndarray, opponent_final_state: np.ndarray,
                        *, weights: np.ndarray | None = None, lower: float | None = None,
                        candidate_state: np.ndarray | None = None, tol: float = 1e-5,
                        max_cuts: int = 400, max_seconds: float = 20.0, n_random: int | None = None,
                        direction: str = "gradient", cuts_per_round: int | None = None,
                        seed: int = 0) -> BoundResult:
    """A proved upper bound on a best response by outer polytopes of the reachable set.

    Builds ``P = simplex ∩ {x : c_k . x <= h(c_k)}`` in coordinates of the simplex's
    affine hull, with verified support values ``h`` (:func:`verified_support`), from the
    structured directions ``±(e_k - 1/M)``, ``grad phi`` at ``candidate_state`` and at
    ``x_own_0``, and ``n_random`` random directions; enumerates its vertices
    (``scipy.spatial.HalfspaceIntersection`` from the Chebyshev center) and, while
    ``max_vertex phi - reference > tol``, adds the cut at the maximizing vertex ``v*``.
    Where ``phi`` is convex on ``P`` (always for ``alpha <= 1``), ``BR <= max_vertex phi``.

    Parameters
    ----------
    game : SwarmGame
    x_own_0 : ndarray, shape (M,)
        The player's initial density.
    opponent_final_state : ndarray, shape (M,) or (n, M)
        The opponent's final density, or ``n`` of them mixed with ``weights``.
    weights : ndarray, shape (n,), optional
        Mixture probabilities (default uniform).
    lower : float, optional
        The payoff to certify (e.g. the player's equilibrium payoff ``J_i``); the bound is
        proved when ``upper - lower <= tol``. Default: the best payoff the cuts reach.
    candidate_state : ndarray, shape (M,), optional
        A good reachable final state (e.g. the best response found); its payoff gradient
        is one of the first cut directions.
    tol : float
        Target of ``upper - reference``.
    max_cuts : int
        Budget of support cuts (each costs one exact sweep and its verification).
    max_seconds : float
        Budget in CPU seconds of the process (checked between cuts).
    n_random : int, optional
        Random initial directions (default ``M``), seeded by ``seed``.
    direction : {"gradient", "normal"}
        Refinement cut at ``v*``: ``grad phi(v*)`` projected to the tangent space, or the
        normal ``v* - xbar`` (``xbar`` the mean of the reachable cut points).
    cuts_per_round : int, optional
        Refinement cuts per vertex enumeration: at the maximizing vertex, then at the next
        best vertices not yet cut off whose payoff still exceeds ``reference + tol``
        (default ``M - 1``, the polytope's dimension; enumeration dominates the cost in
        high dimension, and one enumeration then serves several cuts).
    seed : int

    Returns
    -------
    BoundResult
        Never raises for numerical trouble (a Qhull or LP failure ends the loop with the
        last valid polytope and says so in ``reason``).
    """
    t_start = time.perf_counter()
    cpu_start = time.process_time()  # the budget: CPU time, so a stopped or starved process
    # keeps it (a wall-clock budget made the certificate's kind depend on the host's load)
    if not isinstance(game, SwarmGame):
        raise ValueError(f"`game` must be a SwarmGame; got {type(game).__name__}")
    M = game.n_vertices
    x0 = game.validate_state(x_own_0, "x_own_0")
    if x0.ndim != 1:
        raise ValueError(f"`x_own_0` must be one density of shape (M,); got shape {x0.shape}")
    Y = game.validate_state(opponent_final_state, "opponent_final_state")
    Y = np.atleast_2d(Y)
    if weights is None:
        w = np.full(Y.shape[0], 1.0 / Y.shape[0])
    else:
        w = np.asarray(weights, dtype=float).ravel()
        if (w.shape != (Y.shape[0],) or not np.all(np.isfinite(w)) or np.any(w < 0)
                or not sums_to_one(w)):
            raise ValueError(f"`weights` must be {Y.shape[0]} non-negative numbers summing to "
                             f"1; got {weights!r}")
    if lower is not None:
        if isinstance(lower, bool) or not isinstance(lower, int | float | np.floating) \
                or not math.isfinite(float(lower)):
            raise ValueError(f"`lower` must be a finite number or None; got {lower!r}")
        lower = float(lower)
    if candidate_state is not None:
        candidate_state = game.validate_state(candidate_state, "candidate_state")
        if candidate_state.ndim != 1:
            raise ValueError("`candidate_state` must be one density of shape (M,)")
    tol = _check_positive(tol, "tol")
    max_seconds = _check_positive(max_seconds, "max_seconds")
    max_cuts = _check_int(max_cuts, "max_cuts", 1)
    n_random = M if n_random is None else _check_int(n_random, "n_random", 0)
    per_round = (max(1, M - 1) if cuts_per_round is None
                 else _check_int(cuts_per_round, "cuts_per_round", 1))
    if direction not in ("gradient", "normal"):
        raise ValueError(f"`direction` must be 'gradient' or 'normal'; got {direction!r}")
    alpha = game.alpha

    # coordinates of the affine hull: x = 1/M + V z, V (M, M-1) orthonormal, V^T 1 = 0
    V = _affine_basis(M)
    A_rows = [-V[k] for k in range(M)]  # x_k >= 0  <=>  -V_k . z <= 1/M
    b_rows = [1.0 / M] * M
    lip = 1.0 + 2.0 * alpha  # |grad phi|_inf on the simplex (l1 Lipschitz constant)
    state = {"lower": -math.inf, "x": x0.copy(), "margin": 0.0, "cuts": 0}
    points: list[np.ndarray] = []
    g = game.graph
    x0c = np.ascontiguousarray(x0, dtype=float)

    def grad(x: np.ndarray) -> np.ndarray:
        return response_objective(game, x, Y, w)[1]

    def add_cuts(cs: list[np.ndarray]) -> list[bool]:
        """Add the verified support cut of each direction (normalized: mean 0, max |c| 1),
        all in one compiled call; per direction, whether it was one (not ~0 or NaN)."""
        rows, added = [], []
        for c in cs:
            c = np.asarray(c, dtype=float) - float(np.mean(c))
            nrm = float(np.abs(c).max())
            ok = bool(np.isfinite(nrm) and nrm > 1e-14)
            added.append(ok)
            if ok:
                rows.append(c / nrm)
        if not rows:
            return added
        C = np.array(rows)
        uppers, _, states, margins = _support.support_cuts(
            g.sources, g.targets, g.u_min_array, g.u_max_array, g.incidence, C, x0c,
            float(game.horizon), _n_steps(game, 128), _n_steps(game, 8 * 128),
            _max_switches(game), ROUNDING_MARGIN)
        vals = mixture_objective(game, states, Y, w)[0]
        for i, c in enumerate(rows):
            A_rows.append(c @ V)
            b_rows.append(float(uppers[i]))
            state["cuts"] += 1
            state["margin"] = max(state["margin"], float(margins[i]))
            points.append(states[i])
            if vals[i] > state["lower"]:
                state["lower"], state["x"] = float(vals[i]), states[i]
        return added

    def add_cut(c: np.ndarray) -> bool:
        return add_cuts([c])[0]

    eye = np.eye(M)
    initial = [eye[k] for k in range(M)] + [-eye[k] for k in range(M)]
    if candidate_state is not None:
        initial.append(grad(candidate_state))
    initial.append(grad(x0))
    initial.extend(_random_directions(seed, n_random, M))
    add_cuts(initial)

    history: list[tuple[int, float, float]] = []
    interior: np.ndarray | None = None
    upper = math.inf
    last_Zv: np.ndarray | None = None  # the last polytope's vertices (counted at the end)
    convex = alpha <= 1.0
    reason = ""
    relax = 0.0  # added to every support cut (not the simplex facets): P only grows
    while True:
        A = np.array(A_rows)
        b = np.array(b_rows)
        b[M:] += relax
        Zv = None
        failure = ""
        for _attempt in range(4):
            if interior is None or np.any(A @ interior - b > -1e-9):
                interior, radius = _interior(A, b, (np.array(points) - 1.0 / M) @ V)
                if interior is None or radius <= 1e-9:
                    # (nearly) lower-dimensional: relax the cuts, P stays an outer polytope
                    interior, failure = None, "the outer polytope has no interior point"
                    relax = max(10.0 * relax, 1e-8)
                    b = np.array(b_rows)
                    b[M:] += relax
                    continue
            try:
                Zv = _vertices(A, b, interior)
                break
            except (QhullError, ValueError) as err:
                # a thin or degenerate polytope: relax the cuts and retry
                interior, failure = None, f"vertex enumeration failed ({type(err).__name__})"
                relax = max(10.0 * relax, 1e-8)
                b = np.array(b_rows)
                b[M:] += relax
        if Zv is None or Zv.shape[0] == 0:
            reason = (failure or "vertex enumeration returned no vertices") + \
                "; last bound kept"
            break
        Xv = 1.0 / M + Zv @ V.T
        viol = float(np.max(Zv @ A.T - b))
        vals = _phi_batch(game, Xv, Y, w)
        last_Zv = Zv
        convex, worst = convexity_certified(alpha, Xv, Y)
        top = int(np.argmax(vals))
        upper = float(vals[top]) + lip * (VERTEX_ACCURACY + max(viol, 0.0))
        history.append((state["cuts"], upper if convex else math.inf, state["lower"]))
        ref = lower if lower is not None else state["lower"]
        if not convex and alpha > 1.0 and worst > 2.0:
            # the test can only pass on a smaller polytope; cheap early exit if a reachable
            # point already fails it (every outer polytope contains it)
            if not convexity_certified(alpha, np.array(points), Y)[0]:
                reason = (f"phi is not proved convex: alpha = {alpha:g} > 1 and a reachable "
                          f"state has alpha * range(x - y) > 2")
                break
        if convex and upper - ref <= tol:
            reason = f"upper - reference = {upper - ref:.3g} <= tol"
            break
        if convex and lower is not None and state["lower"] > lower + tol:
            reason = (f"a reachable state beats `lower` by {state['lower'] - lower:.3g} > tol "
                      f"(not an epsilon-best response)")
            break
        if state["cuts"] >= max_cuts:
            reason = f"cut budget reached ({max_cuts})"
            break
        if time.process_time() - cpu_start > max_seconds:
            reason = f"time budget reached ({max_seconds:g} s of CPU time)"
            break
        n_before = len(A_rows)
        x_star = Xv[top]
        z_star = Zv[top]
        if direction == "gradient":
            c = grad(x_star)
        else:
            c = x_star - np.mean(points, axis=0)
        cut = add_cut(c)
        cut_depth = -math.inf if not cut else float(A_rows[-1] @ z_star - b_rows[-1] - relax)
        if not cut or cut_depth <= 1e-13:
            if direction == "normal" and cut:
                cut = add_cut(grad(x_star))  # fall back to the gradient cut
                cut_depth = -math.inf if not cut else float(A_rows[-1] @ z_star
                                                            - b_rows[-1] - relax)
            if not cut or cut_depth <= 1e-13:
                reason = "stalled: the cut at the maximizing vertex does not remove it"
                break
        # further cuts this round at the next-best vertices that the new cuts leave and
        # that still matter (one vertex enumeration serves them all)
        extra = 0
        for k in np.argsort(-vals, kind="stable")[1:]:
            if extra >= per_round - 1 or state["cuts"] >= max_cuts:
                break
            if vals[k] - ref <= tol:
                break
            if np.any(np.array(A_rows[n_before:]) @ Zv[k] - np.array(b_rows[n_before:]) > relax):
                continue  # already cut off this round
            add_cut(grad(Xv[k]) if direction == "gradient"
                    else Xv[k] - np.mean(points, axis=0))
            extra += 1
    seconds = time.perf_counter() - t_start
    n_vertices = (0 if last_Zv is None  # distinct vertices, as np.unique(axis=0)
                  else len({z.tobytes() for z in np.round(last_Zv, 12) + 0.0}))
    if not convex:
        upper = math.inf
        if not reason.startswith("phi is not proved convex"):
            reason = f"phi is not proved convex on the polytope (alpha = {alpha:g}); " + reason
    ref = lower if lower is not None else state["lower"]
    proved = bool(convex and upper - ref <= tol)
    return BoundResult(upper=upper, lower=state["lower"], proved=proved, n_cuts=state["cuts"],
                       n_vertices=n_vertices, seconds=seconds, reason=reason, reference=ref,
                       convex=bool(convex), lower_state=state["x"],
                       max_margin=state["margin"], history=history)
