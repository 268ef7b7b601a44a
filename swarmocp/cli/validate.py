"""``swarmocp validate``: compare methods with certified ground truth and write a report."""

from __future__ import annotations

import argparse
import sys

from .common import print_json


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "validate", help="validation report: methods vs certified ground truth",
        description="Play every given method from the dataset's certified initial states with "
        "the same simulator, compare with the certified open-loop equilibria, and write "
        "DIR/report.html, report.md, metrics.json, per_state.csv and PNG figures.")
    p.add_argument("--data", required=True, metavar="DATASET", help="ground-truth dataset (HDF5)")
    p.add_argument("--pinn", metavar="MODEL", help="a trained PINN model file")
    p.add_argument("--nashq", metavar="MODEL", help="a trained Nash-DQN model directory")
    p.add_argument("--open-loop", action="store_true",
                   help="also replay the certified open-loop equilibria through the simulator")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--dt", type=float, default=0.005, help="simulator step (default 0.005)")
    p.add_argument("--n-states", type=int, help="use the first N certified states (default all)")
    p.add_argument("--n-gap", type=int, help="Nash gaps on the first N of them (default all)")
    p.add_argument("--n-guided", type=int, default=20,
                   help="trajectories in the policy-guided BVP study (default 20)")
    p.add_argument("--json", action="store_true", help="print metrics.json to stdout")
    p.set_defaults(func=run)


def load_methods(pinn: str | None, nashq: str | None) -> dict:
    """Name -> policy for the given model files (torch imported only when needed)."""
    methods = {}
    if pinn:
        from pinn import load_model

        methods["PINN"] = load_model(pinn)
    if nashq:
        from nashq import load_policy

        methods["Nash-DQN"] = load_policy(nashq)
    return methods


def run(args: argparse.Namespace) -> int:
    from ..dataset import load_dataset
    from ..report import validate

    ds = load_dataset(args.data)
    methods = load_methods(args.pinn, args.nashq)
    for name, m in methods.items():
        g = getattr(m, "game", None)
        if g is not None and (g.graph != ds.game.graph or g.horizon != ds.game.horizon):
            raise ValueError(f"the {name} model was trained for game {g.name!r}, which differs "
                             f"from the dataset's {ds.game.name!r}")
    metrics = validate(ds, methods, args.out, dt=args.dt, n_states=args.n_states,
                       n_gap=args.n_gap, n_guided=args.n_guided, open_loop_replay=args.open_loop)
    if args.json:
        print_json(metrics)
    else:
        print(f"wrote {args.out}/report.html, report.md, metrics.json, per_state.csv",
              file=sys.stdout)
    return 0
