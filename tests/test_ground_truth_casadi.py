"""Method "casadi": CasADi multiple shooting of the smoothed PMP BVP, then made exact."""

from __future__ import annotations

import numpy as np
import pytest

from swarmocp import Status, get_case, sample_states, simulate, solve_open_loop
from swarmocp.groundtruth import CandidateStatus, CasadiOptions
from swarmocp.groundtruth._multishoot import multiple_shooting_candidate
from swarmocp.groundtruth._shooting import initial_guess


def test_two_region_casadi_matches_the_closed_form():
    game = get_case("two-region")
    T, u = game.horizon, game.graph.u_max[0]
    for a, b in ((0.3, 0.6), (0.9, 0.15), (0.52, 0.5)):
        r = solve_open_loop(game, [a, 1 - a], [b, 1 - b], method="casadi")
        assert r.status == Status.CERTIFIED_PURE, r.message
        d = 1.0 - np.exp(-T * u) * (1.0 - abs(a - b))
        np.testing.assert_allclose(r.payoffs, d * np.tanh(game.alpha * d), atol=1e-6)
        # the candidates came from converged CasADi solves, made exact by shooting
        assert all(c["casadi_converged"] and c["pmp_converged"]
                   for c in r.diagnostics["candidates"])
        traj = simulate(game, r.schedule, [a, 1 - a], [b, 1 - b])
        np.testing.assert_allclose(traj.payoffs, r.payoffs, atol=1e-8)


def test_casadi_agrees_with_shooting_on_four_region():
    game = get_case("four-region")
    x1, x2 = sample_states(4, 3, seed=4)
    for i in range(3):
        a = solve_open_loop(game, x1[i], x2[i])
        b = solve_open_loop(game, x1[i], x2[i], method="casadi")
        assert a.success and b.success, (a.message, b.message)
        same = [e for e in (a, *a.alternatives)
                if np.max(np.abs(e.x1[-1] - b.x1[-1])) < 1e-4
                and np.max(np.abs(e.x2[-1] - b.x2[-1])) < 1e-4]
        assert same, "the two methods certified different equilibria"
        np.testing.assert_allclose(same[0].payoffs, b.payoffs, atol=1e-4)


def test_smoothed_solve_that_fails_says_so():
    """Jumping straight to a huge sharpness leaves Newton stranded: not converged, and
    the message names the stage; the strategies are still exact bang-bang controls."""
    game = get_case("four-region")
    x1, x2 = sample_states(4, 2, seed=3)
    s1, s2 = initial_guess(game, x1[1], x2[1], "hold")
    opts = dict(sharpness=(1e7,), n_intervals=5, substeps=1)
    out = multiple_shooting_candidate(game, x1[1], x2[1], s1, s2, **opts)
    assert not out.converged and out.status == CandidateStatus.NOT_CONVERGED
    assert out.method == "casadi" and out.n_nodes == 6
    assert "stage 1" in out.message and "did not converge" in out.message
    lo, hi = game.graph.u_min_array, game.graph.u_max_array
    for s in (out.s1, out.s2):
        assert np.all((s.u == lo) | (s.u == hi))
    # solve_open_loop records it, and its status rests on the certificate alone
    r = solve_open_loop(game, x1[1], x2[1], method="casadi", guesses=("hold",),
                        casadi_options=opts)
    cand = r.diagnostics["candidates"][0]
    assert cand["casadi_converged"] is False and "did not converge" in cand["casadi_message"]
    assert r.success == (r.status in (Status.CERTIFIED_PURE, Status.CERTIFIED_MIXED))
    assert r.success == (r.nash_gap <= 1e-5)


def test_casadi_options_are_validated():
    game = get_case("two-region")
    x = np.array([0.4, 0.6])
    with pytest.raises(ValueError, match="solver"):
        solve_open_loop(game, x, x[::-1], method="casadi",
                        casadi_options={"solver": "no-such-plugin"})
    with pytest.raises(ValueError, match="n_intervals"):
        solve_open_loop(game, x, x[::-1], method="casadi", casadi_options={"n_intervals": 0})
    with pytest.raises(ValueError, match="casadi_options"):
        solve_open_loop(game, x, x[::-1], method="casadi", casadi_options=3)
    r = solve_open_loop(game, x, x[::-1], method="casadi")
    assert r.diagnostics["restarts_used"] == 0  # off by default for this method


@pytest.mark.parametrize("fields,match", [
    ({"n_intervals": 0}, "`n_intervals` must be an integer >= 1"),
    ({"substeps": True}, "`substeps` must be an integer >= 1"),
    ({"solver": "no-such-plugin"}, "`solver` must name a CasADi rootfinder"),
    ({"solver": 3}, "`solver` must name a CasADi rootfinder"),
    ({"sharpness": "abc"}, "`sharpness` must be a non-empty sequence"),
    ({"tol": float("inf")}, "`tol` must be a positive number"),
    ({"scale_sharpness": 1}, "`scale_sharpness` must be true or false"),
])
def test_casadi_options_record_is_validated(fields, match):
    with pytest.raises(ValueError, match=match):
        CasadiOptions(**fields)
    with pytest.raises(ValueError, match=match):
        CasadiOptions.coerce(fields)
    opts = CasadiOptions(sharpness=[10, 100])
    assert opts.sharpness == (10.0, 100.0) and opts.replace(substeps=2).substeps == 2
