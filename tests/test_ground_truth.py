"""solve_open_loop: closed forms, exact re-simulation, certification, forced failures, CLI."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

import swarmocp as so
from swarmocp import (
    Graph,
    OpenLoopSchedule,
    Status,
    SwarmGame,
    best_response,
    get_case,
    nash_gap,
    sample_states,
    simulate,
    solve_open_loop,
)
from swarmocp.bimatrix import solve_bimatrix
from swarmocp.cli import main
from swarmocp.groundtruth import SolveOptions, restart_guesses
from swarmocp.groundtruth._bestresponse import _OBJ_MEMO, clear_memo
from swarmocp.groundtruth._sweep import _MEMO, extremal_control


def closed_form(game: SwarmGame, a: float, b: float) -> float:
    """d* = 1 - exp(-T u_max)(1 - |x0 - y0|), value d* tanh(alpha d*).

    (docs/model.md, "Two-region closed form")
    """
    d = 1.0 - np.exp(-game.horizon * game.graph.u_max[0]) * (1.0 - abs(a - b))
    return d * np.tanh(game.alpha * d)


TWO_REGION_CONFIGS = [
    dict(alpha=1.0, horizon=2.5, u_max=1.0),
    dict(alpha=20.0, horizon=2.5, u_max=1.0),
    dict(alpha=0.5, horizon=1.0, u_max=1.0),
    dict(alpha=3.0, horizon=1.5, u_max=2.0),
]


def _two_region(alpha: float, horizon: float, u_max: float) -> SwarmGame:
    return SwarmGame(graph=Graph.bidirected(2, [(0, 1)], u_max=u_max), horizon=horizon,
                     alpha=alpha, name="two-region")


def _check_two_region(cfg: dict, n: int, seed: int) -> None:
    game = _two_region(**cfg)
    rng = np.random.default_rng(seed)
    for a, b in rng.random((n, 2)):
        r = solve_open_loop(game, [a, 1 - a], [b, 1 - b])
        assert r.success, r.message
        assert r.status == Status.CERTIFIED_PURE
        v = closed_form(game, a, b)
        np.testing.assert_allclose(r.payoffs, [v, v], atol=1e-6)
        traj = simulate(game, r.schedule, [a, 1 - a], [b, 1 - b])
        np.testing.assert_allclose(traj.payoffs, r.payoffs, atol=1e-8)


@pytest.mark.parametrize("cfg", TWO_REGION_CONFIGS)
def test_two_region_closed_form(cfg):
    _check_two_region(cfg, n=8, seed=0)


@pytest.mark.slow
@pytest.mark.parametrize("cfg", TWO_REGION_CONFIGS)
def test_two_region_closed_form_200_states(cfg):
    _check_two_region(cfg, n=200, seed=1)


def test_two_region_selects_the_payoff_dominant_equilibrium_and_reports_the_other():
    game = get_case("two-region")
    a, b = 0.3, 0.6
    r = solve_open_loop(game, [a, 1 - a], [b, 1 - b])
    assert r.success
    # the crossing equilibrium d = 1 - exp(-T)(1 + |x0 - y0|) is found too, not selected
    d = 1 - np.exp(-game.horizon) * (1 + abs(a - b))
    assert len(r.alternatives) == 1
    np.testing.assert_allclose(r.alternatives[0].payoffs, d * np.tanh(d), atol=1e-8)
    assert r.payoffs.sum() > r.alternatives[0].payoffs.sum()
    assert "largest J1 + J2" in r.diagnostics["selection_rule"]


@pytest.mark.parametrize("case", ["four-region", "ten-region"])
def test_success_resimulates_exactly_and_is_a_nash_equilibrium(case):
    game = get_case(case)
    x1, x2 = sample_states(game.n_vertices, 2, seed=11)
    for i in range(2 if case == "four-region" else 1):
        r = solve_open_loop(game, x1[i], x2[i])
        assert r.success, r.message
        assert r.nash_gap <= 1e-5
        traj = simulate(game, r.schedule, x1[i], x2[i])
        np.testing.assert_allclose(traj.payoffs, r.payoffs, atol=1e-8)
        # an independent check of the certificate, with extra random starts
        ng = nash_gap(game, x1[i], x2[i], r.schedule, n_random=4, seed=3)
        assert ng.gap <= 1e-5
        # returned trajectory: states and costates on the output grid
        np.testing.assert_allclose(r.x1[-1], traj.x1[-1], atol=1e-12)
        lam1_T = game.algebra.own_payoff_gradients(r.x1[-1], r.x2[-1])[0]
        np.testing.assert_allclose(r.lam1[-1], lam1_T, atol=1e-12)
        # bang-bang: every control at a bound
        for u in (r.schedule.u1, r.schedule.u2):
            assert np.all(np.isclose(u, 0.0) | np.isclose(u, 1.0))
        # the PMP holds along the equilibrium: u = u_max where sigma > 0 (away from switches)
        sig = game.algebra.switching(r.x1[:-1], r.lam1[:-1])
        clear = np.abs(sig) > 1e-6
        assert np.all((r.u1 > 0.5)[clear] == (sig > 0)[clear])


def test_best_response_cycle_ends_in_a_certified_mixed_equilibrium():
    """Dirichlet state seed 4 of four-region: best responses cycle, the double oracle mixes."""
    from swarmocp import best_response

    game = get_case("four-region")
    x1, x2 = sample_states(4, 1, seed=4)
    r = solve_open_loop(game, x1[0], x2[0])
    assert r.success and r.status == Status.CERTIFIED_MIXED, r.message
    assert "cycle" in r.message
    assert r.equilibrium == "mixed"
    p, q = r.probabilities1, r.probabilities2
    assert len(p) >= 2 and len(q) >= 2
    np.testing.assert_allclose([p.sum(), q.sum()], 1.0)
    t = r.schedule.times
    finals1, finals2, expected = [], [], np.zeros(2)
    for a, pa in zip(r.strategies1, p, strict=True):
        for b, qb in zip(r.strategies2, q, strict=True):
            traj = simulate(game, OpenLoopSchedule(times=t, u1=a, u2=b), x1[0], x2[0])
            expected += pa * qb * traj.payoffs
            finals1.append(traj.x1[-1])
            finals2.append(traj.x2[-1])
    np.testing.assert_allclose(expected, r.payoffs, atol=1e-8)
    # nobody gains against the opponent's mixture (independent best responses)
    Y2 = np.array(finals2[:len(q)])
    Y1 = np.array(finals1[::len(q)])
    br1 = best_response(game, 1, x1[0], Y2, weights=q, n_random=3, seed=1)
    br2 = best_response(game, 2, x2[0], Y1, weights=p, n_random=3, seed=1)
    assert br1.payoff - r.payoffs[0] <= 1e-5
    assert br2.payoff - r.payoffs[1] <= 1e-5


def test_best_response_cycle_without_double_oracle_is_a_failure():
    """Dirichlet state 36 of the benchmark (four-region, seed 0) has a period-2 cycle."""
    game = get_case("four-region")
    x1, x2 = sample_states(4, 150, seed=0)
    r = solve_open_loop(game, x1[36], x2[36], double_oracle=False)
    assert not r.success and r.status == Status.BEST_RESPONSE_CYCLE
    assert "cycle of period 2" in r.message and "double oracle disabled" in r.message
    assert r.nash_gap > 1e-5  # the returned (last) pair is exploitable, and says so


def test_restarts_are_seeded_recorded_and_named_in_the_message():
    game = get_case("four-region")
    a, b = restart_guesses(game, 3, seed=5), restart_guesses(game, 3, seed=5)
    for s, t in zip(a, b, strict=True):
        np.testing.assert_array_equal(s.times, t.times)
        np.testing.assert_array_equal(s.u1, t.u1)
        assert set(np.unique(s.u1)) <= {0.0, 1.0} and s.n_intervals == 2
    # state 36 (period-2 cycle): two restarts find no pure equilibrium either
    x1, x2 = sample_states(4, 150, seed=0)
    r = solve_open_loop(game, x1[36], x2[36], restarts=2)
    assert r.diagnostics["restarts_used"] == 2
    assert [c["guess"] for c in r.diagnostics["candidates"]][-2:] == ["restart 0", "restart 1"]
    assert "2 random restart(s) found no pure equilibrium" in r.message
    assert r.status == Status.CERTIFIED_MIXED


def test_restarts_screen_and_a_falsely_certified_pure_point_is_rejected():
    """Ten-region state 12 (seed 0): every default guess cycles (period 4). With the local
    best response alone, the 30th restart (seed 0) gave a "certified" pure equilibrium that
    player 1 beats by ~8.7e-5 (the independent audit agrees); the global search over
    terminal costates rejects it, so the default solve certifies a mixed equilibrium after
    screening all 40 restarts, most of them without iterating."""
    game = get_case("ten-region")
    x1, x2 = sample_states(10, 150, seed=0)
    local = solve_open_loop(game, x1[12], x2[12], br_options={"global_search": False})
    assert local.status == Status.CERTIFIED_PURE
    assert local.diagnostics["selected"] == "restart 29"
    br = so.best_response(game, 1, x1[12], local.x2[-1])
    assert br.payoff - local.payoffs[0] > 5e-5
    r = solve_open_loop(game, x1[12], x2[12])
    assert r.status == Status.CERTIFIED_MIXED and r.nash_gap <= 1e-5
    assert r.diagnostics["restarts_used"] == 40
    iterated = [b for b in r.diagnostics["best_response_iteration"]
                if b["guess"].startswith("restart")]
    assert len(iterated) < 20 and all(b["rounds"] <= 3 for b in iterated)
    screened = [c for c in r.diagnostics["candidates"] if c["guess"].startswith("restart")]
    assert len(screened) == 40 and all(np.isfinite(c["screen_gap"]) for c in screened)


def test_restarts_default_by_method():
    game = get_case("two-region")
    r = solve_open_loop(game, np.array([0.3, 0.7]), np.array([0.6, 0.4]), method="solve_bvp")
    assert r.success and r.diagnostics["restarts_used"] == 0
    with pytest.raises(ValueError, match="restarts"):
        solve_open_loop(game, np.array([0.3, 0.7]), np.array([0.6, 0.4]), restarts=-1)


def test_forced_failure_is_reported_as_failure():
    game = get_case("four-region")
    x1, x2 = sample_states(4, 1, seed=2)
    r = solve_open_loop(game, x1[0], x2[0], guesses=("hold",), pmp_max_iter=0, max_rounds=1,
                        double_oracle=False)
    assert not r.success
    assert r.status == Status.ITERATION_LIMIT
    assert r.message.startswith("iteration limit reached")
    assert "1 best-response rounds" in r.message
    assert r.equilibrium == "none"
    assert not r.certified


def test_uncertified_candidate_is_judged_by_its_gap():
    """certify=False: a PMP point that is not an equilibrium must not be a success."""
    game = get_case("four-region")
    x1, x2 = sample_states(4, 20, seed=0)
    statuses = set()
    for i in range(6):
        r = solve_open_loop(game, x1[i], x2[i], certify=False, guesses=("gradient",))
        assert r.success == (r.nash_gap <= 1e-5)
        assert r.status in (Status.CERTIFIED_PURE, Status.NOT_CERTIFIED)
        statuses.add(r.status)
    assert Status.NOT_CERTIFIED in statuses  # PMP points are often not equilibria


@pytest.mark.parametrize("case", ["two-region", "four-region"])
def test_solve_bvp_agrees_with_shooting_where_both_certify_the_same_equilibrium(case):
    game = get_case(case)
    x1, x2 = sample_states(game.n_vertices, 2, seed=5)
    agreed = 0
    for i in range(2):
        a = solve_open_loop(game, x1[i], x2[i])
        b = solve_open_loop(game, x1[i], x2[i], method="solve_bvp",
                            bvp_options={"sharpness": (10.0, 100.0, 1000.0)})
        assert a.success and b.success, (a.message, b.message)
        eqs = [a, *a.alternatives]
        same = [e for e in eqs if np.max(np.abs(e.x1[-1] - b.x1[-1])) < 1e-4
                and np.max(np.abs(e.x2[-1] - b.x2[-1])) < 1e-4]
        if same:
            np.testing.assert_allclose(same[0].payoffs, b.payoffs, atol=1e-4)
            agreed += 1
    assert agreed >= 1


def test_schedule_guess_from_a_rollout_reaches_the_same_equilibrium():
    game = get_case("four-region")
    x1, x2 = sample_states(4, 1, seed=0)
    r0 = solve_open_loop(game, x1[0], x2[0])
    rollout = simulate(game, r0.schedule, x1[0], x2[0], substeps=5)
    r = solve_open_loop(game, x1[0], x2[0], guesses=[rollout.schedule()])
    assert r.success and r.diagnostics["selected"] == "schedule 0"
    np.testing.assert_allclose(r.payoffs, r0.payoffs, atol=1e-4)


def test_solver_is_deterministic_and_result_pickles():
    game = get_case("four-region")
    x1, x2 = sample_states(4, 1, seed=7)
    r1 = solve_open_loop(game, x1[0], x2[0])
    r2 = pickle.loads(pickle.dumps(solve_open_loop(game, x1[0], x2[0])))
    np.testing.assert_array_equal(r1.payoffs, r2.payoffs)
    np.testing.assert_array_equal(r1.schedule.times, r2.schedule.times)
    assert r1.status == r2.status


def test_memoized_sweeps_do_not_change_results():
    """The exact-result memo (sweep, response objective) is invisible: cold == hot, bitwise."""
    import swarmocp.groundtruth._bestresponse as br_mod
    import swarmocp.groundtruth._sweep as sweep_mod

    game = get_case("ten-region")
    x1, x2 = sample_states(10, 1, seed=3)
    hot = solve_open_loop(game, x1[0], x2[0])
    sweep_mod._MEMO.clear()
    br_mod._OBJ_MEMO.clear()
    cold = solve_open_loop(game, x1[0], x2[0])
    for r in (hot, cold):
        assert r.success
    np.testing.assert_array_equal(hot.payoffs, cold.payoffs)
    np.testing.assert_array_equal(hot.schedule.times, cold.schedule.times)
    np.testing.assert_array_equal(hot.schedule.u1, cold.schedule.u1)
    np.testing.assert_array_equal(hot.schedule.u2, cold.schedule.u2)
    # a returned array is a fresh copy: mutating it does not poison the memo
    _, u = extremal_control(game, np.arange(10.0))
    u[:] = -1.0
    assert np.all(extremal_control(game, np.arange(10.0))[1] >= 0.0)


@pytest.mark.parametrize("case", ["four-region", "ten-region"])
def test_anderson_shooting_reaches_the_plain_iterations_pmp_point(case):
    from swarmocp.groundtruth._shooting import initial_guess, shoot

    game = get_case(case)
    X1, X2 = sample_states(game.n_vertices, 6, seed=0)
    agree = 0
    for x1, x2 in zip(X1, X2, strict=True):
        s1, s2 = initial_guess(game, x1, x2, "gradient")
        plain = shoot(game, x1, x2, s1, s2, max_iter=200, anderson=0)
        fast = shoot(game, x1, x2, s1, s2, max_iter=200)
        if plain.converged and fast.converged:
            np.testing.assert_allclose(fast.s1.final, plain.s1.final, atol=1e-10)
            np.testing.assert_allclose(fast.s2.final, plain.s2.final, atol=1e-10)
            agree += 1
    assert agree >= 3


def test_bimatrix_adapter_matching_pennies_and_selection():
    A = np.array([[1.0, -1.0], [-1.0, 1.0]])
    sol = solve_bimatrix(A, -A)
    np.testing.assert_allclose(sol.p, [0.5, 0.5], atol=1e-9)
    np.testing.assert_allclose(sol.q, [0.5, 0.5], atol=1e-9)
    # coordination game: two pure equilibria, the payoff-dominant one is selected
    A = np.array([[2.0, 0.0], [0.0, 1.0]])
    sol = solve_bimatrix(A, A)
    np.testing.assert_allclose(sol.p, [1, 0])
    assert sol.n_found == 2


def test_lemke_howson_terminates_on_degenerate_games_and_is_verified():
    """Rock-paper-scissors with duplicated strategies: degenerate, no pure equilibrium, 6x6
    (beyond support enumeration); nashpy's Lemke-Howson can cycle on such games."""
    R = np.array([[0.0, -1.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 1.0, 0.0]])
    A = np.kron(R, np.ones((2, 2)))
    sol = solve_bimatrix(A, -A)
    assert sol.method == "lemke-howson"
    np.testing.assert_allclose(sol.values, 0.0, atol=1e-9)
    assert np.max(A @ sol.q) <= sol.values[0] + 1e-9
    assert np.max(sol.p @ -A) <= sol.values[1] + 1e-9


def test_malformed_input_raises():
    game = get_case("four-region")
    x = np.full(4, 0.25)
    with pytest.raises(ValueError, match="method"):
        solve_open_loop(game, x, x, method="newton")
    with pytest.raises(ValueError, match="unknown option"):
        solve_open_loop(game, x, x, tolerance=1e-3)
    with pytest.raises(ValueError, match="tol"):
        solve_open_loop(game, x, x, tol=-1.0)
    with pytest.raises(ValueError, match="guesses"):
        solve_open_loop(game, x, x, guesses=("magic",))
    with pytest.raises(ValueError, match="x1_0"):
        solve_open_loop(game, [0.5, 0.5], x)
    bad = OpenLoopSchedule(times=np.array([0.0, 1.0]), u1=np.zeros((1, 4)), u2=np.zeros((1, 4)))
    with pytest.raises(ValueError, match="span"):
        solve_open_loop(game, x, x, guesses=[bad])
    with pytest.raises(ValueError, match="max_rounds"):
        solve_open_loop(game, x, x, max_rounds=0)
    with pytest.raises(TypeError, match="game"):
        solve_open_loop("four-region", x, x)


def test_cli_json_resimulates(capsys):
    rc = main(["solve", "--case", "four-region", "--random", "--seed", "3", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == (0 if out["success"] else 1)
    for key in ("success", "status", "message", "payoffs", "nash_gap", "wall_time_s", "t",
                "u1", "u2", "equilibrium"):
        assert key in out
    game = get_case("four-region")
    x1, x2 = sample_states(4, 1, seed=3)
    assert out["equilibrium"] == "pure"
    sched = OpenLoopSchedule(times=np.array(out["t"]), u1=np.array(out["u1"]),
                             u2=np.array(out["u2"]))
    traj = simulate(game, sched, x1[0], x2[0])
    np.testing.assert_allclose(traj.payoffs, out["payoffs"], atol=1e-8)


def test_cli_text_and_plot(tmp_path, capsys):
    png = tmp_path / "d.png"
    rc = main(["solve", "--case", "two-region", "--x1", "0.3,0.7", "--x2", "0.6,0.4",
               "--alpha", "2", "--plot", str(png)])
    out = capsys.readouterr().out
    assert rc == 0
    assert "certified_pure" in out and "switches at" in out
    assert png.stat().st_size > 1000


@pytest.mark.parametrize("argv,match", [
    (["solve", "--case", "two-region", "--x1", "0.3,0.8", "--x2", "0.5,0.5"], "sum to 1"),
    (["solve", "--case", "two-region", "--x1", "a,b", "--x2", "0.5,0.5"], "--x1"),
    (["solve", "--case", "two-region"], "--random"),
    (["solve", "--case", "two-region", "--random", "--x1", "0.5,0.5"], "not both"),
    (["solve", "--case", "nowhere", "--random"], "invalid choice"),
    (["solve", "--case", "two-region", "--random", "--tol", "0"], "tol"),
])
def test_cli_bad_input_exits_2(argv, match, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1


def test_results_do_not_depend_on_the_memo():
    """The exact-result memos only save time: a solve after `clear_memo` is identical."""
    game = get_case("four-region")
    x1, x2 = sample_states(4, 3, seed=4)
    warm = solve_open_loop(game, x1[1], x2[1])
    assert _MEMO and _OBJ_MEMO
    clear_memo()
    assert not _MEMO and not _OBJ_MEMO
    cold = solve_open_loop(game, x1[1], x2[1])
    assert cold.status == warm.status
    np.testing.assert_array_equal(cold.payoffs, warm.payoffs)
    np.testing.assert_array_equal(cold.schedule.times, warm.schedule.times)
    np.testing.assert_array_equal(cold.schedule.u1, warm.schedule.u1)


# --------------------------------------------------------------------------- options records
@pytest.mark.parametrize("key,value,match", [
    ("tol", -1.0, "`tol` must be a positive number"),
    ("tol", float("nan"), "`tol` must be a positive number"),
    ("tol", True, "`tol` must be a positive number"),
    ("guesses", ("magic",), "`guesses` must be a non-empty sequence"),
    ("guesses", (), "`guesses` must be a non-empty sequence"),
    ("certify", "yes", "`certify` must be true or false"),
    ("max_rounds", 0, "`max_rounds` must be an integer >= 1"),
    ("restarts", -1, "`restarts` must be an integer >= 0"),
    ("seed", -1, "`seed` must be an integer >= 0"),
    ("double_oracle", 1, "`double_oracle` must be true or false"),
    ("max_oracle", 0, "`max_oracle` must be an integer >= 1"),
    ("pmp_max_iter", 1.5, "`pmp_max_iter` must be an integer >= 0"),
    ("output_points", 1, "`output_points` must be an integer >= 2"),
    ("br_options", {"n_intervals": 0}, "`n_intervals` must be an integer >= 1"),
    ("br_options", {"nope": 1}, "unknown br_options"),
    ("br_options", 3, "`br_options` must be a BestResponseOptions"),
    ("bvp_options", {"n_nodes": 1}, "`n_nodes` must be an integer >= 2"),
    ("bvp_options", {"max_nodes": 0}, "`max_nodes` must be an integer >= 2"),
    ("bvp_options", {"tol": 0.0}, "`tol` must be a positive number"),
    ("bvp_options", {"sharpness": ()}, "`sharpness` must be a non-empty sequence"),
    ("bvp_options", {"scale_sharpness": "no"}, "`scale_sharpness` must be true or false"),
    ("bvp_options", {"nope": 1}, "unknown bvp_options"),
    ("casadi_options", {"substeps": 0}, "`substeps` must be an integer >= 1"),
    ("casadi_options", {"sharpness": (1.0, -1.0)}, "`sharpness` must be a non-empty"),
    ("casadi_options", {"tol": -1}, "`tol` must be a positive number"),
    ("casadi_options", {"nope": 1}, "unknown casadi_options"),
    ("tolerance", 1e-3, "unknown option"),
])
def test_solve_options_are_validated(key, value, match):
    from swarmocp.groundtruth import SolveOptions

    with pytest.raises(ValueError, match=match):
        SolveOptions.coerce(**{key: value})
    game = get_case("two-region")
    with pytest.raises(ValueError, match=match):
        solve_open_loop(game, [0.3, 0.7], [0.6, 0.4], **{key: value})


def test_solve_options_record_and_keywords_agree():
    from swarmocp.groundtruth import (
        BestResponseOptions,
        CasadiOptions,
        CollocationOptions,
        SolveOptions,
    )

    opts = SolveOptions.coerce(tol=1e-6, guesses="gradient", br_options={"n_intervals": 12},
                               bvp_options={"n_nodes": 51}, casadi_options={"substeps": 2})
    assert opts.guesses == ("gradient",)
    assert opts.best_response == BestResponseOptions(n_intervals=12)
    assert opts.collocation == CollocationOptions(n_nodes=51)
    assert opts.casadi == CasadiOptions(substeps=2)
    assert SolveOptions(best_response={"n_intervals": 12}).best_response == opts.best_response
    assert opts.replace(tol=1e-5).tol == 1e-5 and opts.tol == 1e-6  # frozen: a copy
    with pytest.raises(AttributeError):
        opts.tol = 1.0  # type: ignore[misc]
    assert SolveOptions().restarts_for("shooting") == 40
    assert SolveOptions().restarts_for("casadi") == 0
    assert SolveOptions(restarts=3).restarts_for("solve_bvp") == 3
    with pytest.raises(TypeError, match="options"):
        SolveOptions.coerce(3)
    game = get_case("two-region")
    a = solve_open_loop(game, [0.3, 0.7], [0.6, 0.4], tol=1e-6, br_options={"n_intervals": 12})
    b = solve_open_loop(game, [0.3, 0.7], [0.6, 0.4],
                        options=SolveOptions(tol=1e-6,
                                             best_response=BestResponseOptions(n_intervals=12)))
    np.testing.assert_array_equal(a.payoffs, b.payoffs)
    np.testing.assert_array_equal(a.schedule.times, b.schedule.times)
    assert a.status == b.status and a.message == b.message


def test_status_tables_are_complete_and_codes_are_stable():
    from swarmocp.groundtruth import (
        CANDIDATE_MESSAGES,
        ITERATION_MESSAGES,
        STATUS_MESSAGES,
        CandidateStatus,
        IterationStatus,
    )

    # datasets store Status by number: the codes never move (2 is retired)
    assert {s.name: int(s) for s in Status} == {
        "CERTIFIED_PURE": 0, "CERTIFIED_MIXED": 1, "ITERATION_LIMIT": 3,
        "BEST_RESPONSE_CYCLE": 4, "NOT_CERTIFIED": 5, "NUMERICAL_ERROR": 6}
    assert set(STATUS_MESSAGES) == set(Status)
    assert set(CANDIDATE_MESSAGES) == set(CandidateStatus)
    assert set(ITERATION_MESSAGES) == set(IterationStatus)
    # solve_bvp's own codes 0-3 keep their meaning
    assert [int(CandidateStatus[n]) for n in ("CONVERGED", "MAX_NODES", "SINGULAR_JACOBIAN",
                                              "BC_TOLERANCE")] == [0, 1, 2, 3]


def test_certificate_fields_and_candidate_records():
    from swarmocp.groundtruth import Candidate, CandidateStatus
    from swarmocp.groundtruth._shooting import initial_guess, shoot

    game = get_case("two-region")
    r = solve_open_loop(game, [0.3, 0.7], [0.6, 0.4], prove=False)
    assert r.certificate == "searched" and np.isnan(r.nash_gap_bound)
    assert all(a.certificate == "searched" for a in r.alternatives)
    fail = solve_open_loop(game, [0.3, 0.7], [0.6, 0.4], certify=False, guesses="hold",
                           pmp_max_iter=0, prove=False)
    assert fail.certificate == ("searched" if fail.success else "none")
    s1, s2 = initial_guess(game, np.array([0.3, 0.7]), np.array([0.6, 0.4]), "gradient")
    out = shoot(game, np.array([0.3, 0.7]), np.array([0.6, 0.4]), s1, s2, max_iter=1)
    assert isinstance(out, Candidate) and out.method == "shooting"
    assert out.status == (CandidateStatus.CONVERGED if out.converged
                          else CandidateStatus.NOT_CONVERGED)
    with pytest.raises(ValueError, match="certificate"):
        type(r)(success=False, status=Status.NOT_CERTIFIED, message="", certificate="maybe")


def test_internal_bugs_raise_and_numerical_errors_are_results(monkeypatch):
    """Only the expected numerical failures become NUMERICAL_ERROR; a bug raises."""
    import swarmocp.groundtruth._solve as solve_mod

    game = get_case("two-region")

    def linalg(*args, **kwargs):
        raise np.linalg.LinAlgError("SVD did not converge")

    monkeypatch.setattr(solve_mod, "shoot", linalg)
    r = solve_open_loop(game, [0.3, 0.7], [0.6, 0.4])
    assert r.status == Status.NUMERICAL_ERROR and "LinAlgError" in r.message
    assert not r.success and r.certificate == "none"

    def bug(*args, **kwargs):
        raise KeyError("a bug in our own code")

    monkeypatch.setattr(solve_mod, "shoot", bug)
    with pytest.raises(KeyError):
        solve_open_loop(game, [0.3, 0.7], [0.6, 0.4])


def test_pair_schedule_merges_both_grids():
    from swarmocp._pwc import pair_schedule

    s = pair_schedule(np.array([0.0, 1.0, 2.0]), np.array([[0.0], [1.0]]),
                      np.array([0.0, 0.5, 2.0]), np.array([[1.0], [0.0]]))
    np.testing.assert_array_equal(s.times, [0.0, 0.5, 1.0, 2.0])
    np.testing.assert_array_equal(s.u1[:, 0], [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(s.u2[:, 0], [1.0, 0.0, 0.0])


@pytest.mark.parametrize("case,alpha", [("two-region", 1.0), ("four-region", 1.0),
                                        ("four-region", 0.5)])
def test_certificates_are_proved_where_the_payoff_is_convex(case, alpha):
    """alpha <= 1 and M <= 4: every certified state carries a proved bound <= tol, and the
    bound is >= the searched gap (the search is a lower bound, the proof an upper one)."""
    game = get_case(case, alpha=alpha)
    x1, x2 = sample_states(game.n_vertices, 3, seed=17)
    for k in range(3):
        r = solve_open_loop(game, x1[k], x2[k])
        assert r.success
        assert r.certificate == "proved", r.diagnostics.get("proof")
        assert r.nash_gap - 1e-12 <= r.nash_gap_bound <= 1e-5
        proof = r.diagnostics["proof"]
        assert proof["seconds"] > 0 and len(proof["upper"]) == 2
        # each player's proved best-response bound is above what the search found
        for i, (x0, y) in enumerate([(x1[k], r.x2[-1]), (x2[k], r.x1[-1])]):
            br = best_response(game, i + 1, x0, y)
            assert proof["upper"][i] >= br.payoff - 1e-12


def test_proof_is_skipped_where_convexity_is_not_known():
    game = get_case("four-region", alpha=20.0)
    x1, x2 = sample_states(4, 1, seed=17)
    r = solve_open_loop(game, x1[0], x2[0])
    assert r.success and r.certificate == "searched" and np.isnan(r.nash_gap_bound)
    assert "proof" not in r.diagnostics
    ten = get_case("ten-region")
    x1, x2 = sample_states(10, 1, seed=17)
    r = solve_open_loop(ten, x1[0], x2[0])  # M > 4: not proved unless asked
    assert r.success and r.certificate == "searched"
    from swarmocp.groundtruth import SolveOptions

    with pytest.raises(ValueError, match="`prove` must be"):
        SolveOptions(prove="yes")


def test_the_proof_replaces_the_full_round_and_changes_no_answer():
    """Where the solve proves (four-region, alpha 1), a pair the cheap rounds leave unchanged
    is proved instead of searched by a full round: the same equilibria as the searched solve
    (whose full rounds confirm them), fewer best responses, and a bound above the gap."""
    game = get_case("four-region")
    x1, x2 = sample_states(4, 4, seed=23)
    n_proved = 0
    for k in range(4):
        proved = solve_open_loop(game, x1[k], x2[k])
        searched = solve_open_loop(game, x1[k], x2[k], prove=False)
        assert proved.success and searched.success
        assert proved.certificate == "proved" and searched.certificate == "searched"
        assert proved.equilibrium == searched.equilibrium
        np.testing.assert_allclose(proved.payoffs, searched.payoffs, rtol=0, atol=1e-12)
        assert len(proved.alternatives) == len(searched.alternatives)
        assert proved.nash_gap <= proved.nash_gap_bound <= 1e-5
        its_p = proved.diagnostics["best_response_iteration"]
        its_s = searched.diagnostics["best_response_iteration"]
        for a, b in zip(its_p, its_s, strict=True):
            if a["status"] == "certified" and "proved bound" in a["message"]:
                n_proved += 1
                assert a["best_responses"] < b["best_responses"]  # no full round
    assert n_proved >= 4


def test_the_double_oracle_budget_certifies_a_slow_ten_region_mixture():
    """Ten-region, alpha 20, state 14 of seed 2034: best responses cycle and the double
    oracle needs 27 iterations, so 25 (the former default) left it uncertified (the
    budget is the default's: ``SolveOptions().max_oracle``)."""
    assert SolveOptions().max_oracle >= 27
    game = so.get_case("ten-region", alpha=20.0)
    X1, X2 = so.sample_states(10, 60, seed=2034)
    r = so.solve_open_loop(game, X1[14], X2[14])
    assert r.status == Status.CERTIFIED_MIXED and r.nash_gap <= 1e-5
    assert "27 iteration(s)" in r.message
