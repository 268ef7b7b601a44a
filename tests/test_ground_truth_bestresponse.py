"""Best response and Nash gap: exact gradients, closed forms, brute force, validation."""

from __future__ import annotations

import numpy as np
import pytest

import swarmocp as so
from swarmocp import OpenLoopSchedule, get_case, simulate
from swarmocp._pwc import expm_batch, flows, forward
from swarmocp.groundtruth._bestresponse import _GridProblem, _opponents, best_response, nash_gap
from swarmocp.groundtruth._sweep import extremal_control


def _two_region_equilibrium(game, a, b):
    """The separating closed-form equilibrium schedule of two-region.

    (docs/model.md, "Two-region closed form")
    """
    hi = game.graph.u_max[0]
    # edges: (0 -> 1), (1 -> 0); the player with more mass in region 1 gathers there
    to1, to2 = np.array([[0.0, hi]]), np.array([[hi, 0.0]])
    u1, u2 = (to1, to2) if a >= b else (to2, to1)
    return OpenLoopSchedule(times=np.array([0.0, game.horizon]), u1=u1, u2=u2)


def test_expm_batch_matches_scipy():
    from scipy.linalg import expm
    rng = np.random.default_rng(0)
    game = get_case("ten-region")
    u = rng.random((20, game.n_edges)) * 3
    A = game.graph.generator(u) * rng.random(20)[:, None, None] * 2
    np.testing.assert_allclose(expm_batch(A), expm(A), atol=1e-13)


def test_grid_gradient_matches_finite_differences():
    rng = np.random.default_rng(1)
    game = get_case("four-region", alpha=3.0)
    x0, y = rng.dirichlet(np.ones(4)), rng.dirichlet(np.ones(4))
    Y, w = _opponents(game, y, None)
    prob = _GridProblem(game, x0, Y, w, np.linspace(0, game.horizon, 9))
    u = rng.random(prob.K * prob.E)
    _, grad = prob.evaluate(u)
    eye = np.eye(u.size)
    fd = np.array([(prob.evaluate(u + 1e-6 * eye[i])[0] - prob.evaluate(u - 1e-6 * eye[i])[0])
                   / 2e-6 for i in range(u.size)])
    np.testing.assert_allclose(grad, fd, atol=1e-8)


def test_extremal_control_beats_random_schedules():
    """The exact sweep maximizes c . x(T) (dynamic programming); no schedule does better."""
    rng = np.random.default_rng(2)
    game = get_case("four-region")
    for _ in range(3):
        c = rng.normal(size=4)
        x0 = rng.dirichlet(np.ones(4))
        t, u = extremal_control(game, c)
        best = forward(flows(game, t, u), x0)[-1] @ c
        for _ in range(300):
            tt = np.sort(np.concatenate([[0, game.horizon], rng.random(5) * game.horizon]))
            uu = rng.random((6, 4))
            assert forward(flows(game, tt, uu), x0)[-1] @ c <= best + 1e-12


@pytest.mark.parametrize("alpha,horizon,u_max", [(1.0, 2.5, 1.0), (20.0, 1.0, 2.0)])
def test_two_region_best_response_closed_form(alpha, horizon, u_max):
    """Against a fixed final state, the best response gathers everything on one side."""
    from swarmocp import Graph, SwarmGame
    game = SwarmGame(graph=Graph.bidirected(2, [(0, 1)], u_max=u_max), horizon=horizon,
                     alpha=alpha)
    rng = np.random.default_rng(3)
    for _ in range(5):
        a, yb = rng.random(2)
        r = best_response(game, 1, [a, 1 - a], [yb, 1 - yb])
        e = np.exp(-horizon * u_max)
        ends = [1 - (1 - a) * e, a * e]  # region-1 mass gathered in 1, or emptied
        vals = [(x - yb) * np.tanh(alpha * (x - yb)) for x in ends]
        assert r.payoff == pytest.approx(max(vals), abs=1e-12)


def test_nash_gap_of_closed_form_equilibrium_is_zero_and_deviation_resimulates():
    game = get_case("two-region")
    rng = np.random.default_rng(4)
    for _ in range(3):
        a, b = rng.random(2)
        sched = _two_region_equilibrium(game, a, b)
        ng = nash_gap(game, [a, 1 - a], [b, 1 - b], sched)
        assert abs(ng.gap) <= 1e-12
        for i in range(2):
            traj = simulate(game, ng.deviations[i], [a, 1 - a], [b, 1 - b])
            assert traj.payoffs[i] == pytest.approx(ng.best_responses[i], abs=1e-10)


def test_nash_gap_detects_a_bad_strategy():
    """A player that does nothing is exploitable; the gap is its exact improvement."""
    game = get_case("four-region")
    rng = np.random.default_rng(5)
    x1, x2 = rng.dirichlet(np.ones(4)), rng.dirichlet(np.ones(4))
    zero = np.zeros((1, 4))
    sched = OpenLoopSchedule(times=np.array([0.0, game.horizon]), u1=zero, u2=zero)
    ng = nash_gap(game, x1, x2, sched)
    assert ng.gap > 1e-2
    assert len(ng.responses[0].local_values) >= 3
    for i in range(2):
        traj = simulate(game, ng.deviations[i], x1, x2)
        assert traj.payoffs[i] == pytest.approx(ng.best_responses[i], abs=1e-10)
        assert ng.gains[i] == pytest.approx(ng.best_responses[i] - ng.payoffs[i])


def test_mixture_best_response_is_expected_payoff():
    game = get_case("four-region")
    rng = np.random.default_rng(6)
    x0 = rng.dirichlet(np.ones(4))
    Y = rng.dirichlet(np.ones(4), size=2)
    w = np.array([0.3, 0.7])
    r = best_response(game, 2, x0, Y, weights=w)
    xT = forward(flows(game, r.times, r.controls), x0)[-1]
    expected = sum(wj * game.payoffs(xT, yj)[0] for wj, yj in zip(w, Y, strict=True))
    assert r.payoff == pytest.approx(expected, abs=1e-12)


def test_best_response_validation():
    game = get_case("four-region")
    x = np.full(4, 0.25)
    with pytest.raises(ValueError, match="player"):
        best_response(game, 3, x, x)
    with pytest.raises(ValueError, match="opponent_final_state"):
        best_response(game, 1, x, np.ones(3) / 3)
    with pytest.raises(ValueError, match="weights"):
        best_response(game, 1, x, np.stack([x, x]), weights=[0.5, 0.6])
    with pytest.raises(ValueError, match="x_own_0"):
        best_response(game, 1, [0.5, 0.5, 0.5, -0.5], x)
    with pytest.raises(TypeError, match="schedule"):
        nash_gap(game, x, x, "not a schedule")


# ----------------------------------------------------------------- global search over costates
def _reproducer() -> tuple[np.ndarray, np.ndarray]:
    """The ten-region state of the sound-certificates issue (alpha = 1)."""
    x1 = np.array([0.057498, 0.070536, 0.084034, 0.214608, 0.191979, 0.199062, 0.029073,
                   0.006109, 0.000147, 0.146952])
    x2 = np.array([0.011680, 0.017135, 0.029602, 0.184839, 0.397708, 0.050803, 0.013522,
                   0.109949, 0.065483, 0.119280])
    return x1 / x1.sum(), x2 / x2.sum()


def test_global_search_finds_the_missed_deviation():
    """Without the costate search the solver certifies a pair that player 1 beats by 1.1e-3;
    the global best response finds that deviation, and re-simulation confirms it."""
    game = get_case("ten-region", alpha=1.0)
    x1, x2 = _reproducer()
    local = so.solve_open_loop(game, x1, x2, br_options={"global_search": False})
    assert local.equilibrium == "pure"
    np.testing.assert_allclose(local.payoffs, [0.072883, 0.068739], atol=2e-6)
    y2 = local.x2[-1]
    br = best_response(game, 1, x1, y2, starts=[(local.schedule.times, local.schedule.u1)])
    assert br.payoff >= 0.073975 - 1e-6
    dev = so.simulate(game, OpenLoopSchedule(times=br.times, u1=br.controls, u2=br.controls),
                      x1, x1)
    np.testing.assert_allclose(dev.x1[-1], br.final_state, atol=1e-12)
    gap = nash_gap(game, x1, x2, local.schedule)
    assert gap.gains[0] >= 1.0e-3


def test_reproducer_certified_with_global_search():
    """With the costate search the returned equilibrium differs and survives it."""
    game = get_case("ten-region", alpha=1.0)
    x1, x2 = _reproducer()
    res = so.solve_open_loop(game, x1, x2)
    assert res.success
    assert abs(res.payoffs[0] - 0.072883) > 1e-4  # not the falsely certified pair
    gap = nash_gap(game, x1, x2, res.schedule, bank_size=4000, n_basins=8, seed=3)
    assert gap.gap <= 1e-5


def test_direction_bank_flows_are_exact_reachable_states():
    """Each bank entry's flow maps any density to a reachable final state (a density)."""
    from swarmocp.groundtruth._costate import direction_bank

    game = get_case("four-region")
    bank = direction_bank(game, 64, seed=1)
    assert bank.flows.shape == (bank.directions.shape[0], 4, 4)
    np.testing.assert_allclose(bank.flows.sum(axis=1), 1.0, atol=1e-12)  # mass conserved
    assert np.all(bank.flows >= -1e-15)
    # the vertex directions gather at least as much mass as doing nothing
    x0 = np.full(4, 0.25)
    X = bank.flows[:4] @ x0
    assert np.all(np.diag(X) >= 0.25 - 1e-12)


def test_best_response_options_validated():
    with pytest.raises(ValueError, match="`n_basins` must be an integer >= 1; got 0"):
        so.groundtruth.BestResponseOptions(n_basins=0)
    with pytest.raises(ValueError, match="`global_search` must be True or False; got 'yes'"):
        so.groundtruth.BestResponseOptions(global_search="yes")
    with pytest.raises(ValueError, match=r"unknown best-response option\(s\) \['bogus'\]"):
        best_response(get_case("two-region"), 1, [0.5, 0.5], [0.5, 0.5], options={"bogus": 1})


def test_anderson_costate_search_values_are_exact():
    """Every value of the accelerated fixed-point search is the exact payoff of its control."""
    from swarmocp.groundtruth._bestresponse import response_objective
    from swarmocp.groundtruth._costate import costate_search, direction_bank

    game = so.SwarmGame(graph=so.Graph.ring(8), horizon=2.5, alpha=1.0, name="ring8-test")
    rng = np.random.default_rng(4)
    x0, y = rng.dirichlet(np.ones(8), size=2)
    Y, w = _opponents(game, y, None)
    bank = direction_bank(game, 200, 0)
    plain = costate_search(game, x0, Y, w, bank=bank, directions=[y], anderson=0)
    fast = costate_search(game, x0, Y, w, bank=bank, directions=[y], anderson=3)
    for v, t, u, xT in fast:
        xs = forward(flows(game, t, u), x0)[-1]
        np.testing.assert_allclose(xs, xT, atol=1e-13)
        assert abs(response_objective(game, xs, Y, w)[0] - v) <= 1e-12
    # alpha = 1: the payoff is convex, the plain map ascends; the accelerated one finds as much
    assert max(f[0] for f in fast) >= max(p[0] for p in plain) - 1e-9


def test_step_grid_controls_are_exact_and_admissible():
    """The batched step grid (issue 21): each row's control is bang-bang with switches on the
    grid, its exact final state is the grid's, and the bank's flows are the grid's flows."""
    from swarmocp.groundtruth._costate import BANK_STEPS, StepGrid, _batched_flows, _grid_steps

    game = so.SwarmGame(graph=so.Graph.grid(2, 3), horizon=2.5, alpha=1.0, name="grid2x3-test")
    rng = np.random.default_rng(8)
    C = rng.normal(size=(40, 6))
    x0 = rng.dirichlet(np.ones(6))
    grid = StepGrid(game, 48)
    steps = grid.sweep(C)
    X = grid.final_states(steps, x0)
    np.testing.assert_allclose(grid.flows(steps) @ x0, X, atol=1e-14)
    np.testing.assert_allclose(X.sum(axis=1), 1.0, atol=1e-13)
    g = game.graph
    for r in range(0, 40, 7):
        t, u = grid.control(steps, r)
        assert np.all((u == g.u_min_array) | (u == g.u_max_array))
        np.testing.assert_allclose(np.round(t / grid.delta), t / grid.delta, atol=1e-9)
        np.testing.assert_allclose(forward(flows(game, t, u), x0)[-1], X[r], atol=1e-13)
    # a second sweep reuses the kept flows and gives the same result, bit for bit
    np.testing.assert_array_equal(grid.final_states(grid.sweep(C), x0), X)
    bank_grid = StepGrid(game, _grid_steps(game, BANK_STEPS))
    np.testing.assert_array_equal(_batched_flows(game, C), bank_grid.flows(bank_grid.sweep(C)))


@pytest.mark.parametrize("graph", [so.Graph.ring(12), so.Graph.grid(3, 3)],
                         ids=["ring12", "grid3x3"])
def test_grid_stage_reaches_the_exact_search_maximum(graph):
    """Cross-method: the default search (grid stage, 4 exact paths) reaches the maximum of the
    search that refines every basin with the exact sweep (alpha = 1), on 6 seeded states."""
    from swarmocp.groundtruth._bestresponse import response_objective
    from swarmocp.groundtruth._costate import costate_search, direction_bank

    game = so.SwarmGame(graph=graph, horizon=2.5, alpha=1.0, name="grid-stage-test")
    M = game.n_vertices
    bank = direction_bank(game, 30 * M * M, 0)
    rng = np.random.default_rng(12)
    for _ in range(6):
        x0, y = rng.dirichlet(np.ones(M), size=2)
        Y, w = _opponents(game, y, None)
        exact = costate_search(game, x0, Y, w, bank=bank, n_basins=2 * M, directions=[y])
        fast = costate_search(game, x0, Y, w, bank=bank, n_basins=2 * M, directions=[y],
                              n_refined=4)
        assert len(fast) <= 4 < len(exact)  # the grid stage ran
        assert max(f[0] for f in fast) >= max(e[0] for e in exact) - 1e-9
        for v, t, u, xT in fast:
            xs = forward(flows(game, t, u), x0)[-1]
            np.testing.assert_allclose(xs, xT, atol=1e-13)
            assert abs(response_objective(game, xs, Y, w)[0] - v) <= 1e-12


# ring20, dataset seed 2027 (Dirichlet), sample 13, player 1: its initial density, the
# opponent's final density of the equilibrium certified with 2 M basins, and the payoff of
# the independent audit's best deviation (audit_best_response, starts=2), which gains
# 5.47e-6 over the certified pair (benchmarks/results/audit_ring20_n50_gridstage_2026-12-16.json)
_RING20_AUDIT13 = (
    [0.08398676115294149, 0.11687575861020724, 0.03311369944367453, 0.043296348755084396,
     0.011906264383118637, 0.019429969823617808, 0.027775557191765134, 0.015939019232820272,
     0.05586977032430419, 0.017659025682471845, 0.12738517234215369, 0.0029981917571324022,
     0.02306770433365009, 0.024531645695036096, 0.016853446420487892, 0.016393543291702752,
     0.004187247583365837, 0.05909056884010118, 0.15011220916959955, 0.14952809596676483],
    [0.14612986049509502, 0.002192040652463329, 0.01670345921937847, 0.012643567404045937,
     0.021664236376907637, 0.2765785644527028, 0.001404657474729037, 0.0033628008547730943,
     0.005459607774512018, 0.17114662275913414, 0.0004688767526107619, 0.0015021195307171708,
     0.0023368149339790035, 0.24437194453568264, 6.727851705673901e-06, 0.0003330017410336145,
     0.00501136303378906, 0.08021314076471178, 0.003094168904701891, 0.00537642448732705],
    0.01903266927341845,
)


def test_default_basins_reach_the_ring20_audit_deviation():
    """4 M basins (the grid-stage default) reach the audit's deviation; 2 M did not."""
    x_own, y, audit_payoff = _RING20_AUDIT13
    game = so.SwarmGame(graph=so.Graph.ring(20), horizon=2.5, alpha=1.0, name="ring20")
    x_own, y = np.array(x_own), np.array(y)
    br = best_response(game, 1, x_own, y)
    assert br.payoff >= audit_payoff - 1e-9
    old = best_response(game, 1, x_own, y, n_basins=40)
    assert old.payoff < audit_payoff - 1e-6  # the miss this guards against


def test_refined_basins_default_depends_on_alpha():
    from swarmocp.groundtruth._bestresponse import REFINED_BASINS, _refined

    g = so.Graph.ring(6)
    assert _refined(so.SwarmGame(graph=g, alpha=1.0), None) == REFINED_BASINS
    assert _refined(so.SwarmGame(graph=g, alpha=20.0), None) is None  # no grid stage
    assert _refined(so.SwarmGame(graph=g, alpha=20.0), 5) == 5
    assert _refined(so.SwarmGame(graph=so.Graph.ring(4), alpha=1.0), None) is None
    with pytest.raises(ValueError, match="`n_refined` must be an integer >= 1; got 0"):
        so.groundtruth.BestResponseOptions(n_refined=0)




# ring20 (seed 11, Dirichlet(1) pairs): the opponent's final density in a pair the solver
# certified before the fix (an input here), and the final density of the independent
# audit's best deviation (audit_best_response, AuditOptions(starts=2)), re-simulated exactly
# from its controls, with the audit's payoff (docs/certificates.md §6). State 1, player 1
# (missed by 4 basins); state 4, player 2 (missed by 20 = M basins).
_RING20_CASES = {
    "state1-player1": (1, 1, 4, 0.020302653517063854, [
        2.3628707866428730e-02, 1.4635291362663225e-01, 1.9687031985762080e-03,
        5.5358199392518360e-03, 6.1670719783057460e-03, 2.2331387873733285e-02,
        3.7454029232340806e-02, 2.6981515312546939e-01, 3.2504673842644778e-02,
        5.3921597622066052e-05, 4.4490333483835585e-04, 3.1615390561136039e-03,
        7.2137437784076707e-03, 2.0776722098130564e-02, 3.2193681500555976e-01,
        9.6049374976739550e-04, 3.7237813600312945e-03, 8.0749803915613524e-02,
        2.9387227470870844e-03, 1.2281092673445860e-02], [
        4.7552164170337387e-03, 5.6577680105247977e-03, 1.8285413279267651e-02,
        3.4595130626835335e-02, 3.5826981440492361e-01, 4.0605378156948979e-02,
        1.0152878099117845e-04, 1.9185246103818662e-03, 6.4085320739224860e-03,
        1.1995550346757098e-02, 9.5353557073354876e-03, 1.0028191142729435e-02,
        2.4600898982563174e-01, 9.6890285841419923e-03, 1.0439309012321155e-02,
        1.0562542230806816e-01, 2.7147881677071920e-03, 1.9686836648269415e-03,
        8.9257933416820243e-03, 1.1247158153796927e-01]),
    "state4-player2": (4, 2, 20, 0.01666314455033594, [
        2.5878968226569123e-03, 3.6676551043260137e-03, 5.4527078923579308e-03,
        2.4907197785325408e-01, 7.9374372174465543e-04, 3.3044383681571552e-03,
        1.5722689534590037e-01, 2.9119664742708955e-04, 3.9858308173467021e-02,
        4.0418721037459764e-03, 8.2163605462358472e-03, 7.0303879028139008e-03,
        1.5397050203576566e-02, 1.6770559289196213e-01, 2.5043164750533867e-03,
        1.1626222466866397e-02, 2.2027440299678853e-02, 2.5678830822631105e-01,
        4.1385768809639567e-02, 1.0218601448255913e-03], [
        3.0683273527321742e-02, 5.5636891790527693e-02, 2.9836747437065086e-01,
        2.6488415278793616e-03, 1.4968627961689690e-02, 1.6628145877154582e-01,
        4.8131378529066571e-03, 4.3368895731038748e-02, 4.2072710716189749e-03,
        1.1664468039647817e-02, 2.0628359509219551e-02, 1.8289658814731230e-01,
        8.5351666934755897e-03, 9.5434503808293717e-03, 9.1635771421445758e-02,
        1.3113230289773844e-03, 3.6592232028655643e-02, 6.7198599726320967e-04,
        3.5981306693653112e-03, 1.1946651478628317e-02]),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(_RING20_CASES))
def test_ring20_best_response_reaches_the_audit_deviation(case):
    """The default search (2 M basins) reaches the audit's deviation; fewer basins did not."""
    from swarmocp.groundtruth._bestresponse import response_objective

    state, player, old_basins, audit_payoff, y, x_audit = _RING20_CASES[case]
    Y, x_audit = np.array(y), np.array(x_audit)
    game = so.SwarmGame(graph=so.Graph.ring(20), horizon=2.5, alpha=1.0, name="ring20")
    rng = np.random.default_rng(11)
    for _ in range(state + 1):
        x0 = rng.dirichlet(np.ones(20), size=2)[player - 1]
    audit_value = response_objective(game, x_audit, Y[None, :], np.ones(1))[0]
    assert abs(x_audit.sum() - 1.0) < 1e-12
    assert abs(audit_value - audit_payoff) < 1e-12
    br = best_response(game, player, x0, Y)
    assert br.payoff >= audit_value - 1e-9
    old = best_response(game, player, x0, Y, n_basins=old_basins)
    assert old.payoff < audit_value - 1e-6  # the miss this guards against
