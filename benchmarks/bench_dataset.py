"""Dataset generation throughput (issue: ground-truth datasets at scale).

Measures, in one run on this machine:
- four-region: certified samples per second with 1 and with 2 local workers (same seed; the
  two datasets must be identical), and their ratio (target >= 1.8x). A shared 2-core VM
  varies by +-5% from run to run, so the pair is measured ``--repeat`` times (default 3,
  alternating 1 and 2 workers) and the median of the per-pair ratios is reported, with
  every pair. Each pair also reports the per-core slowdown: the ratio of the median
  in-worker solve time with 2 workers to that with 1 (above 1 when the host runs each
  core slower while both are busy, which no parallel code can win back);
- two-region, 1000 states (the paper's validation size), all cores (target <= 60 s);
- four-region, 1000 states, all cores (target <= 300 s).

    python benchmarks/bench_dataset.py --out bench-dataset.json [--quick]

``--quick`` uses 100-state runs (a smoke test, not the acceptance numbers).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from _meta import run_metadata

import swarmocp as so
from swarmocp.dataset import generate_dataset, load_dataset


def run(case: str, n: int, workers: int, path: Path, seed: int = 0) -> dict:
    if path.exists():
        path.unlink()
    t0 = time.perf_counter()
    s = generate_dataset(so.get_case(case), path, n=n, seed=seed, workers=workers,
                         progress=False, overwrite=True)
    wall = time.perf_counter() - t0
    s["wall_s"] = wall
    s["certified_per_s"] = s["certified"] / wall
    return s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench-dataset.json")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--scaling-n", type=int, default=1000,
                    help="four-region states for the 1-vs-2-worker comparison")
    ap.add_argument("--repeat", type=int, default=3,
                    help="1-vs-2-worker pairs measured (the median ratio is reported)")
    ap.add_argument("--scaling-only", action="store_true",
                    help="skip the two 1000-state runs")
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error(f"--repeat must be >= 1; got {args.repeat}")
    n_big = 100 if args.quick else 1000
    n_scale = 60 if args.quick else args.scaling_n
    res: dict = {"cpu_count": os.cpu_count()}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        pairs = []
        diffs: list = []
        for _ in range(args.repeat):
            one = run("four-region", n_scale, 1, d / "w1.h5")
            two = run("four-region", n_scale, 2, d / "w2.h5")
            diffs += load_dataset(d / "w1.h5").differences(load_dataset(d / "w2.h5"))
            # The in-worker median solve time of the two runs: a ratio above 1 means each
            # core ran slower while both were busy (the host, not the parallel code).
            slowdown = two["median_solve_s"] / one["median_solve_s"]
            pairs.append({"workers1": one, "workers2": two,
                          "speedup": two["certified_per_s"] / one["certified_per_s"],
                          "per_core_slowdown": slowdown})
            print(f"  pair {len(pairs)}: 1 worker {one['wall_s']:.1f} s, 2 workers "
                  f"{two['wall_s']:.1f} s, speedup {pairs[-1]['speedup']:.3f}x (median solve "
                  f"{one['median_solve_s']:.4f} s vs {two['median_solve_s']:.4f} s in a "
                  f"worker: per-core slowdown {slowdown:.3f})", flush=True)
        speedups = sorted(p["speedup"] for p in pairs)
        mid = pairs[[p["speedup"] for p in pairs].index(speedups[(len(pairs) - 1) // 2])]
        res["four_region_scaling"] = {
            "n": n_scale, "workers1": mid["workers1"], "workers2": mid["workers2"],
            "speedup": float(np.median(speedups)), "speedups": speedups, "pairs": pairs,
            "identical": not diffs, "differences": diffs,
            "per_core_slowdowns": [p["per_core_slowdown"] for p in pairs],
        }
        if not args.scaling_only:
            res["two_region_1000"] = run("two-region", n_big, os.cpu_count() or 1, d / "t.h5")
            res["four_region_1000"] = run("four-region", n_big, os.cpu_count() or 1,
                                          d / "f.h5")
    sc = res["four_region_scaling"]
    print(f"four-region n={sc['n']}: 1 worker {sc['workers1']['certified_per_s']:.2f} cert/s, "
          f"2 workers {sc['workers2']['certified_per_s']:.2f} cert/s, median speedup "
          f"{sc['speedup']:.2f}x over {len(sc['speedups'])} pairs "
          f"({', '.join(f'{v:.2f}' for v in sc['speedups'])}; target >= 1.8), "
          f"identical={sc['identical']}; per-core slowdowns "
          f"{', '.join(f'{v:.2f}' for v in sc['per_core_slowdowns'])}")
    for key, target in (("two_region_1000", 60), ("four_region_1000", 300)):
        if key not in res:
            continue
        r = res[key]
        print(f"{key}: n={r['n']} wall {r['wall_s']:.1f} s (target <= {target} s), certified "
              f"{r['certified']}, failed {r['failed_by_status']}, median solve "
              f"{r['median_solve_s']:.4f} s")
    res["meta"] = run_metadata(seed=0, config=vars(args))
    Path(args.out).write_text(json.dumps(res, indent=2, default=float) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
