"""The two-region grid DP best response against feedback policies (docs/audit.md)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import two_region_value

import swarmocp as so
from swarmocp.audit import GridDPOptions, GridDPStatus, grid_best_response
from swarmocp.audit._dp import _Flow

#: A coarse simulator step keeps the tests fast; the DP solves whatever step it is given.
DT = 0.025


def _states(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    p, q = rng.uniform(size=n), rng.uniform(size=n)
    return np.stack([p, 1 - p], -1), np.stack([q, 1 - q], -1)


def _smooth(t: float, x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A feedback law with interior controls that depends on time and both states."""
    p, q = x1[..., :1], x2[..., :1]
    return (np.concatenate([q, 1 - p], -1),
            np.concatenate([1 - q * p, 0.5 + 0.5 * np.sin(3 * t + 4 * p)], -1))


def test_flow_is_the_exact_propagation(two_region, rng):
    x, _ = _states(rng, 200)
    u = rng.uniform(size=(200, 2))
    u[:20] = 0.0  # the zero-rate limit
    for h in (1e-3, 0.025, 2.5):
        ref = so.propagate(two_region, x, u, h)[:, 0]
        np.testing.assert_allclose(_Flow(two_region, h)(x[:, 0], u), ref, rtol=0, atol=1e-14)


def test_open_loop_equilibrium_opponent_gives_the_closed_form(two_region, rng):
    # Against the opponent's separating equilibrium schedule (docs/model.md, "Two-region
    # closed form") the best response is the equilibrium value d* tanh(alpha d*).
    x1, x2 = _states(rng, 30)
    x1, x2 = x1[x1[:, 0] > x2[:, 0]], x2[x1[:, 0] > x2[:, 0]]  # player 1 holds region 1
    times = np.linspace(0.0, two_region.horizon, 2)
    push_out = so.OpenLoopSchedule(times=times, u1=[[0.0, 1.0]], u2=[[1.0, 0.0]])
    exact = two_region_value(x1[:, 0], x2[:, 0])
    errors = []
    for G in (51, 101):
        r = grid_best_response(two_region, 1, push_out, options=GridDPOptions(n_grid=G, dt=DT))
        assert r.success and r.status == GridDPStatus.SUCCESS
        errors.append(np.abs(r.value(x1, x2) - exact).max())
        g = r.greedy(x1, x2)
        np.testing.assert_allclose(g.payoff, exact, rtol=0, atol=1e-12)
    assert errors[1] < 1e-3
    assert errors[1] < errors[0] / 1.5


@pytest.mark.parametrize("player", [1, 2])
def test_open_loop_opponent_matches_best_response(two_region, rng, player):
    x1, x2 = _states(rng, 6)
    K = 5
    sched = so.OpenLoopSchedule(times=np.linspace(0.0, two_region.horizon, K + 1),
                                u1=rng.uniform(size=(K, 2)), u2=rng.uniform(size=(K, 2)))
    r = grid_best_response(two_region, player, sched, options=GridDPOptions(n_grid=101, dt=DT))
    final = so.simulate(two_region, sched, x1, x2).final_state
    own, opp = (x1, final[1]) if player == 1 else (x2, final[0])
    br = np.array([so.best_response(two_region, player, own[s], opp[s]).payoff
                   for s in range(len(own))])
    np.testing.assert_allclose(r.greedy(x1, x2).payoff, br, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.value(x1, x2), br, rtol=0, atol=1e-3)


@pytest.mark.parametrize("player", [1, 2])
def test_feedback_opponent_converges_and_greedy_matches(two_region, rng, player):
    pol = so.FeedbackPolicy(_smooth)
    x1, x2 = _states(rng, 20)
    closed = so.simulate(two_region, pol, x1, x2, dt=DT).payoffs[:, player - 1]
    gaps, payoffs = [], []
    for G in (26, 51, 101):
        r = grid_best_response(two_region, player, pol, options=GridDPOptions(n_grid=G, dt=DT))
        g = r.greedy(x1, x2)
        gaps.append(np.abs(g.predicted - g.payoff).max())
        payoffs.append(g.payoff)
        # The greedy deviation is a real control: never worse than following the policy
        # minus the grid error, and re-simulated exactly (the schedule replays the payoff).
        assert np.all(g.payoff >= closed - gaps[-1])
        replay = so.simulate(two_region, g.schedules[0], x1[0], x2[0]).payoffs[player - 1]
        assert abs(replay - g.payoff[0]) < 1e-12
    assert gaps[2] < gaps[1] < gaps[0]
    assert gaps[2] < 2e-3
    # The greedy payoffs settle: successive refinements change them less (or not at all).
    assert np.abs(payoffs[2] - payoffs[1]).max() <= np.abs(payoffs[1] - payoffs[0]).max()


def test_value_grid_orientation(two_region):
    # value0[a, b] is at x1[0] = grid[a], x2[0] = grid[b] for both deviating players.
    times = np.linspace(0.0, two_region.horizon, 2)
    idle = so.OpenLoopSchedule(times=times, u1=[[0.0, 0.0]], u2=[[0.0, 0.0]])
    for player in (1, 2):
        r = grid_best_response(two_region, player, idle, options=GridDPOptions(n_grid=11, dt=0.5))
        x1 = np.array([[0.9, 0.1]])
        x2 = np.array([[0.2, 0.8]])
        assert r.value(x1, x2)[0] == pytest.approx(r.value0[9, 2], abs=1e-12)
        assert r.history is not None and r.history.shape == (r.n_steps + 1, 11, 11)


def test_nonfinite_controls_are_a_status(two_region):
    pol = so.FeedbackPolicy(lambda t, x1, x2: (np.full(x1.shape, np.nan),
                                               np.full(x1.shape, np.nan)))
    r = grid_best_response(two_region, 1, pol, options=GridDPOptions(n_grid=11, dt=0.5))
    assert not r.success and r.status == GridDPStatus.NONFINITE_CONTROL
    assert np.isnan(r.value0).all()


def test_bad_input(two_region, four_region):
    pol = so.FeedbackPolicy(_smooth)
    with pytest.raises(ValueError, match="two-region game; got 4"):
        grid_best_response(four_region, 1, pol)
    with pytest.raises(ValueError, match="`player` must be 1 or 2; got 3"):
        grid_best_response(two_region, 3, pol)
    with pytest.raises(ValueError, match="control"):
        grid_best_response(two_region, 1, object())
    with pytest.raises(ValueError, match="`n_grid` must be an integer >= 3; got 2"):
        GridDPOptions(n_grid=2)
    with pytest.raises(ValueError, match="`n_levels`"):
        GridDPOptions(n_levels=1)
    with pytest.raises(ValueError, match="`dt`"):
        GridDPOptions(dt=0.0)
    with pytest.raises(ValueError, match="`dt` must be in"):
        grid_best_response(two_region, 1, pol, options=GridDPOptions(dt=3.0))
    r = grid_best_response(two_region, 1, pol,
                           options=GridDPOptions(n_grid=5, dt=0.5, store_history=False))
    with pytest.raises(ValueError, match="store_history"):
        r.greedy([0.5, 0.5], [0.5, 0.5])
