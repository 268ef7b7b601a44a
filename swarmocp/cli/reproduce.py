"""``swarmocp reproduce``: rerun the paper's case studies and write the reports."""

from __future__ import annotations

import argparse
import sys

from .common import check_output_dir, interrupt_code, positive_int, print_json


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "reproduce", help="the whole study: ground truth, PINN, Nash-DQN, reports, index",
        description="Ground truth, PINN and Nash-DQN for two-, four- and ten-region, the "
        "alpha = 20 variant and four-region at alpha = 0.5, a validation report per case and "
        "an index page comparing every number with the paper's. A rerun reuses finished "
        "artifacts.")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quick", dest="mode", action="store_const", const="quick",
                   help="reduced budgets and the quick PINN preset (default; about 8 minutes "
                   "on a quiet 2-core CPU plus the exploitability studies)")
    g.add_argument("--recipe", dest="mode", action="store_const", const="recipe",
                   help="every reported PINN by the default recipe (its own cached certified "
                   "pool, best of two seeds, held-out accuracy in the index); hours on 2 cores")
    g.add_argument("--paper", dest="mode", action="store_const", const="paper",
                   help="the paper's sizes and the paper's PINN schedules, labelled as such (hours "
                   "on a CPU)")
    p.set_defaults(mode="quick")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--workers", type=positive_int,
                   help="dataset worker processes (default: all cores)")
    p.add_argument("--cache-dir", metavar="DIR",
                   help="ground-truth cache of the PINN recipe (default: OUT/cache; give "
                   "~/.cache/swarmocp to share pools with train-pinn)")
    p.add_argument("--only", nargs="+", metavar="KEY",
                   help="only these studies (two-region, four-region, four-region-alpha0.5, "
                   "ten-region)")
    p.add_argument("--json", action="store_true", help="print index.json to stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..reproduce import reproduce

    check_output_dir(args.out, "--out")
    try:
        index = reproduce(args.out, mode=args.mode, workers=args.workers, only=args.only,
                          cache_dir=args.cache_dir)
    except KeyboardInterrupt as exc:
        print(f"swarmocp: interrupted; finished artifacts in {args.out} are reused by a rerun",
              file=sys.stderr)
        return interrupt_code(exc)
    if args.json:
        print_json(index)
    else:
        print(f"wrote {args.out}/index.html ({index['wall_s']:.0f} s)")
    return 0
