"""Ground-truth datasets: content, determinism across workers and Dask, crash safety, format."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import swarmocp as so
from swarmocp.cli import main
from swarmocp.dataset import generate_dataset, load_dataset
from swarmocp.dataset.generate import journal_path
from tests.conftest import two_region_value


def _md5(p: Path) -> str:
    return hashlib.md5(p.read_bytes()).hexdigest()


def test_two_region_dataset_content(tmp_path):
    out = tmp_path / "two"
    s = generate_dataset(so.get_case("two-region"), out, n=16, seed=3, workers=1,
                         progress=False)
    assert out.exists() and not journal_path(out).exists()  # used exactly as given
    assert s["n"] == 16 and s["certified"] == 16 and s["failed_by_status"] == {}
    ds = load_dataset(out)
    assert ds.complete and ds.n == 16
    V = two_region_value(ds.x1_0[:, 0], ds.x2_0[:, 0])
    np.testing.assert_allclose(ds.payoffs[:, 0], V, atol=1e-6)
    np.testing.assert_allclose(ds.payoffs[:, 1], V, atol=1e-6)
    game = ds.game
    assert game == so.get_case("two-region")
    for i in range(ds.n):
        sched = ds.schedule(i)
        tr = so.simulate(game, sched, ds.x1_0[i], ds.x2_0[i])
        np.testing.assert_allclose(tr.payoffs, ds.payoffs[i], atol=1e-8)
        np.testing.assert_allclose(ds.x1[i, -1], tr.x1[-1], atol=1e-12)
        # Terminal costates are the payoff gradients.
        g1, g2 = game.algebra.own_payoff_gradients(ds.x1[i, -1], ds.x2[i, -1])
        np.testing.assert_allclose(ds.lam1[i, -1], g1, atol=1e-12)
        np.testing.assert_allclose(ds.lam2[i, -1], g2, atol=1e-12)
    pts = ds.points
    assert pts["x1"].shape == (16 * 101, 2)
    np.testing.assert_allclose(pts["V1"], np.repeat(ds.payoffs[:, 0], 101))
    np.testing.assert_allclose(pts["t"] + pts["tau"], game.horizon)
    assert ds.meta["seed"] == 3 and ds.meta["sampler"] == "dirichlet"


def test_one_and_two_workers_and_dask_give_identical_datasets(tmp_path):
    game = so.get_case("four-region")
    a, b, c = tmp_path / "w1.h5", tmp_path / "w2.h5", tmp_path / "dask.h5"
    generate_dataset(game, a, n=10, seed=1, workers=1, progress=False)
    generate_dataset(game, b, n=10, seed=1, workers=2, chunk_size=2, progress=False)
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        generate_dataset(game, c, n=10, seed=1, scheduler=cluster.scheduler_address,
                         chunk_size=3, progress=False)
    da, db, dc = load_dataset(a), load_dataset(b), load_dataset(c)
    assert da.differences(db) == []
    assert da.differences(dc) == []
    assert da.n == 10 and da.done.all()


def _start_until_first_chunk(cmd: list[str], out, **popen) -> subprocess.Popen:
    """Start a `dataset` command and return once its journal holds a finished chunk (or it
    ended, or 120 s passed)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, **popen)
    jdir = journal_path(out)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if out.exists() and len(list(jdir.glob("chunk-*.npz"))) >= 1:
            break
        time.sleep(0.01)
    return proc


def test_sigkill_mid_run_then_rerun_equals_uninterrupted(tmp_path):
    ref = tmp_path / "ref.h5"
    generate_dataset(so.get_case("four-region"), ref, n=30, seed=5, workers=1, progress=False)
    out = tmp_path / "killed.h5"
    cmd = [sys.executable, "-m", "swarmocp", "dataset", "--case", "four-region", "-n", "30",
           "--seed", "5", "--workers", "1", "--out", str(out), "--no-progress",
           "--checkpoint-s", "0.2"]
    proc = _start_until_first_chunk(cmd, out)
    jdir = journal_path(out)
    assert proc.poll() is None, "generation finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = load_dataset(out)  # a readable file after SIGKILL
    assert 0 < partial.done.sum() < 30
    assert main(["dataset", "--case", "four-region", "-n", "30", "--seed", "5", "--workers", "1",
                 "--out", str(out), "--no-progress"]) == 0
    assert load_dataset(out).differences(load_dataset(ref)) == []
    assert not jdir.exists()


def test_sigterm_stops_the_worker_pool_and_leaves_a_resumable_file(tmp_path):
    """SIGTERM stops `dataset --workers 2` as Ctrl-C does: promptly, exit code 143, the
    interrupt's message, no worker or forkserver left alive in its session, and a readable
    partial file (resuming one is the SIGKILL test's)."""
    out = tmp_path / "term.h5"
    # 400 states: far more than run before the signal (the compiled solver does 40 in a
    # few seconds), so the run is certainly stopped mid-way; it is killed, not finished
    cmd = [sys.executable, "-m", "swarmocp", "dataset", "--case", "ten-region", "-n", "400",
           "--seed", "3", "--workers", "2", "--out", str(out), "--no-progress",
           "--checkpoint-s", "0.2"]
    proc = _start_until_first_chunk(cmd, out, start_new_session=True)
    assert proc.poll() is None, "generation finished before it could be stopped"
    t0 = time.time()
    os.kill(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    # promptly: the running workers are terminated, not waited for (a ten-region chunk
    # runs for tens of seconds)
    assert time.time() - t0 < 8.0
    assert proc.returncode == 143, err
    assert b"rerun the same command to resume" in err
    deadline = time.time() + 10
    alive = True
    while alive and time.time() < deadline:
        try:
            os.killpg(proc.pid, 0)  # anyone left in the run's session (workers, forkserver)?
        except ProcessLookupError:
            alive = False
        else:
            time.sleep(0.1)
    assert not alive, "processes of the stopped run are still alive"
    assert 0 < load_dataset(out).done.sum() < 400


def test_an_interrupt_between_chunks_stops_the_pool_before_generation_returns(tmp_path,
                                                                             monkeypatch):
    """An interrupt raised in the writer's loop body (here: at the first journal write, where
    the SIGTERM of CI landed), not at the runner's wait, still stops the workers before
    :func:`generate_dataset` re-raises it; before the fix the suspended runner kept the pool
    alive and the interpreter's exit waited for the running chunks."""
    import swarmocp.dataset.generate as gen

    stopped: list[list] = []
    real_stop = gen.stop_pool

    def recording_stop(pool):
        procs = list((getattr(pool, "_processes", None) or {}).values())
        real_stop(pool)
        stopped.append(procs)

    def interrupted_write(jdir, records):
        raise KeyboardInterrupt

    monkeypatch.setattr(gen, "stop_pool", recording_stop)
    monkeypatch.setattr(gen, "_journal_write", interrupted_write)
    try:
        generate_dataset(so.get_case("four-region"), tmp_path / "i.h5", n=8, seed=5, workers=2,
                         progress=False)
    except KeyboardInterrupt:
        # counted while the exception, and with it the runner, is still alive
        stopped_when_raised = len(stopped)
    else:
        pytest.fail("the interrupt was swallowed")
    assert stopped_when_raised == 1, "the pool was still running when generation re-raised"
    for proc in stopped[0]:
        proc.join(timeout=10)
        assert not proc.is_alive()
    # interrupted before its first chunk reached the journal: no file is left behind
    assert not (tmp_path / "i.h5").exists()


def test_different_parameters_are_refused_and_nothing_is_lost(tmp_path, capsys):
    out = tmp_path / "d.h5"
    generate_dataset(so.get_case("two-region"), out, n=4, seed=0, workers=1, progress=False)
    before = _md5(out)
    with pytest.raises(ValueError, match=r"different parameters \(seed\); use --overwrite"):
        generate_dataset(so.get_case("two-region"), out, n=4, seed=1, workers=1, progress=False)
    assert main(["dataset", "--case", "two-region", "--alpha", "2", "-n", "4", "--out", str(out),
                 "--workers", "1", "--no-progress"]) == 2
    assert "different parameters (game_toml)" in capsys.readouterr().err
    assert _md5(out) == before
    # Rerunning the same finished command resumes with nothing to do.
    s = generate_dataset(so.get_case("two-region"), out, n=4, seed=0, workers=1, progress=False)
    assert s["resumed"] == 4
    s = generate_dataset(so.get_case("two-region"), out, n=4, seed=1, workers=1, progress=False,
                         overwrite=True)
    assert load_dataset(out).meta["seed"] == 1 and s["resumed"] == 0


def test_foreign_files_are_refused(tmp_path):
    junk = tmp_path / "notes.txt"
    junk.write_text("my notes")
    with pytest.raises(ValueError, match="not a readable HDF5 file"):
        generate_dataset(so.get_case("two-region"), junk, n=2, workers=1, progress=False)
    assert junk.read_text() == "my notes"
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["data"] = np.arange(3)
    with pytest.raises(ValueError, match="not a swarmocp ground-truth dataset"):
        generate_dataset(so.get_case("two-region"), other, n=2, workers=1, progress=False)
    with pytest.raises(ValueError, match="does not exist"):
        generate_dataset(so.get_case("two-region"), tmp_path / "no" / "d.h5", n=2,
                         progress=False)
    with pytest.raises(ValueError, match="`n` must be a positive integer; got 0"):
        generate_dataset(so.get_case("two-region"), tmp_path / "d.h5", n=0, progress=False)


def test_cli_json_summary(tmp_path, capsys):
    out = tmp_path / "cli.h5"
    assert main(["dataset", "--case", "two-region", "-n", "6", "--seed", "2", "--out", str(out),
                 "--workers", "1", "--json", "--sampler", "lhs"]) == 0
    s = json.loads(capsys.readouterr().out)
    for key in ("n", "succeeded", "certified", "failed_by_status", "mean_payoffs",
                "median_solve_s", "wall_s", "samples_per_s"):
        assert key in s
    assert s["n"] == 6 and s["certified"] == 6
    assert load_dataset(out).meta["sampler"] == "lhs"
    assert main(["dataset", "--case", "two-region", "-n", "2", "--out", str(out),
                 "--options", "[1]"]) == 2


def test_plain_h5py_reading(tmp_path):
    """The snippet of docs/dataset.md, without importing swarmocp's loader."""
    out = tmp_path / "four.h5"
    generate_dataset(so.get_case("four-region"), out, n=4, seed=0, workers=1, progress=False)
    with h5py.File(out, "r") as f:
        game_toml = f.attrs["game_toml"]
        names = json.loads(f.attrs["status_names"])
        ok = f["samples/certified"][:]
        J = f["samples/payoffs"][:][ok]
        t = f["trajectories/t"][:]
        x1 = f["trajectories/x1"][:][ok]
        msgs = f["samples/message"].asstr()[:]
    assert "[graph]" in game_toml and names["0"] == "CERTIFIED_PURE"
    assert J.shape == (ok.sum(), 2) and t.shape == (101,)
    assert x1.shape == (ok.sum(), 101, 4)
    np.testing.assert_allclose(x1.sum(-1), 1.0, atol=1e-12)
    assert len(msgs) == 4


def test_non_selected_equilibria_are_stored_and_resimulate(tmp_path):
    """Formats >= 2 keep the other certified pure equilibria of a sample, exactly."""
    game = so.get_case("four-region")
    out = tmp_path / "alt.h5"
    generate_dataset(game, out, n=12, seed=3, workers=1, progress=False)
    ds = load_dataset(out)
    assert ds.meta["format_version"] == 3
    summary = ds.summary()
    assert summary["alternatives"] == ds.n_alternatives
    assert summary["samples_with_alternatives"] == len(set(ds.alternatives["sample"].tolist()))
    alt = ds.alternatives
    assert ds.n_alternatives >= 1  # samples 3, 8 and 9 of this seed have two equilibria
    for j, i in enumerate(alt["sample"]):
        assert j in ds.alternatives_of(int(i))
        tr = so.simulate(game, ds.alternative_schedule(j), ds.x1_0[i], ds.x2_0[i])
        np.testing.assert_allclose(tr.payoffs, alt["payoffs"][j], atol=1e-8)
        np.testing.assert_allclose(alt["x1"][j, 0], ds.x1_0[i], atol=1e-14)
        np.testing.assert_allclose(alt["x2"][j, -1], tr.x2[-1], atol=1e-12)
        assert alt["nash_gap"][j] <= 1e-5
        # a distinct equilibrium, and the selection rule (largest J1 + J2) picked the other
        assert np.max(np.abs(alt["payoffs"][j] - ds.payoffs[i])) > 1e-6
        assert alt["payoffs"][j].sum() <= ds.payoffs[i].sum() + 1e-10
    assert ds.alternatives_of(0).size == 0 or 0 in alt["sample"]


def test_version_1_files_load_without_alternatives_and_are_not_resumed(tmp_path):
    game = so.get_case("four-region")
    out = tmp_path / "v1.h5"
    generate_dataset(game, out, n=12, seed=7, workers=1, progress=False)
    with h5py.File(out, "a") as f:  # what swarmocp wrote before format 2
        del f["alternatives"]
        f.attrs["format_version"] = 1
    before = _md5(out)
    ds = load_dataset(out)
    assert ds.n_alternatives == 0 and ds.certified.all()
    with pytest.raises(ValueError, match="format version 1"):
        generate_dataset(game, out, n=12, seed=7, workers=1, progress=False)
    assert _md5(out) == before


def test_version_2_files_load_as_unaudited_and_are_not_resumed(tmp_path):
    """Format 3 stores each sample's certificate and proved Nash-gap bound; older files
    still load, with certificate "unaudited" and no bound."""
    game = so.get_case("two-region")
    out = tmp_path / "v2.h5"
    generate_dataset(game, out, n=3, seed=0, workers=1, progress=False)
    ds = load_dataset(out)
    assert ds.meta["format_version"] == 3
    assert set(ds.certificate) <= {"proved", "searched"}
    assert ds.nash_gap_bound.shape == (3,)
    with h5py.File(out, "a") as f:  # what swarmocp wrote before format 3
        del f["samples/certificate"], f["samples/nash_gap_bound"]
        f.attrs["format_version"] = 2
    before = _md5(out)
    old = load_dataset(out)
    assert list(old.certificate) == ["unaudited"] * 3 and np.isnan(old.nash_gap_bound).all()
    assert old.summary()["certificates"] == {"unaudited": 3}
    with pytest.raises(ValueError, match=r"format version 2 .* cannot be resumed or extended"):
        generate_dataset(game, out, n=3, seed=0, workers=1, progress=False)
    assert _md5(out) == before


def test_a_failed_overwrite_keeps_the_old_file(tmp_path, monkeypatch):
    game = so.get_case("two-region")
    out = tmp_path / "d.h5"
    generate_dataset(game, out, n=2, seed=0, workers=1, progress=False)
    before = _md5(out)
    import swarmocp.dataset.generate as gen

    def interrupted(*a, **k):
        raise KeyboardInterrupt
        yield  # pragma: no cover

    monkeypatch.setattr(gen, "_run_serial", interrupted)
    with pytest.raises(KeyboardInterrupt):
        generate_dataset(game, out, n=2, seed=1, workers=1, progress=False, overwrite=True)
    assert _md5(out) == before
    assert not journal_path(out).exists() and not (tmp_path / "d.h5.lock").exists()
