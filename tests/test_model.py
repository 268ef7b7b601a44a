"""Dynamics, switching functions and payoffs: invariants, closed forms, AD vs finite differences."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import swarmocp as so
from tests.conftest import two_region_value


@st.composite
def games_states_controls(draw):
    m = draw(st.integers(2, 6))
    pairs = [(s, t) for s in range(m) for t in range(m) if s != t]
    idx = draw(st.lists(st.integers(0, len(pairs) - 1), min_size=1, max_size=len(pairs),
                        unique=True))
    edges = [pairs[i] for i in idx]
    e = len(edges)
    lo = np.array(draw(st.lists(st.floats(0, 2), min_size=e, max_size=e)))
    span = np.array(draw(st.lists(st.floats(0, 3), min_size=e, max_size=e)))
    graph = so.Graph.from_edges(m, edges, u_min=lo.tolist(), u_max=(lo + span).tolist())
    game = so.SwarmGame(graph=graph, alpha=draw(st.floats(0.1, 30)))
    w = np.array(draw(st.lists(st.floats(0, 1), min_size=m, max_size=m))) + 1e-3
    zero = draw(st.lists(st.booleans(), min_size=m, max_size=m))
    w[np.array(zero)] = 0.0
    if w.sum() == 0:
        w[0] = 1.0
    frac = np.array(draw(st.lists(st.floats(0, 1), min_size=e, max_size=e)))
    u = lo + frac * span
    h = draw(st.floats(1e-3, 5.0))
    return game, w / w.sum(), u, h


@settings(max_examples=150, deadline=None)
@given(games_states_controls())
def test_dynamics_conserve_mass_and_positivity(case):
    game, x, u, h = case
    f = game.dynamics(x, u)
    assert abs(f.sum()) < 1e-12
    # Positivity: an empty region can only gain mass.
    assert np.all(f[x == 0] >= -1e-15)
    x_next = so.propagate(game, x, u, h)
    assert abs(x_next.sum() - 1.0) < 1e-10
    assert np.all(x_next >= 0)
    # The CasADi function is the same expression.
    fc = np.asarray(so.symbolic(game).dynamics(x, u)).ravel()
    np.testing.assert_allclose(fc, f, atol=1e-14)


@settings(max_examples=60, deadline=None)
@given(games_states_controls())
def test_hamiltonian_costates_and_switching_agree(case):
    game, x, u, _ = case
    sym = so.symbolic(game)
    lam = np.linspace(-1, 2, game.n_vertices) ** 2
    H = float(sym.hamiltonian(x, lam, u))
    assert np.isclose(H, lam @ game.dynamics(x, u), atol=1e-12)
    sigma = np.asarray(sym.switching(x, lam)).ravel()
    assert np.isclose(H, u @ sigma, atol=1e-12)
    # Costate rhs is -dH/dx, checked by central differences.
    fd = np.array([(float(sym.hamiltonian(x + 1e-6 * ei, lam, u))
                    - float(sym.hamiltonian(x - 1e-6 * ei, lam, u))) / 2e-6
                   for ei in np.eye(game.n_vertices)])
    np.testing.assert_allclose(np.asarray(sym.costate_rhs(lam, u)).ravel(), -fd, atol=1e-7)
    # Bang-bang law maximizes H over the box's vertices.
    ub = np.asarray(sym.bang_bang(x, lam)).ravel()
    assert u @ sigma <= ub @ sigma + 1e-12
    lo, hi = game.graph.u_min_array, game.graph.u_max_array
    assert np.all((np.isclose(ub, lo)) | (np.isclose(ub, hi)))


def test_two_region_payoff_is_d_tanh_alpha_d(rng):
    for alpha in (1.0, 0.5, 20.0):
        game = so.get_case("two-region", alpha=alpha)
        x = rng.random(50)
        y = rng.random(50)
        g = game.payoffs(np.stack([x, 1 - x], 1), np.stack([y, 1 - y], 1))
        d = x - y
        np.testing.assert_allclose(g[:, 0], d * np.tanh(alpha * d), atol=1e-14)
        np.testing.assert_allclose(g[:, 1], d * np.tanh(alpha * d), atol=1e-14)


def test_payoff_gradients_match_finite_differences_and_closed_form(rng):
    for name, alpha in (("two-region", 1.0), ("four-region", 1.0), ("ten-region", 20.0)):
        game = so.get_case(name, alpha=alpha)
        sym = so.symbolic(game)
        m = game.n_vertices
        x1, x2 = so.sample_states(m, 3, seed=7)
        for a, b in zip(x1, x2, strict=True):
            d1, d2 = (np.asarray(v).ravel() for v in sym.payoff_gradients(a, b))
            h = 1e-6
            g = sym.payoffs
            fd1 = np.array([(float(g(a + h * e, b)[0]) - float(g(a - h * e, b)[0])) / (2 * h)
                            for e in np.eye(m)])
            fd2 = np.array([(float(g(a, b + h * e)[1]) - float(g(a, b - h * e)[1])) / (2 * h)
                            for e in np.eye(m)])
            np.testing.assert_allclose(d1, fd1, atol=1e-7)
            np.testing.assert_allclose(d2, fd2, atol=1e-7)
            # The paper's closed form: softmax_j(a w) [1 + a (w_j - S_a(w))], w = x1 - x2.
            w = a - b
            p = np.exp(alpha * w) / np.exp(alpha * w).sum()
            s = (w * p).sum()
            np.testing.assert_allclose(d1, p * (1 + alpha * (w - s)), atol=1e-12)
            lam1, lam2 = (np.asarray(v).ravel() for v in sym.terminal_costates(a, b))
            np.testing.assert_allclose(lam1, d1, atol=1e-12)
            np.testing.assert_allclose(lam2, d2, atol=1e-12)


def test_two_region_paper_mean_value():
    # docs/model.md, "Two-region closed form": the mean of d* tanh(d*) over
    # x0, y0 ~ U(0, 1) at T = 2.5 is 0.697.
    g = np.linspace(0, 1, 801)
    x, y = np.meshgrid(g, g)
    assert abs(two_region_value(x, y).mean() - 0.697) < 1e-3


def test_boltzmann_is_stable_for_large_alpha():
    game = so.get_case("four-region", alpha=1e4)
    w = np.array([[0.3, -0.1, 0.0, -0.2]])
    alg = game.algebra
    assert np.isclose(alg.boltzmann(w)[0, 0], 0.3)
    assert np.all(np.isfinite(alg.boltzmann_grad(w)))


def test_boltzmann_and_grad_matches_the_value_and_central_differences():
    alg = so.get_case("four-region", alpha=3.0).algebra
    w = np.random.default_rng(5).uniform(-1, 1, (7, 4))
    s, ds = alg.boltzmann_and_grad(w)
    assert np.allclose(s, alg.boltzmann(w), atol=1e-14)
    h = 1e-6
    fd = np.stack([(alg.boltzmann(w + h * np.eye(4)[j]) - alg.boltzmann(w - h * np.eye(4)[j]))
                   [:, 0] / (2 * h) for j in range(4)], -1)
    assert np.allclose(ds, fd, atol=1e-8)
    assert np.allclose(alg.boltzmann_grad(w), ds)


def test_casadi_ops_and_numpy_ops_give_the_same_smoothed_law(four_region):
    x = np.array([0.1, 0.2, 0.3, 0.4])
    lam = np.array([0.5, -0.2, 0.1, 0.0])
    sym = so.symbolic(four_region)
    alg = four_region.algebra
    sigma = alg.switching(x, lam)
    for k in (1.0, 10.0, 1e3):
        np.testing.assert_allclose(np.asarray(sym.smoothed_control(x, lam, k)).ravel(),
                                   alg.smoothed(sigma, k).ravel(), atol=1e-14)


def test_pmp_rhs_jacobian_matches_finite_differences(four_region):
    sym = so.symbolic(four_region)
    rng = np.random.default_rng(3)
    y = np.concatenate([rng.dirichlet(np.ones(4)), rng.dirichlet(np.ones(4)),
                        rng.normal(size=8)])
    k = 5.0
    J = np.asarray(sym.pmp_rhs_jac(y, k))
    h = 1e-6
    fd = np.stack([(np.asarray(sym.pmp_rhs(y + h * e, k)) - np.asarray(sym.pmp_rhs(y - h * e, k)))
                   .ravel() / (2 * h) for e in np.eye(16)], axis=1)
    np.testing.assert_allclose(J, fd, atol=1e-6)
    # The smoothed rhs is the joint rhs at the smoothed controls.
    M = 4
    u1 = np.asarray(sym.smoothed_control(y[:M], y[2 * M:3 * M], k)).ravel()
    u2 = np.asarray(sym.smoothed_control(y[M:2 * M], y[3 * M:], k)).ravel()
    np.testing.assert_allclose(np.asarray(sym.pmp_rhs(y, k)), np.asarray(sym.joint_rhs(y, u1, u2)),
                               atol=1e-14)


def test_numpy_laws_keep_unbatched_and_batched_shapes(four_region):
    alg = four_region.algebra
    x = np.array([0.1, 0.2, 0.3, 0.4])
    lam = np.array([0.3, -0.1, 0.2, 0.0])
    sigma = alg.switching(x, lam)
    assert sigma.shape == (4,)
    assert alg.bang_bang(sigma).shape == (4,)
    assert alg.smoothed(sigma, 10.0).shape == (4,)
    X = np.tile(x, (3, 1))
    assert alg.bang_bang(alg.switching(X, np.tile(lam, (3, 1)))).shape == (3, 4)
