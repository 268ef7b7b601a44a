"""The independent best-response audit: closed form, cross-method check, reproducer, CLI."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np
import pytest

import swarmocp as so
from swarmocp.audit import (
    AuditOptions,
    AuditStatus,
    audit_best_response,
    audit_equilibrium,
)
from swarmocp.cli import main
from swarmocp.dataset import generate_dataset
from tests.conftest import two_region_value

FAST = AuditOptions(starts=2, refine=2)


def test_audit_imports_nothing_from_groundtruth():
    for path in (Path(so.__file__).parent / "audit").glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                assert "groundtruth" not in (node.module or ""), path
                assert not (node.level == 2 and node.module is None), path  # from .. import
            elif isinstance(node, ast.Import):
                assert all("groundtruth" not in a.name for a in node.names), path


def test_two_region_best_response_equals_closed_form(two_region):
    T = two_region.horizon
    x0, y0 = 0.3, 0.6
    x1, x2 = np.array([x0, 1 - x0]), np.array([y0, 1 - y0])
    idle = so.OpenLoopSchedule(times=[0.0, T], u1=[[0.0, 0.0]], u2=[[0.0, 0.0]])
    audit = audit_equilibrium(two_region, x1, x2, idle, options=FAST)
    # against an idle opponent, x(T) in region 1 ranges over [x0 e^-T, 1 - (1 - x0) e^-T]
    for i, (own, other) in enumerate(((x0, y0), (1 - y0, 1 - x0))):
        ends = np.array([own * np.exp(-T), 1 - (1 - own) * np.exp(-T)])
        d = ends - other
        best = float(np.max(d * np.tanh(d)))
        assert audit.best_deviations[i] == pytest.approx(best, abs=1e-6)
    d0 = abs(x0 - y0)
    assert audit.payoffs == pytest.approx([d0 * np.tanh(d0)] * 2, abs=1e-12)
    assert audit.max_gain > 0.2  # the idle pair is far from an equilibrium
    assert audit.success and audit.status == AuditStatus.CONVERGED
    # each deviation re-simulates to the reported payoff
    for i, dev in enumerate(audit.deviations):
        pay = so.simulate(two_region, dev, x1, x2).payoffs[i]
        assert pay == pytest.approx(audit.best_deviations[i], abs=1e-12)


def test_two_region_equilibrium_is_not_beaten(two_region):
    T = two_region.horizon
    x0, y0 = 0.55, 0.4  # swarm 1 gathers in region 1 (edge 2->1 at u_max), swarm 2 in region 2
    x1, x2 = np.array([x0, 1 - x0]), np.array([y0, 1 - y0])
    eq = so.OpenLoopSchedule(times=[0.0, T], u1=[[0.0, 1.0]], u2=[[1.0, 0.0]])
    audit = audit_equilibrium(two_region, x1, x2, eq, options=FAST)
    value = float(two_region_value(x0, y0))
    assert audit.payoffs == pytest.approx([value, value], abs=1e-12)
    assert audit.best_deviations == pytest.approx([value, value], abs=1e-6)
    assert np.all(audit.gains >= -1e-12) and audit.max_gain <= 1e-8


def test_mixture_weights_match_a_single_opponent(two_region):
    x = np.array([0.3, 0.7])
    y = np.array([0.6, 0.4])
    one = audit_best_response(two_region, 1, x, y, options=FAST)
    two = audit_best_response(two_region, 1, x, np.stack([y, y]), weights=[0.25, 0.75],
                              options=FAST)
    assert two.payoff == pytest.approx(one.payoff, abs=1e-10)
    far = np.array([0.0, 1.0])  # a mixture: the value is the weighted sum of the payoffs
    mix = audit_best_response(two_region, 1, x, np.stack([y, far]), weights=[0.5, 0.5],
                              options=FAST)
    g = two_region.algebra.boltzmann(mix.final_state[None, :] - np.stack([y, far]))[:, 0]
    assert mix.payoff == pytest.approx(0.5 * g.sum(), abs=1e-12)


class _MixedResult:
    """A duck-typed mixed OpenLoopResult: supports on ``schedule.times`` with probabilities."""

    equilibrium = "mixed"

    def __init__(self, schedule, s1, s2, p1, p2):
        self.schedule = schedule
        self.strategies1, self.strategies2 = s1, s2
        self.probabilities1, self.probabilities2 = np.asarray(p1), np.asarray(p2)


def test_mixed_pair_is_judged_against_every_support(two_region):
    T = two_region.horizon
    x1, x2 = np.array([0.3, 0.7]), np.array([0.6, 0.4])
    t = np.array([0.0, 1.0, T])
    a = np.array([[0.0, 1.0], [0.0, 1.0]])
    b = np.array([[1.0, 0.0], [0.0, 0.0]])
    sched = so.OpenLoopSchedule(times=t, u1=a, u2=b)
    res = _MixedResult(sched, [a, b], [b, a], [0.25, 0.75], [0.6, 0.4])
    audit = audit_equilibrium(two_region, x1, x2, res, options=FAST)
    assert audit.equilibrium == "mixed"
    J = np.zeros(2)
    for ua, pa in zip([a, b], [0.25, 0.75], strict=True):
        for ub, pb in zip([b, a], [0.6, 0.4], strict=True):
            J += pa * pb * so.simulate(two_region, so.OpenLoopSchedule(times=t, u1=ua, u2=ub),
                                       x1, x2).payoffs
    assert audit.payoffs == pytest.approx(J, abs=1e-12)
    r1 = audit.responses[0]
    grid = np.union1d(r1.times, t)

    def on(times, u):  # piecewise-constant controls on the intervals of ``grid``
        return u[np.searchsorted(times, grid[:-1], side="right") - 1]

    dev = [so.simulate(two_region, so.OpenLoopSchedule(times=grid, u1=on(r1.times, r1.controls),
                                                       u2=on(t, ub)), x1, x2).payoffs[0]
           for ub in (b, a)]
    assert audit.best_deviations[0] == pytest.approx(0.6 * dev[0] + 0.4 * dev[1], abs=1e-12)
    assert np.all(audit.gains > 0)


def test_four_region_agrees_with_the_projects_best_response():
    game = so.get_case("four-region", alpha=1.0)
    X1, X2 = so.sample_states(4, 2, seed=1)
    # the opponent stays put: a deliberately bad pair with a large best-response gain
    ref = so.best_response(game, 1, X1[1], X2[1])
    audit = audit_best_response(game, 1, X1[1], X2[1], options=FAST)
    assert audit.payoff == pytest.approx(ref.payoff, abs=1e-6)
    assert audit.payoff > game.payoffs(X1[1], X2[1])[0] + 0.05
    traj = so.simulate(game, so.OpenLoopSchedule(times=audit.times, u1=audit.controls,
                                                 u2=audit.controls), X1[1], X1[1])
    assert np.allclose(traj.final_state[0], audit.final_state, atol=1e-12)
    assert audit.n_starts == len(audit.ipopt_statuses) == len(audit.local_payoffs)


TEN_X1 = np.array([0.057498, 0.070536, 0.084034, 0.214608, 0.191979, 0.199062, 0.029073,
                   0.006109, 0.000147, 0.146952])
TEN_X2 = np.array([0.011680, 0.017135, 0.029602, 0.184839, 0.397708, 0.050803, 0.013522,
                   0.109949, 0.065483, 0.119280])


#: The pure equilibrium solve_open_loop returned for TEN_X1, TEN_X2 on 2026-12-16 (payoffs
#: 0.072883, 0.068739; certified with Nash gap 2e-13), which player 1 beats by +1.09e-3.
ISSUE17_TIMES = [0.0, 0.7711130110329186, 1.4504313204927728, 1.5185397309213546,
                 1.7793865977027215, 2.1360960930486512, 2.140090141399447, 2.5]
ISSUE17_U1 = [[1, 1, 1, 1, 1, 0, 0, 1, 1, 1], [1, 1, 1, 1, 1, 0, 0, 0, 1, 1],
              [1, 1, 1, 1, 1, 0, 0, 0, 0, 1], [1, 1, 0, 1, 1, 0, 0, 0, 0, 1],
              [1, 1, 0, 1, 1, 0, 0, 0, 0, 1], [1, 1, 0, 1, 1, 0, 0, 0, 0, 1],
              [1, 1, 0, 0, 1, 0, 0, 0, 0, 1]]
ISSUE17_U2 = [[1, 1, 1, 1, 0, 1, 1, 1, 1, 0]] * 4 + [[0, 1, 1, 1, 0, 1, 1, 1, 1, 0]] + [
    [0, 0, 1, 1, 0, 1, 1, 1, 1, 0]] * 2


@pytest.mark.slow
def test_audit_beats_the_issue17_equilibrium():
    """The stored issue-17 pair: player 1 gains about +1.09e-3, player 2 nothing."""
    game = so.get_case("ten-region", alpha=1.0)
    x1, x2 = TEN_X1 / TEN_X1.sum(), TEN_X2 / TEN_X2.sum()
    pair = so.OpenLoopSchedule(times=ISSUE17_TIMES, u1=ISSUE17_U1, u2=ISSUE17_U2)
    audit = audit_equilibrium(game, x1, x2, pair, options=AuditOptions(starts=2, refine=2))
    assert audit.payoffs == pytest.approx([0.072883, 0.068739], abs=1e-6)
    assert audit.gains[0] == pytest.approx(1.09e-3, abs=5e-5)
    assert -1e-12 <= audit.gains[1] <= 1e-5
    dev = so.simulate(game, audit.deviations[0], x1, x2).payoffs
    assert dev[0] == pytest.approx(audit.best_deviations[0], abs=1e-12)
    assert dev[0] >= 0.0739


@pytest.mark.slow
def test_audit_finds_known_deviation():
    """Issue 17: a certified ten-region equilibrium that player 1 beats by +1.09e-3.

    Documents the bug: the audit, given the equilibrium ``solve_open_loop`` returns
    today, finds the deviation. Once the solver returns another equilibrium, the
    test instead requires the audit not to beat it by more than its Nash gap.
    """
    game = so.get_case("ten-region", alpha=1.0)
    x1, x2 = TEN_X1 / TEN_X1.sum(), TEN_X2 / TEN_X2.sum()
    res = so.solve_open_loop(game, x1, x2)
    assert res.success and res.schedule is not None
    y2 = so.simulate(game, res.schedule, x1, x2).final_state[1]
    audit = audit_best_response(game, 1, x1, y2, candidate=res.schedule,
                                options=AuditOptions(starts=0, refine=1))
    if abs(res.payoffs[0] - 0.072883) > 1e-4:
        # the solver now returns another equilibrium: it must survive the audit
        assert audit.payoff - res.payoffs[0] <= res.nash_gap + 1e-5
        pytest.skip("solve_open_loop returns another equilibrium now (issue 17 fixed?)")
    assert audit.payoff >= 0.0739
    assert audit.payoff - res.payoffs[0] > 5e-4
    assert res.nash_gap < 1e-5  # the certificate the audit contradicts


def test_options_and_inputs_are_validated(two_region):
    for bad in (dict(n_intervals=0), dict(starts=-1), dict(tol=0.0), dict(stretch=0.5),
                dict(refine=True), dict(max_iter=2.5)):
        name = next(iter(bad))
        with pytest.raises(ValueError, match=name):
            AuditOptions(**bad)
    x = np.array([0.5, 0.5])
    with pytest.raises(ValueError, match="player"):
        audit_best_response(two_region, 3, x, x)
    with pytest.raises(ValueError, match="weights"):
        audit_best_response(two_region, 1, x, np.stack([x, x]), weights=[0.5, 0.6])
    with pytest.raises(ValueError, match="opponent_final_state"):
        audit_best_response(two_region, 1, x, np.ones(3) / 3)
    with pytest.raises(TypeError, match="options"):
        audit_best_response(two_region, 1, x, x, options={"starts": 1})
    with pytest.raises(TypeError, match="schedule_or_result"):
        audit_equilibrium(two_region, x, x, "schedule")


def test_cli_audit_json_and_bad_input(tmp_path, capsys):
    path = tmp_path / "two.h5"
    generate_dataset(so.get_case("two-region"), path, n=4, seed=0, workers=1, progress=False)
    capsys.readouterr()
    rc = main(["audit", str(path), "-n", "3", "--json", "--starts", "1", "--intervals", "10"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert {"version", "swarmocp_version", "dataset", "game", "options", "samples", "skipped",
            "summary"} <= set(out)
    assert len(out["samples"]) + len(out["skipped"]) == 3
    for s in out["samples"]:
        assert {"index", "stored_nash_gap", "gains", "max_gain", "beaten"} <= set(s)
        assert s["max_gain"] <= 1e-6 and not s["beaten"]
    assert out["summary"]["n_beaten"] == 0 and out["summary"]["audited"] == len(out["samples"])
    rc = main(["audit", str(path), "-n", "1"])
    text = capsys.readouterr().out
    assert rc == 0 and "audited 1" in text and "max gain" in text
    for argv, needle in ((["audit", str(tmp_path / "missing.h5")], "missing.h5"),
                         (["audit", str(path), "-n", "0"], "got 0"),
                         (["audit", str(path), "--starts", "-2"], "--starts")):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert needle in err and len(err.strip().splitlines()) == 1
