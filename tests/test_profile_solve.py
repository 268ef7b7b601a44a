"""benchmarks/profile_solve.py: its timers change no result and its phases add up."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import swarmocp as so
from swarmocp.groundtruth import _bestresponse as brm
from swarmocp.groundtruth import _iteration as itm

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import profile_solve as ps


def test_profiled_solve_equals_the_plain_one_and_phases_add_up() -> None:
    game = so.SwarmGame(graph=so.Graph.line(5), alpha=1.0, horizon=2.5, name="line5")
    X1, X2 = so.sample_states(5, 1, seed=3)
    brm.clear_memo()
    plain = so.solve_open_loop(game, X1[0], X2[0])
    originals = (itm._best_response, brm.costate_search, brm.minimize)
    prof = ps.Profiler()
    ps.install(prof)
    try:
        brm.clear_memo()
        t0 = time.perf_counter()
        profiled = so.solve_open_loop(game, X1[0], X2[0])
        total = time.perf_counter() - t0
    finally:
        prof.unwrap()
    assert (itm._best_response, brm.costate_search, brm.minimize) == originals
    assert profiled.status == plain.status
    np.testing.assert_array_equal(profiled.payoffs, plain.payoffs)
    ph = ps.phases(prof.t, total)
    assert set(ph) == set(ps.PHASES)
    assert prof.n["full BR"] >= 2 and prof.n["grid stage"] >= 1  # five regions: grid stage on
    assert all(v >= -1e-9 for v in ph.values()), ph
    assert abs(sum(ph.values()) - total) < 1e-9
