"""``swarmocp solve``: a certified open-loop Nash equilibrium from one initial state."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from .common import (
    CLIError,
    add_game_options,
    check_output_file,
    game_from_args,
    nonneg_int,
    parse_density,
    positive_float,
    print_json,
)

#: Version of the ``solve --json`` object (docs/outputs.md).
SOLVE_JSON_VERSION = 1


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
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed of --random (default 0)")
    p.add_argument("--method", choices=("shooting", "casadi", "solve_bvp"), default="shooting",
                   help="PMP candidates: exact-sweep shooting (default), CasADi multiple "
                   "shooting of the smoothed BVP (then made exact), or the paper's solve_bvp; "
                   "all are certified the same way")
    p.add_argument("--tol", type=positive_float, default=1e-5,
                   help="Nash-gap tolerance (default 1e-5)")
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


def _switches(times: np.ndarray, u: np.ndarray) -> list[np.ndarray]:
    """Per edge: the interior times where the piecewise-constant control ``u`` (K x E) changes."""
    u = np.asarray(u, float)
    if u.shape[0] < 2:
        return [np.zeros(0) for _ in range(u.shape[1])]
    change = np.abs(np.diff(u, axis=0)) > 0
    return [np.asarray(times[1:-1])[change[:, e]] for e in range(u.shape[1])]


def _mixed_support(result: Any) -> list[dict[str, Any]]:
    """Each player's mixed strategy: its support (pure strategies) and their probabilities."""
    if result.equilibrium != "mixed" or result.schedule is None:
        return []
    times = np.asarray(result.schedule.times, float)
    out = []
    for strategies, probs in ((result.strategies1, result.probabilities1),
                              (result.strategies2, result.probabilities2)):
        probs = np.asarray(probs if probs is not None else [], float)
        out.append({"probabilities": probs.tolist(), "strategies": [
            {"probability": float(p), "u_start": np.asarray(u, float)[0].tolist(),
             "switching_times": [t.tolist() for t in _switches(times, u)]}
            for u, p in zip(strategies, probs, strict=False)]})
    return out


def result_to_json(result: Any, *, game: Any = None, x1: Any = None, x2: Any = None,
                   inputs: dict[str, Any] | None = None) -> dict[str, Any]:
    """The JSON object printed by ``swarmocp solve --json`` (docs/outputs.md)."""
    from .._version import __version__

    sched = result.schedule
    out: dict[str, Any] = {
        "version": SOLVE_JSON_VERSION,
        "swarmocp_version": __version__,
    }
    if game is not None:
        out["game"] = {"name": game.name, "alpha": game.alpha, "horizon": game.horizon,
                       "n_vertices": game.n_vertices, "n_edges": game.n_edges,
                       "toml": game.to_toml()}
    if x1 is not None:
        out["x1_0"] = np.asarray(x1, float)
        out["x2_0"] = np.asarray(x2, float)
    if inputs is not None:
        out["inputs"] = inputs
    out.update({
        "success": bool(result.success),
        "status": result.status.name.lower(),
        "status_code": int(result.status),
        "message": result.message,
        "equilibrium": result.equilibrium,
        "certificate": str(getattr(result, "certificate", "searched")),
        "payoffs": result.payoffs,
        "nash_gap": result.nash_gap,
        "nash_gap_bound": float(getattr(result, "nash_gap_bound", float("nan"))),
        "wall_time_s": result.wall_time,
        "t": sched.times if sched is not None else None,
        "u1": sched.u1 if sched is not None else None,
        "u2": sched.u2 if sched is not None else None,
        "switching_times": [[s for s in player] for player in result.switching_times],
        "alternatives": [{"payoffs": a.payoffs, "nash_gap": a.nash_gap,
                          "equilibrium": a.equilibrium} for a in result.alternatives],
    })
    if result.equilibrium == "mixed":
        out.update({"strategies1": result.strategies1, "strategies2": result.strategies2,
                    "probabilities1": result.probabilities1,
                    "probabilities2": result.probabilities2,
                    "support": _mixed_support(result)})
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
    title = (f"{game.name} (alpha = {game.alpha:g}, T = {game.horizon:g}): J = "
             f"({result.payoffs[0]:.4f}, {result.payoffs[1]:.4f}), "
             f"{result.status.name.lower()}")
    if result.equilibrium == "mixed":
        sup = _mixed_support(result)
        probs = "; ".join(f"swarm {i + 1} p = "
                          + ", ".join(f"{p:.3f}" for p in s["probabilities"])
                          for i, s in enumerate(sup))
        title += (f"\nmixed equilibrium: curves show the most probable pure pair only; "
                  f"support {probs}")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fmt_state(x: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.6g}" for v in x) + ")"


def run(args: argparse.Namespace) -> int:
    from .._io import atomic_path

    game = game_from_args(args)
    plot = check_output_file(args.plot, "--plot")
    if plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.backend_bases import FigureCanvasBase

        kinds = FigureCanvasBase.get_supported_filetypes()
        if plot.suffix.lstrip(".").lower() not in kinds:
            raise CLIError(f"--plot must end in one of {', '.join('.' + k for k in kinds)}; "
                           f"got {args.plot!r}")
    x1, x2 = _initial_state(args, game.n_vertices)
    for name, x in (("--x1", x1), ("--x2", x2)):
        try:
            game.validate_state(x, name)
        except ValueError as exc:
            raise CLIError(str(exc)) from None

    from ..groundtruth import solve_open_loop

    result = solve_open_loop(game, x1, x2, method=args.method, tol=args.tol,
                             certify=not args.no_certify)
    if plot is not None and result.x1 is not None:
        with atomic_path(plot, suffix=plot.suffix) as tmp:
            _plot(result, game, str(tmp))
    inputs = {"method": args.method, "tol": args.tol, "certify": not args.no_certify,
              "random": bool(args.random), "seed": args.seed if args.random else None}
    if args.json:
        print_json(result_to_json(result, game=game, x1=x1, x2=x2, inputs=inputs))
        return 0 if result.success else 1
    g = game.graph
    origin = f" (--random, seed {args.seed})" if args.random else ""
    print(f"game {game.name!r}: {g.n_vertices} regions, {g.n_edges} edges, alpha = "
          f"{game.alpha:g}, horizon T = {game.horizon:g}; method {args.method}, tol "
          f"{args.tol:g}")
    print(f"initial state{origin}: x1 = {_fmt_state(x1)}, x2 = {_fmt_state(x2)}")
    print(f"{result.status.name.lower()}: {result.message}")
    bound = float(getattr(result, "nash_gap_bound", float("nan")))
    cert = str(getattr(result, "certificate", "searched"))
    print(f"payoffs J1 = {result.payoffs[0]:.8f}, J2 = {result.payoffs[1]:.8f}; Nash gap "
          f"{result.nash_gap:.2e} (found by search), proved bound "
          f"{'none' if not np.isfinite(bound) else f'{bound:.2e}'}; certificate {cert}; "
          f"{result.wall_time:.3f} s")
    if result.equilibrium == "mixed":
        times = np.asarray(result.schedule.times, float)
        for i, sup in enumerate(_mixed_support(result)):
            k = len(sup["strategies"])
            print(f"  swarm {i + 1} mixes {k} pure strategies:")
            strategies = (result.strategies1, result.strategies2)[i]
            for j, (u, st) in enumerate(zip(strategies, sup["strategies"], strict=False)):
                print(f"    strategy {j + 1}, probability {st['probability']:.4f}:")
                for e, ts in enumerate(_switches(times, u)):
                    print(f"      edge {g.edge_label(e)}: u starts at "
                          f"{np.asarray(u)[0, e]:g}, switches at "
                          f"{', '.join(f'{t:.6f}' for t in ts) or 'never'}")
    else:
        for i, sw in enumerate(result.switching_times):
            for e, ts in enumerate(sw):
                if sched := result.schedule:
                    u = (sched.u1, sched.u2)[i][:, e]
                    print(f"  swarm {i + 1} edge {g.edge_label(e)}: u starts at {u[0]:g}, "
                          f"switches at {', '.join(f'{t:.6f}' for t in ts) or 'never'}")
    for a in result.alternatives:
        print(f"  other certified equilibrium (not selected): J = ({a.payoffs[0]:.6f}, "
              f"{a.payoffs[1]:.6f})")
    if plot is not None and result.x1 is not None:
        print(f"plot: {args.plot}")
    return 0 if result.success else 1
