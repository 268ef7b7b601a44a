"""CLI: help, version, cases, show, export; bad input exits 2 with one line on stderr."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import swarmocp as so
from swarmocp.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_help_and_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for cmd in ("cases", "show", "export"):
        assert cmd in out
    with pytest.raises(SystemExit):
        main(["--version"])
    assert so.__version__ in capsys.readouterr().out


def test_cases_lists_presets_with_dimensions(capsys):
    assert main(["cases", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)["cases"]}
    assert rows["ten-region"]["regions"] == 10
    assert rows["ten-region"]["edges"] == 10
    assert rows["ten-region"]["state_dim"] == 18
    assert rows["two-region"]["edges"] == 2
    assert main(["cases"]) == 0
    assert "four-region" in capsys.readouterr().out


def test_show_ten_region(capsys):
    assert main(["show", "--case", "ten-region"]) == 0
    out = capsys.readouterr().out
    assert "10 regions, 10 edges" in out
    assert "e10:   10->1" in out
    assert "d x1_1/dt = ((x1_10*u1_10)-(x1_1*u1_1))" in out
    assert "H2 = " in out and "d lam2_10/dt" in out and "sigma1_10" in out


def test_show_game_file(capsys):
    assert main(["show", "--game", str(ROOT / "examples" / "three-region-line.toml")]) == 0
    out = capsys.readouterr().out
    assert "'three-region-line'" in out and "u in [0, 0.5]" in out


@pytest.mark.parametrize(("argv", "pattern"), [
    (["show"], "give --case NAME or --game FILE.toml"),
    (["show", "--case", "nope"], "invalid choice: 'nope'"),
    (["show", "--game", "/nonexistent/g.toml"], "cannot read game file"),
    (["show", "--case", "two-region", "--alpha", "-1"],
     "argument --alpha: must be a finite number > 0; got -1"),
    (["show", "--case", "two-region", "--horizon", "nan"],
     "argument --horizon: must be a finite number > 0; got nan"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
])
def test_bad_input_exits_2_with_one_line(argv, pattern, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert pattern in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_console_script_subprocess_no_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[graph]\nvertices = 2\nedges = [[1, 1]]\n")
    proc = subprocess.run([sys.executable, "-m", "swarmocp", "show", "--game", str(bad)],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 2
    assert f"{bad}: edge 1 [1, 1] is a self-loop" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_export_writes_functions(tmp_path, capsys):
    assert main(["export", "--case", "two-region", "--out", str(tmp_path), "--json"]) == 0
    manifest = json.loads(capsys.readouterr().out)
    assert "pmp_rhs" in manifest["functions"]
    for name in manifest["functions"]:
        assert (tmp_path / f"{name}.casadi").exists()
    assert (tmp_path / "two_region_model.c").exists()
    assert so.SwarmGame.from_toml(tmp_path / "game.toml") == so.get_case("two-region")
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["export", "--case", "two-region", "--out", str(f)]) == 2
