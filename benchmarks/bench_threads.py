"""PINN training speed against torch's intra-op thread count, alone and beside a busy process.

Issue 18: torch starts one intra-op thread per core; on a small machine where
another process is busy that oversubscribes the CPU and PINN training slows
down by an order of magnitude. This benchmark trains the four-region ``quick``
preset (64 x 3, batch 512, seeded) for ``--steps`` Adam steps with

* ``auto``: the project's default (:func:`swarmocp._torch.auto_threads`, with
  ``OMP_NUM_THREADS`` unset), and
* ``torch``: torch's own default count (read in a fresh process), plus any
  ``--also`` counts,

each in a fresh subprocess, once alone and once beside ``--burners`` CPU-burning
processes (a Python busy loop each, killed afterwards), ``--repeats`` times,
and reports the median training steps per second. It prints a table and
writes JSON (with :func:`_meta.run_metadata`) to
``benchmarks/results/threads_<date>.json``.

    python benchmarks/bench_threads.py                 # 50 steps, 2 repeats
    python benchmarks/bench_threads.py --steps 100 --also 1,2,4

"Alone" means no burner of this benchmark's: on a shared machine other
users' load is still there (the JSON records the load average).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from _meta import run_metadata

HERE = Path(__file__).resolve().parent
BURN = "while True:\n    pass\n"


def _child(threads: str, steps: int, seed: int) -> dict[str, Any]:
    """One timed training in this (fresh) process; ``threads``: 'auto', 'torch' or N."""
    import torch

    torch_default = torch.get_num_threads()  # before anything sets it
    import pinn
    import swarmocp as so
    from swarmocp._torch import resolve_threads

    value: int | str = torch_default if threads == "torch" else (
        "auto" if threads == "auto" else int(threads))
    game = so.get_case("four-region")
    cfg = pinn.preset("quick", game).replace(steps=steps, seed=seed, device="cpu",
                                             threads=value, log_every=max(1, steps))
    res = pinn.train(game, cfg, progress=False)
    return {"threads_setting": threads, "threads": resolve_threads(value),
            "torch_default": torch_default, "steps": res.steps, "wall_s": res.wall_time_s,
            "steps_per_s": res.steps / res.wall_time_s, "loss": res.history[-1]["loss"]}


def _run_child(threads: str, steps: int, seed: int) -> dict[str, Any]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}  # torch's own default
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", threads,
                           "--steps", str(steps), "--seed", str(seed)], env=env,
                          capture_output=True, text=True, check=True, cwd=HERE.parent)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _measure(settings: list[str], steps: int, seed: int, repeats: int, burners: int
             ) -> list[dict[str, Any]]:
    procs = [subprocess.Popen([sys.executable, "-c", BURN]) for _ in range(burners)]
    try:
        time.sleep(0.5 if burners else 0.0)  # let the burners get going
        rows = []
        for s in settings:
            runs = [_run_child(s, steps, seed) for _ in range(repeats)]
            rows.append({**runs[0], "burners": burners,
                         "wall_s": [r["wall_s"] for r in runs],
                         "steps_per_s": statistics.median(r["steps_per_s"] for r in runs)})
            print(f"  burners={burners} threads={s:>5} ({rows[-1]['threads']}): "
                  f"{rows[-1]['steps_per_s']:8.1f} steps/s", file=sys.stderr, flush=True)
        return rows
    finally:
        for p in procs:
            p.kill()
            p.wait()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=50, help="Adam steps per run (default 50)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=2, help="runs per cell; median (default 2)")
    ap.add_argument("--burners", type=int, default=1,
                    help="busy processes beside the 'busy' runs (default 1)")
    ap.add_argument("--also", default="", metavar="N1,N2",
                    help="further explicit thread counts to time")
    ap.add_argument("--out", type=Path, help="JSON file (default "
                    "benchmarks/results/threads_<date>.json)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:
        print(json.dumps(_child(args.child, args.steps, args.seed)))
        return 0
    for key in ("steps", "repeats"):
        if getattr(args, key) < 1:
            raise SystemExit(f"--{key} must be >= 1; got {getattr(args, key)}")
    settings = ["auto", "torch"] + [s.strip() for s in args.also.split(",") if s.strip()]
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    alone = _measure(settings, args.steps, args.seed, args.repeats, 0)
    busy = _measure(settings, args.steps, args.seed, args.repeats, args.burners)
    rows = alone + busy
    print(f"PINN four-region quick preset, {args.steps} Adam steps, median of {args.repeats}; "
          f"cores: {os.cpu_count()}, load average at start: {load}")
    print(f"{'setting':>8} {'threads':>7} {'alone steps/s':>14} "
          f"{'busy steps/s':>13} {'busy slowdown':>13}")
    for a, b in zip(alone, busy, strict=True):
        print(f"{a['threads_setting']:>8} {a['threads']:>7} {a['steps_per_s']:>14.1f} "
              f"{b['steps_per_s']:>13.1f} {a['steps_per_s'] / b['steps_per_s']:>12.1f}x")
    from swarmocp._io import atomic_write_text

    out = args.out or HERE / "results" / f"threads_{datetime.now(UTC):%Y-%m-%d}.json"
    result = {"benchmark": "threads", "case": "four-region", "preset": "quick",
              "steps": args.steps, "repeats": args.repeats, "burners": args.burners,
              "cpu_count": os.cpu_count(), "loadavg_at_start": load, "rows": rows,
              "meta": run_metadata(seed=args.seed, config={k: (str(v) if isinstance(v, Path)
                                                               else v)
                                                           for k, v in vars(args).items()})}
    atomic_write_text(out, json.dumps(result, indent=2) + "\n")
    print(f"written to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
