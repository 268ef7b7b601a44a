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
        assert r.n_test >= 1000 and r.seeds == (0, 1) and r.train_prove is False
        # held-out and validation blocks are disjoint and cover the evaluation pool; the
        # training block is all of the training pool (another seed)
        ev = [set(r.test_samples), set(r.validation_samples)]
        assert not ev[0] & ev[1] and ev[0] | ev[1] == set(range(r.n_evaluation))
        assert r.train_samples == range(r.n_train) and r.n_pool == r.n_evaluation + r.n_train
        assert r.train_pool_seed == r.pool_seed + 2**31
        assert r.train_solver_options == {"prove": False}
        assert r.replace(train_prove=True).train_solver_options == {}


def test_recipe_fields_are_validated():
    base = default_recipe(TWO)
    with pytest.raises(ValueError, match="`n_test` must be an integer >= 1; got 0"):
        base.replace(n_test=0)
    with pytest.raises(ValueError, match="`seeds` must be a non-empty tuple"):
        base.replace(seeds=(1, 1))
    with pytest.raises(ValueError, match="`config` must be a PINNConfig"):
        Recipe(config={}, n_train=0, n_validation=0, n_test=1)
    with pytest.raises(ValueError, match="`train_prove` must be True or False; got 1"):
        base.replace(train_prove=1)
    with pytest.raises(ValueError, match="`pool_seed` must be below 2\\*\\*31"):
        base.replace(pool_seed=2**31)
    assert base.replace(n_test=5).name == "custom"
    assert base.to_dict()["train_prove"] is False
    assert base.replace(train_prove=True).to_dict()["train_prove"] is True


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
    # a searched-only pool never shares a proved pool's entry
    assert cache_key(TWO, seed=0, options={"prove": False}) != key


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


def _tiny(**changes):
    """Two states per block, one seed, 20 steps: the ground truth is what these tests see."""
    base = dict(n_train=2, n_validation=2, n_test=2, seeds=(0,),
                config=dict(steps=20, log_every=10))
    return default_recipe(TWO).replace(**{**base, **changes})


def _run(tmp_path, recipe, **kw):
    msgs: list[str] = []
    res = train_recipe(TWO, recipe, cache_dir=tmp_path, workers=1, progress=False,
                       log=msgs.append, **kw)
    return res, "\n".join(msgs)


def _stored(path):
    from swarmocp.dataset import load_dataset

    ds = load_dataset(path)
    return ds, list(ds.certificate)


def test_evaluation_blocks_proved_training_block_searched(tmp_path):
    res, log = _run(tmp_path, _tiny())
    ev, tr = res.pool["evaluation"], res.pool["training"]
    assert res.pool["path"] == ev["path"] != tr["path"]
    # what the files store, not only what the record says
    ds_ev, certs_ev = _stored(ev["path"])
    ds_tr, certs_tr = _stored(tr["path"])
    assert ds_ev.n == 4 and certs_ev == ["proved"] * 4 and ds_ev.meta["options"] == {}
    assert ds_tr.n == 2 and certs_tr == ["searched"] * 2
    assert ds_tr.meta["options"] == {"prove": False}
    assert (ds_ev.meta["seed"], ds_tr.meta["seed"]) == (0, 2**31)
    assert res.pool["certificates"] == {"held-out": {"proved": 2}, "validation": {"proved": 2},
                                        "training": {"searched": 2}}
    assert ev["blocks"] == {"held-out": [0, 2], "validation": [2, 4]}
    assert tr["blocks"] == {"training": [0, 2]}
    assert ("ground truth certificates: held-out 2 proved; validation 2 proved; training "
            "2 searched") in log
    assert "(training pool: searched certificates, prove=False)" in log
    # the two entries have different keys; the record is plain JSON
    assert ev["key"] != tr["key"]
    import json

    d = json.loads(json.dumps(res.to_dict()))
    assert d["pool"]["certificates"]["training"] == {"searched": 2}
    assert d["pool"]["training"]["path"] == str(tr["path"])
    assert d["recipe"]["train_prove"] is False


def test_train_prove_gives_proved_everywhere(tmp_path):
    searched, _ = _run(tmp_path, _tiny())
    res, log = _run(tmp_path, _tiny(train_prove=True))
    assert res.pool["certificates"] == {"held-out": {"proved": 2}, "validation": {"proved": 2},
                                        "training": {"proved": 2}}
    assert _stored(res.pool["training"]["path"])[1] == ["proved"] * 2
    assert "training 2 proved" in log
    # the evaluation entry is shared, the training entries are not (options in the key)
    assert res.pool["evaluation"]["reused"]
    assert res.pool["evaluation"]["key"] == searched.pool["evaluation"]["key"]
    assert not res.pool["training"]["reused"]
    assert res.pool["training"]["key"] != searched.pool["training"]["key"]
    assert res.pool["training"]["path"] != searched.pool["training"]["path"]
    # same training states, only their certificates differ
    a, b = _stored(searched.pool["training"]["path"])[0], _stored(res.pool["training"]["path"])[0]
    np.testing.assert_array_equal(a.x1_0, b.x1_0)


def test_pools_are_disjoint_and_a_rerun_reuses_both(tmp_path):
    res, log = _run(tmp_path, _tiny(n_train=5))
    ds_ev = _stored(res.pool["evaluation"]["path"])[0]
    ds_tr = _stored(res.pool["training"]["path"])[0]
    ev = {tuple(np.r_[a, b]) for a, b in zip(ds_ev.x1_0, ds_ev.x2_0, strict=True)}
    tr = {tuple(np.r_[a, b]) for a, b in zip(ds_tr.x1_0, ds_tr.x2_0, strict=True)}
    assert len(ev) == 4 and len(tr) == 5 and not ev & tr
    assert log.count("ground truth: solving") == 2
    paths = [res.pool[k]["path"] for k in ("evaluation", "training")]
    stamps = [p.stat().st_mtime_ns for p in paths]
    again, log2 = _run(tmp_path, _tiny(n_train=5))
    assert again.pool["evaluation"]["reused"] and again.pool["training"]["reused"]
    assert log2.count("reusing the cached pool") == 2 and "solving" not in log2
    assert [again.pool[k]["path"] for k in ("evaluation", "training")] == paths
    assert [p.stat().st_mtime_ns for p in paths] == stamps


def test_given_pools(tmp_path):
    from swarmocp.dataset import generate_dataset

    one = tmp_path / "one.h5"  # a single dataset: every block, split by index as before
    generate_dataset(TWO, one, n=6, seed=0, workers=1, progress=False)
    res, log = _run(tmp_path / "cache", _tiny(), pool=one)
    assert res.pool["path"] == one and res.pool["training"]["path"] == one
    assert res.pool["training"]["blocks"] == {"training": [4, 6]}
    assert res.pool["certificates"]["training"] == {"proved": 2}  # as solved
    assert "for every block" in log and not (tmp_path / "cache" / "pools").exists()
    # a pair: evaluation pool, then a training pool of other states
    other = tmp_path / "train.h5"
    generate_dataset(TWO, other, n=3, seed=5, workers=1, progress=False,
                     options={"prove": False})
    res, _ = _run(tmp_path / "cache", _tiny(), pool=(one, other))
    assert res.pool["training"]["path"] == other
    assert res.pool["certificates"] == {"held-out": {"proved": 2}, "validation": {"proved": 2},
                                        "training": {"searched": 2}}
    # a training pool that holds evaluation states is refused
    with pytest.raises(ValueError, match="shares 2 states with the evaluation pool"):
        _run(tmp_path / "cache", _tiny(), pool=(one, one))
    with pytest.raises(ValueError, match="with seed 3 of game"):
        _run(tmp_path / "cache", _tiny(pool_seed=3), pool=one)


def test_train_recipe_end_to_end_and_cli(tmp_path, monkeypatch, capsys):
    tiny = default_recipe(TWO).replace(n_train=2, n_validation=2, n_test=2,
                                       config=dict(steps=20, log_every=10))
    res = train_recipe(TWO, tiny, cache_dir=tmp_path, workers=1, progress=False,
                       log=lambda m: None)
    assert res.n_heldout == 2 and res.seed in (0, 1) and len(res.scores) == 2
    assert set(res.stages) == {"ground truth", "load", "train+select", "held-out"}
    assert "on 2 held-out certified states" in res.accuracy_line()
    # the evaluation pool holds the held-out and validation states only (4 samples)
    from swarmocp.dataset import load_dataset

    assert load_dataset(res.pool["path"]).n == 4 and res.pool["training"]["n"] == 2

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
