"""The compiled step-grid sweeps (swarmocp/_compiled/grid.py) against a numpy reference.

Reference: per step, the dense flow ``scipy.linalg.expm(delta A(u))`` of the pattern of the
costate at the step's end (``u_max`` where ``lam_t > lam_s`` on an active edge), ``lam <-
Q^T lam`` backward and ``x <- Q x`` forward: the batched grid stage as it was before the
kernels (``StepGrid`` with a dense exponential per pattern).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

import swarmocp as so
from swarmocp._compiled.grid import (
    TAIL,
    grid_final_states,
    grid_flows,
    grid_forward,
    grid_sweep,
    order,
    series_table,
    uniform_rate,
)
from swarmocp.groundtruth._costate import StepGrid

HORIZON = 2.5


def _mixed_graph() -> so.Graph:
    """Six regions, some edges inactive (``u_min == u_max``, one of them at rate 0), some
    with ``u_min > 0``."""
    edges = [(0, 1), (1, 2), (2, 0), (1, 0), (3, 4), (4, 5), (5, 3), (2, 3), (3, 2), (0, 5),
             (4, 0)]
    u_min = [0.0, 0.2, 0.5, 0.0, 0.3, 0.0, 0.0, 0.4, 0.1, 0.1, 0.0]
    u_max = [1.0, 0.2, 1.5, 0.7, 0.3, 2.0, 0.8, 0.4, 1.2, 0.1, 0.0]
    return so.Graph.from_edges(6, edges, u_min=u_min, u_max=u_max)


GRAPHS = {"ring10": so.Graph.ring(10), "grid3x3": so.Graph.grid(3, 3), "mixed": _mixed_graph()}


def _arrays(g: so.Graph):
    return (np.ascontiguousarray(g.sources), np.ascontiguousarray(g.targets),
            g.u_min_array, g.u_max_array)


def _reference(g: so.Graph, n: int, C: np.ndarray, x0: np.ndarray):
    """Patterns (n, N, E), final states (N, M) and flows (N, M, M) by dense expm per step."""
    delta = HORIZON / n
    lo, hi = g.u_min_array, g.u_max_array
    active = hi > lo
    src, dst = g.sources, g.targets
    N, M = C.shape
    pats = np.zeros((n, N, g.n_edges), dtype=bool)
    X = np.empty((N, M))
    F = np.empty((N, M, M))
    for r in range(N):
        lam = C[r].copy()
        Qs = [None] * n
        for k in range(n - 1, -1, -1):
            p = active & (lam[dst] > lam[src])
            pats[k, r] = p
            Qs[k] = expm(delta * g.generator(np.where(p, hi, lo)))
            lam = Qs[k].T @ lam
        x, Phi = x0.copy(), np.eye(M)
        for Q in Qs:
            x, Phi = Q @ x, Q @ Phi
        X[r], F[r] = x, Phi
    return pats, X, F


@pytest.mark.parametrize("n", [48, 3], ids=["n48", "n3-substeps"])
@pytest.mark.parametrize("name", list(GRAPHS))
def test_sweep_and_forward_match_dense_reference(name, n):
    """Patterns identical; final states and flows within 1e-13 of the dense reference; the
    fused kernel is the sweep then the forward pass, bit for bit."""
    g = GRAPHS[name]
    M = g.n_vertices
    rng = np.random.default_rng(3)
    C = rng.normal(size=(24, M))
    x0 = rng.dirichlet(np.ones(M))
    src, dst, lo, hi = _arrays(g)
    delta = HORIZON / n
    pats = grid_sweep(src, dst, lo, hi, delta, n, C)
    X = grid_forward(src, dst, lo, hi, delta, pats, x0)
    F = grid_flows(src, dst, lo, hi, delta, pats, M)
    ref_pats, ref_X, ref_F = _reference(g, n, C, x0)
    assert pats.shape == (n, 24, g.n_edges) and pats.dtype == np.bool_
    np.testing.assert_array_equal(pats, ref_pats)
    np.testing.assert_allclose(X, ref_X, rtol=0, atol=1e-13)
    np.testing.assert_allclose(F, ref_F, rtol=0, atol=1e-13)
    np.testing.assert_allclose(F @ x0, X, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(grid_final_states(src, dst, lo, hi, delta, n, C, x0), X)
    assert np.all(X >= -1e-17)
    np.testing.assert_allclose(X.sum(axis=1), x0.sum(), rtol=0, atol=1e-14)
    # some rows switch pattern along the way (the runs of equal steps are exercised)
    assert np.any(pats[1:] != pats[:-1])


def test_step_grid_uses_the_kernels():
    """``StepGrid``'s sweep, final states, flows and controls are the kernels' and the
    reference's; a row's control reproduces its final state with exact flows."""
    from swarmocp._pwc import flows, forward

    g = GRAPHS["mixed"]
    game = so.SwarmGame(graph=g, horizon=HORIZON, alpha=1.0, name="mixed-test")
    rng = np.random.default_rng(5)
    C = rng.normal(size=(12, g.n_vertices))
    x0 = rng.dirichlet(np.ones(g.n_vertices))
    grid = StepGrid(game, 40)
    steps = grid.sweep(C)
    X = grid.final_states(steps, x0)
    ref_pats, ref_X, _ = _reference(g, 40, C, x0)
    np.testing.assert_array_equal(steps, ref_pats)
    np.testing.assert_allclose(X, ref_X, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(grid.sweep_final_states(C, x0), X)
    for r in range(0, 12, 5):
        t, u = grid.control(steps, r)
        assert np.all((u == g.u_min_array) | (u == g.u_max_array))
        np.testing.assert_allclose(forward(flows(game, t, u), x0)[-1], X[r], rtol=0, atol=1e-13)


def test_ties_and_constant_costates():
    """Strict comparison: a constant costate (every difference exactly 0) gives ``u_min``
    everywhere and stays constant (the fluxes of a constant are exactly 0)."""
    g = GRAPHS["grid3x3"]
    src, dst, lo, hi = _arrays(g)
    C = np.array([np.zeros(9), np.full(9, 0.3), np.full(9, -2.0)])
    pats = grid_sweep(src, dst, lo, hi, HORIZON / 48, 48, C)
    assert not pats.any()
    x0 = np.full(9, 1 / 9)
    X = grid_forward(src, dst, lo, hi, HORIZON / 48, pats, x0)
    np.testing.assert_array_equal(X, np.broadcast_to(x0, X.shape))  # u_min = 0: no motion


def test_series_truncation():
    """The order meets the tail bound (and is the least that does); 12 terms at ``q delta
    = 1/4``, the most ``_grid_steps`` allows; runs stay within their cap."""
    assert order(0.25) == 12
    for s in (0.01, 0.039, 0.25, 0.5, 1.0, 2.0):
        K = order(s)
        tail = sum(math.exp(-s) * s ** i / math.factorial(i) for i in range(K + 1, K + 60))
        assert 2 * tail <= TAIL
        prev = sum(math.exp(-s) * s ** i / math.factorial(i) for i in range(K, K + 60))
        assert K == 0 or 2 * prev > TAIL / 2  # not far more terms than needed
    m, cap, Ks, coef = series_table(1.0, HORIZON / 64, 64, 0.5)
    assert m == 1 and cap == 12 and Ks[1] == order(HORIZON / 64)
    np.testing.assert_allclose(coef[3, :3], [math.exp(-3 * HORIZON / 64) * (3 * HORIZON / 64) ** i
                                             / math.factorial(i) for i in (1, 2, 3)], rtol=1e-15)
    m, cap, Ks, _ = series_table(4.0, HORIZON / 3, 3, 0.5)
    assert cap == 1 and m == math.ceil(4.0 * HORIZON / 3 / 0.5)
    g = GRAPHS["grid3x3"]
    assert uniform_rate(g.sources, g.u_max_array, 9) == 4.0  # the centre's four out-edges


def test_distinct_rows_is_the_greedy_loop():
    """The compiled screen equals the plain greedy loop it replaced, on clustered points."""
    from swarmocp._compiled.screen import distinct_rows

    rng = np.random.default_rng(9)
    centers = rng.normal(size=(7, 5))
    X = centers[rng.integers(0, 7, 300)] + rng.normal(scale=1e-8, size=(300, 5))
    order = np.argsort(-rng.normal(size=300), kind="stable")
    for n_max, atol in ((4, 1e-7), (50, 1e-7), (50, 1e-9), (3, 10.0)):
        ref: list[int] = []
        for k in order:
            if len(ref) >= n_max:
                break
            if any(np.max(np.abs(X[k] - X[p])) <= atol for p in ref):
                continue
            ref.append(int(k))
        np.testing.assert_array_equal(distinct_rows(X, order, n_max, atol), ref)


def _grid_stage_reference(game, x0, Y, w, C, n_iter):
    """The grid stage before rows merged: every live row swept at every iteration."""
    from swarmocp.groundtruth._costate import mixture_objective, step_grid

    grid = step_grid(game)
    N = C.shape[0]
    best_v = np.full(N, -np.inf)
    best_x = np.zeros((N, x0.shape[0]))
    Z = np.full_like(best_x, np.nan)
    C = np.array(C, dtype=float)
    live = np.arange(N)
    for _ in range(max(n_iter, 1)):
        X = grid.sweep_final_states(C[live], x0)
        v, G = mixture_objective(game, X, Y, w)
        up = v > best_v[live]
        best_v[live[up]] = v[up]
        best_x[live[up]] = X[up]
        moved = ~(np.max(np.abs(X - Z[live]), axis=1) <= 1e-13)
        Z[live] = X
        C[live] = G
        live = live[moved]
        if not live.size:
            break
    return best_v, best_x


@pytest.mark.parametrize("graph", [so.Graph.ring(10), so.Graph.ring(20), so.Graph.grid(4, 4)])
def test_grid_stage_with_merged_rows_is_bit_identical(graph):
    """Rows whose states coincide follow one leader; each row's best value and state are
    those of the stage that sweeps every row (repeated starts force merges)."""
    from swarmocp.groundtruth._costate import _grid_stage

    game = so.SwarmGame(graph=graph)
    rng = np.random.default_rng(1)
    M = game.n_vertices
    for _ in range(3):
        x0 = rng.dirichlet(np.ones(M))
        Y = rng.dirichlet(np.ones(M), size=2)
        w = np.array([0.5, 0.5])
        C = np.r_[rng.normal(size=(20, M)), np.repeat(rng.normal(size=(3, M)), 4, axis=0)]
        got = _grid_stage(game, x0, Y, w, C, 30)
        ref = _grid_stage_reference(game, x0, Y, w, C, 30)
        np.testing.assert_array_equal(got[0], ref[0])
        np.testing.assert_array_equal(got[1], ref[1])
