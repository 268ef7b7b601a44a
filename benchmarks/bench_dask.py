"""A dataset from a Dask cluster on loopback against one from local workers (issue 21).

The same ``-n`` states (seed ``--seed``) of one graph (``--graph``, the names of
``bench_scaling.py``: ``ring20``, ``grid4x4``, ...) are solved twice by
:func:`swarmocp.dataset.generate_dataset`: with ``--workers`` local processes,
then on a ``distributed.LocalCluster`` of ``--workers`` single-threaded worker
processes listening on 127.0.0.1 only, started by this script (its start-up
timed apart). The two HDF5 files must be equal in every dataset and attribute
except the per-sample solve times (``samples/solve_time_s``); the script says
which fields differ, if any, and exits 1 then. Solver options: ``--options
JSON`` (the ``swarmocp dataset --options`` keywords; default the solver's
defaults).

Writes JSON (with the ``"meta"`` record of ``_meta.py``): per run the wall time,
samples per second and the dataset summary (certified counts, median in-worker
solve time); the cluster's start-up; ``identical`` and ``differences``. Default
``--out``: ``benchmarks/results/dask_<graph>_n<n>_<UTC date>.json``.

    python benchmarks/bench_dask.py --graph ring20 -n 8
    python benchmarks/bench_dask.py --graph ring4 -n 4 --out /tmp/d.json    # a smoke run
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from bench_scaling import REPO, parse_graph

#: Fields that may differ between runs of the same dataset (seconds).
RUN_DEPENDENT = frozenset({"samples/solve_time_s"})


def h5_contents(path: Path) -> dict[str, Any]:
    """``{name: value}`` of every dataset (its array) and attribute (``name@attr``) of a file."""
    import h5py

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


def h5_differences(a: Path, b: Path, ignore: frozenset[str] = RUN_DEPENDENT) -> list[str]:
    """Names whose values are not exactly equal (NaN equals NaN; missing in one file counts)."""
    ca, cb = h5_contents(a), h5_contents(b)
    diffs = sorted((set(ca) ^ set(cb)) - ignore)
    for name in sorted((set(ca) & set(cb)) - ignore):
        x, y = np.asarray(ca[name]), np.asarray(cb[name])
        if x.shape != y.shape or x.dtype != y.dtype or not np.array_equal(
                x, y, equal_nan=x.dtype.kind in "fc"):
            diffs.append(name)
    return diffs


def _summary(s: dict[str, Any]) -> dict[str, Any]:
    keys = ("n", "done", "certified", "certificates", "failed_by_status", "median_solve_s",
            "wall_s", "samples_per_s", "mean_payoffs")
    return {k: s.get(k) for k in keys}


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--graph", default="ring20",
                   help="ringN, gridRxC, lineN, starN, ... (default ring20)")
    p.add_argument("-n", type=int, default=8, help="states (default 8)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--alpha", type=float, default=1.0)
    p.add_argument("--workers", type=int, default=2,
                   help="local worker processes, and Dask workers (default 2)")
    p.add_argument("--options", default=None, help="solve_open_loop options as JSON")
    p.add_argument("--out", default=None)
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    from _meta import run_metadata

    import swarmocp as so
    from swarmocp.dataset import generate_dataset
    from swarmocp.dataset.generate import check_solver_options

    if args.n < 1:
        p.error(f"-n must be at least 1; got {args.n}")
    if args.workers < 1:
        p.error(f"--workers must be at least 1; got {args.workers}")
    try:
        _, graph = parse_graph(args.graph, option="--graph")
        game = so.SwarmGame(graph=graph, alpha=args.alpha, name=args.graph)
        options = json.loads(args.options) if args.options else {}
        options = check_solver_options(game, options, "--options")
    except (ValueError, TypeError) as exc:  # json.JSONDecodeError is a ValueError
        p.error(str(exc))
    try:
        import distributed
    except ImportError:
        p.error("needs dask.distributed: pip install 'swarmocp[dask]'")
    date = datetime.now(UTC).strftime("%Y-%m-%d")
    out = (Path(args.out) if args.out else
           REPO / "benchmarks" / "results" / f"dask_{args.graph}_n{args.n}_{date}.json")
    if not out.parent.is_dir():
        p.error(f"--out {str(out)!r}: directory {str(out.parent)!r} does not exist")
    progress = not args.no_progress and sys.stderr.isatty()
    meta = run_metadata(seed=args.seed, config=vars(args))  # the commit that runs, not later ones

    with tempfile.TemporaryDirectory(prefix="bench-dask-") as tmp:
        local, dask = Path(tmp) / "local.h5", Path(tmp) / "dask.h5"
        kw = {"n": args.n, "seed": args.seed, "options": options, "chunk_size": 1,
              "progress": progress}
        s_local = generate_dataset(game, local, workers=args.workers, **kw)
        t0 = time.perf_counter()
        with distributed.LocalCluster(n_workers=args.workers, threads_per_worker=1,
                                      processes=True, host="127.0.0.1",
                                      dashboard_address=None) as cluster:
            startup = time.perf_counter() - t0
            address = cluster.scheduler_address
            s_dask = generate_dataset(game, dask, scheduler=address, **kw)
        diffs = h5_differences(local, dask)
    result = {
        "meta": meta,
        "graph": {"name": args.graph, "M": game.n_vertices, "E": game.n_edges,
                  "alpha": game.alpha},
        "options": options,
        "local": _summary(s_local),
        "dask": {**_summary(s_dask), "scheduler": address, "cluster_startup_s": startup,
                 "n_workers": args.workers, "threads_per_worker": 1},
        "compared": "every HDF5 dataset and attribute except " + ", ".join(sorted(RUN_DEPENDENT)),
        "identical": not diffs,
        "differences": diffs,
    }
    out.write_text(json.dumps(result, indent=1, default=str) + "\n")
    print(f"{args.graph} (M={game.n_vertices}, E={game.n_edges}), n={args.n}, seed {args.seed}: "
          f"local {args.workers} workers {s_local['wall_s']:.1f} s "
          f"({s_local['certified']}/{args.n} certified), Dask {args.workers} workers on "
          f"{address} {s_dask['wall_s']:.1f} s (+ {startup:.1f} s cluster start-up); "
          + ("identical" if not diffs else f"DIFFERENT: {diffs}"))
    print(f"results: {out}")
    return 0 if not diffs else 1


if __name__ == "__main__":
    raise SystemExit(main())
