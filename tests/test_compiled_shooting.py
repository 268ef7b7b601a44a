"""The compiled PMP shooting loop (swarmocp/_compiled/shooting.py) against the Python loop
it replaced, kept here as it was (its gradients from the game's numpy algebra)."""

from __future__ import annotations

import numpy as np
import pytest

import swarmocp as so
from swarmocp.groundtruth._shooting import initial_guess, shoot
from swarmocp.groundtruth._strategy import Strategy
from swarmocp.groundtruth._sweep import extremal_control


def _shoot_reference(game, x1_0, x2_0, s1, s2, max_iter=40, atol=1e-12, anderson=4):
    def grads(y1, y2):
        a, b = game.algebra.own_payoff_gradients(y1, y2)
        return np.asarray(a, float), np.asarray(b, float)

    y1, y2 = s1.final.copy(), s2.final.copy()
    M = y1.size
    best, stall, beta, res = np.inf, 0, 1.0, np.inf
    accelerate = anderson > 0
    hist_y, hist_g = [], []
    for it in range(1, max_iter + 1):
        c1, _ = grads(y1, y2)
        n1 = Strategy.of(game, x1_0, *extremal_control(game, c1))
        y1_new = n1.final if accelerate else y1 + beta * (n1.final - y1)
        _, c2 = grads(y1_new, y2)
        n2 = Strategy.of(game, x2_0, *extremal_control(game, c2))
        res = float(max(np.max(np.abs(n1.final - y1)), np.max(np.abs(n2.final - y2))))
        s1, s2 = n1, n2
        if res <= atol:
            return s1, s2, True, it, res
        if res < 0.5 * best:
            best, stall = res, 0
        else:
            stall += 1
            if stall >= 3:
                if accelerate:
                    accelerate, hist_y, hist_g = False, [], []
                else:
                    beta = max(beta * 0.5, 0.05)
                stall, best = 0, res
        if accelerate:
            hist_y.append(np.concatenate([y1, y2]))
            hist_g.append(np.concatenate([n1.final, n2.final]))
            del hist_y[:-(anderson + 1)], hist_g[:-(anderson + 1)]
            g = hist_g[-1]
            if len(hist_y) >= 2:
                F = np.array(hist_g) - np.array(hist_y)
                gamma = np.linalg.lstsq(np.diff(F, axis=0).T, F[-1], rcond=None)[0]
                g = g - np.diff(np.array(hist_g), axis=0).T @ gamma
            y1, y2 = g[:M].copy(), g[M:].copy()
        else:
            y1, y2 = y1_new, y2 + beta * (n2.final - y2)
    return s1, s2, False, max_iter, res


@pytest.mark.parametrize("case,alpha", [("four-region", 1.0), ("ten-region", 1.0),
                                        ("ten-region", 20.0)])
def test_shooting_equals_the_python_loop(case, alpha):
    game = so.get_case(case, alpha=alpha)
    x1, x2 = so.sample_states(game.n_vertices, 6, seed=31)
    n_conv = 0
    for k in range(6):
        for guess in ("gradient", "reverse"):
            s1, s2 = initial_guess(game, x1[k], x2[k], guess)
            got = shoot(game, x1[k], x2[k], s1, s2)
            r1, r2, conv, it, _ = _shoot_reference(game, x1[k], x2[k], s1, s2)
            assert got.converged == conv
            n_conv += conv
            if conv:  # the same PMP point (the gradients agree to rounding)
                np.testing.assert_allclose(got.s1.final, r1.final, rtol=0, atol=1e-11)
                np.testing.assert_allclose(got.s2.final, r2.final, rtol=0, atol=1e-11)
                assert abs(got.iterations - it) <= 2
    assert n_conv >= 3  # at alpha = 20 fewer PMP points exist (3 of 12 here)


def test_shooting_with_no_iteration_returns_the_pair():
    game = so.get_case("four-region")
    x1, x2 = so.sample_states(4, 1, seed=2)
    s1, s2 = initial_guess(game, x1[0], x2[0], "gradient")
    c = shoot(game, x1[0], x2[0], s1, s2, max_iter=0)
    assert not c.converged and c.iterations == 0 and c.s1 is s1 and c.s2 is s2
