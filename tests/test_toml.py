"""The TOML game format: round trip, the example file, malformed files name the key."""

from __future__ import annotations

from pathlib import Path

import pytest

import swarmocp as so

ROOT = Path(__file__).resolve().parents[1]


def test_example_file_loads():
    game = so.SwarmGame.from_toml(ROOT / "examples" / "three-region-line.toml")
    assert game.name == "three-region-line"
    assert game.graph.edges == ((0, 1), (1, 0), (1, 2), (2, 1))
    assert game.graph.u_max == (1.0, 1.0, 0.5, 0.5)
    assert game.horizon == 2.5


@pytest.mark.parametrize("case", sorted(so.CASES))
def test_round_trip(case):
    game = so.get_case(case, alpha=0.5, horizon=3.0)
    again = so.SwarmGame.from_toml_string(game.to_toml())
    assert again == game


def test_round_trip_per_edge_bounds():
    g = so.Graph.from_edges(3, [(0, 1), (1, 2)], u_min=[0.0, 0.1], u_max=[0.5, 2.0])
    game = so.SwarmGame(graph=g, name='quote"d')
    assert so.SwarmGame.from_toml_string(game.to_toml()) == game


BASE = 'name = "g"\nhorizon = 2.5\nalpha = 1.0\n[graph]\nvertices = 3\nedges = [[1, 2], [2, 3]]\n'


@pytest.mark.parametrize(("text", "pattern"), [
    ("horizon = = 2", r"malformed TOML"),
    (BASE.replace("vertices = 3", 'vertices = "3"'), r"`graph.vertices` must be an integer"),
    (BASE.replace("[[1, 2], [2, 3]]", "[[1, 2], [2]]"), r"`graph.edges` entry 2 must be a pair"),
    (BASE.replace("[[1, 2], [2, 3]]", "[]"), r"`graph.edges` must be a non-empty list"),
    (BASE.replace("horizon = 2.5", 'horizon = "long"'), r"`horizon` must be a number"),
    (BASE.replace("horizon = 2.5", "horizon = -1"), r"`horizon` must be a finite number > 0"),
    (BASE + "u_max = [1, 2, 3]\n",
     r"`graph.u_max` must be a number or a list of one bound per edge \(2\); got 3"),
    (BASE + 'u_min = "low"\n', r"`graph.u_min` must be a number or a list of numbers"),
    (BASE + "colour = 1\n", r"unknown key\(s\) in \[graph\]: \['colour'\]"),
    ("speed = 1\n" + BASE, r"unknown key\(s\) \['speed'\]"),
    ('name = "g"\n', r"missing table `\[graph\]`"),
    (BASE.replace("[2, 3]", "[2, 4]"), r"edge 2 \[2, 4\]: vertex 4 is out of range 1\.\.3$"),
    (BASE.replace("[2, 3]", "[2, 2]"), r"self-loop"),
])
def test_malformed_toml_names_the_key(text, pattern):
    with pytest.raises(ValueError, match=pattern):
        so.SwarmGame.from_toml_string(text, source="bad.toml")


def test_unreadable_file_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match=r"cannot read game file .*missing.toml"):
        so.SwarmGame.from_toml(tmp_path / "missing.toml")
