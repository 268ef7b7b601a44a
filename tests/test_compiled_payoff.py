"""The compiled mixture payoff (swarmocp/_compiled/payoff.py) against the game's algebra.

The algebra's numpy ``boltzmann_and_grad`` (swarmocp/algebra.py, the formula shared with
CasADi and torch) is the reference; finite differences check the gradient independently.
"""

from __future__ import annotations

import numpy as np
import pytest

import swarmocp as so
from swarmocp.groundtruth._costate import mixture_objective


@pytest.mark.parametrize("alpha", [0.5, 1.0, 20.0, 200.0])
@pytest.mark.parametrize("M", [2, 4, 10, 25])
def test_mixture_equals_the_algebra(alpha, M):
    game = so.SwarmGame(graph=so.Graph.ring(M), alpha=alpha)
    rng = np.random.default_rng(M + int(alpha))
    X = rng.dirichlet(np.ones(M), size=7)
    Y = rng.dirichlet(np.ones(M), size=3)
    w = rng.dirichlet(np.ones(3))
    v, G = mixture_objective(game, X, Y, w)
    S, dS = game.algebra.boltzmann_and_grad(X[:, None, :] - Y[None, :, :])
    np.testing.assert_allclose(v, S[..., 0] @ w, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(G, np.einsum("j,njm->nm", w, dS), rtol=1e-13, atol=1e-14)


def test_mixture_gradient_by_finite_differences():
    game = so.SwarmGame(graph=so.Graph.ring(5), alpha=3.0)
    rng = np.random.default_rng(2)
    x = rng.dirichlet(np.ones(5))
    Y = rng.dirichlet(np.ones(5), size=2)
    w = np.array([0.3, 0.7])
    _, G = mixture_objective(game, x[None, :], Y, w)
    h = 1e-6
    fd = [(mixture_objective(game, (x + h * e)[None, :], Y, w)[0][0]
           - mixture_objective(game, (x - h * e)[None, :], Y, w)[0][0]) / (2 * h)
          for e in np.eye(5)]
    np.testing.assert_allclose(G[0], fd, rtol=0, atol=1e-8)


def test_large_differences_do_not_overflow():
    game = so.SwarmGame(graph=so.Graph.ring(3), alpha=1e4)
    v, G = mixture_objective(game, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 1.0]]),
                             np.ones(1))
    assert np.all(np.isfinite(v)) and np.all(np.isfinite(G))
    assert abs(v[0] - 1.0) <= 1e-12
