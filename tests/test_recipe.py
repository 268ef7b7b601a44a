"""The default PINN recipe: its sizing rule, the ground-truth cache's safety, one-command runs."""

from __future__ import annotations

import threading

import numpy as np
import pytest

pytest.importorskip("torch")

import swarmocp as so
from pinn._cache import cache_key, default_cache_dir, ground_truth_pool
from pinn.recipe import Recipe, default_recipe, train_recipe

TWO = so.get_case("two-region")


def _pool(tmp_path, game=TWO, n=2, **kw):
    msgs: list[str] = []
    info = ground_truth_pool(game, n, cache_dir=tmp_path, workers=1, progress=False,
                             log=msgs.append, **kw)
    return info, " ".join(msgs)


def test_rule_sizes_follow_the_graph():
    r2, r4, r10 = (default_recipe(so.get_case(c)) for c in ("two-region", "four-region",
                                                            "ten-region"))
    assert (r2.config.width, r2.config.depth, r2.config.steps, r2.n_train) == (64, 3, 30_000, 0)
    assert (r4.config.width, r4.config.depth, r4.config.steps, r4.n_train) == (128, 4, 30_000,
                                                                               8000)
    assert r4.config.switching_weight == 100 and r4.config.lbfgs_steps == 500
    assert (r10.config.depth, r10.config.steps, r10.n_train) == (5, 12_000, 200)
    line, star, grid = (default_recipe(so.SwarmGame.from_toml(f"examples/{g}.toml"))
                        for g in ("line-5", "star-7", "grid-3x3"))
    assert (line.config.steps, line.n_train, line.config.lbfgs_steps) == (12_000, 600, 0)
    assert (star.n_train, grid.n_train) == (400, 200)
    for r in (r2, r4, r10, line):
        assert r.n_test >= 1000 and r.seeds == (0, 1)
        # the three blocks of the pool are disjoint and cover it
        blocks = [set(r.test_samples), set(r.validation_samples), set(r.train_samples)]
        assert sum(len(b) for b in blocks) == r.n_pool == len(set().union(*blocks))


def test_recipe_fields_are_validated():
    base = default_recipe(TWO)
    with pytest.raises(ValueError, match="`n_test` must be an integer >= 1; got 0"):
        base.replace(n_test=0)
    with pytest.raises(ValueError, match="`seeds` must be a non-empty tuple"):
        base.replace(seeds=(1, 1))
    with pytest.raises(ValueError, match="`config` must be a PINNConfig"):
        Recipe(config={}, n_train=0, n_validation=0, n_test=1)
    assert base.replace(n_test=5).name == "custom"


def test_default_cache_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("SWARMOCP_CACHE", str(tmp_path / "c"))
    assert default_cache_dir() == tmp_path / "c"
    monkeypatch.delenv("SWARMOCP_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert default_cache_dir() == tmp_path / "x" / "swarmocp"


def test_key_changes_with_every_defining_input():
    key = cache_key(TWO, seed=0)
    assert key == cache_key(so.get_case("two-region"), seed=0)  # content, not identity
    changed = [
        so.get_case("two-region", alpha=0.5),
        so.SwarmGame(graph=TWO.graph, horizon=2.0, alpha=TWO.alpha, name=TWO.name),
        so.SwarmGame(graph=so.Graph.from_edges(2, [(0, 1), (1, 0)], u_max=[1.0, 0.5]),
                     horizon=TWO.horizon, alpha=TWO.alpha, name=TWO.name),
        so.SwarmGame(graph=so.Graph.from_edges(2, [(0, 1)]), horizon=TWO.horizon,
                     alpha=TWO.alpha, name=TWO.name),
    ]
    keys = {cache_key(g, seed=0) for g in changed}
    assert key not in keys and len(keys) == len(changed)
    assert cache_key(TWO, seed=1) != key
    assert cache_key(TWO, seed=0, grid_intervals=50) != key
    assert cache_key(TWO, seed=0, options={"pmp_max_iter": 7}) != key


def test_second_run_reuses_and_says_so(tmp_path):
    first, log1 = _pool(tmp_path)
    assert not first["reused"] and "solving 2 states" in log1
    stamp = first["path"].stat().st_mtime_ns
    again, log2 = _pool(tmp_path)
    assert again["reused"] and "reusing the cached pool" in log2
    assert again["path"] == first["path"] and first["path"].stat().st_mtime_ns == stamp
    smaller, _ = _pool(tmp_path, n=1)  # a prefix of the entry serves a smaller request
    assert smaller["reused"]
    bigger, log3 = _pool(tmp_path, n=3)  # a larger one extends it, first samples unchanged
    assert not bigger["reused"] and bigger["extended_from"] == 2
    from swarmocp.dataset import load_dataset

    ds = load_dataset(bigger["path"])
    assert "solving 3 states" in log3 and ds.n == 3 and bool(ds.done.all())


def test_changed_game_never_reuses_a_stale_entry(tmp_path):
    a, _ = _pool(tmp_path)
    hot = so.get_case("two-region", alpha=20.0)
    b, log = _pool(tmp_path, game=hot)
    assert b["path"] != a["path"] and not b["reused"]
    # a stale file copied over the entry's name (digest and all) is refused by its metadata
    import shutil

    c_path = b["path"]
    shutil.copy(a["path"], c_path)
    shutil.copy(a["path"].with_name(a["path"].name + ".sha256"),
                c_path.with_name(c_path.name + ".sha256"))
    fixed, log = _pool(tmp_path, game=hot)
    assert fixed["rebuilt"] and "game_toml" in fixed["rebuilt"] and "rebuilding" in log
    from swarmocp.dataset import load_dataset

    assert load_dataset(c_path).game.to_toml() == hot.to_toml()


def test_corrupted_or_partial_entry_is_rebuilt(tmp_path):
    from swarmocp.dataset import load_dataset

    info, _ = _pool(tmp_path)
    path = info["path"]
    good = load_dataset(path).payoffs.copy()
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0xFF  # one flipped byte somewhere in the data
    path.write_bytes(bytes(raw))
    again, log = _pool(tmp_path)
    assert again["rebuilt"].startswith("digest mismatch") and not again["reused"]
    assert "rebuilding" in log
    np.testing.assert_allclose(load_dataset(path).payoffs, good)
    # a truncated file without its digest (a crash mid-copy): unreadable, rebuilt
    path.write_bytes(path.read_bytes()[:200])
    path.with_name(path.name + ".sha256").unlink()
    third, log = _pool(tmp_path)
    assert third["rebuilt"] and not third["reused"]
    np.testing.assert_allclose(load_dataset(path).payoffs, good)
    fourth, _ = _pool(tmp_path)
    assert fourth["reused"]


def test_concurrent_runs_share_one_entry(tmp_path):
    from swarmocp.dataset import load_dataset

    out: list[dict] = []
    errors: list[BaseException] = []

    def run() -> None:
        try:
            out.append(ground_truth_pool(TWO, 2, cache_dir=tmp_path, workers=1, progress=False,
                                         log=lambda m: None))
        except BaseException as exc:  # reported below
            errors.append(exc)

    threads = [threading.Thread(target=run) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert sorted(i["reused"] for i in out) == [False, True]
    ds = load_dataset(out[0]["path"])
    assert ds.n == 2 and bool(ds.done.all())
    assert _pool(tmp_path)[0]["reused"]


def test_train_recipe_end_to_end_and_cli(tmp_path, monkeypatch, capsys):
    tiny = default_recipe(TWO).replace(n_train=2, n_validation=2, n_test=2,
                                       config=dict(steps=20, log_every=10))
    res = train_recipe(TWO, tiny, cache_dir=tmp_path, workers=1, progress=False,
                       log=lambda m: None)
    assert res.n_heldout == 2 and res.seed in (0, 1) and len(res.scores) == 2
    assert set(res.stages) == {"ground truth", "load", "train+select", "held-out"}
    assert "on 2 held-out certified states" in res.accuracy_line()
    # the supervision is the training block only: samples 4, 5 of the 6-state pool
    from pinn import supervision_from_dataset

    sup = supervision_from_dataset(res.pool["path"], TWO, samples=tiny.train_samples)
    full = supervision_from_dataset(res.pool["path"], TWO)
    assert 0 < len(sup) < len(full)

    import pinn.recipe
    from swarmocp.cli import main

    monkeypatch.setattr(pinn.recipe, "default_recipe", lambda game: tiny)
    out = tmp_path / "m.pt"
    assert main(["train-pinn", "--case", "two-region", "--out", str(out), "--no-progress",
                 "--cache-dir", str(tmp_path)]) == 0
    cap = capsys.readouterr()
    assert "recipe 'custom'" in cap.err and "reusing the cached pool" in cap.err
    last = cap.out.strip().splitlines()[-1]
    assert last.startswith("held-out accuracy: mean V̂ - V =") and "2 held-out" in last
    assert out.exists()
    assert main(["train-pinn", "--case", "two-region", "--out", str(out), "--recipe",
                 "default", "--config", "quick"]) == 2
    assert "give --recipe or --config, not both" in capsys.readouterr().err
