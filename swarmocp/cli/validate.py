"""``swarmocp validate``: compare methods with certified ground truth and write a report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .common import (
    CLIError,
    check_output_dir,
    nonneg_int,
    positive_float,
    positive_int,
    print_json,
)


def _threads_type():
    try:  # the train-pinn owner's parser: "auto" or a positive integer
        from .train_pinn import parse_threads
    except ImportError:  # pragma: no cover - kept working if it moves
        return positive_int
    return parse_threads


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
    p.add_argument("--dt", type=positive_float, default=0.005,
                   help="simulator step (default 0.005)")
    p.add_argument("--n-states", type=positive_int,
                   help="use the first N certified states (default all)")
    p.add_argument("--n-gap", type=nonneg_int,
                   help="Nash gaps on the first N of them (default all)")
    p.add_argument("--n-guided", type=nonneg_int, default=20,
                   help="trajectories in the policy-guided BVP study (default 20)")
    p.add_argument("--exploitability", type=nonneg_int, default=0, metavar="N",
                   help="exploitability of each feedback method (best response to the "
                   "opponent's feedback law, the opponent reacting) on the first N certified "
                   "states (default 0: not computed; a best-response search per state and "
                   "player)")
    p.add_argument("--workers", type=positive_int, default=1, metavar="N",
                   help="worker processes of the --exploitability searches (default 1; the "
                   "numbers do not depend on it)")
    p.add_argument("--threads", type=_threads_type(), metavar="N|auto",
                   help="torch intra-op threads for the PINN / Nash-DQN models (default auto: "
                   "1 on machines with at most 4 cores)")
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


def _check_inputs(args: argparse.Namespace) -> None:
    """Every path checked before anything is loaded or computed."""
    check_output_dir(args.out, "--out")
    if not (args.pinn or args.nashq or args.open_loop):
        raise CLIError("give at least one method to validate: --pinn MODEL, --nashq MODEL or "
                       "--open-loop")
    if not Path(args.data).is_file():
        raise CLIError(f"--data {args.data!r}: no such file")
    if args.pinn is not None and not Path(args.pinn).is_file():
        raise CLIError(f"--pinn {args.pinn!r}: no such model file")
    if args.nashq is not None and not Path(args.nashq).exists():
        raise CLIError(f"--nashq {args.nashq!r}: no such model")


def run(args: argparse.Namespace) -> int:
    from ..dataset import load_dataset
    from ..report import validate
    from .common import cleanup_new_dir

    _check_inputs(args)
    if args.pinn or args.nashq or args.threads is not None:
        from .common import require_torch

        require_torch("validate --pinn/--nashq/--threads", "pinn")
        from .._torch import apply_threads

        apply_threads(args.threads)
    ds = load_dataset(args.data)
    from ..report.validate import states_used

    n_used = states_used(ds, args.n_states)
    if args.exploitability > n_used:
        raise CLIError(f"--exploitability must be at most the number of certified states used "
                       f"({n_used}); got {args.exploitability}")
    missing = int(ds.n - ds.done.sum())
    if missing:
        print(f"swarmocp: warning: {args.data} is incomplete: {missing} of {ds.n} samples were "
              "never solved (rerun its `swarmocp dataset` command to finish it); validating "
              "against the solved ones", file=sys.stderr)
    methods = load_methods(args.pinn, args.nashq)
    for name, m in methods.items():
        g = getattr(m, "game", None)
        if g is not None and (g.graph != ds.game.graph or g.horizon != ds.game.horizon):
            raise ValueError(f"the {name} model was trained for game {g.name!r}, which differs "
                             f"from the dataset's {ds.game.name!r}")
    with cleanup_new_dir(args.out):
        metrics = validate(ds, methods, args.out, dt=args.dt, n_states=args.n_states,
                           n_gap=args.n_gap, n_guided=args.n_guided,
                           open_loop_replay=args.open_loop,
                           n_exploitability=args.exploitability, workers=args.workers)
    if args.json:
        print_json(metrics)
    else:
        print(headline(metrics, args.out))
    return 0


def headline(metrics: dict, out: str) -> str:
    """The report's headline numbers for the terminal."""
    gt = metrics["ground_truth"]

    def f(v, spec=".4f"):
        return "n/a" if v is None else format(v, spec)

    certs = ", ".join(f"{k} {v}" for k, v in sorted(gt.get("certificates", {}).items()))
    lines = [f"{metrics['case']}: {gt['states_used']} certified states used ({certs}); ground "
             f"truth mean payoffs {f(gt['mean_payoffs'][0])}, {f(gt['mean_payoffs'][1])}"]
    if gt.get("not_solved"):
        lines.append(f"warning: dataset incomplete, {gt['not_solved']} of {gt['n']} samples "
                     "never solved")
    for name, m in metrics["methods"].items():
        gap = m["payoff_gap"]
        lines.append(f"  {name}: mean V̂ - V = {f(gap[0])}, {f(gap[1])}; Nash gap mean "
                     f"{f(m['nash_gap_mean'], '.2e')}, max {f(m['nash_gap_max'], '.2e')} "
                     f"(n={m['nash_gap_n']})")
        if m.get("exploitability_n"):
            ex, mx = m["exploitability_mean"], m["exploitability_max"]
            lines.append(f"    exploitability P1 mean {f(ex[0], '.2e')}, max {f(mx[0], '.2e')}; "
                         f"P2 mean {f(ex[1], '.2e')}, max {f(mx[1], '.2e')} "
                         f"(n={m['exploitability_n']}, {m['exploitability_s']:.0f} s)")
    lines.append(f"wrote {out}/report.html, report.md, metrics.json, per_state.csv")
    return "\n".join(lines)
