"""Every user-facing validation error: clear message naming the value."""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest

import swarmocp as so


def test_graph_errors():
    with pytest.raises(ValueError, match="self-loop"):
        so.Graph.from_edges(3, [(0, 1), (1, 1)])
    with pytest.raises(ValueError, match="duplicate edge"):
        so.Graph.from_edges(3, [(0, 1), (0, 1)])
    with pytest.raises(ValueError, match=r"vertex 3 out of range 0\.\.2"):
        so.Graph.from_edges(3, [(0, 3)])
    with pytest.raises(ValueError, match="vertex -1 out of range"):
        so.Graph.from_edges(3, [(-1, 2)])
    with pytest.raises(ValueError, match=r"u_min > u_max \(2.0 > 1.0\)"):
        so.Graph.from_edges(2, [(0, 1)], u_min=2.0, u_max=1.0)
    with pytest.raises(ValueError, match=r"`u_max` of edge 1 must be non-negative.*got -0\.5"):
        so.Graph.from_edges(2, [(0, 1), (1, 0)], u_max=[1.0, -0.5])
    with pytest.raises(ValueError, match="`u_min` of edge 0 must be finite; got nan"):
        so.Graph.from_edges(2, [(0, 1)], u_min=math.nan)
    with pytest.raises(ValueError, match="`u_max` of edge 0 must be finite; got inf"):
        so.Graph.from_edges(2, [(0, 1)], u_max=math.inf)
    with pytest.raises(ValueError, match="one bound per edge"):
        so.Graph.from_edges(2, [(0, 1)], u_max=[1.0, 2.0])
    with pytest.raises(ValueError, match="at least 2; got 1"):
        so.Graph.from_edges(1, [(0, 0)])
    with pytest.raises(ValueError, match="at least one edge"):
        so.Graph(n_vertices=2, edges=())
    with pytest.raises(ValueError, match=r"edge 0 must be a pair"):
        so.Graph.from_edges(3, [(0, 1, 2)])


def test_graph_is_immutable_and_hashable():
    g = so.Graph.ring(3)
    with pytest.raises(AttributeError):
        g.n_vertices = 4  # type: ignore[misc]
    assert hash(g) == hash(so.Graph.ring(3))
    assert g == so.Graph.ring(3)
    assert g != so.Graph.ring(3, u_max=2.0)


@pytest.mark.parametrize(("key", "value", "pattern"), [
    ("horizon", 0.0, r"`horizon` must be a finite number > 0; got 0.0"),
    ("horizon", -1.0, r"`horizon` must be a finite number > 0; got -1.0"),
    ("horizon", math.nan, r"`horizon` must be a finite number > 0; got nan"),
    ("alpha", 0.0, r"`alpha` must be a finite number > 0; got 0.0"),
    ("alpha", -2.0, r"`alpha` must be a finite number > 0; got -2.0"),
    ("alpha", math.nan, r"`alpha` must be a finite number > 0; got nan"),
])
def test_game_errors(key, value, pattern):
    with pytest.raises(ValueError, match=pattern):
        so.get_case("two-region").replace(**{key: value})


def test_game_type_errors():
    with pytest.raises(TypeError, match=r"`graph` must be a swarmocp\.Graph"):
        so.SwarmGame(graph="ring")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="`alpha` must be a number"):
        so.SwarmGame(graph=so.Graph.ring(3), alpha="1")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown case 'five-region'"):
        so.get_case("five-region")


@pytest.mark.parametrize(("x", "pattern"), [
    ([0.5, 0.5, 0.0], r"`x1_0` must have 2 entries \(one per region\); got shape \(3,\)"),
    ([1.2, -0.2], r"`x1_0` must be non-negative; got min -0.2"),
    ([0.5, 0.6], r"`x1_0` must sum to 1 \(a density on the simplex\); got sum 1.1"),
    ([math.nan, 1.0], r"`x1_0` must be finite"),
    ([[0.5, 0.5], [0.3, 0.3]], r"must sum to 1 .*got sum 0.6"),
    ("abc", r"`x1_0` must be an array of numbers"),
])
def test_density_errors(x, pattern, two_region):
    sched = so.OpenLoopSchedule(times=[0, 2.5], u1=[[0, 0]], u2=[[0, 0]])
    with pytest.raises(ValueError, match=pattern):
        so.simulate(two_region, sched, x, [0.5, 0.5])


def test_schedule_and_simulation_errors(two_region):
    with pytest.raises(ValueError, match="strictly increasing"):
        so.OpenLoopSchedule(times=[0, 1, 1], u1=[[0, 0]] * 2, u2=[[0, 0]] * 2)
    with pytest.raises(ValueError, match=r"`u1` must have one row per interval \(1\)"):
        so.OpenLoopSchedule(times=[0, 2.5], u1=[[0, 0]] * 2, u2=[[0, 0]])
    with pytest.raises(ValueError, match=r"`u1` must be a 2-D array .*got shape \(1, 2, 2\)"):
        so.OpenLoopSchedule(times=[0, 2.5], u1=[[[0, 0], [0, 0]]], u2=[[0, 0]])
    with pytest.raises(ValueError, match="`u2` must be finite"):
        so.OpenLoopSchedule(times=[0, 2.5], u1=[[0, 0]], u2=[[np.nan, 0]])
    bad = so.OpenLoopSchedule(times=[0, 2.5], u1=[[0, 3.0]], u2=[[0, 0]])
    with pytest.raises(ValueError, match=r"`u1` leaves the control box .*3"):
        so.simulate(two_region, bad, [0.5, 0.5], [0.5, 0.5])
    short = so.OpenLoopSchedule(times=[0, 2.0], u1=[[0, 0]], u2=[[0, 0]])
    with pytest.raises(ValueError, match=r"schedule must span \[0, T\] = \[0, 2.5\]"):
        so.simulate(two_region, short, [0.5, 0.5], [0.5, 0.5])
    pol = so.FeedbackPolicy(lambda t, a, b: (np.zeros(2), np.zeros(2)))
    with pytest.raises(ValueError, match=r"`dt` must be in \(0, T=2.5\]; got -0.1"):
        so.simulate(two_region, pol, [0.5, 0.5], [0.5, 0.5], dt=-0.1)
    with pytest.raises(ValueError, match="`method` must be one of"):
        so.simulate(two_region, pol, [0.5, 0.5], [0.5, 0.5], method="euler")


def test_sampler_errors():
    with pytest.raises(ValueError, match="`n` must be a positive integer; got 0"):
        so.sample_states(3, 0)
    with pytest.raises(ValueError, match="`method` must be one of"):
        so.sample_states(3, 5, method="sobol")


@pytest.fixture(scope="module")
def two_state_dataset(tmp_path_factory):
    from swarmocp.dataset import generate_dataset

    path = tmp_path_factory.mktemp("validate") / "gt.h5"
    generate_dataset(so.get_case("two-region"), path, n=2, seed=0, workers=1, progress=False)
    return path


@pytest.mark.parametrize(("n", "pattern"), [
    (-1, r"^`n_exploitability` must be a non-negative integer; got -1$"),
    (1.5, r"^`n_exploitability` must be a non-negative integer; got 1\.5$"),
    (True, r"^`n_exploitability` must be a non-negative integer; got True$"),
    ("2", r"^`n_exploitability` must be a non-negative integer; got '2'$"),
    (3, r"^`n_exploitability` must be at most the number of certified states used \(2\); "
        r"got 3$"),
])
def test_validate_refuses_a_bad_exploitability_count_before_work(n, pattern, two_state_dataset,
                                                                  tmp_path, monkeypatch):
    rv = importlib.import_module("swarmocp.report.validate")  # the package shadows the name

    def boom(*a, **k):
        raise AssertionError("validation started before n_exploitability was checked")

    monkeypatch.setattr(rv, "evaluate_policy", boom)
    out = tmp_path / "report"
    with pytest.raises(ValueError, match=pattern):
        rv.validate(two_state_dataset, {}, out, open_loop_replay=True, n_exploitability=n)
    assert not out.exists()


def test_exploitability_count_is_bounded_by_the_states_used(two_state_dataset, tmp_path,
                                                            monkeypatch):
    rv = importlib.import_module("swarmocp.report.validate")  # the package shadows the name

    monkeypatch.setattr(rv, "evaluate_policy", lambda *a, **k: (_ for _ in ()).throw(
        AssertionError("validation started")))
    with pytest.raises(ValueError, match=r"certified states used \(1\); got 2$"):
        rv.validate(two_state_dataset, {}, tmp_path / "r", open_loop_replay=True, n_states=1,
                    n_exploitability=2)
