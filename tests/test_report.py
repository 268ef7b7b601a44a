"""Validation report from a tiny dataset and tiny models: every section, valid HTML, consistency."""

from __future__ import annotations

import csv
import json
import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

import swarmocp as so
from swarmocp.cli import main
from swarmocp.dataset import generate_dataset

# the report's structure does not depend on the simulator step: 4x coarser than the default
FAST = ("--dt", "0.02")
SECTIONS = ("Table I", "Fig. 2", "Figs. 4-5", "Figs. 6 and 8", "Policy-guided BVP study",
            "Temperature study (Fig. 7)", "Open-loop vs feedback")


class _Checker(HTMLParser):
    """Collects images and checks that tags are balanced (no external tools needed)."""

    VOID = frozenset({"meta", "img", "br", "hr", "link", "input"})

    def __init__(self) -> None:
        super().__init__()
        self.stack: list[str] = []
        self.images: list[str] = []
        self.errors: list[str] = []

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs).get("src", ""))
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"unbalanced </{tag}>")
        else:
            self.stack.pop()


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    pinn = pytest.importorskip("pinn")
    d = tmp_path_factory.mktemp("report")
    game = so.get_case("two-region")
    data = d / "gt.h5"
    generate_dataset(game, data, n=6, seed=0, workers=1, progress=False)
    cfg = pinn.preset("quick", game).replace(steps=30, lbfgs_steps=0)
    model = pinn.train(game, cfg, progress=False).model()
    model_path = d / "pinn.pt"
    model.save(model_path)
    return d, data, model_path


def test_report_has_every_section_and_valid_html(tiny):
    d, data, model_path = tiny
    out = d / "out"
    assert main(["validate", "--data", str(data), "--pinn", str(model_path), "--open-loop",
                 "--out", str(out), "--n-gap", "3", "--n-guided", "2", *FAST]) == 0
    md = (out / "report.md").read_text()
    page = (out / "report.html").read_text()
    for s in SECTIONS:
        assert f"## {s}" in md, s
        assert s in page, s
    chk = _Checker()
    chk.feed(page)
    assert not chk.errors and not chk.stack
    assert len(chk.images) >= 8
    assert all(src.startswith("data:image/png;base64,") for src in chk.images)
    for ref in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md):
        assert (out / ref).exists(), ref  # no broken image references in the Markdown


def test_metrics_json_matches_markdown_table(tiny):
    d, data, model_path = tiny
    out = d / "out2"
    assert main(["validate", "--data", str(data), "--pinn", str(model_path), "--out", str(out),
                 "--n-gap", "2", "--n-guided", "1", *FAST]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["case"] == "two-region"
    assert m["ground_truth"]["n"] == 6 and m["ground_truth"]["certified"] == 6
    assert len(m["ground_truth"]["mean_payoffs"]) == 2
    r = m["methods"]["PINN"]
    for k in ("payoff_gap", "nash_gap_mean", "nash_gap_max", "n"):
        assert k in r
    md = (out / "report.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| PINN |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    from swarmocp.report.render import _fmt

    assert cells[3] == _fmt(r["payoff_gap"][0]) and cells[4] == _fmt(r["payoff_gap"][1])
    assert cells[1] == _fmt(r["mean_payoffs"][0])
    gt_row = next(line for line in md.splitlines() if line.startswith("| ground truth"))
    assert _fmt(m["ground_truth"]["mean_payoffs"][0]) in gt_row
    # per_state.csv: one row per (state, method) with the documented columns.
    with open(out / "per_state.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6
    assert list(rows[0]) == ["method", "state", "x1_1", "x1_2", "x2_1", "x2_2", "V1_hat",
                             "V2_hat", "V1_true", "V2_true", "nash_gap", "certificate",
                             "exploitability_1", "exploitability_2", "exploitability_s"]
    # not asked for (the default --exploitability 0): empty cells, null statistics
    assert all(x[c] == "" for x in rows for c in ("exploitability_1", "exploitability_2",
                                                  "exploitability_s"))
    assert r["exploitability_n"] == 0 and m["exploitability"]["n"] == 0
    assert r["exploitability_mean"] == r["exploitability_max"] == [None, None]
    assert "exploitability" not in m["figures"]
    assert row.count("not computed") == 2 and "Not computed in this run" in md
    assert [int(x["state"]) for x in rows] == list(range(6))
    v_hat = np.array([float(x["V1_hat"]) for x in rows])
    v_true = np.array([float(x["V1_true"]) for x in rows])
    assert np.isclose((v_hat - v_true).mean(), r["payoff_gap"][0], atol=1e-9)


def test_validate_refuses_a_model_of_another_game(tiny, capsys):
    d, _, model_path = tiny
    other = d / "four.h5"
    generate_dataset(so.get_case("four-region"), other, n=2, seed=0, workers=1, progress=False)
    assert main(["validate", "--data", str(other), "--pinn", str(model_path),
                 "--out", str(d / "bad")]) == 2
    assert "differs from the dataset's" in capsys.readouterr().err
    assert not Path(d / "bad" / "report.html").exists()


def test_exploitability_end_to_end(tiny, capsys):
    """``--exploitability 2``: the first two states get both players' gains, >= 0 and never
    below the replayed open-loop lower bound; the others stay empty."""
    pytest.importorskip("swarmocp.exploit")
    d, data, model_path = tiny
    out = d / "out_exploit"
    assert main(["validate", "--data", str(data), "--pinn", str(model_path), "--out", str(out),
                 "--n-gap", "2", "--n-guided", "0", "--exploitability", "2", *FAST]) == 0
    assert "exploitability P1 mean" in capsys.readouterr().out
    m = json.loads((out / "metrics.json").read_text())
    r = m["methods"]["PINN"]
    assert r["exploitability_n"] == 2 and m["exploitability"]["states"] == [0, 1]
    assert r["exploitability_solver"] and set(r["exploitability_solver"]) <= {
        "casadi", "derivative-free"}
    with open(out / "per_state.csv") as f:
        rows = list(csv.DictReader(f))
    e = np.array([[float(x["exploitability_1"]), float(x["exploitability_2"])]
                  for x in rows[:2]])
    assert np.all(e >= 0) and all(float(x["exploitability_s"]) > 0 for x in rows[:2])
    assert all(x["exploitability_1"] == x["exploitability_2"] == "" for x in rows[2:])
    for k, f in (("mean", np.mean), ("median", np.median), ("max", np.max)):
        assert r[f"exploitability_{k}"] == pytest.approx(f(e, axis=0).tolist(), rel=1e-8), k
    lb = m["open_loop_vs_feedback"]["PINN"]  # the same two states (--n-gap 2)
    assert e.max(1).mean() >= lb["feedback_gap_lower_bound_mean"] - 1e-9
    assert e.max() >= lb["feedback_gap_lower_bound_max"] - 1e-9
    assert (out / m["figures"]["exploitability"]).exists()
    md = (out / "report.md").read_text()
    assert "## Exploitability of the feedback policies" in md
    assert "Computed on the first 2 certified states" in md
    from swarmocp.report.render import _fmt

    row = next(line for line in md.splitlines() if line.startswith("| PINN |"))
    assert f"{_fmt(r['exploitability_mean'][0])} / {_fmt(r['exploitability_median'][0])} / " \
           f"{_fmt(r['exploitability_max'][0])} (n=2)" in row
