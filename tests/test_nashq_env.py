"""The DQN environment is the swarmocp game: exact steps, mass, terminal payoffs."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nashq.env import SwarmEnv, control_vertices, observation
from swarmocp import get_case, propagate, sample_states


def test_actions_are_the_control_box_vertices_in_paper_order() -> None:
    game = get_case("two-region")
    np.testing.assert_array_equal(control_vertices(game), [[0, 0], [0, 1], [1, 0], [1, 1]])
    assert control_vertices(get_case("four-region")).shape == (16, 4)
    with pytest.raises(ValueError, match="at most 10 edges"):
        from swarmocp import Graph, SwarmGame
        control_vertices(SwarmGame(graph=Graph.ring(11)))


@settings(max_examples=15, deadline=None)
@given(case=st.sampled_from(["two-region", "four-region"]), seed=st.integers(0, 10_000),
       dt=st.sampled_from([0.1, 0.25, 0.7]))
def test_episode_conserves_mass_and_matches_propagate(case: str, seed: int, dt: float) -> None:
    game = get_case(case)
    env = SwarmEnv(game, dt=dt, n_envs=5)
    rng = np.random.default_rng(seed)
    env.reset(rng=rng)
    x1, x2 = env.x1.copy(), env.x2.copy()
    done = False
    while not done:
        a1, a2 = rng.integers(0, env.n_actions, size=(2, 5))
        obs, rewards, done = env.step(a1, a2)
        x1 = propagate(game, x1, env.actions[a1], env.h)
        x2 = propagate(game, x2, env.actions[a2], env.h)
        np.testing.assert_allclose(env.x1, x1, atol=1e-13)
        np.testing.assert_allclose(env.x2, x2, atol=1e-13)
        np.testing.assert_allclose(env.x1.sum(1), 1.0, atol=1e-12)
        np.testing.assert_allclose(env.x2.sum(1), 1.0, atol=1e-12)
        assert np.all(env.x1 >= 0) and np.all(env.x2 >= 0)
        if not done:
            np.testing.assert_array_equal(rewards, 0.0)
    assert env.k == env.n_steps and np.isclose(env.t, game.horizon)
    np.testing.assert_allclose(rewards, game.payoffs(env.x1, env.x2), rtol=0, atol=0)
    np.testing.assert_allclose(obs[:, -1], 0.0, atol=1e-12)


def test_two_region_constant_separation_reaches_closed_form() -> None:
    # Both players separate (x0 > y0): player 1 pulls into region 1, player 2 pushes out.
    game = get_case("two-region")
    x1, x2 = sample_states(2, 50, seed=3)
    x1, x2 = np.where((x1[:, :1] > x2[:, :1]), x1, x2), np.where(x1[:, :1] > x2[:, :1], x2, x1)
    env = SwarmEnv(game, dt=0.25, n_envs=50)
    env.reset(x1, x2)
    done = False
    while not done:
        _, rewards, done = env.step(np.full(50, 1), np.full(50, 2))  # u1=(0,1), u2=(1,0)
    d = 1 - np.exp(-game.horizon) * (1 - np.abs(x1[:, 0] - x2[:, 0]))
    np.testing.assert_allclose(rewards, np.stack([d * np.tanh(d)] * 2, axis=1), atol=1e-12)


def test_step_grid_matches_simulate_and_observation() -> None:
    env = SwarmEnv(get_case("two-region"), dt=0.3)
    assert env.n_steps == 9 and np.isclose(env.h, 2.5 / 9)
    obs = observation(env.game, np.array([0.2, 0.8]), np.array([0.5, 0.5]), 0.5)
    np.testing.assert_allclose(obs, [0.2, 0.8, 0.5, 0.5, 0.8])


def test_env_errors() -> None:
    game = get_case("two-region")
    with pytest.raises(ValueError, match="`dt`"):
        SwarmEnv(game, dt=0.0)
    with pytest.raises(ValueError, match="`n_envs`"):
        SwarmEnv(game, n_envs=0)
    env = SwarmEnv(game, n_envs=2)
    with pytest.raises(ValueError, match="shape"):
        env.reset(np.array([[0.5, 0.5]]), np.array([[0.5, 0.5]]))
    env.reset(rng=0)
    with pytest.raises(ValueError, match="`a1`"):
        env.step(np.array([4, 0]), np.array([0, 0]))
    with pytest.raises(ValueError, match="sum to 1"):
        env.reset(np.array([[0.5, 0.6]] * 2), np.array([[0.5, 0.5]] * 2))
