"""``swarmocp solve``: a certified open-loop Nash equilibrium from one initial state."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from .common import CLIError, add_game_options, game_from_args, parse_density, print_json


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("solve", help="certified open-loop Nash equilibrium from one state",
                       description="Solve the open-loop Nash PMP from (x1, x2), certify the "
                       "result by best responses (Nash gap), and print payoffs, status, Nash "
                       "gap and switching times. Regions and edges are numbered from 1. Exit "
                       "code 0: certified; 1: the solver failed (status and message say why).")
    add_game_options(p)
    p.add_argument("--x1", metavar="A,B,...", help="swarm 1's initial density (sums to 1)")
    p.add_argument("--x2", metavar="A,B,...", help="swarm 2's initial density (sums to 1)")
    p.add_argument("--random", action="store_true",
                   help="a Dirichlet(1) random initial state (see --seed)")
    p.add_argument("--seed", type=int, default=0, help="seed of --random (default 0)")
    p.add_argument("--method", choices=("shooting", "casadi", "solve_bvp"), default="shooting",
                   help="PMP candidates: exact-sweep shooting (default), CasADi multiple "
                   "shooting of the smoothed BVP (then made exact), or the paper's solve_bvp; "
                   "all are certified the same way")
    p.add_argument("--tol", type=float, default=1e-5, help="Nash-gap tolerance (default 1e-5)")
    p.add_argument("--no-certify", action="store_true",
                   help="skip best-response iteration (report the PMP candidate's gap)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="plot both swarms' densities over time")
    p.set_defaults(func=run)


def _initial_state(args: argparse.Namespace, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    if args.random:
        if args.x1 is not None or args.x2 is not None:
            raise CLIError("give either --x1/--x2 or --random, not both")
        from ..states import sample_states
        x1, x2 = sample_states(n_vertices, 1, seed=args.seed)
        return x1[0], x2[0]
    if args.x1 is None or args.x2 is None:
        raise CLIError("give --x1 A,B,... and --x2 A,B,... (or --random)")
    return parse_density(args.x1, "--x1"), parse_density(args.x2, "--x2")


def result_to_json(result: Any) -> dict[str, Any]:
    """The JSON object printed by ``swarmocp solve --json``."""
    sched = result.schedule
    out: dict[str, Any] = {
        "success": bool(result.success),
        "status": result.status.name.lower(),
        "status_code": int(result.status),
        "message": result.message,
        "equilibrium": result.equilibrium,
        "payoffs": result.payoffs,
        "nash_gap": result.nash_gap,
        "wall_time_s": result.wall_time,
        "t": sched.times if sched is not None else None,
        "u1": sched.u1 if sched is not None else None,
        "u2": sched.u2 if sched is not None else None,
        "switching_times": [[s for s in player] for player in result.switching_times],
        "alternatives": [{"payoffs": a.payoffs, "nash_gap": a.nash_gap,
                          "equilibrium": a.equilibrium} for a in result.alternatives],
    }
    if result.equilibrium == "mixed":
        out.update({"strategies1": result.strategies1, "strategies2": result.strategies2,
                    "probabilities1": result.probabilities1,
                    "probabilities2": result.probabilities2})
    d = result.diagnostics
    out["diagnostics"] = {k: d[k] for k in ("method", "selected", "selection_rule",
                                            "pmp_converged", "n_equilibria",
                                            "resimulation_error") if k in d}
    return out


def _plot(result: Any, game: Any, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for ax, x, name in ((axes[0], result.x1, "swarm 1"), (axes[1], result.x2, "swarm 2")):
        for v in range(game.n_vertices):
            ax.plot(result.times, x[:, v], label=f"region {v + 1}")
        ax.set_title(name)
        ax.set_xlabel("t")
    axes[0].set_ylabel("density")
    axes[1].legend(fontsize=7, ncol=2 if game.n_vertices > 5 else 1)
    fig.suptitle(f"{game.name}: J = ({result.payoffs[0]:.4f}, {result.payoffs[1]:.4f}), "
                 f"{result.status.name.lower()}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    from ..groundtruth import solve_open_loop

    game = game_from_args(args)
    x1, x2 = _initial_state(args, game.n_vertices)
    result = solve_open_loop(game, x1, x2, method=args.method, tol=args.tol,
                             certify=not args.no_certify)
    if args.plot and result.x1 is not None:
        _plot(result, game, args.plot)
    if args.json:
        print_json(result_to_json(result))
    else:
        g = game.graph
        print(f"{result.status.name.lower()}: {result.message}")
        print(f"payoffs J1 = {result.payoffs[0]:.8f}, J2 = {result.payoffs[1]:.8f}; Nash gap "
              f"{result.nash_gap:.2e}; {result.wall_time:.3f} s")
        for i, sw in enumerate(result.switching_times):
            for e, ts in enumerate(sw):
                if sched := result.schedule:
                    u = (sched.u1, sched.u2)[i][:, e]
                    print(f"  swarm {i + 1} edge {g.edge_label(e)}: u starts at {u[0]:g}, "
                          f"switches at {', '.join(f'{t:.6f}' for t in ts) or 'never'}")
        for a in result.alternatives:
            print(f"  other certified equilibrium (not selected): J = ({a.payoffs[0]:.6f}, "
                  f"{a.payoffs[1]:.6f})")
        if args.plot:
            print(f"plot: {args.plot}")
    return 0 if result.success else 1
