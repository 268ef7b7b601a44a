"""Certified solve time against the graph's size: rings and bidirected grids (issue 21).

For each graph (``--graphs``, default rings of 4, 10, 20, 30, 40 and 50 regions
and bidirected grids 3x3 ... 6x6), ``--states K`` Dirichlet(1) joint initial
states (:func:`swarmocp.sample_states`, ``--seed``) are solved by
:func:`swarmocp.solve_open_loop` with its defaults (temperature ``--alpha``,
horizon 2.5), all in this one process:

- the **first call** (state 0, solved once before the timed states) pays the
  one-off work of a new game (direction bank, compiled
  functions); it is timed and reported on its own (``first_s``). A two-region
  solve before everything (``warm_up_s``, and in each baseline subprocess) takes
  the process's lazy imports out of it;
- then the ``K`` states are timed one by one, each with empty result memos
  (:func:`swarmocp.groundtruth._bestresponse.clear_memo`, where the revision
  has it), so that state 0 does not reuse the first call's sweeps; the
  **median** of these ``K`` wall times is the number the issue's targets are
  about (``median_s``; ``median_cpu_s`` is the same in CPU seconds).

``--baseline REV`` (default ``037ed66``, the solver before its compiled
kernels) solves the same states, graph by graph right after this code, with the
package at git revision ``REV``: a temporary ``git worktree`` imported through
``PYTHONPATH`` by a subprocess that runs this script's ``--worker`` mode
(graphs are passed as edge lists, so the baseline needs none of today's
constructors; the worktree and the comparison are ``_baseline.py``'s, shared
with ``bench_ground_truth.py``). Each graph's
baseline gets ``--baseline-budget`` seconds (first call included); when they run
out (counted from its first call, after the subprocess's imports) the
subprocess is killed, the states it finished are kept and the graph is marked
``stopped`` with how long the unfinished solve had run (``ratio_lower_bound``:
that over this code's time on the same solve). ``--baseline none`` skips it.

Per graph: ``M``, ``E``, the first call, median/max wall and median CPU time, the
status, equilibrium and certificate-kind counts; the baseline's same numbers, the
ratio of the baseline's median to this code's over the states both finished, and
the largest ``|payoff difference|`` over the states both certified (a different
certified equilibrium of the same state shows up here as a large difference:
``n_payoffs_differ`` counts those above 1e-6). Fitted exponents: the least-squares
slope of ``log median`` against ``log M`` (and ``log E``), per family (ring,
grid) and over all graphs, once over every graph and once over ``M >= 10``.

Writes JSON (with the ``"meta"`` record of ``_meta.py``) to ``--out`` (default
``benchmarks/results/scaling_<UTC date>.json``), a log-log figure to ``--figure``
(default ``docs/figures/scaling.png``; ``--figure none`` skips it) and a table to
stdout.

    python benchmarks/bench_scaling.py                                  # everything
    python benchmarks/bench_scaling.py --graphs ring4,ring10 --states 2 --baseline none \\
        --out /tmp/s.json --figure /tmp/s.png                           # a smoke run
    python benchmarks/bench_scaling.py --graphs ring20 --baseline-budget 120 --out /tmp/s.json
    python benchmarks/bench_scaling.py --replot RESULT.json --figure docs/figures/scaling.png
"""

from __future__ import annotations

import argparse
import json
import math
import re
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Sequence
from contextlib import nullcontext
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import _baseline
import numpy as np
from _baseline import DEFAULT_BASELINE, REPO

DEFAULT_GRAPHS = ("ring4,ring10,ring20,ring30,ring40,ring50,"
                  "grid3x3,grid4x4,grid5x5,grid6x6")
#: Seconds a baseline subprocess may take to import and warm up before its budget starts.
STARTUP_S = 120.0
_SPEC = re.compile(r"^(ring|line|star|oneway-line|oneway-star)(\d+)$|^grid(\d+)x(\d+)$")


# ---------------------------------------------------------------------- graphs
def parse_graph(name: str, option: str = "--graphs") -> tuple[str, Any]:
    """``(family, graph)`` for a name ``ringN``, ``gridRxC``, ``lineN``, ``starN`` (both ways),
    ``oneway-lineN`` or ``oneway-starN``."""
    from swarmocp import Graph

    m = _SPEC.match(name)
    if m is None:
        raise ValueError(f"{option}: unknown graph {name!r}; expected ringN, gridRxC, lineN, "
                         "starN, oneway-lineN or oneway-starN (e.g. ring20, grid5x5)")
    if m.group(3) is not None:
        return "grid", Graph.grid(int(m.group(3)), int(m.group(4)))
    family, n = m.group(1), int(m.group(2))
    if family == "ring":
        return family, Graph.ring(n)
    make = Graph.line if family.endswith("line") else Graph.star
    return family, make(n, bidirected=not family.startswith("oneway"))


def graph_spec(name: str, graph: Any, x1: np.ndarray, x2: np.ndarray, alpha: float,
               horizon: float) -> dict[str, Any]:
    """What a solver run needs, as plain JSON: edge list, bounds, temperature, states."""
    return {"name": name, "n_vertices": graph.n_vertices, "edges": [list(e) for e in graph.edges],
            "u_min": list(graph.u_min), "u_max": list(graph.u_max), "alpha": alpha,
            "horizon": horizon, "x1": x1.tolist(), "x2": x2.tolist()}


# ---------------------------------------------------------------------- solving (both revisions)
def solve_graph(spec: dict[str, Any], emit: Callable[[dict[str, Any]], None],
                progress: bool = False) -> None:
    """Solve ``spec``'s states with the importable ``swarmocp``; ``emit`` one record per event.

    Written against the API both revisions share (``Graph.from_edges``,
    ``SwarmGame``, ``solve_open_loop``): this runs in the baseline's subprocess too.
    Events: ``start`` (before each solve, with the UNIX time) and ``solve``.
    """
    import swarmocp
    from swarmocp import Graph, SwarmGame, solve_open_loop

    try:
        from swarmocp.groundtruth._bestresponse import clear_memo
    except ImportError:  # a revision without result memos (or with them elsewhere)
        clear_memo = None
    g = Graph.from_edges(spec["n_vertices"], [tuple(e) for e in spec["edges"]],
                         u_min=spec["u_min"], u_max=spec["u_max"])
    game = SwarmGame(graph=g, alpha=spec["alpha"], horizon=spec["horizon"], name=spec["name"])
    X1, X2 = np.asarray(spec["x1"], float), np.asarray(spec["x2"], float)
    jobs = [("first", 0)] + [("state", i) for i in range(len(X1))]
    bar = None
    if progress:
        try:
            from tqdm import tqdm
            bar = tqdm(total=len(jobs), desc=f"{spec['name']} {spec.get('label', '')}".strip(),
                       file=sys.stderr, leave=False)
        except ImportError:  # pragma: no cover - tqdm is a dependency
            bar = None
    for kind, i in jobs:
        emit({"event": "start", "kind": kind, "index": i, "time": time.time()})
        if clear_memo is not None:
            clear_memo()
        t0, c0 = time.perf_counter(), time.process_time()
        r = solve_open_loop(game, X1[i], X2[i])
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        emit({"event": "solve", "kind": kind, "index": i, "wall_s": wall, "cpu_s": cpu,
              "status": r.status.name, "success": bool(r.success),
              "equilibrium": r.equilibrium, "certificate": getattr(r, "certificate", None),
              "payoffs": [float(v) for v in r.payoffs], "nash_gap": float(r.nash_gap),
              "nash_gap_bound": float(getattr(r, "nash_gap_bound", math.nan)),
              "memo_cleared": clear_memo is not None, "swarmocp_file": swarmocp.__file__})
        if bar is not None:
            bar.update()
    if bar is not None:
        bar.close()


def warm_up() -> float:
    """One two-region solve, so that no graph's first call pays the process's lazy imports."""
    from swarmocp import Graph, SwarmGame, solve_open_loop

    t0 = time.perf_counter()
    game = SwarmGame(graph=Graph.from_edges(2, [(0, 1), (1, 0)]), name="warm-up")
    solve_open_loop(game, np.array([0.7, 0.3]), np.array([0.4, 0.6]))
    return time.perf_counter() - t0


def _worker(spec_path: str, out_path: str) -> int:
    spec = json.loads(Path(spec_path).read_text())
    warm_up()
    with open(out_path, "a") as fh:
        def emit(rec: dict[str, Any]) -> None:
            fh.write(json.dumps(rec) + "\n")
            fh.flush()
        solve_graph(spec, emit, progress=spec.get("progress", False))
    return 0


class Baseline(_baseline.Baseline):
    """A temporary ``git worktree`` at ``rev`` whose package a subprocess imports
    (:class:`_baseline.Baseline`), run one graph at a time."""

    def run(self, spec: dict[str, Any], budget_s: float, progress: bool) -> dict[str, Any]:
        """Solve ``spec`` at this revision within ``budget_s`` seconds; records and stop info."""
        assert self.path is not None
        with tempfile.TemporaryDirectory(prefix="bench-scaling-") as tmp:
            spec_path, out_path = Path(tmp) / "spec.json", Path(tmp) / "out.jsonl"
            spec_path.write_text(json.dumps({**spec, "progress": progress, "label": "baseline"}))
            env = self.env()
            cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(spec_path),
                   str(out_path)]
            t0 = time.time()
            stopped = False
            # the budget starts at the first call, after the subprocess's imports and warm-up
            # (which get STARTUP_S at most)
            deadline, started = t0 + STARTUP_S + budget_s, False
            with subprocess.Popen(cmd, env=env, cwd=self.path) as proc:
                while proc.poll() is None:
                    time.sleep(0.2)
                    if not started and out_path.exists():
                        first = out_path.read_text().split("\n", 1)[0]
                        if first.endswith("}"):  # the first call's start event is written
                            deadline, started = json.loads(first)["time"] + budget_s, True
                    if time.time() > deadline:
                        proc.kill()
                        proc.wait()
                        stopped = True
                rc = proc.returncode
            t_end = time.time()
            lines = out_path.read_text().splitlines() if out_path.exists() else []
        events = [json.loads(s) for s in lines if s.strip()]
        records = [e for e in events if e["event"] == "solve"]
        out: dict[str, Any] = {"records": records, "stopped": stopped, "returncode": rc,
                               "elapsed_s": t_end - t0, "budget_s": budget_s}
        self.check_imported(r["swarmocp_file"] for r in records)
        if stopped and events and events[-1]["event"] == "start":
            last = events[-1]
            out["unfinished"] = {"kind": last["kind"], "index": last["index"],
                                 "elapsed_s": t_end - last["time"]}
        return out


# ---------------------------------------------------------------------- summaries
def summarize(records: list[dict[str, Any]]) -> dict[str, Any]:
    """First call and the timed states' statistics."""
    first = [r for r in records if r["kind"] == "first"]
    timed = [r for r in records if r["kind"] == "state"]
    walls = np.array([r["wall_s"] for r in timed])
    cert = [r["wall_s"] for r in timed if r["success"]]
    return {
        "first_s": first[0]["wall_s"] if first else None,
        "n": len(timed),
        "median_s": float(np.median(walls)) if timed else None,
        "max_s": float(np.max(walls)) if timed else None,
        "median_cpu_s": float(np.median([r["cpu_s"] for r in timed])) if timed else None,
        "median_certified_s": float(np.median(cert)) if cert else None,
        "certified": sum(r["success"] for r in timed),
        "statuses": dict(Counter(r["status"] for r in timed)),
        "equilibria": dict(Counter(str(r["equilibrium"]) for r in timed)),
        "certificates": dict(Counter(str(r["certificate"]) for r in timed if r["success"])),
        "memo_cleared": all(r["memo_cleared"] for r in records) if records else None,
    }


def compare(new: list[dict[str, Any]], base: list[dict[str, Any]]) -> dict[str, Any]:
    """Ratio of medians over the states both finished; payoff differences where both certified
    (:func:`_baseline.compare_records`)."""
    return _baseline.compare_records({r["index"]: r for r in new if r["kind"] == "state"},
                                     {r["index"]: r for r in base if r["kind"] == "state"},
                                     "wall_s")


def fit_exponent(x: Sequence[float], y: Sequence[float]) -> dict[str, Any] | None:
    """Least-squares ``log y = p log x + c``; None with fewer than two distinct ``x``."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y) & (y > 0)
    if np.unique(x[ok]).size < 2:
        return None
    p, c = np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)
    return {"exponent": float(p), "log_intercept": float(c), "n_points": int(ok.sum()),
            "x": x[ok].tolist()}


def fits(rows: list[dict[str, Any]], side: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    families = [*sorted({r["family"] for r in rows}), "all"]
    for fam in families:
        sel = [r for r in rows if (fam == "all" or r["family"] == fam)
               and r.get(side) and r[side]["median_s"] is not None
               and not r[side].get("stopped")]
        for key, lo in (("all_M", 0), ("M_ge_10", 10)):
            pts = [r for r in sel if r["M"] >= lo]
            out.setdefault(fam, {})[key] = {
                "M": fit_exponent([r["M"] for r in pts], [r[side]["median_s"] for r in pts]),
                "E": fit_exponent([r["E"] for r in pts], [r[side]["median_s"] for r in pts])}
    return out


# ---------------------------------------------------------------------- output
def _fmt(v: float | None, spec: str = ".3g") -> str:
    return "-" if v is None else format(v, spec)


def table(rows: list[dict[str, Any]], rev: str | None) -> str:
    head = ["graph", "M", "E", "first s", "median s", "max s", "cert", "kinds"]
    if rev:
        head += [f"{rev} first", f"{rev} median", "ratio", "max|dJ|"]
    lines = [" | ".join(head)]
    for r in rows:
        n = r["new"]
        kinds = ",".join(f"{k}:{v}" for k, v in sorted(n["certificates"].items())) or "-"
        cells = [r["name"], str(r["M"]), str(r["E"]), _fmt(n["first_s"]), _fmt(n["median_s"]),
                 _fmt(n["max_s"]), f"{n['certified']}/{n['n']}", kinds]
        if rev:
            b, c = r.get("baseline"), r.get("comparison") or {}
            if b is None:
                cells += ["-"] * 4
            else:
                ratio = _fmt(c.get("ratio"))
                if b["stopped"]:
                    ratio += f" ({c.get('n_common', 0)}/{n['n']} states, stopped"
                    lb = b.get("ratio_lower_bound")
                    if lb is not None:
                        what = "first call" if lb["of"] == "first" else f"state {lb['index']}"
                        ratio += f"; {what} >= {lb['value']:.3g}x"
                    ratio += ")"
                cells += [_fmt(b["first_s"]), _fmt(b["median_s"]), ratio,
                          _fmt(c.get("max_payoff_diff"), ".2g")]
        lines.append(" | ".join(cells))
    return "\n".join(lines)


def figure(rows: list[dict[str, Any]], rev: str | None, path: Path, caption: str = "") -> Path:
    """Log-log median solve time against M: one panel per family; solid = this code,
    dashed = the baseline (line style = source, as in swarmocp/report/figures.py).
    ``caption`` (the run: states, seed, alpha, commit, date, host) goes on top."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullLocator

    from swarmocp.report.figures import DPI

    families = [f for f in ("ring", "grid", "line", "star", "oneway-line", "oneway-star")
                if any(r["family"] == f for r in rows)]
    fig, axes = plt.subplots(1, len(families), figsize=(4.2 * len(families), 3.6),
                             squeeze=False, sharey=True)
    for ax, fam in zip(axes[0], families, strict=True):
        sel = sorted((r for r in rows if r["family"] == fam), key=lambda r: r["M"])
        M = np.array([r["M"] for r in sel], float)
        med = np.array([r["new"]["median_s"] for r in sel], float)
        ax.loglog(M, med, "o-", color="black", label="this code (median)")
        ax.loglog(M, [r["new"]["first_s"] for r in sel], "x", color="black", alpha=0.5,
                  label="this code (first call)")
        if rev:
            ok = [r for r in sel if r.get("baseline") and r["baseline"]["median_s"] is not None]
            if ok:
                ax.loglog([r["M"] for r in ok], [r["baseline"]["median_s"] for r in ok], "s--",
                          color="black", mfc="none", label=f"{rev} (median)")
            cut = [r for r in sel if r.get("baseline") and r["baseline"]["stopped"]
                   and r["baseline"].get("unfinished")]
            for r in cut:  # the unfinished solve's elapsed time: the baseline is above it
                ax.annotate("", xy=(r["M"], r["baseline"]["unfinished"]["elapsed_s"] * 2),
                            xytext=(r["M"], r["baseline"]["unfinished"]["elapsed_s"]),
                            arrowprops={"arrowstyle": "->", "ls": "--"})
        if M.size and np.all(np.isfinite(med)):
            ref = med[-1] * (M / M[-1]) ** 3
            ax.loglog(M, ref, ":", color="grey", label="slope 3 (M^3)")
        ax.set_xticks(M, [str(int(m)) for m in M])
        ax.xaxis.set_minor_locator(NullLocator())
        ax.set_xlabel("regions M")
        ax.set_title(f"{fam}s: certified solve_open_loop", fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    axes[0, 0].set_ylabel("wall time per state (s)")
    if caption:
        fig.suptitle(caption, fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def caption(result: dict[str, Any]) -> str:
    """The figure's top line: the run's states, seed, temperature, commit, date and CPUs."""
    meta, cfg = result["meta"], result["meta"]["config"]
    commit = (meta["commit"] or "?")[:7] + ("+dirty" if meta["dirty"] else "")
    return (f"median of {cfg['states']} Dirichlet(1) states per graph (seed {cfg['seed']}), "
            f"alpha {float(cfg['alpha']):g}; commit {commit}, {meta['utc'][:10]}, "
            f"{meta['host']['cpu_count']} CPUs")


def replot(path: Path, fig_path: Path) -> int:
    """Draw the figure of a result file again (no solving)."""
    result = json.loads(path.read_text())
    rev = (result.get("baseline") or {}).get("rev")
    figure(result["rows"], rev, fig_path, caption=caption(result))
    print(f"figure: {fig_path}")
    return 0


# ---------------------------------------------------------------------- main
def _positive(kind: type, name: str) -> Callable[[str], Any]:
    def parse(text: str) -> Any:
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a {kind.__name__}; got {text!r}"
                                             ) from None
        if not v > 0 or (isinstance(v, float) and not math.isfinite(v)):
            raise argparse.ArgumentTypeError(f"{name} must be > 0; got {text}")
        return v
    return parse


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--worker"]:
        return _worker(*argv[1:3])
    from _meta import run_metadata

    from swarmocp import sample_states

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--graphs", default=DEFAULT_GRAPHS,
                   help="comma-separated ringN, gridRxC, lineN, starN, oneway-lineN, "
                   f"oneway-starN (default {DEFAULT_GRAPHS})")
    p.add_argument("--states", type=_positive(int, "--states"), default=4,
                   help="timed states per graph (default 4; the median is over these)")
    p.add_argument("--seed", type=int, default=0, help="seed of the Dirichlet(1) states")
    p.add_argument("--alpha", type=_positive(float, "--alpha"), default=1.0)
    p.add_argument("--baseline", default=DEFAULT_BASELINE,
                   help=f"git revision to compare with (default {DEFAULT_BASELINE}); 'none': skip")
    p.add_argument("--baseline-budget", type=_positive(float, "--baseline-budget"), default=600.0,
                   help="seconds per graph for the baseline, first call included (default 600)")
    p.add_argument("--out", default=None,
                   help="result JSON (default benchmarks/results/scaling_<UTC date>.json)")
    p.add_argument("--figure", default=str(REPO / "docs" / "figures" / "scaling.png"),
                   help="log-log PNG (default docs/figures/scaling.png; 'none': skip)")
    p.add_argument("--replot", metavar="JSON", default=None,
                   help="only draw --figure again from a result file of this script")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    if args.replot is not None:
        if args.figure == "none" or not Path(args.replot).is_file():
            p.error("--replot needs an existing result file and a --figure path")
        return replot(Path(args.replot), Path(args.figure))
    if args.seed < 0:
        p.error(f"--seed must be >= 0; got {args.seed}")
    graphs = []
    for name in filter(None, args.graphs.split(",")):
        try:
            graphs.append((name, *parse_graph(name)))
        except (ValueError, TypeError) as exc:
            p.error(str(exc) if str(exc).startswith("--graphs") else f"--graphs {name}: {exc}")
    if not graphs:
        p.error("--graphs: no graph given")
    if len({g[0] for g in graphs}) != len(graphs):
        p.error(f"--graphs: a graph is named twice in {args.graphs!r}")
    date = datetime.now(UTC).strftime("%Y-%m-%d")
    out = Path(args.out) if args.out else REPO / "benchmarks" / "results" / f"scaling_{date}.json"
    fig_path = None if args.figure == "none" else Path(args.figure)
    for label, path in (("--out", out), ("--figure", fig_path)):
        if path is not None and not path.parent.is_dir():
            p.error(f"{label} {str(path)!r}: directory {str(path.parent)!r} does not exist")
    rev = None if args.baseline == "none" else args.baseline
    try:
        baseline = Baseline(rev) if rev else None
    except ValueError as exc:
        p.error(str(exc))
    progress = not args.no_progress and sys.stderr.isatty()

    rows: list[dict[str, Any]] = []
    result: dict[str, Any] = {
        "meta": run_metadata(seed=args.seed, config=vars(args)),
        "baseline": None if baseline is None else {"rev": rev, "commit": baseline.commit,
                                                   "budget_s": args.baseline_budget},
        "rows": rows}

    def write() -> None:
        result["fits"] = {"new": fits(rows, "new")}
        if baseline is not None:
            result["fits"]["baseline"] = fits(rows, "baseline")
        out.write_text(json.dumps(result, indent=1, default=str) + "\n")

    result["warm_up_s"] = warm_up()
    with baseline if baseline is not None else nullcontext():
        for name, family, graph in graphs:
            X1, X2 = sample_states(graph.n_vertices, args.states, seed=args.seed)
            spec = graph_spec(name, graph, X1, X2, args.alpha, 2.5)
            new: list[dict[str, Any]] = []
            solve_graph(spec, lambda rec, new=new: new.append(rec) if rec["event"] == "solve"
                        else None, progress=progress)
            row = {"name": name, "family": family, "M": graph.n_vertices, "E": graph.n_edges,
                   "new": {**summarize(new), "records": new}}
            if baseline is not None:
                b = baseline.run(spec, args.baseline_budget, progress)
                row["baseline"] = {**summarize(b["records"]), **b}
                row["comparison"] = compare(new, b["records"])
                unf = b.get("unfinished")
                if unf is not None:  # this code's time on the solve the baseline did not finish
                    mine = next(r["wall_s"] for r in new
                                if r["kind"] == unf["kind"] and r["index"] == unf["index"])
                    row["baseline"]["ratio_lower_bound"] = {
                        "of": unf["kind"], "index": unf["index"],
                        "value": unf["elapsed_s"] / mine}
            rows.append(row)
            write()  # a partial file after every graph
            print(table([row], rev).splitlines()[-1], file=sys.stderr, flush=True)
    write()
    print(table(rows, rev))
    for side, f in result["fits"].items():
        for fam, by in f.items():
            for key, d in by.items():
                if d["M"] is not None:
                    print(f"exponent in M ({side}, {fam}, {key}): {d['M']['exponent']:.2f} "
                          f"over M = {[int(m) for m in d['M']['x']]}")
    if fig_path is not None:
        figure(rows, rev, fig_path, caption=caption(result))
        print(f"figure: {fig_path}")
    print(f"results: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
