"""``swarmocp dataset``: generate (or resume) a certified ground-truth dataset."""

from __future__ import annotations

import argparse
import json
import sys

from ..states import SAMPLERS
from .common import (
    CLIError,
    add_game_options,
    check_output_file,
    game_from_args,
    interrupt_code,
    nonneg_float,
    nonneg_int,
    positive_int,
    print_json,
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "dataset", help="generate a certified open-loop Nash ground-truth dataset (HDF5)",
        description="Solve N initial states for certified open-loop Nash equilibria and write "
        "them, with trajectories on a common time grid, to one HDF5 file (docs/dataset.md). "
        "Parallel on local processes or a Dask cluster; interrupt at any time and rerun the "
        "same command to resume.")
    add_game_options(p)
    p.add_argument("-n", type=positive_int, required=True,
                   help="number of initial states (a larger -n on an existing dataset made with "
                   "the same parameters extends it; its first samples stay as they are)")
    p.add_argument("--seed", type=nonneg_int, default=0,
                   help="seed of the initial states (default 0)")
    p.add_argument("--out", required=True, metavar="PATH",
                   help="output HDF5 file, used exactly as given")
    p.add_argument("--sampler", choices=SAMPLERS, default="dirichlet",
                   help="initial-state sampler (default dirichlet = uniform on the simplex)")
    p.add_argument("--workers", type=positive_int,
                   help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask distributed scheduler, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--grid-intervals", type=positive_int, default=100,
                   help="intervals of the stored common time grid (default 100)")
    p.add_argument("--options", metavar="JSON", default="{}",
                   help="solver options for solve_open_loop as a JSON object")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing dataset made with other parameters")
    p.add_argument("--checkpoint-s", type=nonneg_float, default=30.0,
                   help="seconds between atomic rewrites of the file (default 30)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..dataset import generate_dataset
    from ..dataset.generate import check_solver_options

    game = game_from_args(args)
    check_output_file(args.out, "--out")
    try:
        options = json.loads(args.options)
    except json.JSONDecodeError as exc:
        raise CLIError(f"--options must be a JSON object; got {args.options!r} ({exc})") from None
    if not isinstance(options, dict):
        raise CLIError(f"--options must be a JSON object; got {args.options!r}")
    check_solver_options(game, options, "--options")
    try:
        summary = generate_dataset(
            game, args.out, n=args.n, seed=args.seed, sampler=args.sampler,
            workers=args.workers, scheduler=args.scheduler, overwrite=args.overwrite,
            options=options, grid_intervals=args.grid_intervals, checkpoint_s=args.checkpoint_s,
            progress=None if not args.no_progress else False)
    except KeyboardInterrupt as exc:
        print(f"swarmocp: interrupted; {args.out} holds every finished sample; rerun the same "
              "command to resume", file=sys.stderr)
        return interrupt_code(exc)
    if args.json:
        print_json(summary)
        return 0
    print(summary_text(summary))
    return 0


def summary_text(summary: dict) -> str:
    """The terminal summary of a run: what the file holds, then what this run did."""
    s = summary
    fails = ", ".join(f"{k}: {v}" for k, v in s["failed_by_status"].items()) or "none"
    certs = ", ".join(f"{k} {v}" for k, v in sorted(s.get("certificates", {}).items()))
    lines = [f"{s['out']}: {s['done']} of {s['n']} samples solved, {s['certified']} certified"
             + (f" ({certs})" if certs else "")
             + f", {s['succeeded']} succeeded; failures: {fails}; "
             f"{s['samples_with_alternatives']} with more than one certified pure equilibrium"]
    if not s["complete"]:
        lines.append(f"warning: {s['not_solved']} of {s['n']} samples not solved yet; rerun the "
                     "same command to finish")
    mp = s["mean_payoffs"]
    if s["certified"]:
        lines.append(f"mean payoffs (certified): {mp[0]:.4f}, {mp[1]:.4f}; median solve "
                     f"{s['median_solve_s']:.4f} s")
    if s["solved"] == 0:
        lines.append(f"dataset complete: {s['n']} samples (nothing to do)" if s["complete"]
                     else "nothing solved in this run")
    else:
        grown = (f"; extended from {s['extended_from']} samples" if s.get("extended_from")
                 else "")
        lines.append(f"this run: {s['solved']} samples solved, {s['resumed']} already done"
                     f"{grown}; wall {s['wall_s']:.1f} s ({s['samples_per_s']:.2f} samples/s)")
    return "\n".join(lines)
