"""End-to-end ``reproduce`` on tiny budgets: index, reports, artifact reuse."""

from __future__ import annotations

import json
import re

import pytest

pytest.importorskip("torch")


def test_reproduce_smoke_then_rerun_reuses(tmp_path, capsys):
    from swarmocp.reproduce import reproduce

    out = tmp_path / "study"
    index = reproduce(out, mode="smoke", workers=1, progress=False)
    assert set(index["cases"]) == {"two-region", "four-region", "four-region-alpha20",
                                   "four-region-alpha0.5", "ten-region"}
    page = (out / "index.html").read_text()
    for link in re.findall(r'href="([^"]+)"', page):
        assert (out / link).exists(), link
    for key in ("two-region", "four-region", "four-region-alpha0.5", "ten-region"):
        m = json.loads((out / key / "report" / "metrics.json").read_text())
        assert index["cases"][key]["metrics"]["methods"] == m["methods"]
        assert "PINN" in m["methods"]
        assert m["budgets"]["mode"] == "smoke"
    assert "Nash-DQN" in index["cases"]["two-region"]["metrics"]["methods"]
    assert "paper" in (out / "index.md").read_text()
    two = index["cases"]["two-region"]["metrics"]["methods"]  # smoke: exploitability of 1 state
    assert two["PINN"]["exploitability_n"] == two["Nash-DQN"]["exploitability_n"] == 1
    assert "PINN: exploitability mean P1 / P2 (n=1)" in (out / "index.md").read_text()
    capsys.readouterr()
    again = reproduce(out, mode="smoke", workers=1, progress=False)
    err = capsys.readouterr().err
    assert err.count("reusing") >= 8  # models and reports
    assert "training" not in err
    assert again["cases"]["two-region"]["metrics"] == index["cases"]["two-region"]["metrics"]
