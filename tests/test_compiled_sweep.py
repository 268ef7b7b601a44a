"""The compiled exact sweep (swarmocp/_compiled/sweep.py) against references that share no
code with it: dense ``scipy.linalg.expm`` flows, and the bang-bang law checked along the arcs.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

import swarmocp as so
from swarmocp._compiled import flows as cflows
from swarmocp.groundtruth import _sweep


def _games():
    return [
        so.get_case("four-region"),
        so.get_case("ten-region"),
        so.SwarmGame(graph=so.Graph.ring(12), horizon=2.5, alpha=1.0, name="ring12-test"),
        so.SwarmGame(graph=so.Graph.grid(3, 3), horizon=2.5, alpha=1.0, name="grid3-test"),
        # an inactive edge (u_min == u_max) and non-uniform bounds
        so.SwarmGame(graph=so.Graph.star(5, u_min=[0.0, 0.2, 0.1, 0.0, 0.3, 0.0, 0.1, 0.3],
                                         u_max=[1.0, 0.2, 0.8, 1.5, 0.9, 1.0, 0.6, 0.3]),
                     horizon=2.0, alpha=1.0, name="star5-test"),
    ]


def _dense_final(game, times, u, x0):
    x = np.asarray(x0, dtype=float)
    for k in range(u.shape[0]):
        x = expm(game.graph.generator(u[k]) * (times[k + 1] - times[k])) @ x
    return x


@pytest.mark.parametrize("game", _games(), ids=lambda g: g.name)
def test_extremal_control_obeys_the_law_and_final_states_are_exact(game):
    g = game.graph
    D = g.incidence
    lo, hi = g.u_min_array, g.u_max_array
    active = hi > lo
    rng = np.random.default_rng(11)
    for c in rng.normal(size=(8, game.n_vertices)):
        times, u = _sweep._extremal_control(game, c)
        assert times[0] == 0.0 and times[-1] == game.horizon
        assert np.all(np.diff(times) > 0)
        assert np.all((u == lo) | (u == hi))
        # the costate backward along the arcs with dense exponentials (no shared code)
        lam = c.copy()
        scale = float(np.max(np.abs(c @ D)))
        for k in range(u.shape[0] - 1, -1, -1):
            AT = g.generator(u[k]).T
            h = times[k + 1] - times[k]
            for s in np.linspace(0.0, h, 7)[1:-1]:  # interior of the arc: the law holds
                dl = expm(AT * s) @ lam @ D
                law = np.where(dl > 1e-9 * scale, hi, np.where(dl < -1e-9 * scale, lo, u[k]))
                np.testing.assert_array_equal(np.where(active, law, lo)[active], u[k][active])
            lam = expm(AT * h) @ lam
        x0 = rng.dirichlet(np.ones(game.n_vertices))
        np.testing.assert_allclose(_sweep._final_state(game, times, u, x0),
                                   _dense_final(game, times, u, x0), rtol=0, atol=1e-14)


def test_switching_times_are_roots():
    """At every interior switch, some edge that flips has ``lam_t - lam_s = 0`` there."""
    game = so.get_case("ten-region")
    g = game.graph
    D = g.incidence
    rng = np.random.default_rng(5)
    n_checked = 0
    for c in rng.normal(size=(10, game.n_vertices)):
        times, u = _sweep._extremal_control(game, c)
        lam = c.copy()
        scale = float(np.max(np.abs(c @ D)))
        for k in range(u.shape[0] - 1, 0, -1):
            lam = expm(g.generator(u[k]).T * (times[k + 1] - times[k])) @ lam
            flipped = np.flatnonzero(u[k] != u[k - 1])
            assert flipped.size
            assert np.min(np.abs((lam @ D)[flipped])) <= 1e-11 * scale
            n_checked += 1
    assert n_checked >= 10


def test_final_state_of_any_control_matches_dense_flows():
    """Non-bang-bang controls take the same substepped series (no pattern tables)."""
    game = so.get_case("four-region")
    g = game.graph
    rng = np.random.default_rng(2)
    times = np.sort(np.r_[0.0, rng.uniform(0, game.horizon, 6), game.horizon])
    u = rng.uniform(g.u_min_array, g.u_max_array, size=(7, g.n_edges))
    x0 = rng.dirichlet(np.ones(4))
    np.testing.assert_allclose(_sweep._final_state(game, times, u, x0),
                               _dense_final(game, times, u, x0), rtol=0, atol=1e-14)


def test_expm_kernels_match_scipy():
    """On generators of this game's kind (off-diagonal rates, columns summing to zero)."""
    rng = np.random.default_rng(0)
    for M in (2, 4, 10, 30):
        A = rng.uniform(0.0, 3.0, size=(3, M, M))
        A -= np.eye(M) * A.sum(axis=1, keepdims=True)
        np.testing.assert_allclose(cflows.expm_batch(A), np.stack([expm(a) for a in A]),
                                   rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(cflows.expm(A[0]), expm(A[0]), rtol=1e-12, atol=1e-13)
        v = rng.normal(size=M)
        np.testing.assert_allclose(cflows.expm_apply(A[0], v, 0.7), expm(0.7 * A[0]) @ v,
                                   rtol=1e-12, atol=1e-12)


def test_kernel_cache_is_emptied_when_the_sources_change(tmp_path, monkeypatch):
    """A stale cache (sources changed since it was written) is removed before any kernel
    loads from it; an unchanged one is kept."""
    from swarmocp._compiled import _jit

    monkeypatch.setattr(_jit, "cache_dirs", lambda: [tmp_path])
    (tmp_path / "sweep.extremal_arcs-1.py311.nbi").write_bytes(b"stale")
    (tmp_path / "sweep.extremal_arcs-1.py311.1.nbc").write_bytes(b"stale")
    _jit.check_cache()  # no stamp: the cache is not known to match the sources
    assert not list(tmp_path.glob("*.nb*"))
    assert (tmp_path / "swarmocp-kernels.stamp").read_text() == _jit.sources_digest()
    (tmp_path / "flows.expm-1.py311.nbi").write_bytes(b"fresh")
    _jit.check_cache()  # stamp matches: kept
    assert (tmp_path / "flows.expm-1.py311.nbi").exists()
    (tmp_path / "swarmocp-kernels.stamp").write_text("another version")
    _jit.check_cache()
    assert not (tmp_path / "flows.expm-1.py311.nbi").exists()


@pytest.mark.parametrize("name", ["four-region", "ten-region"])
def test_a_table_of_step_flows_changes_no_sweep(name):
    """Sweeps through a table of step flows (filled on the way, then read back) return the
    controls of sweeps without one, bit for bit; a table of another step is not used."""
    from swarmocp._compiled import sweep as ksweep

    game = so.get_case(name)
    g = game.graph
    n = _sweep._n_steps(game, 128)
    args = (g.sources, g.targets, g.u_min_array, g.u_max_array)
    table = ksweep.flow_table(game.n_vertices, game.horizon / n)
    other = ksweep.flow_table(game.n_vertices, game.horizon / (2 * n))
    rng = np.random.default_rng(4)
    for c in rng.normal(size=(40, game.n_vertices)):
        plain = ksweep.extremal_control(*args, c, game.horizon, n, 130)
        for _ in range(2):  # the first fills the table, the second reads it
            tabled = ksweep.extremal_control_tabled(*args, c, game.horizon, n, 130, *table)
            np.testing.assert_array_equal(tabled[0], plain[0])
            np.testing.assert_array_equal(tabled[1], plain[1])
        ksweep.extremal_control_tabled(*args, c, game.horizon, n, 130, *other)
    keys, flows, meta = table
    filled = keys >= 0
    assert meta[1] == filled.sum() > 0 and other[2][1] == 0  # the wrong step: never used
    for key, Q in zip(keys[filled], flows[filled], strict=True):  # each entry its pattern's
        pat = np.array([(int(key) >> e) & 1 for e in range(game.n_edges)], dtype=bool)
        rate = np.where(pat, g.u_max_array, g.u_min_array)
        np.testing.assert_array_equal(Q, ksweep._step_flow_T(g.sources, g.targets, rate,
                                                             game.horizon / n, g.n_vertices))
