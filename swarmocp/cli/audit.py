"""``swarmocp audit``: re-check a dataset's certified equilibria with the independent audit."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from .common import CLIError, print_json

#: Version of the ``--json`` object's layout.
JSON_SCHEMA = 1


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("audit", help="re-check certified equilibria by an independent audit",
                       description="Re-check the first K certified samples of a ground-truth "
                       "dataset: each player's best unilateral deviation is searched by IPOPT "
                       "multiple shooting from many starts (no code shared with the "
                       "certificate's search) and judged by exact re-simulation. Prints per "
                       "sample the largest deviation gain found beside the stored Nash gap, "
                       "then a summary. Mixed samples are skipped (the file stores no "
                       "supports). Exit code 0 when no sample is beaten, 1 otherwise.")
    p.add_argument("dataset", metavar="DATASET", help="a ground-truth HDF5 file")
    p.add_argument("-n", type=int, default=10, metavar="K",
                   help="audit the first K certified samples (default 10)")
    p.add_argument("--starts", type=int, default=8, help="random IPOPT starts (default 8)")
    p.add_argument("--intervals", type=int, default=50,
                   help="control intervals of the multiple shooting (default 50)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random starts (default 0)")
    p.add_argument("--tol", type=float, default=1e-5,
                   help="a sample is beaten when a deviation gains more than its stored Nash "
                   "gap plus TOL (default 1e-5)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _options(args: argparse.Namespace) -> Any:
    from ..audit import AuditOptions

    if args.n < 1:
        raise CLIError(f"-n must be a positive integer; got {args.n}")
    if not (args.tol >= 0 and np.isfinite(args.tol)):
        raise CLIError(f"--tol must be a non-negative number; got {args.tol}")
    try:
        return AuditOptions(n_intervals=args.intervals, starts=args.starts, seed=args.seed)
    except ValueError as exc:
        flag = {"n_intervals": "--intervals", "starts": "--starts", "seed": "--seed"}
        msg = str(exc)
        for k, v in flag.items():
            msg = msg.replace(f"`{k}`", v)
        raise CLIError(msg) from None


def run(args: argparse.Namespace) -> int:
    from ..audit import audit_equilibrium
    from ..dataset import load_dataset

    opts = _options(args)
    path = Path(args.dataset)
    if not path.is_file():
        raise CLIError(f"dataset file {args.dataset!r} does not exist")
    ds = load_dataset(path)
    game = ds.game
    certified = np.flatnonzero(ds.done & ds.certified)[:args.n]
    t0 = time.perf_counter()
    samples: list[dict[str, Any]] = []
    skipped: list[dict[str, Any]] = []
    if not args.json:
        print(f"{path}: {game.name}, {ds.n} samples, {int((ds.done & ds.certified).sum())} "
              f"certified; auditing {certified.size} (starts {opts.starts}, intervals "
              f"{opts.n_intervals}, seed {opts.seed})")
        print(f"{'sample':>6}  {'J1':>9} {'J2':>9}  {'stored gap':>10}  {'gain 1':>10} "
              f"{'gain 2':>10}  {'max gain':>10}  {'s':>6}")
    for i in certified:
        i = int(i)
        sched = ds.schedule(i)
        if ds.equilibrium[i] != "pure" or sched is None:
            skipped.append({"index": i, "reason": f"{ds.equilibrium[i]} equilibrium (supports "
                                                  "not stored)"})
            if not args.json:
                print(f"{i:>6}  skipped: {skipped[-1]['reason']}")
            continue
        a = audit_equilibrium(game, ds.x1_0[i], ds.x2_0[i], sched, options=opts)
        gap = float(ds.nash_gap[i])
        beaten = bool(a.max_gain > gap + args.tol)
        samples.append({
            "index": i, "stored_payoffs": ds.payoffs[i], "stored_nash_gap": gap,
            "payoffs": a.payoffs, "best_deviations": a.best_deviations, "gains": a.gains,
            "max_gain": a.max_gain, "excess": a.max_gain - gap, "beaten": beaten,
            "audit_success": a.success, "audit_status": a.status.name.lower(),
            "ipopt_statuses": [list(r.ipopt_statuses) for r in a.responses],
            "best_starts": [r.best_start for r in a.responses], "wall_time_s": a.wall_time})
        if not args.json:
            print(f"{i:>6}  {a.payoffs[0]:>9.6f} {a.payoffs[1]:>9.6f}  {gap:>10.2e}  "
                  f"{a.gains[0]:>10.2e} {a.gains[1]:>10.2e}  {a.max_gain:>10.2e}  "
                  f"{a.wall_time:>6.1f}{'  BEATEN' if beaten else ''}"
                  f"{'' if a.success else '  (' + a.status.name.lower() + ')'}")
    gains = [s["max_gain"] for s in samples]
    excess = [s["excess"] for s in samples]
    summary = {
        "audited": len(samples), "skipped": len(skipped),
        "max_gain": max(gains) if gains else float("nan"),
        "max_excess": max(excess) if excess else float("nan"),
        "n_beaten": sum(s["beaten"] for s in samples),
        "n_gain_above_tol": sum(g > args.tol for g in gains), "tol": args.tol,
        "audit_failures": sum(not s["audit_success"] for s in samples),
        "wall_time_s": time.perf_counter() - t0,
    }
    if args.json:
        from .._version import __version__

        print_json({"version": JSON_SCHEMA, "swarmocp_version": __version__,
                    "dataset": str(path),
                    "game": game.name,
                    "options": {"starts": opts.starts, "intervals": opts.n_intervals,
                                "seed": opts.seed, "refine": opts.refine},
                    "samples": samples, "skipped": skipped, "summary": summary})
    else:
        print(f"audited {summary['audited']} (skipped {summary['skipped']}): max gain "
              f"{summary['max_gain']:.3e}, max excess over the stored gap "
              f"{summary['max_excess']:.3e}; {summary['n_beaten']} beaten by more than "
              f"{args.tol:g}; {summary['wall_time_s']:.1f} s")
    return 1 if summary["n_beaten"] else 0
