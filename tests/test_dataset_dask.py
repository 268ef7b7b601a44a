"""Datasets from a Dask cluster on loopback equal those from local workers, byte for byte.

Every dataset and attribute of the two HDF5 files is compared exactly (NaN equal to NaN),
except the per-sample solve times (``samples/solve_time_s``), which are the only
run-dependent field (docs/dataset.md). The default run does four regions; the
``slow`` test does a 20-region ring (issue 21).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

import swarmocp as so
from swarmocp.dataset import generate_dataset, load_dataset

distributed = pytest.importorskip("distributed")

#: Fields that may differ between runs of the same dataset (seconds).
RUN_DEPENDENT = {"samples/solve_time_s"}


def h5_contents(path: Path) -> dict[str, Any]:
    """``{name: value}`` of every dataset (its array) and attribute (``name@attr``) of a file."""
    out: dict[str, Any] = {}
    with h5py.File(path, "r") as f:
        for k, v in f.attrs.items():
            out[f"@{k}"] = v

        def visit(name: str, obj: Any) -> None:
            for k, v in obj.attrs.items():
                out[f"{name}@{k}"] = v
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[()]

        f.visititems(visit)
    return out


def h5_differences(a: Path, b: Path, ignore: set[str] = RUN_DEPENDENT) -> list[str]:
    """Names whose values are not exactly equal (missing in one file counts)."""
    ca, cb = h5_contents(a), h5_contents(b)
    diffs = sorted((set(ca) ^ set(cb)) - ignore)
    for name in sorted((set(ca) & set(cb)) - ignore):
        x, y = np.asarray(ca[name]), np.asarray(cb[name])
        if x.shape != y.shape or x.dtype != y.dtype or not np.array_equal(
                x, y, equal_nan=x.dtype.kind in "fc"):
            diffs.append(name)
    return diffs


def _local_and_dask(game: so.SwarmGame, tmp_path: Path, n: int, seed: int,
                    options: dict[str, Any] | None = None) -> tuple[Path, Path]:
    local, dask = tmp_path / "local.h5", tmp_path / "dask.h5"
    s_local = generate_dataset(game, local, n=n, seed=seed, workers=2, chunk_size=1,
                               options=options, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        s_dask = generate_dataset(game, dask, n=n, seed=seed, scheduler=cluster.scheduler_address,
                                  chunk_size=1, options=options, progress=False)
    assert s_local["done"] == s_dask["done"] == n
    return local, dask


def test_h5_differences_sees_a_changed_value(tmp_path):
    """The comparison can fail: one changed payoff and one changed attribute are reported."""
    game = so.get_case("two-region")
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    generate_dataset(game, a, n=2, seed=0, workers=1, progress=False)
    generate_dataset(game, b, n=2, seed=0, workers=1, progress=False)
    assert h5_differences(a, b) == []
    assert "samples/solve_time_s" in h5_contents(a)  # ignored, not absent
    with h5py.File(b, "r+") as f:
        f["samples/payoffs"][0, 0] += 1e-15
        f.attrs["seed"] = 99
    assert h5_differences(a, b) == ["@seed", "samples/payoffs"]


def test_ring4_dask_cluster_equals_local_workers(tmp_path):
    game = so.SwarmGame(graph=so.Graph.ring(4), name="ring4")
    local, dask = _local_and_dask(game, tmp_path, n=4, seed=5)
    assert h5_differences(local, dask) == []
    da, db = load_dataset(local), load_dataset(dask)
    assert da.differences(db) == []
    assert da.complete and da.certified.sum() >= 1  # something was solved, not only failures
    assert da.x1_0.shape == (4, 4)


@pytest.mark.slow
def test_ring20_dask_cluster_equals_local_workers(tmp_path):
    game = so.SwarmGame(graph=so.Graph.ring(20), name="ring20")
    local, dask = _local_and_dask(game, tmp_path, n=3, seed=21)
    assert h5_differences(local, dask) == []
    da = load_dataset(local)
    assert da.complete and da.x1_0.shape == (3, 20) and da.certified.sum() >= 1
    assert da.differences(load_dataset(dask)) == []
