"""Exact simulation of schedules, convergence order of feedback rollouts, batching."""

from __future__ import annotations

import numpy as np
import pytest

import swarmocp as so


def _rk4_reference(game, sched, x1, x2, n_sub=4000):
    """Classical RK4 with many substeps per schedule interval (the reference)."""
    f = game.algebra.dynamics
    a, b = x1.copy(), x2.copy()
    for k in range(sched.n_intervals):
        h = (sched.times[k + 1] - sched.times[k]) / n_sub
        for ua, state in ((sched.u1[k], "a"), (sched.u2[k], "b")):
            x = a if state == "a" else b
            for _ in range(n_sub):
                k1 = f(x, ua)
                k2 = f(x + h / 2 * k1, ua)
                k3 = f(x + h / 2 * k2, ua)
                k4 = f(x + h * k3, ua)
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if state == "a":
                a = x
            else:
                b = x
    return a, b


def _random_schedule(game, rng, k=5):
    times = np.concatenate([[0.0], np.sort(rng.uniform(0, game.horizon, k - 1)), [game.horizon]])
    lo, hi = game.graph.u_min_array, game.graph.u_max_array
    u1 = lo + rng.random((k, game.n_edges)) * (hi - lo)
    u2 = np.where(rng.random((k, game.n_edges)) > 0.5, hi, lo)
    return so.OpenLoopSchedule(times=times, u1=u1, u2=u2)


@pytest.mark.parametrize("case", ["two-region", "four-region", "ten-region"])
def test_exact_schedule_matches_fine_rk4(case, rng):
    game = so.get_case(case)
    sched = _random_schedule(game, rng)
    x1, x2 = (v[0] for v in so.sample_states(game.n_vertices, 1, seed=1))
    tr = so.simulate(game, sched, x1, x2)
    ref1, ref2 = _rk4_reference(game, sched, x1, x2)
    np.testing.assert_allclose(tr.x1[-1], ref1, atol=1e-10)
    np.testing.assert_allclose(tr.x2[-1], ref2, atol=1e-10)
    np.testing.assert_allclose(tr.payoffs, game.payoffs(ref1, ref2), atol=1e-10)
    assert tr.method == "exact"
    np.testing.assert_allclose(tr.x1.sum(-1), 1.0, atol=1e-12)


def test_substeps_do_not_change_the_exact_result(four_region, rng):
    sched = _random_schedule(four_region, rng)
    x1, x2 = (v[0] for v in so.sample_states(4, 1, seed=2))
    a = so.simulate(four_region, sched, x1, x2)
    b = so.simulate(four_region, sched, x1, x2, substeps=7)
    assert b.times.size == 7 * sched.n_intervals + 1
    np.testing.assert_allclose(a.payoffs, b.payoffs, atol=1e-13)


def _smooth_feedback(game):
    lo, hi = game.graph.u_min_array, game.graph.u_max_array

    def fn(t, x1, x2):
        s = x1 @ game.graph.source_matrix.T
        r = x2 @ game.graph.source_matrix.T
        u1 = lo + (hi - lo) * 0.5 * (1 + np.tanh(3 * (s - r) + np.sin(2 * t)))
        u2 = lo + (hi - lo) * 0.5 * (1 + np.tanh(3 * (r - s) - t))
        return u1, u2

    return so.FeedbackPolicy(fn)


@pytest.mark.parametrize(("method", "order"), [("rk4", 4.0), ("zoh", 1.0)])
def test_feedback_rollouts_converge_at_expected_order(method, order, four_region):
    pol = _smooth_feedback(four_region)
    x1, x2 = (v[0] for v in so.sample_states(4, 1, seed=3))
    ref = so.simulate(four_region, pol, x1, x2, dt=2.5 / 2048, method="rk4").x1[-1]
    errs = []
    dts = [2.5 / 20, 2.5 / 40, 2.5 / 80]
    for dt in dts:
        errs.append(np.abs(so.simulate(four_region, pol, x1, x2, dt=dt, method=method).x1[-1]
                           - ref).max())
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(rates - order) < 0.3), (errs, rates)


def test_batched_rollouts_equal_single_rollouts(four_region, rng):
    x1, x2 = so.sample_states(4, 6, seed=4)
    sched = _random_schedule(four_region, rng)
    batch = so.simulate(four_region, sched, x1, x2)
    assert batch.x1.shape == (6, sched.n_intervals + 1, 4)
    pol = _smooth_feedback(four_region)
    fb = so.simulate(four_region, pol, x1, x2, dt=0.05)
    for i in range(6):
        np.testing.assert_allclose(batch[i].payoffs,
                                   so.simulate(four_region, sched, x1[i], x2[i]).payoffs,
                                   atol=1e-14)
        np.testing.assert_allclose(fb[i].x1, so.simulate(four_region, pol, x1[i], x2[i],
                                                         dt=0.05).x1, atol=1e-14)


def test_realized_schedule_resimulates_feedback_exactly(four_region):
    pol = _smooth_feedback(four_region)
    x1, x2 = (v[0] for v in so.sample_states(4, 1, seed=5))
    tr = so.simulate(four_region, pol, x1, x2, dt=0.05, method="zoh")
    again = so.simulate(four_region, tr.schedule(), x1, x2)
    np.testing.assert_allclose(again.x1, tr.x1, atol=1e-13)
    np.testing.assert_allclose(again.payoffs, tr.payoffs, atol=1e-13)


def test_open_loop_schedule_control_lookup(two_region):
    sched = so.OpenLoopSchedule(times=[0, 1, 2.5], u1=[[0, 1], [1, 0]], u2=[[1, 1], [0, 0]])
    u1, _ = sched.control(0.5, np.array([0.5, 0.5]), None)
    np.testing.assert_array_equal(u1, [0, 1])
    u1, _ = sched.control(1.0, np.zeros((3, 2)), None)
    assert u1.shape == (3, 2)
    np.testing.assert_array_equal(u1[0], [1, 0])
    np.testing.assert_array_equal(sched.control(2.5, np.zeros(2), None)[1], [0, 0])


def test_costates_are_payoff_sensitivities(four_region, rng):
    """lam_i(0) = dJ_i/dx_i(0) for the fixed schedule (up to a constant vector)."""
    sched = _random_schedule(four_region, rng)
    x1, x2 = (v[0] for v in so.sample_states(4, 1, seed=6))
    tr = so.simulate(four_region, sched, x1, x2, substeps=3)
    lam1, lam2 = so.costates(four_region, tr)
    np.testing.assert_allclose(np.einsum("km,km->k", lam1, tr.x1), lam1[-1] @ tr.x1[-1],
                               atol=1e-13)

    def final(x, u_rows):
        for k in range(sched.n_intervals):
            x = so.propagate(four_region, x, u_rows[k], sched.times[k + 1] - sched.times[k])
        return x

    h = 1e-6
    for lam, x0, u_own, other_final, player in ((lam1, x1, sched.u1, tr.x2[-1], 0),
                                                 (lam2, x2, sched.u2, tr.x1[-1], 1)):
        fd = []
        for e in np.eye(4):
            gp = four_region.payoffs(*((final(x0 + h * e, u_own), other_final)[::1 - 2 * player]))
            gm = four_region.payoffs(*((final(x0 - h * e, u_own), other_final)[::1 - 2 * player]))
            fd.append((gp[player] - gm[player]) / (2 * h))
        fd = np.array(fd)
        np.testing.assert_allclose(fd - fd.mean(), lam[0] - lam[0].mean(), atol=1e-7)


def test_compiled_chains_equal_the_numpy_step_loops():
    """simulate's and costates' compiled chains (swarmocp/_compiled/flows.py) against the
    numpy loops they replaced, on a batch of states."""
    from scipy.linalg import expm as scipy_expm

    from swarmocp import OpenLoopSchedule, costates, get_case, sample_states, simulate

    game = get_case("four-region")
    g = game.graph
    rng = np.random.default_rng(3)
    times = np.r_[0.0, np.sort(rng.uniform(0, game.horizon, 6)), game.horizon]
    u1 = rng.uniform(size=(7, game.n_edges)) * g.u_max_array
    u2 = rng.uniform(size=(7, game.n_edges)) * g.u_max_array
    x1, x2 = sample_states(4, 3, seed=8)
    traj = simulate(game, OpenLoopSchedule(times=times, u1=u1, u2=u2), x1, x2)
    h = np.diff(times)
    for X, u, x0 in ((traj.x1, u1, x1), (traj.x2, u2, x2)):
        ref = [x0]
        for k in range(h.size):
            ref.append(np.clip(ref[-1] @ scipy_expm(h[k] * g.generator(u[k])).T, 0.0, None))
        np.testing.assert_allclose(X, np.stack(ref, axis=-2), rtol=0, atol=1e-14)
    lam1, lam2 = costates(game, traj)
    l1T, l2T = game.algebra.own_payoff_gradients(traj.x1[:, -1], traj.x2[:, -1])
    for lam, u, lT in ((lam1, u1, l1T), (lam2, u2, l2T)):
        ref = [lT]
        for k in range(h.size - 1, -1, -1):
            ref.append(ref[-1] @ scipy_expm(h[k] * g.generator(u[k])))
        np.testing.assert_allclose(lam, np.stack(ref[::-1], axis=-2), rtol=0, atol=1e-14)
