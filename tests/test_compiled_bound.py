"""The compiled HJB sign check of the proof (swarmocp/_compiled/bound.py, docs/certificates.md §3).

Reference: the former numpy implementation of ``_arc_violation`` (breadth-first
bisection with batched matrix exponentials) and of ``_certify_control``'s backward
pass, kept here as they were, with the numpy ``expm_batch`` they used.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import swarmocp as so
from swarmocp._compiled.bound import arc_violation, costates
from swarmocp.groundtruth._bound import _arc_arrays, _arc_violation, _certify_control
from swarmocp.groundtruth._sweep import extremal_control, final_state

_LEAF = 1e-15
_MAX_DEPTH = 48
_MAX_INTERVALS = 20000


def _expm_batch_reference(A: np.ndarray) -> np.ndarray:
    M = A.shape[-1]
    nrm = float(np.abs(A).sum(axis=-2).max())
    s = int(np.ceil(np.log2(nrm / 0.25))) if nrm > 0.25 else 0
    X = A / (2.0 ** s)
    eye = np.eye(M)
    out = eye + X / 12
    for k in range(11, 0, -1):
        out = eye + (X @ out) / k
    for _ in range(s):
        out = out @ out
    return out


def _arc_violation_reference(game, times, u, lam_end, crange):
    """The numpy ``_arc_violation`` as it was before the compiled kernel."""
    g = game.graph
    D = g.incidence
    lo, hi = g.u_min_array, g.u_max_array
    span = np.where(hi > lo, hi - lo, 0.0)
    if not np.any(span > 0):
        return 0.0
    h = np.diff(times)
    K = h.size
    AT = np.stack([g.generator(u[k]).T for k in range(K)])  # (K, M, M)
    sign = np.where(u >= hi, 1.0, -1.0)  # (K, E)
    rates = np.array([np.bincount(g.sources, weights=u[k], minlength=g.n_vertices).max()
                      for k in range(K)])
    eps = 1e-14 * max(crange, 1e-300)  # rounding of the computed f
    span_sum = float(span.sum())
    order = 12
    A = AT.transpose(0, 2, 1)
    G = np.empty((K, order + 1, AT.shape[1], D.shape[1]))
    G[:, 0] = D
    for j in range(1, order + 1):
        G[:, j] = A @ G[:, j - 1] / j
    G = G.transpose(0, 2, 1, 3).reshape(K, AT.shape[1], -1)  # (K, M, (order+1) E)
    orders = np.arange(order + 1)
    n0 = np.maximum(1, np.ceil(8.0 * rates * h)).astype(int)
    arc = np.repeat(np.arange(K), n0)
    frac = np.concatenate([np.arange(n) for n in n0])
    wd = h[arc] / n0[arc]
    ta = wd * frac
    live = np.broadcast_to(span > 0, (arc.size, span.size)).copy()  # edges still open
    total = 0.0
    for _ in range(_MAX_DEPTH):
        lam_a = np.einsum("nij,nj->ni", _expm_batch_reference(AT[arc] * ta[:, None, None]),
                          lam_end[arc])
        coef = np.einsum("nm,nmq->nq", lam_a, G[arc]).reshape(arc.size, order + 1, -1)
        coef *= sign[arc][:, None, :] * (wd[:, None] ** orders)[:, :, None]
        low = coef[:, 0] + np.minimum(coef[:, 1:], 0.0).sum(axis=1)
        high = coef[:, 0] + np.maximum(coef[:, 1:], 0.0).sum(axis=1)
        rem = (2.0 * rates[arc] * wd) ** (order + 1) * crange / math.factorial(order + 1)
        low -= rem[:, None] + eps
        high += rem[:, None] + eps
        part = wd[:, None] * np.maximum(0.0, -low) * span  # (n, E) violation bounds
        certain = live & (high < 0)
        total += float(part[certain].sum())
        live &= (low < 0) & ~certain
        contrib = np.where(live, part, 0.0).sum(axis=1)
        leaf = live.any(axis=1) & (contrib <= np.maximum(_LEAF, 4.0 * wd * eps * span_sum))
        total += float(contrib[leaf].sum())
        live[leaf] = False
        keep = live.any(axis=1)
        if not np.any(keep):
            return total
        if np.count_nonzero(keep) > _MAX_INTERVALS:
            return total + float(contrib[keep].sum())
        arc, ta, wd, live = arc[keep], ta[keep], 0.5 * wd[keep], live[keep]
        arc = np.concatenate([arc, arc])
        ta = np.concatenate([ta, ta + wd])
        wd = np.concatenate([wd, wd])
        live = np.concatenate([live, live])
    lam_a = np.einsum("nij,nj->ni", _expm_batch_reference(AT[arc] * ta[:, None, None]),
                      lam_end[arc])
    f = sign[arc] * (lam_a @ D)
    lip = (2.0 * rates[arc] * crange * wd)[:, None]
    part = wd[:, None] * np.maximum(0.0, -(f - lip - eps)) * span
    return total + float(part[live].sum())


def _costates_reference(game, times, u, c):
    h = np.diff(times)
    P = _expm_batch_reference(np.stack([game.graph.generator(u[k]).T * h[k]
                                        for k in range(h.size)]))
    lam_end = np.empty((h.size, c.size))
    lam = c.copy()
    for k in range(h.size - 1, -1, -1):
        lam_end[k] = lam
        lam = P[k] @ lam
    return lam_end, lam


GAMES = {
    "ring4": lambda: so.SwarmGame(graph=so.Graph.ring(4), alpha=1.0),
    "ring10": lambda: so.SwarmGame(graph=so.Graph.ring(10), alpha=1.0),
    "grid3x3": lambda: so.SwarmGame(graph=so.Graph.grid(3, 3), alpha=1.0),
    "star5": lambda: so.SwarmGame(graph=so.Graph.star(5), alpha=1.0),
    "four-region": lambda: so.get_case("four-region", alpha=1.0),
    "ten-region": lambda: so.get_case("ten-region", alpha=1.0),
}


def _controls(game, rng):
    """Extremal controls of vertex directions (exact ties: edges with ``f_e = 0``) and of
    random directions, coarse-step ones, perturbed switching times and one flipped arc:
    the checks see zero, rounding-level, small and large margins."""
    M = game.n_vertices
    for c in (np.eye(M)[0] - 1.0 / M, 1.0 / M - np.eye(M)[M // 2]):
        c = c / np.abs(c).max()  # as the bound's cuts are scaled
        yield c, *extremal_control(game, c)
    for _ in range(3):
        c = rng.normal(size=M)
        c -= c.mean()
        for steps in (128, 4):
            times, u = extremal_control(game, c, n_steps=steps)
            yield c, times, u
        if times.size > 2:
            jitter = times.copy()
            jitter[1:-1] += rng.uniform(-1e-3, 1e-3, size=times.size - 2) * game.horizon
            if np.all(np.diff(jitter) > 0):
                yield c, jitter, u
        flipped = u.copy()
        flipped[-1] = game.graph.u_max_array - flipped[-1] + game.graph.u_min_array
        yield c, times, flipped


def _agree(a: float, b: float, game, times, crange: float) -> bool:
    """Relative ``1e-12``, plus ``1e-3`` of the rounding scale ``eps T sum(span)``
    (``eps = 1e-14 crange``, the rounding allowance of every ``f_e``): on exact ties
    (``f_e = 0``) each interval's bound is ``delta span_e (eps + remainder)`` up to the
    rounding of its Taylor coefficients, which differs with the order of the operations
    (measured: up to 4e-4 relative on totals of ``~2e-13``, 2e-13 relative on margins
    ``~1e-6``)."""
    g = game.graph
    span = np.where(g.u_max_array > g.u_min_array, g.u_max_array - g.u_min_array, 0.0)
    scale = 1e-14 * crange * float(times[-1] - times[0]) * float(span.sum())
    return abs(a - b) <= 1e-12 * max(abs(a), abs(b)) + 1e-3 * scale


@pytest.mark.parametrize("name", list(GAMES))
def test_compiled_arc_check_equals_the_numpy_reference(name):
    game = GAMES[name]()
    rng = np.random.default_rng(len(name))
    margins = []
    for c, times, u in _controls(game, rng):
        crange = float(c.max() - c.min())
        lam_end, _ = _costates_reference(game, times, u, c)
        ref = _arc_violation_reference(game, times, u, lam_end, crange)
        got = _arc_violation(game, times, u, lam_end, crange)
        assert _agree(got, ref, game, times, crange), (got, ref)
        margins.append(ref)
    margins = np.array(margins)
    assert np.any(margins > 1e-9)  # violations exist
    assert np.any(margins <= 1e-12)  # and verified extremal controls


@pytest.mark.parametrize(("name", "K", "longest"), [("ring4", 600, 3.0), ("grid3x3", 3, 40.0)])
def test_many_and_long_arcs_equal_the_numpy_reference(name, K, longest):
    # any costates at the arcs' ends (not one flow's): thousands of open intervals, deep
    # bisection; long arcs (flows by squaring)
    game = GAMES[name]()
    rng = np.random.default_rng(11)
    g = game.graph
    u = np.where(rng.random((K, game.n_edges)) < 0.5, g.u_min_array, g.u_max_array)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, longest, size=K))])
    lam_end = rng.normal(size=(K, game.n_vertices))
    crange = float(np.ptp(lam_end))
    ref = _arc_violation_reference(game, times, u, lam_end, crange)
    got = _arc_violation(game, times, u, lam_end, crange)
    assert ref > 1e-3 and _agree(got, ref, game, times, crange), (got, ref)
    c = rng.normal(size=game.n_vertices)
    ref_end, ref0 = _costates_reference(game, times, u, c)
    lam_end, lam0 = costates(_arc_arrays(game, u)[0], np.diff(times), c)
    np.testing.assert_allclose(lam_end, ref_end, rtol=0, atol=1e-13 * np.abs(c).max())
    np.testing.assert_allclose(lam0, ref0, rtol=0, atol=1e-13 * np.abs(c).max())


@pytest.mark.parametrize("name", ["ring4", "grid3x3"])
def test_compiled_costates_equal_the_numpy_products(name):
    game = GAMES[name]()
    rng = np.random.default_rng(7)
    for c, times, u in _controls(game, rng):
        ref_end, ref0 = _costates_reference(game, times, u, c)
        AT, _ = _arc_arrays(game, u)
        lam_end, lam0 = costates(AT, np.diff(times), c)
        scale = float(np.abs(c).max())
        np.testing.assert_allclose(lam_end, ref_end, rtol=0, atol=1e-14 * scale)
        np.testing.assert_allclose(lam0, ref0, rtol=0, atol=1e-14 * scale)


def test_certified_support_is_above_random_controls():
    game = GAMES["grid3x3"]()
    rng = np.random.default_rng(3)
    x0 = rng.dirichlet(np.ones(game.n_vertices))
    c = rng.normal(size=game.n_vertices)
    times, u = extremal_control(game, c, n_steps=4)  # coarse: maybe missed switches
    sv = _certify_control(game, c, x0, times, u)
    grid = np.linspace(0.0, game.horizon, 7)
    for _ in range(30):
        v = rng.uniform(size=(6, game.n_edges)) * game.graph.u_max_array
        xT = final_state(game, grid, v, x0)
        assert float(c @ xT) <= sv.upper


def test_edge_cases():
    game = GAMES["ring4"]()
    M, E = game.n_vertices, game.n_edges
    AT, rates = _arc_arrays(game, np.ones((2, E)))
    args = (np.ones((2, E)), rates, np.zeros((2, M)), game.graph.incidence)
    # fixed rates (zero spans) are never checked; a constant costate violates nothing
    assert arc_violation(AT, *args, np.zeros(E), np.ones(2), 1.0) == 0.0
    assert arc_violation(AT, *args, np.ones(E), np.ones(2), 0.0) <= 1e-15
    # no arcs
    assert arc_violation(AT[:0], args[0][:0], rates[:0], args[2][:0], args[3], np.ones(E),
                         np.ones(0), 1.0) == 0.0


def test_chebyshev_center_of_an_interval_is_the_lp_s():
    """The closed form of one dimension (two regions) equals the LP's centre and radius."""
    from scipy.optimize import linprog

    from swarmocp.groundtruth._bound import _chebyshev

    rng = np.random.default_rng(4)
    for _ in range(20):
        A = rng.normal(size=(6, 1))
        b = rng.uniform(0.5, 2.0, size=6)
        z, r = _chebyshev(A, b)
        res = linprog(np.r_[0.0, -1.0], A_ub=np.c_[A, np.abs(A)], b_ub=b,
                      bounds=[(None, None), (0, None)], method="highs")
        if res.status != 0:  # unbounded (all a of one sign): no interval
            assert z is None
            continue
        assert z is not None
        assert abs(r - res.x[1]) <= 1e-9
        assert abs(z[0] - res.x[0]) <= 1e-9 or res.x[1] <= 1e-12
    assert _chebyshev(np.array([[1.0], [-1.0]]), np.array([-1.0, -1.0]))[0] is None  # empty


@pytest.mark.parametrize("name", ["ring4", "star5", "four-region"])
def test_arc_arrays_are_the_generators_and_out_rates(name):
    game = GAMES[name]()
    g = game.graph
    rng = np.random.default_rng(11)
    u = rng.uniform(size=(5, game.n_edges)) * g.u_max_array
    AT, rates = _arc_arrays(game, u)
    np.testing.assert_allclose(AT, np.stack([g.generator(v).T for v in u]), rtol=0, atol=1e-15)
    ref = [np.bincount(g.sources, weights=v, minlength=g.n_vertices).max() for v in u]
    np.testing.assert_allclose(rates, ref, rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", ["ring4", "grid3x3", "four-region"])
def test_fused_support_value_is_the_composition_of_the_references(name):
    """One compiled call (swarmocp/_compiled/support.py) equals the pieces chained in numpy:
    the sweep, exact final state, the reference costates and the reference bisection."""
    from swarmocp.groundtruth._bound import ROUNDING_MARGIN, verified_support

    game = GAMES[name]()
    g = game.graph
    rng = np.random.default_rng(5)
    x0 = rng.dirichlet(np.ones(game.n_vertices))
    for c, times, u in _controls(game, rng):
        crange = float(c.max() - c.min())
        sv = _certify_control(game, c, x0, times, u)
        xT = final_state(game, times, u, x0)
        assert abs(sv.value - float(c @ xT)) <= 1e-14
        np.testing.assert_allclose(sv.state, xT, rtol=0, atol=1e-15)
        bang = np.all((u == g.u_min_array) | (u == g.u_max_array))
        if not bang:
            assert sv.upper == math.inf and sv.margin == math.inf
            continue
        lam_end, lam0 = _costates_reference(game, times, u, c)
        margin = _arc_violation_reference(game, times, u, lam_end, crange)
        upper = (max(float(lam0 @ x0) + margin, float(c @ xT))
                 + ROUNDING_MARGIN * (float(np.abs(c).sum()) + 1.0) * (1 + u.shape[0]))
        assert _agree(sv.margin, margin, game, times, crange), (sv.margin, margin)
        assert abs(sv.upper - upper) <= 1e-13 + abs(sv.margin - margin), (sv.upper, upper)
    # the verified support value: the better of the two detections, above every control
    c = rng.normal(size=game.n_vertices)
    sv = verified_support(game, c, x0)
    first = _certify_control(game, c, x0, *extremal_control(game, c))
    assert sv.upper <= first.upper
    grid = np.linspace(0.0, game.horizon, 5)
    for _ in range(20):
        v = g.u_min_array + rng.uniform(size=(4, game.n_edges)) * (g.u_max_array
                                                                   - g.u_min_array)
        assert float(c @ final_state(game, grid, v, x0)) <= sv.upper


def test_interior_point_is_deep_inside_or_the_chebyshev_center():
    from swarmocp.groundtruth._bound import INTERIOR_RADIUS, _chebyshev, _interior

    rng = np.random.default_rng(9)
    A = rng.normal(size=(12, 3))
    A /= np.linalg.norm(A, axis=1)[:, None]
    b = np.ones(12)
    Z = rng.uniform(-0.1, 0.1, size=(6, 3))  # points well inside the unit-ish polytope
    z, r = _interior(A, b, Z)
    np.testing.assert_allclose(z, Z.mean(axis=0))
    assert r >= INTERIOR_RADIUS and np.all(A @ z - b <= -r + 1e-15)
    # a thin slab: the mean of its points is too close to a facet, the LP's centre is used
    A2 = np.r_[A, [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]]
    b2 = np.r_[b, 1e-3, 1e-3]
    Z2 = np.c_[Z[:, :2], np.full(6, 9e-4)]
    z2, r2 = _interior(A2, b2, Z2)
    zc, rc = _chebyshev(A2, b2)
    np.testing.assert_allclose(z2, zc)
    assert r2 == rc and abs(rc - 1e-3) <= 1e-9


@pytest.mark.parametrize("name", ["ring4", "four-region"])
def test_batched_support_cuts_equal_one_call_per_direction(name):
    """support_cuts (the proof's cuts in one call) is verified_support row by row."""
    from swarmocp._compiled import support as _support
    from swarmocp.groundtruth._bound import ROUNDING_MARGIN, verified_support
    from swarmocp.groundtruth._sweep import _max_switches, _n_steps

    game = GAMES[name]()
    g = game.graph
    rng = np.random.default_rng(11)
    x0 = rng.dirichlet(np.ones(game.n_vertices))
    C = rng.normal(size=(6, game.n_vertices))
    C -= C.mean(axis=1, keepdims=True)
    C /= np.abs(C).max(axis=1, keepdims=True)
    up, val, X, mg = _support.support_cuts(
        g.sources, g.targets, g.u_min_array, g.u_max_array, g.incidence, C, x0,
        float(game.horizon), _n_steps(game, 128), _n_steps(game, 1024), _max_switches(game),
        ROUNDING_MARGIN)
    for i, c in enumerate(C):
        sv = verified_support(game, c, x0)
        assert (up[i], val[i], mg[i]) == (sv.upper, sv.value, sv.margin)
        np.testing.assert_array_equal(X[i], sv.state)
