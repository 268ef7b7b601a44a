"""``swarmocp dataset``: generate (or resume) a certified ground-truth dataset."""

from __future__ import annotations

import argparse
import json
import sys

from ..states import SAMPLERS
from .common import CLIError, add_game_options, game_from_args, print_json


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "dataset", help="generate a certified open-loop Nash ground-truth dataset (HDF5)",
        description="Solve N initial states for certified open-loop Nash equilibria and write "
        "them, with trajectories on a common time grid, to one HDF5 file (docs/dataset.md). "
        "Parallel on local processes or a Dask cluster; interrupt at any time and rerun the "
        "same command to resume.")
    add_game_options(p)
    p.add_argument("-n", type=int, required=True, help="number of initial states")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial states (default 0)")
    p.add_argument("--out", required=True, metavar="PATH",
                   help="output HDF5 file, used exactly as given")
    p.add_argument("--sampler", choices=SAMPLERS, default="dirichlet",
                   help="initial-state sampler (default dirichlet = uniform on the simplex)")
    p.add_argument("--workers", type=int, help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask distributed scheduler, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--grid-intervals", type=int, default=100,
                   help="intervals of the stored common time grid (default 100)")
    p.add_argument("--options", metavar="JSON", default="{}",
                   help="solver options for solve_open_loop as a JSON object")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing dataset made with other parameters")
    p.add_argument("--checkpoint-s", type=float, default=30.0,
                   help="seconds between atomic rewrites of the file (default 30)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..dataset import generate_dataset

    game = game_from_args(args)
    try:
        options = json.loads(args.options)
    except json.JSONDecodeError as exc:
        raise CLIError(f"--options must be a JSON object; got {args.options!r} ({exc})") from None
    if not isinstance(options, dict):
        raise CLIError(f"--options must be a JSON object; got {args.options!r}")
    try:
        summary = generate_dataset(
            game, args.out, n=args.n, seed=args.seed, sampler=args.sampler,
            workers=args.workers, scheduler=args.scheduler, overwrite=args.overwrite,
            options=options, grid_intervals=args.grid_intervals, checkpoint_s=args.checkpoint_s,
            progress=None if not args.no_progress else False)
    except KeyboardInterrupt:
        print(f"swarmocp: interrupted; {args.out} holds every finished sample; rerun the same "
              "command to resume", file=sys.stderr)
        return 130
    if args.json:
        print_json(summary)
        return 0
    fails = ", ".join(f"{k}: {v}" for k, v in summary["failed_by_status"].items()) or "none"
    print(f"{summary['out']}: {summary['n']} samples, {summary['certified']} certified, "
          f"{summary['succeeded']} succeeded; failures: {fails}; "
          f"{summary['samples_with_alternatives']} with more than one certified pure equilibrium")
    print(f"mean payoffs (certified): {summary['mean_payoffs'][0]:.4f}, "
          f"{summary['mean_payoffs'][1]:.4f}; median solve {summary['median_solve_s']:.4f} s; "
          f"wall {summary['wall_s']:.1f} s ({summary['samples_per_s']:.1f} samples/s)")
    return 0
