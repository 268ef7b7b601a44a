"""Where a certified solve's time goes, phase by phase, as the graph grows (issue 21).

For each graph (``--graphs``, the names of ``bench_scaling.py``: ``ringN``,
``gridRxC``, ``lineN``, ``starN``) this solves state 0 once (the new game's
one-off work, not profiled), then ``--states K`` Dirichlet(1) states
(``--seed``) with :func:`swarmocp.solve_open_loop` and its defaults, each with
empty result memos, and splits each solve's wall time into phases by timing
the solver's own internal functions (wrapped for the run, results unchanged):

- ``candidates``: the PMP candidates from the guesses (exact shooting);
- ``cheap BR``: best responses of the cheap rounds (starts and bang-bang
  polishing, no global search, no local optimization);
- ``full BR``: best responses of the full rounds, split into
  ``grid stage`` (the batched fixed-point iteration of every bank basin on the
  uniform step grid), ``exact paths`` (the rest of the costate search: bank
  screening and the exact fixed-point paths of the refined basins),
  ``polish`` (exact bang-bang polishing), ``L-BFGS`` (local optimization on the
  merged grid) and ``other``;
- ``restarts``: random restarts' PMP points and their cheap screens;
- ``double oracle``, ``proof`` (the proved bound, where the solve proves: its
  first computation for each pair, which the result reuses) and ``other``
  (selection, re-simulation, result assembly).

It also counts cheap and full best responses, grid-stage and exact-sweep calls.
The same states are first solved unwrapped, and each graph's line gives both
medians (profiled and unprofiled), so that the timers' cost can be read off
against the noise between solves.

    python benchmarks/profile_solve.py --graphs ring10,ring20,ring30,grid4x4,grid5x5 \\
        --states 3 --out benchmarks/results/profile_solve_NAME.json

Writes JSON (``--out``; with the ``"meta"`` record) and prints a table of the
median seconds per phase and each phase's share of the total.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _meta import run_metadata
from bench_scaling import parse_graph

PHASES = ("candidates", "cheap BR", "full BR: grid stage", "full BR: exact paths",
          "full BR: polish", "full BR: L-BFGS", "full BR: other", "restarts",
          "double oracle", "proof", "other")


class Profiler:
    """Inclusive timers around named module functions; phases are derived from them."""

    def __init__(self) -> None:
        self.t: dict[str, float] = defaultdict(float)
        self.n: dict[str, int] = defaultdict(int)
        self.stack: list[str] = []
        self._undo: list[tuple[Any, str, Any]] = []

    def wrap(self, module: Any, name: str, key: Callable[..., str | None]) -> None:
        f = getattr(module, name)

        def timed(*a: Any, **k: Any) -> Any:
            label = key(*a, **k)
            if label is None:
                return f(*a, **k)
            self.stack.append(label)
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                self.t[label] += time.perf_counter() - t0
                self.n[label] += 1
                self.stack.pop()

        setattr(module, name, timed)
        self._undo.append((module, name, f))

    def inside(self, label: str) -> bool:
        return label in self.stack

    def reset(self) -> None:
        self.t.clear()
        self.n.clear()

    def unwrap(self) -> None:
        for module, name, f in reversed(self._undo):
            setattr(module, name, f)
        self._undo.clear()


def install(prof: Profiler) -> None:
    from swarmocp.groundtruth import _bestresponse as brm
    from swarmocp.groundtruth import _costate as csm
    from swarmocp.groundtruth import _iteration as itm
    from swarmocp.groundtruth import _solve as svm

    def br_kind(game: Any, player: int, x0: Any, Y: Any, w: Any, starts: Any, opts: Any) -> str:
        return "full BR" if opts.max_iter > 0 else "cheap BR"

    prof.wrap(itm, "_best_response", br_kind)
    prof.wrap(svm, "_candidates", lambda *a, **k: "candidates")
    # restarts: their candidates and screens (called from _certify, outside _candidates)
    prof.wrap(svm, "_candidate", lambda *a, **k: None if prof.inside("candidates")
              else "restarts")
    prof.wrap(svm, "nash_gap", lambda *a, **k: "restart screens")
    prof.wrap(svm, "double_oracle", lambda *a, **k: "double oracle")
    prof.wrap(svm, "_prove", lambda *a, **k: "proof")  # the proved bound (M <= 4, alpha <= 1)
    inner = lambda label: (lambda *a, **k: label if prof.inside("full BR") else None)  # noqa: E731
    prof.wrap(brm, "costate_search", inner("costate search"))
    prof.wrap(csm, "_grid_stage", inner("grid stage"))
    prof.wrap(brm, "_polish", inner("polish"))
    prof.wrap(brm, "minimize", inner("L-BFGS"))
    prof.wrap(brm, "extremal_control", lambda *a, **k: "exact sweeps")


def phases(t: dict[str, float], total: float) -> dict[str, float]:
    full = t.get("full BR", 0.0)
    cs, grid = t.get("costate search", 0.0), t.get("grid stage", 0.0)
    out = {"candidates": t.get("candidates", 0.0), "cheap BR": t.get("cheap BR", 0.0),
           "full BR: grid stage": grid, "full BR: exact paths": cs - grid,
           "full BR: polish": t.get("polish", 0.0), "full BR: L-BFGS": t.get("L-BFGS", 0.0)}
    out["full BR: other"] = full - cs - out["full BR: polish"] - out["full BR: L-BFGS"]
    out["restarts"] = t.get("restarts", 0.0) + t.get("restart screens", 0.0)
    out["double oracle"] = t.get("double oracle", 0.0)
    out["proof"] = t.get("proof", 0.0)
    out["other"] = total - sum(out.values())
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--graphs", default="ring10,ring20,ring30,grid4x4,grid5x5")
    p.add_argument("--states", type=int, default=3)
    p.add_argument("--seed", type=int, default=2026)
    p.add_argument("--alpha", type=float, default=1.0)
    p.add_argument("--out", help="result JSON")
    args = p.parse_args(argv)
    names = [s.strip() for s in args.graphs.split(",") if s.strip()]
    graphs = [(n, *parse_graph(n)) for n in names]  # bad names fail here, before any solve
    if args.states < 1:
        p.error(f"--states must be >= 1; got {args.states}")

    import swarmocp as so
    from swarmocp.groundtruth._bestresponse import clear_memo

    so.solve_open_loop(so.get_case("two-region"), np.array([0.5, 0.5]), np.array([0.3, 0.7]))
    rows = []
    for name, family, graph in graphs:
        game = so.SwarmGame(graph=graph, alpha=args.alpha, horizon=2.5, name=name)
        X1, X2 = so.sample_states(graph.n_vertices, args.states, seed=args.seed)
        so.solve_open_loop(game, X1[0], X2[0])  # the first call: one-off work, not profiled
        plain = []
        for i in range(args.states):
            clear_memo()
            t0 = time.perf_counter()
            so.solve_open_loop(game, X1[i], X2[i])
            plain.append(time.perf_counter() - t0)
        prof = Profiler()
        install(prof)
        solves = []
        try:
            for i in range(args.states):
                clear_memo()
                prof.reset()
                t0 = time.perf_counter()
                r = so.solve_open_loop(game, X1[i], X2[i])
                total = time.perf_counter() - t0
                solves.append({"index": i, "total_s": total, "status": r.status.name,
                               "certificate": r.certificate, "phases_s": phases(prof.t, total),
                               "calls": dict(prof.n), "inclusive_s": dict(prof.t)})
        finally:
            prof.unwrap()
        med = {ph: float(np.median([s["phases_s"][ph] for s in solves])) for ph in PHASES}
        calls = {k: float(np.median([s["calls"].get(k, 0) for s in solves]))
                 for k in ("cheap BR", "full BR", "grid stage", "exact sweeps", "L-BFGS")}
        row = {"name": name, "family": family, "M": graph.n_vertices, "E": graph.n_edges,
               "median_total_s": float(np.median([s["total_s"] for s in solves])),
               "median_unprofiled_s": float(np.median(plain)), "median_phases_s": med,
               "median_calls": calls, "solves": solves}
        rows.append(row)
        tot = row["median_total_s"]
        print(f"\n{name} (M = {graph.n_vertices}, E = {graph.n_edges}): median {tot:.2f} s "
              f"profiled, {row['median_unprofiled_s']:.2f} s unprofiled ({args.states} states)")
        for ph in PHASES:
            print(f"  {ph:24s} {med[ph]:8.3f} s  {100 * med[ph] / tot:5.1f} %")
        print("  calls (median): " + ", ".join(f"{k} {v:g}" for k, v in calls.items()))
        if args.out:
            Path(args.out).write_text(json.dumps(
                {"rows": rows, "meta": run_metadata(seed=args.seed, config=vars(args))},
                indent=2, default=str) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
