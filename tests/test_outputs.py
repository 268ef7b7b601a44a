"""Issue 18 item 4: outputs that describe themselves (docs/outputs.md is checked here)."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import h5py
import pytest

import swarmocp as so
from swarmocp.cli import main
from swarmocp.dataset import generate_dataset, load_dataset

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "outputs.md"


def documented(section: str, marker: str = "keys") -> list[str]:
    """The backticked first-column entries of the table after ``<!-- keys: section -->``."""
    text = DOC.read_text(encoding="utf-8")
    start = text.index(f"<!-- {marker}: {section} -->")
    rows = []
    for line in text[start:].splitlines()[1:]:
        if not line.startswith("|"):
            if rows:
                break
            continue
        m = re.match(r"\|\s*`([^`]+)`", line)
        if m:
            rows.append(m.group(1))
    assert rows, f"no documented keys for {section}"
    return rows


def assert_documented_keys(obj: dict, section: str) -> None:
    missing = []
    for key in documented(section):
        todo = [obj]
        for part in key.split("."):
            nxt = []
            for o in todo:
                if part == "<name>":
                    nxt += list(o.values())
                elif isinstance(o, dict) and part in o:
                    nxt.append(o[part])
                else:
                    missing.append(key)
            todo = nxt
    assert not missing, f"documented in docs/outputs.md but missing: {sorted(set(missing))}"
    assert obj["version"] == 1


def test_solve_json_describes_what_was_solved(capsys):
    assert main(["solve", "--case", "two-region", "--random", "--seed", "3", "--alpha", "2",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert_documented_keys(out, "solve")
    x1, x2 = (v[0] for v in so.sample_states(2, 1, seed=3))
    assert out["x1_0"] == pytest.approx(x1.tolist()) and out["x2_0"] == pytest.approx(x2.tolist())
    assert out["game"]["name"] == "two-region" and out["game"]["alpha"] == 2.0
    assert out["game"]["horizon"] == 2.5 and out["inputs"]["seed"] == 3
    assert out["status"] == "certified_pure" and out["certificate"] in ("proved", "searched")
    assert main(["solve", "--case", "two-region", "--random", "--seed", "3"]) == 0
    text = capsys.readouterr().out
    assert "game 'two-region': 2 regions, 2 edges, alpha = 1, horizon T = 2.5" in text
    assert (f"initial state (--random, seed 3): x1 = ({x1[0]:.6g}, {x1[1]:.6g}), "
            f"x2 = ({x2[0]:.6g}, {x2[1]:.6g})") in text
    assert "certificate " in text and "proved bound" in text


def test_mixed_equilibrium_shows_support_and_probabilities(capsys, tmp_path):
    """Dirichlet seed 4 of four-region: certified mixed (tests/test_ground_truth.py)."""
    plot = tmp_path / "mixed.png"
    assert main(["solve", "--case", "four-region", "--random", "--seed", "4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["equilibrium"] == "mixed"
    sup = out["support"]
    assert len(sup) == 2
    for player, probs in zip(sup, (out["probabilities1"], out["probabilities2"]), strict=True):
        assert player["probabilities"] == pytest.approx(probs)
        assert len(player["strategies"]) == len(probs) >= 2
    assert main(["solve", "--case", "four-region", "--random", "--seed", "4", "--plot",
                 str(plot)]) == 0
    text = capsys.readouterr().out
    p = out["probabilities1"]
    assert f"swarm 1 mixes {len(p)} pure strategies:" in text
    for k, pk in enumerate(p):
        assert f"strategy {k + 1}, probability {pk:.4f}:" in text
    assert plot.exists()


def test_dataset_summary_and_cases_and_manifest_keys(tmp_path, capsys):
    out = tmp_path / "d.h5"
    assert main(["dataset", "--case", "two-region", "-n", "3", "--out", str(out), "--workers",
                 "1", "--no-progress", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert_documented_keys(s, "dataset")
    assert s["done"] == s["n"] == 3 and s["solved"] == 3 and s["complete"]
    assert s["failed_by_status"] == {} and sum(s["certificates"].values()) == s["certified"]
    assert main(["cases", "--json"]) == 0
    assert_documented_keys(json.loads(capsys.readouterr().out), "cases")
    exp = tmp_path / "exp"
    assert main(["export", "--case", "two-region", "--out", str(exp), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert_documented_keys(printed, "manifest")
    assert json.loads((exp / "manifest.json").read_text()) == printed


def test_status_names_are_lower_case_everywhere(tmp_path):
    out = tmp_path / "d.h5"
    generate_dataset(so.get_case("two-region"), out, n=2, workers=1, progress=False)
    with h5py.File(out, "a") as f:
        f["samples/certified"][0] = False
        f["samples/status"][0] = int(so.Status.NOT_CERTIFIED)
    s = load_dataset(out).summary()
    assert s["failed_by_status"] == {"not_certified": 1}


@pytest.fixture(scope="module")
def incomplete_report(tmp_path_factory):
    """An interrupted dataset (2 of 6 samples never solved), validated from the CLI."""
    d = tmp_path_factory.mktemp("incomplete")
    data = d / "d.h5"
    generate_dataset(so.get_case("two-region"), data, n=6, seed=1, workers=1, progress=False)
    with h5py.File(data, "a") as f:  # what an interrupted run leaves
        done = f["samples/done"][:]
        done[4:] = False
        f["samples/done"][:] = done
    rep = d / "report"
    import contextlib
    import io

    err, outp = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(outp):
        code = main(["validate", "--data", str(data), "--open-loop", "--out", str(rep),
                     "--n-guided", "0", "--n-gap", "2"])
    return {"code": code, "err": err.getvalue(), "out": outp.getvalue(), "dir": rep,
            "data": data}


def test_incomplete_dataset_is_flagged_and_counted(incomplete_report):
    r = incomplete_report
    assert r["code"] == 0
    assert (f"swarmocp: warning: {r['data']} is incomplete: 2 of 6 samples were never solved"
            in r["err"])
    m = json.loads((r["dir"] / "metrics.json").read_text())
    gt = m["ground_truth"]
    assert gt["not_solved"] == 2 and gt["done"] == 4 and gt["complete"] is False
    assert gt["failures"] == {}  # never solved is not a failure...
    md = (r["dir"] / "report.md").read_text()
    assert "Warning: the dataset is incomplete: 2 of 6 samples were never solved" in md  # ...
    assert "failures: none" in md and "6 states, 4 solved" in md
    assert "warning: dataset incomplete, 2 of 6 samples never solved" in r["out"]
    assert m["dataset"] == str(r["data"])  # not "<memory>"


def test_validate_prints_headline_numbers(incomplete_report):
    out = incomplete_report["out"]
    assert "two-region: 4 certified states used" in out
    assert "open-loop replay: mean V̂ - V = " in out and "Nash gap mean" in out
    assert out.rstrip().endswith("metrics.json, per_state.csv")


def test_metrics_and_per_state_have_the_documented_keys(incomplete_report):
    d = incomplete_report["dir"]
    m = json.loads((d / "metrics.json").read_text())
    assert_documented_keys(m, "metrics")
    gt = m["ground_truth"]
    assert gt["proved"] + gt["searched"] + gt["certificates"].get("unaudited", 0) == \
        gt["states_used"]
    with open(d / "per_state.csv", newline="") as f:
        rows = list(csv.reader(f))
    header = rows[0]
    expected = []
    for col in documented("per_state", "columns"):
        if col in ("x1_1", "x2_1"):  # x1_1 ... x1_M (not exploitability_1: one per player)
            stem = col[:-2]
            expected += [f"{stem}_{v}" for v in range(1, m["game"]["n_vertices"] + 1)]
        elif col.endswith("_M"):
            continue
        else:
            expected.append(col)
    assert header == expected
    assert len(rows) - 1 == m["ground_truth"]["states_used"]
    assert {r[header.index("certificate")] for r in rows[1:]} <= {"proved", "searched"}


def test_every_documented_output_has_a_version_row():
    text = DOC.read_text(encoding="utf-8")
    for section in ("solve", "dataset", "cases", "manifest", "metrics"):
        assert documented(section)[0] == "version", section
    assert text.count("| `version` | 1 |") >= 6
