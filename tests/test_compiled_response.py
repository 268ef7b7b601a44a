"""The best response's compiled loops (swarmocp/_compiled/response.py) against the Python
loops they replaced, kept here as they were (polishing, the fixed-point paths with
Anderson acceleration, the grid objective)."""

from __future__ import annotations

import numpy as np
import pytest

import swarmocp as so
from swarmocp._compiled import gradient as _gradient
from swarmocp.groundtruth._bestresponse import (
    _GL_NODES,
    _GL_WEIGHTS,
    _GridProblem,
    _polish,
    response_objective,
)
from swarmocp.groundtruth._costate import costate_search, direction_bank
from swarmocp.groundtruth._sweep import clear_memo, extremal_control, final_state

GAMES = {
    "four-region": lambda: so.get_case("four-region"),
    "ten-region": lambda: so.get_case("ten-region"),
    "ring6-a20": lambda: so.SwarmGame(graph=so.Graph.ring(6), alpha=20.0),
}


def _problem(name, seed):
    game = GAMES[name]()
    rng = np.random.default_rng(seed)
    M = game.n_vertices
    x0 = rng.dirichlet(np.ones(M))
    Y = rng.dirichlet(np.ones(M), size=2)
    w = np.array([0.4, 0.6])
    return game, x0, Y, w, rng


def _polish_reference(game, x0, Y, w, times, u, val, xT, n_polish):
    for _ in range(n_polish):
        c = response_objective(game, xT, Y, w)[1]
        t2, u2 = extremal_control(game, c)
        x2 = final_state(game, t2, u2, x0)
        v2 = response_objective(game, x2, Y, w)[0]
        if v2 > val + 1e-15:
            times, u, val, xT = t2, u2, v2, x2
        else:
            break
    return val, times, u, xT


def _paths_reference(game, x0, Y, w, starts, n_iter, same_atol=1e-7, anderson=3):
    M = x0.shape[0]
    seen = np.empty((len(starts) * max(n_iter, 1), M))
    n_seen = 0
    out = []
    for c0 in starts:
        c = c0
        best = None
        z = None
        hist_z, hist_g = [], []
        for _ in range(max(n_iter, 1)):
            t, u = extremal_control(game, c)
            xT = final_state(game, t, u, x0)
            v, gr = response_objective(game, xT, Y, w)
            improved = best is None or v > best[0]
            if improved:
                best = (float(v), t, u, xT)
            if z is not None and np.max(np.abs(xT - z)) <= 1e-13:
                break
            if n_seen and np.min(np.max(np.abs(seen[:n_seen] - xT), axis=1)) <= same_atol:
                break
            seen[n_seen] = xT
            n_seen += 1
            if anderson <= 0 or z is None:
                z = xT
            elif not improved:
                hist_z, hist_g = [], []
                z = best[3]
            else:
                hist_z.append(z)
                hist_g.append(xT)
                del hist_z[:-(anderson + 1)], hist_g[:-(anderson + 1)]
                z = xT
                if len(hist_z) >= 2:
                    G = np.array(hist_g)
                    F = G - np.array(hist_z)
                    gamma = np.linalg.lstsq(np.diff(F, axis=0).T, F[-1], rcond=None)[0]
                    z = xT - np.diff(G, axis=0).T @ gamma
            c = gr if z is xT else response_objective(game, z, Y, w)[1]
        out.append(best)
    return out


@pytest.mark.parametrize("name", list(GAMES))
def test_polish_equals_the_python_loop(name):
    game, x0, Y, w, rng = _problem(name, 1)
    for _ in range(4):
        times = np.r_[0.0, np.sort(rng.uniform(0, game.horizon, 3)), game.horizon]
        u = rng.uniform(size=(4, game.n_edges)) * game.graph.u_max_array
        xT = final_state(game, times, u, x0)
        val = response_objective(game, xT, Y, w)[0]
        clear_memo()
        got = _polish(game, x0, Y, w, times, u, val, xT, 4)
        ref = _polish_reference(game, x0, Y, w, times, u, val, xT, 4)
        assert got[0] == ref[0]
        for a, b in zip(got[1:], ref[1:], strict=True):
            np.testing.assert_array_equal(a, b)
        again = _polish(game, x0, Y, w, times, u, val, xT, 4)  # memoized: the same
        assert again[0] == got[0] and np.array_equal(again[2], got[2])


@pytest.mark.parametrize("name", list(GAMES))
def test_fixed_point_paths_equal_the_python_loop(name):
    game, x0, Y, w, rng = _problem(name, 2)
    M = game.n_vertices
    starts = [rng.normal(size=M) for _ in range(3)] + [np.eye(M)[0]]
    got = costate_search(game, x0, Y, w, bank=direction_bank(game, 50, 0), n_basins=1,
                         n_iter=25, directions=starts)
    ref = _paths_reference(game, x0, Y, w, _starts_of(game, x0, Y, w, starts), 25)
    assert len(got) == len(ref)
    for a, b in zip(got, ref, strict=True):
        assert abs(a[0] - b[0]) <= 1e-14
        np.testing.assert_allclose(a[3], b[3], rtol=0, atol=1e-14)
        np.testing.assert_array_equal(a[1], b[1])
        np.testing.assert_array_equal(a[2], b[2])


def _starts_of(game, x0, Y, w, directions):
    """costate_search's starts: the given directions, then the bank's best entry's gradient."""
    from swarmocp.groundtruth._costate import mixture_objective

    bank = direction_bank(game, 50, 0)
    X = (bank.flows.reshape(-1, x0.size) @ x0).reshape(-1, x0.size)  # as costate_search
    vals, grads = mixture_objective(game, X, Y, w)
    return [*directions, grads[int(np.argmax(vals))]]


@pytest.mark.parametrize("name", list(GAMES))
def test_grid_objective_equals_its_pieces(name):
    game, x0, Y, w, rng = _problem(name, 3)
    g = game.graph
    times = np.linspace(0.0, game.horizon, 9)
    prob = _GridProblem(game, x0, Y, w, times)
    u = rng.uniform(size=(8, game.n_edges)) * g.u_max_array
    val, grad = prob.evaluate(u.ravel())
    h = np.diff(times)
    xs, xi = _gradient.grid_forward(g.sources, g.targets, h, u, x0, _GL_NODES)
    ref_v, lam_T = response_objective(game, xs[-1], Y, w)
    ref_g = _gradient.grid_gradient(g.sources, g.targets, h, u, xi, np.ascontiguousarray(lam_T),
                                    _GL_NODES, _GL_WEIGHTS)
    assert val == ref_v
    np.testing.assert_array_equal(grad, ref_g.ravel())


@pytest.mark.parametrize("name", list(GAMES))
def test_the_start_test_is_l_bfgs_b_s_own(name):
    """Where the projected-gradient test holds, scipy's L-BFGS-B returns the start after no
    iteration; where it fails, L-BFGS-B iterates (the shortcut never skips real work)."""
    from scipy.optimize import Bounds, minimize

    from swarmocp.groundtruth._bestresponse import LBFGS_GTOL, _negated, _stops_at_start

    game, x0, Y, w, rng = _problem(name, 4)
    g = game.graph
    times = np.linspace(0.0, game.horizon, 7)
    outcomes = set()
    for trial in range(12):
        if trial % 2:  # a polished bang-bang start: usually stationary
            c = rng.normal(size=game.n_vertices)
            t_s, u_s = extremal_control(game, c)
            t_s, u_s = _polish(game, x0, Y, w, t_s, u_s,
                               response_objective(game, final_state(game, t_s, u_s, x0),
                                                  Y, w)[0],
                               final_state(game, t_s, u_s, x0), 4)[1:3]
            from swarmocp._pwc import merge_times, resample

            grid = merge_times(times, t_s)
            u0 = resample(t_s, u_s, grid)
        else:  # an interior start: never stationary
            grid = times
            u0 = rng.uniform(0.2, 0.8, size=(6, game.n_edges)) * g.u_max_array
        prob = _GridProblem(game, x0, Y, w, grid)
        lb, ub = np.tile(g.u_min_array, prob.K), np.tile(g.u_max_array, prob.K)
        stops = _stops_at_start(prob, u0.ravel(), lb, ub, LBFGS_GTOL)
        res = minimize(_negated(prob), u0.ravel(), jac=True, method="L-BFGS-B",
                       bounds=Bounds(lb, ub),
                       options={"maxiter": 60, "ftol": 1e-15, "gtol": LBFGS_GTOL})
        assert stops == (res.nit == 0), (stops, res.nit, res.message)
        if stops:
            np.testing.assert_array_equal(res.x, u0.ravel())
        outcomes.add(stops)
    assert outcomes == {True, False}


def _starts_reference(game, x0, Y, w, given, R, found, n_polished, n_polish):
    """The best response's starts as its Python loop built, valued and polished them."""
    from swarmocp.groundtruth._bestresponse import _vertex_extremals

    g = game.graph
    cands = [(t, np.clip(u, g.u_min_array, g.u_max_array)) for t, u in given]
    grads = [response_objective(game, final_state(game, t, u, x0), Y, w)[1] for t, u in cands]
    grads.append(response_objective(game, x0, Y, w)[1])
    cands += [extremal_control(game, c) for c in grads]
    cands += list(_vertex_extremals(game))
    cands += [extremal_control(game, r) for r in R]
    cands += found
    raw = []
    for t, u in cands:
        xT = final_state(game, t, u, x0)
        raw.append((response_objective(game, xT, Y, w)[0], t, u, xT))
    vals = np.array([r[0] for r in raw])
    n_given = len(given)
    limit = len(cands) if n_polished < 0 else n_given + n_polished
    rank = list(range(n_given)) + [int(k) + n_given
                                   for k in np.argsort(-vals[n_given:], kind="stable")]
    chosen = set(rank[:limit])
    polished = [_polish_reference(game, x0, Y, w, r[1], r[2], r[0], r[3], n_polish)
                if k in chosen and n_polish > 0 else r for k, r in enumerate(raw)]
    return vals, polished


@pytest.mark.parametrize("name", list(GAMES))
@pytest.mark.parametrize("n_polished", [-1, 0, 2])
def test_screened_starts_equal_the_python_loop(name, n_polished):
    """screen_starts (one compiled call) builds, values and polishes the starts exactly as
    the Python loop of the best response did: the same order, values and controls."""
    from swarmocp._compiled import response as _response
    from swarmocp.groundtruth._bestresponse import _padded, _vertex_table
    from swarmocp.groundtruth._sweep import _max_switches, _n_steps, flow_table

    game, x0, Y, w, rng = _problem(name, 5)
    g = game.graph
    M, E = game.n_vertices, game.n_edges
    times = np.r_[0.0, np.sort(rng.uniform(0, game.horizon, 2)), game.horizon]
    given = [(times, rng.uniform(-0.5, 1.5, size=(3, E)) * g.u_max_array),  # clipped
             extremal_control(game, rng.normal(size=M))]
    R = rng.normal(size=(2, M))
    found = [extremal_control(game, rng.normal(size=M)) for _ in range(2)]
    clear_memo()
    vals, pv, PX, PT, PU, PK = _response.screen_starts(
        g.sources, g.targets, g.u_min_array, g.u_max_array, float(game.horizon),
        _n_steps(game, 128), _max_switches(game), x0, Y, w, float(game.alpha),
        *_padded(given, E), *_vertex_table(game), R, *_padded(found, E), n_polished, 4,
        *flow_table(game, _n_steps(game, 128)))
    ref_vals, ref = _starts_reference(game, x0, Y, w, given, R, found, n_polished, 4)
    assert len(vals) == len(ref) == 2 + 3 + M + 2 + 2
    np.testing.assert_array_equal(vals, ref_vals)
    for k, (v, t, u, xT) in enumerate(ref):
        assert pv[k] == v
        np.testing.assert_array_equal(PX[k], xT)
        np.testing.assert_array_equal(PT[k, :PK[k] + 1], t)
        np.testing.assert_array_equal(PU[k, :PK[k]], u)
    polished = int(np.sum(pv > vals))
    assert polished >= 1 if n_polished else polished <= 2  # the given ones are polished


def test_random_starts_drawn_at_once_are_the_loop_s_draws():
    """``n_random`` rows drawn at once are the draws of ``n_random`` calls of size M."""
    a = np.random.default_rng(7).normal(size=(3, 4))
    rng = np.random.default_rng(7)
    np.testing.assert_array_equal(a, np.stack([rng.normal(size=4) for _ in range(3)]))
