"""Issue 18: inputs checked before any work, one writer per dataset, messages in the
user's terms, datasets that grow."""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import swarmocp as so
from swarmocp.cli import main
from swarmocp.cli.common import CLIError, check_training_outputs
from swarmocp.dataset import generate_dataset, load_dataset
from swarmocp.dataset.generate import journal_path, lock_path

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}


def _one_line(err: str) -> None:
    assert err.count("\n") == 1 and "Traceback" not in err, err


@pytest.fixture
def no_solver(monkeypatch):
    """Any solve is a test failure: the command must refuse before the work starts."""
    import swarmocp.groundtruth as gt

    def boom(*a, **k):
        raise AssertionError("the solver ran before the input was checked")

    monkeypatch.setattr(gt, "solve_open_loop", boom)


# ---------------------------------------------------------------------- item 2
def test_typo_in_options_is_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / "d.h5"
    assert main(["dataset", "--case", "two-region", "-n", "3", "--out", str(out),
                 "--workers", "1", "--no-progress", "--options", '{"bogus": 1}']) == 2
    err = capsys.readouterr().err
    _one_line(err)
    assert "--options: unknown option(s) ['bogus']" in err
    assert not out.exists() and not journal_path(out).exists()
    with pytest.raises(ValueError, match=r"`options`: unknown option\(s\) \['bogus'\]"):
        generate_dataset(so.get_case("two-region"), out, n=3, workers=1, progress=False,
                         options={"bogus": 1})
    with pytest.raises(ValueError, match=r"`options`: `tol` must be a positive number"):
        generate_dataset(so.get_case("two-region"), out, n=3, workers=1, progress=False,
                         options={"tol": -1})
    assert not out.exists()


@pytest.mark.parametrize(("argv", "pattern"), [
    (["solve", "--case", "two-region", "--random", "--plot", "{tmp}/missing/p.png"],
     "--plot '{tmp}/missing/p.png': directory '{tmp}/missing' does not exist"),
    (["solve", "--case", "two-region", "--random", "--plot", "{tmp}"],
     "--plot '{tmp}' is a directory"),
    (["dataset", "--case", "two-region", "-n", "2", "--out", "{tmp}/missing/d.h5"],
     "--out '{tmp}/missing/d.h5': directory '{tmp}/missing' does not exist"),
    (["validate", "--data", "{tmp}/d.h5", "--open-loop", "--out", "{tmp}/file/report"],
     "--out '{tmp}/file/report': '{tmp}/file' is not a directory"),
    (["export", "--case", "two-region", "--out", "{tmp}/file"],
     "--out '{tmp}/file' exists and is not a directory"),
    (["validate", "--data", "{tmp}/d.h5", "--out", "{tmp}/r"],
     "give at least one method to validate: --pinn MODEL, --nashq MODEL or --open-loop"),
    (["validate", "--data", "{tmp}/missing.h5", "--open-loop", "--out", "{tmp}/r"],
     "--data '{tmp}/missing.h5': no such file"),
    (["reproduce", "--out", "{tmp}/file/x"], "--out '{tmp}/file/x': '{tmp}/file' is not a "
     "directory"),
])
def test_unwritable_output_paths_are_refused_before_work(argv, pattern, tmp_path, capsys,
                                                         no_solver):
    (tmp_path / "file").write_text("keep me")
    (tmp_path / "d.h5").write_text("")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    _one_line(err)
    assert pattern.replace("{tmp}", str(tmp_path)) in err
    assert (tmp_path / "file").read_text() == "keep me"


def test_training_output_checks_for_train_pinn(tmp_path):
    ok = argparse.Namespace(out=str(tmp_path / "m.pt"), checkpoint=None, log=None, steps=None)
    check_training_outputs(ok)
    bad = argparse.Namespace(**{**vars(ok), "out": str(tmp_path / "missing" / "m.pt")})
    with pytest.raises(CLIError, match=r"--out '.*missing/m\.pt': directory .* does not exist"):
        check_training_outputs(bad)
    with pytest.raises(CLIError, match=r"--log '.*': directory .* does not exist"):
        check_training_outputs(argparse.Namespace(**{**vars(ok), "log": "/no/such/dir/l.csv"}))
    with pytest.raises(CLIError, match=r"--steps must be an integer >= 1; got 0"):
        check_training_outputs(argparse.Namespace(**{**vars(ok), "steps": 0}))


def test_train_pinn_refuses_bad_outputs_before_training(tmp_path, capsys, monkeypatch):
    """`train-pinn --out /missing/dir/m.pt` and `--steps 0` exit 2 before any training."""
    pytest.importorskip("torch")
    import pinn

    def no_training(*a, **k):
        raise AssertionError("training started")

    monkeypatch.setattr(pinn, "train", no_training)
    for extra, pattern in ((["--out", str(tmp_path / "missing" / "m.pt")], "--out"),
                           (["--out", str(tmp_path / "m.pt"), "--steps", "0"],
                            "--steps must be an integer >= 1; got 0")):
        assert main(["train-pinn", "--case", "two-region", *extra]) == 2
        err = capsys.readouterr().err
        _one_line(err)
        assert pattern in err
    assert not (tmp_path / "m.pt").exists()


def test_non_identifier_game_name_is_refused_and_leaves_no_directory(tmp_path, capsys):
    game = tmp_path / "g.toml"
    game.write_text('name = "2-fast"\n[graph]\nvertices = 2\nedges = [[1, 2], [2, 1]]\n')
    out = tmp_path / "new" / "export"
    assert main(["export", "--game", str(game), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    _one_line(err)
    assert "game name '2-fast' gives the C prefix '2_fast', which is not a C identifier" in err
    assert not out.exists() and not out.parent.exists()
    from swarmocp.export import export_model

    with pytest.raises(ValueError, match="not a C identifier"):
        export_model(so.SwarmGame.from_toml(game), out)
    assert not out.exists()


# ---------------------------------------------------------------------- item 3
_HOLDER = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from swarmocp.dataset.generate import DatasetLock
    lock = DatasetLock(Path(sys.argv[1])).acquire()
    print("locked", flush=True)
    time.sleep(120)
""")


def _hold_lock(out: Path) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", _HOLDER, str(out)], stdout=subprocess.PIPE,
                            text=True, env=ENV)
    assert proc.stdout.readline().strip() == "locked"
    return proc


def test_second_writer_is_refused_while_the_first_holds_the_lock(tmp_path, capsys):
    out = tmp_path / "d.h5"
    holder = _hold_lock(out)
    try:
        assert main(["dataset", "--case", "two-region", "-n", "2", "--out", str(out),
                     "--workers", "1", "--no-progress"]) == 2
        err = capsys.readouterr().err
        _one_line(err)
        assert (f"another swarmocp run is writing '{out}' (lock '{lock_path(out)}'); wait for "
                "it or choose another --out") in err
        assert not out.exists() and not journal_path(out).exists()
    finally:
        holder.kill()
        holder.wait()


def test_two_concurrent_runs_one_refused_the_file_complete_and_correct(tmp_path, capsys):
    ref = tmp_path / "ref.h5"
    generate_dataset(so.get_case("two-region"), ref, n=24, seed=4, workers=1, progress=False)
    out = tmp_path / "d.h5"
    cmd = [sys.executable, "-m", "swarmocp", "dataset", "--case", "two-region", "-n", "24",
           "--seed", "4", "--workers", "1", "--out", str(out), "--no-progress",
           "--checkpoint-s", "0"]
    first = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env=ENV)
    deadline = time.time() + 120
    while not lock_path(out).exists() and first.poll() is None and time.time() < deadline:
        time.sleep(0.005)
    assert first.poll() is None, "the first run ended before the second could start"
    # the second writer: this test's own process, the same command line
    assert main(cmd[3:]) == 2
    err = capsys.readouterr().err
    _one_line(err)
    assert "another swarmocp run is writing" in err and "Errno" not in err
    f_out, f_err = first.communicate(timeout=300)
    assert first.returncode == 0, f_err
    ds = load_dataset(out)
    assert ds.complete and ds.n == 24
    assert ds.differences(load_dataset(ref)) == []
    assert f"24 of 24 samples solved, {int(ds.certified.sum())} certified" in f_out
    assert not lock_path(out).exists() and not journal_path(out).exists()


def test_a_killed_writers_lock_does_not_block_the_next_run(tmp_path):
    out = tmp_path / "d.h5"
    holder = _hold_lock(out)
    os.kill(holder.pid, signal.SIGKILL)
    holder.wait()
    assert lock_path(out).exists()  # a SIGKILLed run cannot clean up its lock file...
    s = generate_dataset(so.get_case("two-region"), out, n=2, workers=1, progress=False)
    assert s["done"] == 2  # ...but the kernel released the lock itself
    assert not lock_path(out).exists()


# ---------------------------------------------------------------------- item 5
@pytest.mark.parametrize(("toml", "pattern"), [
    ("[graph]\nvertices = 2\nedges = [[1, 1]]\n", r"edge 1 \[1, 1\] is a self-loop"),
    ("[graph]\nvertices = 3\nedges = [[1, 2], [2, 4]]\n", r"edge 2 \[2, 4\]: vertex 4 is out "
     r"of range 1\.\.3"),
    ("[graph]\nvertices = 3\nedges = [[1, 2], [1, 2]]\n", r"edge 2 \[1, 2\] duplicates edge 1"),
    ("[graph]\nvertices = 2\nedges = [[1, 2], [2, 1]]\nu_max = [1, -1]\n",
     r"`graph.u_max` of edge 2 \[2, 1\] must be a finite number >= 0; got -1"),
    ("[graph]\nvertices = 2\nedges = [[1, 2]]\nu_min = 2\n",
     r"edge 1 \[1, 2\]: u_min > u_max \(2 > 1.0\)"),
])
def test_game_file_messages_are_1_based_and_name_the_file(toml, pattern, tmp_path):
    path = tmp_path / "g.toml"
    path.write_text(toml)
    with pytest.raises(ValueError, match=f"^{path}: {pattern}") as exc:
        so.SwarmGame.from_toml(path)
    assert "edge 0" not in str(exc.value) and "(0, 0)" not in str(exc.value)


@pytest.mark.parametrize("key", ["alpha", "horizon"])
def test_game_file_alpha_horizon_messages_have_no_numbering_note(key, tmp_path):
    path = tmp_path / "g.toml"
    path.write_text(f"{key} = -1\n[graph]\nvertices = 2\nedges = [[1, 2]]\n")
    with pytest.raises(ValueError, match=f"`{key}` must be a finite number > 0; got -1$"):
        so.SwarmGame.from_toml(path)


def test_binary_files_are_named(tmp_path, capsys):
    blob = tmp_path / "g.toml"
    blob.write_bytes(b"\x89HDF\xff\xfe\x00\x01")
    with pytest.raises(ValueError, match=f"^{blob}: not a TOML text file"):
        so.SwarmGame.from_toml(blob)
    from swarmocp.configfile import read_config_spec

    with pytest.raises(ValueError, match=f"^{blob}: not a TOML text file"):
        read_config_spec(blob, ["quick"])
    data = tmp_path / "d.h5"
    generate_dataset(so.get_case("two-region"), data, n=2, workers=1, progress=False)
    with h5py.File(data, "a") as f:  # a damaged file: the attributes read, a group is gone
        del f["trajectories"]
    with pytest.raises(ValueError, match=f"'{data}' is a damaged swarmocp dataset"):
        load_dataset(data)
    assert main(["validate", "--data", str(data), "--open-loop",
                 "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    _one_line(err)
    assert str(data) in err and not (tmp_path / "r").exists()


@pytest.mark.parametrize(("argv", "pattern"), [
    (["dataset", "--case", "two-region", "-n", "2", "--out", "x.h5", "--seed", "-3"],
     "argument --seed: must be an integer >= 0; got -3"),
    (["dataset", "--case", "two-region", "-n", "0", "--out", "x.h5"],
     "argument -n: must be an integer >= 1; got 0"),
    (["dataset", "--case", "two-region", "-n", "2", "--out", "x.h5", "--workers", "0"],
     "argument --workers: must be an integer >= 1; got 0"),
    (["solve", "--case", "two-region", "--random", "--seed", "-3"],
     "argument --seed: must be an integer >= 0; got -3"),
    (["show", "--case", "two-region", "--alpha", "-1"],
     "argument --alpha: must be a finite number > 0; got -1"),
    (["validate", "--data", "x.h5", "--out", "r", "--dt", "0"],
     "argument --dt: must be a finite number > 0; got 0"),
    (["validate", "--data", "x.h5", "--out", "r", "--threads", "0"],
     "argument --threads: must be a positive integer or auto; got '0'"),
    (["validate", "--data", "x.h5", "--out", "r", "--exploitability", "-1"],
     "argument --exploitability: must be an integer >= 0; got -1"),
    (["solve", "--case", "two-region", "--random", "--tol", "-1"],
     "argument --tol: must be a finite number > 0; got -1"),
])
def test_bad_numbers_name_the_option(argv, pattern, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    _one_line(err)
    assert pattern in err
    assert list(tmp_path.iterdir()) == []


def test_show_into_a_closed_pipe_exits_0_quietly():
    proc = subprocess.run(f"{sys.executable} -m swarmocp show --case ten-region | head -n 1",
                          shell=True, capture_output=True, text=True, env=ENV,
                          executable="/bin/bash", check=False)
    assert proc.stdout.startswith("game 'ten-region'")
    assert proc.stderr == ""
    status = subprocess.run(f"set -o pipefail; {sys.executable} -m swarmocp show --case "
                            "ten-region | head -n 1 >/dev/null", shell=True, env=ENV,
                            executable="/bin/bash", check=False)
    assert status.returncode == 0


def test_finished_rerun_says_it_is_complete(tmp_path, capsys):
    out = tmp_path / "d.h5"
    argv = ["dataset", "--case", "two-region", "-n", "3", "--out", str(out), "--workers", "1",
            "--no-progress"]
    assert main(argv) == 0
    capsys.readouterr()
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "dataset complete: 3 samples (nothing to do)" in text
    assert "samples/s" not in text


def test_unreachable_scheduler_leaves_no_files(tmp_path, capsys, monkeypatch, no_solver):
    distributed = pytest.importorskip("distributed")

    def refuse(address, timeout=None, **kw):
        raise OSError(f"Timed out trying to connect to {address} after {timeout}")

    monkeypatch.setattr(distributed, "Client", refuse)
    out = tmp_path / "d.h5"
    assert main(["dataset", "--case", "two-region", "-n", "2", "--out", str(out),
                 "--scheduler", "tcp://127.0.0.1:1", "--no-progress"]) == 2
    err = capsys.readouterr().err
    _one_line(err)
    assert "--scheduler 'tcp://127.0.0.1:1': cannot connect" in err
    assert list(tmp_path.iterdir()) == []


def test_failed_validate_leaves_no_empty_directory(tmp_path, capsys):
    data = tmp_path / "d.h5"
    generate_dataset(so.get_case("two-region"), data, n=2, workers=1, progress=False)
    with h5py.File(data, "a") as f:
        f["samples/certified"][:] = False
    out = tmp_path / "a" / "b"
    assert main(["validate", "--data", str(data), "--open-loop", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    _one_line(err)
    assert "no certified samples" in err
    assert not (tmp_path / "a").exists()


def test_validate_refuses_more_exploitability_states_than_certified(tmp_path, capsys,
                                                                   monkeypatch):
    """Issue 19: `--exploitability N` beyond the certified states used exits 2 before work."""
    data = tmp_path / "d.h5"
    generate_dataset(so.get_case("two-region"), data, n=2, workers=1, progress=False)
    import swarmocp.report as report

    def boom(*a, **k):
        raise AssertionError("validation started before --exploitability was checked")

    monkeypatch.setattr(report, "validate", boom)
    out = tmp_path / "r"
    for argv, used in ((["--exploitability", "3"], 2),
                       (["--exploitability", "2", "--n-states", "1"], 1)):
        assert main(["validate", "--data", str(data), "--open-loop", "--out", str(out),
                     *argv]) == 2
        err = capsys.readouterr().err
        _one_line(err)
        assert (f"--exploitability must be at most the number of certified states used "
                f"({used}); got {argv[1]}") in err
        assert not out.exists()
    assert main(["validate", "--data", str(data), "--open-loop", "--out", str(out),
                 "--exploitability", "1", "--workers", "0"]) == 2
    err = capsys.readouterr().err
    _one_line(err)
    assert "argument --workers: must be an integer >= 1; got 0" in err
    assert not out.exists()


# ---------------------------------------------------------------------- item 6
def test_larger_n_extends_the_dataset_keeping_the_first_samples(tmp_path, capsys):
    game = so.get_case("four-region")
    out = tmp_path / "d.h5"
    generate_dataset(game, out, n=4, seed=2, workers=1, progress=False)
    small = load_dataset(out)
    assert main(["dataset", "--case", "four-region", "-n", "7", "--seed", "2", "--out",
                 str(out), "--workers", "1", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "7 of 7 samples solved" in text and "extended from 4 samples" in text
    big = load_dataset(out)
    assert big.n == 7 and big.complete
    for name in ("x1_0", "x2_0", "payoffs", "nash_gap", "status", "x1", "u2", "certificate"):
        a, b = getattr(small, name), getattr(big, name)[:4]
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name
    for i in range(4):
        assert np.array_equal(small.schedule(i).times, big.schedule(i).times)
    fresh = tmp_path / "fresh.h5"
    generate_dataset(game, fresh, n=7, seed=2, workers=1, progress=False)
    assert load_dataset(fresh).differences(big) == []


def test_datasets_never_shrink_and_lhs_cannot_grow(tmp_path):
    game = so.get_case("two-region")
    out = tmp_path / "d.h5"
    generate_dataset(game, out, n=3, seed=0, workers=1, progress=False)
    with pytest.raises(ValueError, match=r"a dataset never shrinks\); give -n 3 or more"):
        generate_dataset(game, out, n=2, seed=0, workers=1, progress=False)
    lhs = tmp_path / "lhs.h5"
    generate_dataset(game, lhs, n=2, seed=0, workers=1, progress=False, sampler="lhs")
    with pytest.raises(ValueError, match=r"the 'lhs' sampler spreads its states over all n"):
        generate_dataset(game, lhs, n=3, seed=0, workers=1, progress=False, sampler="lhs")
    assert load_dataset(lhs).n == 2
