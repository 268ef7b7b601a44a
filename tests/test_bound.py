"""The proved best-response bound (swarmocp/groundtruth/_bound.py, docs/certificates.md)."""

from __future__ import annotations

import numpy as np
import pytest

import swarmocp as so
from swarmocp.groundtruth._bound import (
    _certify_control,
    best_response_bound,
    boltzmann_quadratic_form,
    convexity_certified,
    verified_support,
)
from swarmocp.groundtruth._sweep import extremal_control, final_state


def _boltzmann(alpha: float, w: np.ndarray) -> float:
    p = np.exp(alpha * (w - w.max()))
    p /= p.sum()
    return float(p @ w)


def _fd_hessian(alpha: float, w: np.ndarray, h: float = 1e-4) -> np.ndarray:
    M = w.size
    H = np.empty((M, M))
    E = np.eye(M) * h
    for i in range(M):
        for j in range(M):
            H[i, j] = (_boltzmann(alpha, w + E[i] + E[j]) - _boltzmann(alpha, w + E[i] - E[j])
                       - _boltzmann(alpha, w - E[i] + E[j])
                       + _boltzmann(alpha, w - E[i] - E[j])) / (4 * h * h)
    return H


def _tangent_basis(M: int) -> np.ndarray:
    return np.linalg.svd(np.eye(M) - 1.0 / M)[0][:, : M - 1]


@pytest.mark.parametrize("alpha", [0.5, 1.0, 5.0])
def test_quadratic_form_identity_matches_finite_differences(alpha):
    rng = np.random.default_rng(1)
    M = 4
    for _ in range(20):
        w = rng.dirichlet(np.ones(M)) - rng.dirichlet(np.ones(M))
        H = _fd_hessian(alpha, w)
        for v in rng.normal(size=(3, M)):
            v -= v.mean()
            exact = float(boltzmann_quadratic_form(alpha, w, v))
            assert abs(v @ H @ v - exact) <= 1e-5 * (1.0 + alpha**2) * (v @ v)


def test_tangent_curvature_sign_by_temperature():
    rng = np.random.default_rng(2)
    M = 4
    V = _tangent_basis(M)
    # random points plus the extreme pairs x = e_i, y = e_j (range of w = 2)
    X = np.vstack([rng.dirichlet(np.full(M, 0.3), size=300), np.eye(M)[[0, 0, 1]]])
    Y = np.vstack([rng.dirichlet(np.full(M, 0.3), size=300), np.eye(M)[[1, 2, 3]]])
    W = (X - Y)[:, None, None, :]  # (N, 1, 1, M)
    plus = (V.T[:, None, :] + V.T[None, :, :])[None]  # (1, M-1, M-1, M)
    minus = (V.T[:, None, :] - V.T[None, :, :])[None]
    smallest = {}
    for alpha in (0.5, 1.0, 5.0, 20.0):
        # the tangent Hessians from the identity (polarization), (N, M-1, M-1)
        Q = 0.25 * (boltzmann_quadratic_form(alpha, W, plus)
                    - boltzmann_quadratic_form(alpha, W, minus))
        smallest[alpha] = float(np.linalg.eigvalsh(Q)[:, 0].min())
    assert smallest[0.5] >= -1e-12 and smallest[1.0] >= -1e-12
    assert smallest[5.0] < -0.1 and smallest[20.0] < -1.0
    ok, worst = convexity_certified(5.0, np.eye(M), np.full((1, M), 0.25))
    assert not ok and worst == pytest.approx(5.0)
    assert convexity_certified(5.0, np.full((2, M), 0.25) + [[0.02, -0.02, 0, 0]] * 2,
                               np.full((1, M), 0.25))[0]


@pytest.mark.parametrize("alpha", [1.0, 0.5])
def test_two_region_bound_is_the_closed_form(alpha):
    game = so.get_case("two-region", alpha=alpha)
    T = game.horizon
    for x0, y0 in [(0.7, 0.2), (0.4, 0.45), (0.9, 0.1)]:
        d = 1 - np.exp(-T) * (1 - abs(x0 - y0))
        closed = d * np.tanh(alpha * d)
        yT = y0 * np.exp(-T) if x0 >= y0 else 1 - (1 - y0) * np.exp(-T)
        r = best_response_bound(game, np.array([x0, 1 - x0]), np.array([yT, 1 - yT]),
                                lower=float(closed))
        assert r.proved, r.reason
        assert r.upper >= closed - 1e-12
        assert abs(r.upper - closed) <= 1e-6
        assert abs(r.lower - closed) <= 1e-9
        assert r.n_vertices == 2


def test_four_region_bound_is_above_every_best_response():
    game = so.get_case("four-region", alpha=1.0)
    x1, x2 = so.sample_states(4, 3, seed=3)
    zero = np.zeros((1, game.n_edges))
    for i in range(3):
        # a deliberately bad opponent candidate: the opponent never moves
        for y in (x2[i], so.simulate(game, so.OpenLoopSchedule(times=[0.0, game.horizon],
                                                              u1=zero, u2=zero),
                                     x1[i], x2[i]).final_state[1]):
            br = so.best_response(game, 1, x1[i], y)
            bad = float(game.payoffs(x1[i], y)[0])  # payoff of standing still
            r = best_response_bound(game, x1[i], y, lower=bad)
            assert r.convex
            assert r.upper >= br.payoff - 1e-12
            assert r.lower > bad + 1e-5 and not r.proved  # the bad candidate is beaten
            assert "beats" in r.reason


def test_four_region_bound_converges_on_an_equilibrium():
    game = so.get_case("four-region", alpha=1.0)
    x1, x2 = so.sample_states(4, 1, seed=0)
    res = so.solve_open_loop(game, x1[0], x2[0])
    br = so.best_response(game, 1, x1[0], res.x2[-1])
    r = best_response_bound(game, x1[0], res.x2[-1], lower=float(res.payoffs[0]),
                            candidate_state=br.final_state)
    assert r.proved, r.reason
    assert br.payoff - 1e-12 <= r.upper <= br.payoff + 1e-5
    assert r.gap <= 1e-5
    assert r.lower <= br.payoff + 1e-9  # every cut point is reachable
    # random admissible controls never beat the bound
    rng = np.random.default_rng(5)
    times = np.linspace(0.0, game.horizon, 9)
    for _ in range(100):
        u = rng.uniform(size=(8, game.n_edges)) ** rng.choice([0.2, 1.0, 5.0])
        xT = final_state(game, times, u, x1[0])
        assert float(game.payoffs(xT, res.x2[-1])[0]) <= r.upper
    # without a reference the bound brackets the best response by itself
    r2 = best_response_bound(game, x1[0], res.x2[-1])
    assert r2.proved and r2.upper - r2.lower <= 1e-5
    assert r2.upper >= br.payoff - 1e-12


def test_mixture_bound_is_above_the_best_response():
    game = so.get_case("four-region", alpha=0.5)
    x1, x2 = so.sample_states(4, 3, seed=4)
    Y, w = x2, np.array([0.5, 0.3, 0.2])
    br = so.best_response(game, 1, x1[0], Y, weights=w)
    r = best_response_bound(game, x1[0], Y, weights=w)
    assert r.convex and r.upper >= br.payoff - 1e-12
    assert r.upper - max(r.lower, br.payoff) <= 1e-4


def test_support_verification_catches_a_wrong_control():
    game = so.get_case("four-region", alpha=1.0)
    x0 = np.array([0.1, 0.2, 0.3, 0.4])
    c = np.array([0.2, -0.7, 1.0, -0.5])
    sv = verified_support(game, c, x0)
    assert sv.margin <= 1e-12
    assert sv.value <= sv.upper <= sv.value + 1e-10
    # a control with one arc flipped is not optimal: its own costate bound still holds
    times, u = extremal_control(game, c)
    wrong = u.copy()
    wrong[0] = game.graph.u_max_array - wrong[0]
    bad = _certify_control(game, c, x0, times, wrong)
    assert bad.value < sv.value - 1e-6
    assert bad.margin > 1e-6
    assert bad.upper >= sv.value - 1e-12


def test_high_temperature_is_not_proved():
    game = so.get_case("four-region", alpha=5.0)
    x1, x2 = so.sample_states(4, 1, seed=0)
    r = best_response_bound(game, x1[0], x2[0], max_cuts=40)
    assert not r.proved and not r.convex
    assert r.upper == np.inf
    assert "not proved convex" in r.reason


def test_high_temperature_short_horizon_is_proved_by_the_vertex_range_test():
    # a small reachable set: alpha * range(x - y) <= 2 on the whole outer polytope
    game = so.get_case("four-region", alpha=2.0).replace(horizon=0.3)
    x1, x2 = so.sample_states(4, 10, seed=1)
    res = so.solve_open_loop(game, x1[1], x2[1])
    br = so.best_response(game, 1, x1[1], res.x2[-1])
    r = best_response_bound(game, x1[1], res.x2[-1], lower=float(res.payoffs[0]))
    assert r.convex and r.proved, r.reason
    assert br.payoff - 1e-12 <= r.upper <= br.payoff + 1e-5
    # against an opponent concentrated on one region, alpha * range(x - y) > 2: refused
    r0 = best_response_bound(game, x1[0], np.eye(4)[0])
    assert not r0.convex and not r0.proved and r0.upper == np.inf


@pytest.mark.parametrize("u_max", [0.0, [1.0, 0.0, 0.0, 0.0]])
def test_a_single_reachable_point_is_bounded(u_max):
    # nothing can move (no mass at the only active edge's source): R = {x0}, a degenerate
    # polytope that the bound relaxes until Qhull can enumerate it
    game = so.SwarmGame(graph=so.Graph.ring(4, u_max=u_max), alpha=1.0)
    x0, y = np.array([0.0, 0.3, 0.3, 0.4]), np.full(4, 0.25)
    stay = float(game.payoffs(x0, y)[0])
    r = best_response_bound(game, x0, y)
    assert r.proved, r.reason
    assert stay <= r.upper <= stay + 1e-6
    assert r.lower == pytest.approx(stay, abs=1e-12)


def test_bad_input():
    game = so.get_case("four-region", alpha=1.0)
    x = np.full(4, 0.25)
    with pytest.raises(ValueError, match="x_own_0"):
        best_response_bound(game, np.ones(3) / 3, x)
    with pytest.raises(ValueError, match="opponent_final_state"):
        best_response_bound(game, x, [0.5, 0.6, -0.1, 0.0])
    with pytest.raises(ValueError, match="weights"):
        best_response_bound(game, x, np.vstack([x, x]), weights=[0.9, 0.9])
    with pytest.raises(ValueError, match="tol"):
        best_response_bound(game, x, x, tol=0.0)
    with pytest.raises(ValueError, match="max_cuts"):
        best_response_bound(game, x, x, max_cuts=0)
    with pytest.raises(ValueError, match="lower"):
        best_response_bound(game, x, x, lower=float("nan"))
    with pytest.raises(ValueError, match="direction"):
        best_response_bound(game, x, x, direction="steepest")
    with pytest.raises(ValueError, match="game"):
        best_response_bound("four-region", x, x)


def test_the_time_budget_is_cpu_time_not_wall_time(monkeypatch):
    """A process stopped or starved between cuts keeps its budget: wall time that passes
    without CPU time does not end the bound (it did in an audit run under SIGSTOP), and
    a budget of CPU time does."""
    import itertools

    import swarmocp.groundtruth._bound as bound_mod

    game = so.get_case("four-region")
    x1, x2 = so.sample_states(4, 1, seed=3)
    r = so.solve_open_loop(game, x1[0], x2[0])
    y = r.x2[-1]
    ref = best_response_bound(game, x1[0], y, lower=float(r.payoffs[0]))
    assert ref.proved
    hours = itertools.count(0.0, 3600.0)  # an hour of wall time between any two readings
    monkeypatch.setattr(bound_mod.time, "perf_counter", lambda: next(hours))
    stopped = best_response_bound(game, x1[0], y, lower=float(r.payoffs[0]), max_seconds=1.0)
    assert stopped.proved and stopped.upper == ref.upper
    monkeypatch.undo()
    cpu = itertools.count(0.0, 3600.0)
    monkeypatch.setattr(bound_mod.time, "process_time", lambda: next(cpu))
    starved = best_response_bound(game, x1[0], y, lower=float(r.payoffs[0]), tol=1e-14,
                                  max_seconds=1.0)
    assert "CPU time" in starved.reason
