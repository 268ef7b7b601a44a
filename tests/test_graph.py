"""Named graph constructors: line, star, grid (and ring's checks) against brute-force edge sets."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import swarmocp as so
from swarmocp import Graph


def _lattice_links(rows: int, cols: int) -> set[tuple[int, int]]:
    """Every ordered pair of 4-neighbours of a rows x cols lattice (brute force)."""
    cells = list(itertools.product(range(rows), range(cols)))
    return {(ra * cols + ca, rb * cols + cb) for (ra, ca), (rb, cb) in
            itertools.product(cells, cells) if abs(ra - rb) + abs(ca - cb) == 1}


@pytest.mark.parametrize(("rows", "cols"), [(1, 2), (1, 5), (2, 2), (3, 3), (2, 4), (4, 3)])
def test_grid_is_the_bidirected_lattice(rows, cols):
    g = Graph.grid(rows, cols)
    assert g.n_vertices == rows * cols
    assert g.n_edges == 2 * (rows * (cols - 1) + cols * (rows - 1))
    assert set(g.edges) == _lattice_links(rows, cols)
    # listed as (a, b), (b, a) pairs, as Graph.bidirected lists them
    assert all(g.edges[2 * k + 1] == g.edges[2 * k][::-1] for k in range(g.n_edges // 2))


def test_grid_3x3_degrees():
    g = Graph.grid(3, 3)
    assert (g.n_vertices, g.n_edges) == (9, 24)
    out_degree = np.bincount(g.sources, minlength=9)
    np.testing.assert_array_equal(out_degree, [2, 3, 2, 3, 4, 3, 2, 3, 2])
    np.testing.assert_array_equal(np.bincount(g.targets, minlength=9), out_degree)


@pytest.mark.parametrize("n", [2, 3, 7])
def test_line_both_ways_and_one_way(n):
    both = Graph.line(n)
    assert both.n_edges == 2 * (n - 1)
    assert set(both.edges) == {(a, b) for a in range(n) for b in range(n) if abs(a - b) == 1}
    one = Graph.line(n, bidirected=False)
    assert one.edges == tuple((v, v + 1) for v in range(n - 1))
    # a one-way line drains towards the last vertex: no mass ever leaves it
    assert not np.any(one.sources == n - 1)
    assert Graph.line(n) == Graph.grid(1, n)


@pytest.mark.parametrize("n", [2, 3, 6])
def test_star_hub_and_leaves(n):
    both = Graph.star(n)
    assert both.n_edges == 2 * (n - 1)
    assert set(both.edges) == {(0, k) for k in range(1, n)} | {(k, 0) for k in range(1, n)}
    one = Graph.star(n, bidirected=False)
    assert one.edges == tuple((0, k) for k in range(1, n))


@pytest.mark.parametrize("make", [
    lambda **kw: Graph.line(4, **kw), lambda **kw: Graph.line(4, bidirected=False, **kw),
    lambda **kw: Graph.star(4, **kw), lambda **kw: Graph.grid(2, 3, **kw),
    lambda **kw: Graph.ring(5, **kw)])
def test_bounds_keywords(make):
    g = make(u_min=0.25, u_max=2.0)
    assert set(g.u_min) == {0.25} and set(g.u_max) == {2.0}
    per_edge = [0.5 + e for e in range(g.n_edges)]
    g2 = make(u_max=per_edge)
    assert g2.u_max == tuple(per_edge) and set(g2.u_min) == {0.0}
    with pytest.raises(ValueError, match=r"`u_max` must be a number or a list of one bound per "
                       rf"edge \({g.n_edges}\); got 1 values"):
        make(u_max=[1.0])
    with pytest.raises(ValueError, match=r"u_min > u_max"):
        make(u_min=2.0, u_max=1.0)


def test_generator_conserves_mass_on_every_constructor():
    rng = np.random.default_rng(0)
    for g in (Graph.line(5), Graph.line(5, bidirected=False), Graph.star(5), Graph.grid(3, 4)):
        A = g.generator(rng.uniform(size=g.n_edges))
        np.testing.assert_allclose(A.sum(axis=0), 0.0, atol=1e-12)  # columns sum to zero


@pytest.mark.parametrize(("call", "exc", "match"), [
    (lambda: Graph.grid(0, 3), ValueError, r"`rows` must be at least 1; got 0"),
    (lambda: Graph.grid(3, -1), ValueError, r"`cols` must be at least 1; got -1"),
    (lambda: Graph.grid(1, 1), ValueError, r"a grid needs at least 2 vertices; got rows=1, cols=1"),
    (lambda: Graph.grid(2.0, 3), TypeError, r"`rows` must be an integer; got 2.0"),
    (lambda: Graph.line(1), ValueError, r"`n_vertices` must be at least 2; got 1"),
    (lambda: Graph.star(0), ValueError, r"`n_vertices` must be at least 2; got 0"),
    (lambda: Graph.star(True), TypeError, r"`n_vertices` must be an integer; got True"),
    (lambda: Graph.line(3, bidirected="yes"), TypeError,
     r"`bidirected` must be True or False; got 'yes'"),
    (lambda: Graph.ring(2.5), TypeError, r"`n_vertices` must be an integer; got 2.5"),
    (lambda: Graph.ring(1), ValueError, r"`n_vertices` must be at least 2; got 1"),
    (lambda: Graph.grid(2, 2, u_min=-1.0), ValueError, r"`u_min` of edge 0 must be non-negative"),
])
def test_constructor_errors_are_one_line(call, exc, match):
    with pytest.raises(exc, match=match) as info:
        call()
    assert "\n" not in str(info.value)


def test_grid_game_round_trips_through_toml():
    game = so.SwarmGame(graph=Graph.grid(2, 3, u_max=1.5), alpha=2.0, name="grid2x3")
    back = so.SwarmGame.from_toml_string(game.to_toml())
    assert back == game
    assert back.graph.edges == game.graph.edges


def test_solve_on_a_small_grid_is_certified_and_resimulates():
    game = so.SwarmGame(graph=Graph.grid(2, 2))
    X1, X2 = so.sample_states(4, 1, seed=3)
    r = so.solve_open_loop(game, X1[0], X2[0])
    assert r.success, r.message
    if r.equilibrium == "pure":
        tr = so.simulate(game, r.schedule, X1[0], X2[0])
        np.testing.assert_allclose(tr.payoffs, r.payoffs, atol=1e-8)
