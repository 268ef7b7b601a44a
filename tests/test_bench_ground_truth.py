"""benchmarks/bench_ground_truth.py: the ``paper`` yardstick, the baseline revision, the journal."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import pytest

from swarmocp.groundtruth import SolveOptions

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import _baseline
import bench_ground_truth as bgt


def _run(tmp_path: Path, *args: str) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    out, journal = tmp_path / "gt.json", tmp_path / "gt.jsonl"
    rc = bgt.main(["--cases", "two-region", "--alphas", "1", "--no-progress",
                   "--journal", str(journal), "--out", str(out), *args])
    assert rc == 0
    return (json.loads(out.read_text()),
            [json.loads(s) for s in journal.read_text().splitlines() if s.strip()])


def test_paper_variant_without_baseline_and_resume(tmp_path: Path, capsys: Any) -> None:
    args = ("--n", "2", "--variants", "shooting,paper", "--baseline", "none")
    summary, records = _run(tmp_path, *args)
    assert summary["baseline"] is None and summary["warm_up_s"] > 0
    rows = {r["variant"]: r for r in summary["rows"]}
    assert set(rows) == {"shooting", "paper"}
    paper, ours = rows["paper"], rows["shooting"]
    # the paper's method alone: convergence and time, no certificate
    assert paper["n"] == 2 and paper["pmp_converged"] == 1.0 and paper["guesses_converged"] == 1.0
    assert paper["statuses"] == {"CONVERGED": 2 * len(SolveOptions().guesses)}
    assert paper["median_time"] > 0
    assert paper["ratio_to_paper"] == 1.0 and "certified" not in paper
    # our certified solve against it, on the same two states
    assert ours["certified"] == 1.0 and ours["n_common_paper"] == 2
    assert math.isfinite(ours["ratio_to_paper"]) and ours["ratio_to_paper"] > 0
    assert "baseline" not in ours and "comparison" not in ours
    prec = [r for r in records if r["variant"] == "paper"]
    assert len(prec) == 2 and not any("baseline_commit" in r for r in records)
    for r in prec:
        assert [g["guess"] for g in r["guesses"]] == list(SolveOptions().guesses)
        assert r["wall_time"] == pytest.approx(sum(g["wall_time"] for g in r["guesses"]))
        assert all(g["converged"] and g["wall_time"] > 0
                   for g in r["guesses"])
    table = capsys.readouterr().out
    assert "/paper" in table and "\ntwo-region       1 paper " in table

    # a resumed run solves nothing again and ignores another revision's records
    fake = {**records[0], "payoffs": [9.0, 9.0], "wall_time": 99.0,
            "baseline_rev": "x", "baseline_commit": "0" * 40}
    with (tmp_path / "gt.jsonl").open("a") as fh:
        fh.write(json.dumps(fake) + "\n")
    summary2, records2 = _run(tmp_path, *args)
    assert len(records2) == len(records) + 1
    rows2 = {r["variant"]: r for r in summary2["rows"]}
    assert rows2["shooting"]["median_time"] == ours["median_time"]
    assert rows2["shooting"]["mean_payoffs_certified"] == ours["mean_payoffs_certified"]
    assert summary2["warm_up_s"] is None  # nothing to solve: no warm-up

    # another seed's run on the same journal reuses none of these records: its states differ
    _, records3 = _run(tmp_path, "--seed", "7", *args)
    assert len(records3) == len(records2) + len(records)  # all solved again, appended
    assert "are of other states or code" in capsys.readouterr().err
    assert {r["state"] for r in records3[len(records2):]}.isdisjoint(
        {r["state"] for r in records})
    assert all(r["code"] == records[0]["code"] for r in records3 if r["variant"] == "shooting")


def test_bad_baseline_options_are_refused(tmp_path: Path) -> None:
    with pytest.raises(SystemExit):
        _run(tmp_path, "--n", "1", "--baseline", "no-such-revision-xyz")
    with pytest.raises(SystemExit):
        _run(tmp_path, "--n", "1", "--baseline-variants", "paper")


def test_compare_records() -> None:
    def rec(t: float, J: list[float], ok: bool = True) -> dict[str, Any]:
        return {"wall_time": t, "payoffs": J, "success": ok, "status": "CERTIFIED_PURE"
                if ok else "NOT_CERTIFIED", "equilibrium": "pure", "certificate": "proved"}
    new = {0: rec(1.0, [0.5, 0.5]), 1: rec(2.0, [0.4, 0.6]), 2: rec(5.0, [0.1, 0.1])}
    base = {0: rec(3.0, [0.5, 0.5 + 1e-12]), 1: rec(4.0, [0.4, 0.7]), 3: rec(1.0, [0.0, 0.0])}
    c = _baseline.compare_records(new, base, "wall_time")
    assert c["n_common"] == 2 and c["ratio"] == pytest.approx(3.5 / 1.5)
    assert c["n_both_certified"] == 2 and c["max_payoff_diff"] == pytest.approx(0.1)
    assert c["n_payoffs_differ"] == 1 and c["same_status"] == 2
    base[1] = rec(4.0, [0.4, 0.6], ok=False)
    c = _baseline.compare_records(new, base, "wall_time")
    assert c["n_both_certified"] == 1 and c["max_payoff_diff"] == pytest.approx(1e-12)
    assert c["same_status"] == 1 and c["baseline"]["statuses"] == {"CERTIFIED_PURE": 1,
                                                                   "NOT_CERTIFIED": 1}


@pytest.mark.slow
def test_baseline_revision_on_the_same_state(tmp_path: Path) -> None:
    try:
        commit = _baseline.resolve(_baseline.DEFAULT_BASELINE)
    except ValueError:
        pytest.skip(f"{_baseline.DEFAULT_BASELINE} is not a commit of this checkout")
    summary, records = _run(tmp_path, "--n", "1", "--variants", "shooting",
                            "--baseline", _baseline.DEFAULT_BASELINE)
    assert summary["baseline"]["commit"] == commit
    assert summary["baseline"]["variants"] == ["shooting", "shooting-noproof"]
    assert summary["baseline"]["warm_up_s"] > 0
    rows = {r["variant"]: r for r in summary["rows"]}
    assert set(rows) == {"shooting", "shooting-noproof"}
    for row in rows.values():
        b, c = row["baseline"], row["comparison"]
        assert b["commit"] == commit and b["n"] == 1 and b["certified"] == 1.0
        assert c["n_common"] == 1 and c["n_both_certified"] == 1
        assert math.isfinite(c["ratio"]) and c["ratio"] > 0
        # two-region's answers are not expected to change between the revisions
        assert c["max_payoff_diff"] <= 1e-9 and c["n_payoffs_differ"] == 0
        assert c["same_status"] == c["same_equilibrium_kind"] == c["same_certificate"] == 1
    base = [r for r in records if "baseline_commit" in r]
    assert len(base) == 2 and all(r["baseline_commit"] == commit for r in base)
    root = str(Path(__file__).resolve().parents[1] / "swarmocp")
    for r in base:  # imported from the worktree, which is gone again
        assert not r["swarmocp_file"].startswith(root)
        assert not Path(r["swarmocp_file"]).exists()
