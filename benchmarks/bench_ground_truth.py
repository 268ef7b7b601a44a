"""Benchmark of the open-loop Nash ground truth (issue 3).

For each preset and temperature, ``--n`` Dirichlet(1) initial states (seed 0,
:func:`swarmocp.sample_states`) are solved in this one process by

- ``shooting``: the default method and options (exact-sweep PMP shooting +
  certification; 40 screened random restarts on the states where no guess
  reaches a pure equilibrium),
- ``shooting-no-restarts``: the same with ``restarts=0`` (not in the default
  ``--variants``),
- ``casadi`` and ``casadi-no-cert``: method ``"casadi"`` (CasADi multiple
  shooting of the smoothed BVP with a rootfinder, then exact shooting),
  with and without certification (not in the default ``--variants``),
- ``solve_bvp``: the paper's approach, without certification (its PMP
  candidate, judged by its Nash gap) and with certification (the same
  best-response iteration / double oracle as the default).

Per row: PMP convergence rate, certified rate (Nash gap <= tol), pure and
mixed rates, failure statuses, mean payoffs over certified states, median and
max wall time per solve (and median CPU time, robust to other jobs on the
machine), and the median-time ratio to ``solve_bvp``. Every
per-state record is appended to a JSONL journal, so an interrupted run resumes
where it stopped (``--journal``); the summary goes to ``--out`` (JSON) and a
table to stdout. Every solve starts with empty result memos
(:func:`swarmocp.bestresponse.clear_memo`), so that a variant run after another
on the same state does not reuse its exact sweeps (the per-game pattern tables
are kept: they are built once per game, as in any long run).

    python benchmarks/bench_ground_truth.py                       # everything
    python benchmarks/bench_ground_truth.py --cases four-region --n 20
    python benchmarks/bench_ground_truth.py --bvp-n 10            # fewer solve_bvp states
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from _meta import run_metadata

from swarmocp import get_case, sample_states, simulate, solve_open_loop
from swarmocp.groundtruth._bestresponse import clear_memo

VARIANTS = {
    "shooting": {"method": "shooting"},  # the defaults: 40 screened restarts where needed
    # without the seeded random restarts (the defaults before 2026-12-15)
    "shooting-no-restarts": {"method": "shooting", "restarts": 0},
    "casadi": {"method": "casadi"},
    "casadi-no-cert": {"method": "casadi", "certify": False},
    "solve_bvp": {"method": "solve_bvp", "certify": False},
    "solve_bvp+cert": {"method": "solve_bvp"},
}


def _record(case: str, alpha: float, i: int, variant: str, x1: np.ndarray, x2: np.ndarray,
            bvp_options: dict[str, Any]) -> dict[str, Any]:
    game = get_case(case, alpha=alpha)
    kw = dict(VARIANTS[variant])
    if kw["method"] == "solve_bvp":
        kw["bvp_options"] = bvp_options
    clear_memo()  # no variant profits from an earlier variant's sweeps of the same state
    t0, c0 = time.perf_counter(), time.process_time()
    r = solve_open_loop(game, x1, x2, **kw)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    resim = float("nan")
    if r.success and r.equilibrium == "pure":
        resim = float(np.max(np.abs(simulate(game, r.schedule, x1, x2).payoffs - r.payoffs)))
    return {"case": case, "alpha": alpha, "index": i, "variant": variant,
            "status": r.status.name, "success": bool(r.success), "equilibrium": r.equilibrium,
            "payoffs": [float(v) for v in r.payoffs], "nash_gap": float(r.nash_gap),
            "wall_time": wall, "cpu_time": cpu,
            "pmp_converged": bool(r.diagnostics.get("pmp_converged", False)),
            # method "casadi": did any candidate's smoothed multiple-shooting solve converge
            "casadi_converged": any(c.get("casadi_converged", False)
                                    for c in r.diagnostics.get("candidates", [])),
            "n_equilibria": int(r.diagnostics.get("n_equilibria", int(r.success))),
            "resimulation_error": resim, "message": r.message}


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    n = len(rows)
    cert = [r for r in rows if r["success"]]
    times = np.array([r["wall_time"] for r in rows])
    ctimes = np.array([r["wall_time"] for r in cert]) if cert else np.array([np.nan])
    resim = [r["resimulation_error"] for r in cert if not math.isnan(r["resimulation_error"])]
    return {
        "n": n,
        "pmp_converged": sum(r["pmp_converged"] for r in rows) / n,
        "casadi_converged": sum(r.get("casadi_converged", False) for r in rows) / n,
        "certified": len(cert) / n,
        "pure": sum(r["equilibrium"] == "pure" and r["success"] for r in rows) / n,
        "mixed": sum(r["equilibrium"] == "mixed" and r["success"] for r in rows) / n,
        "statuses": dict(Counter(r["status"] for r in rows)),
        "multiple_equilibria": sum(r["n_equilibria"] > 1 for r in rows),
        "mean_payoffs_certified": (np.mean([r["payoffs"] for r in cert], axis=0).tolist()
                                   if cert else [float("nan")] * 2),
        "mean_payoffs_all": np.nanmean([r["payoffs"] for r in rows], axis=0).tolist(),
        "median_time": float(np.median(times)),
        "max_time": float(np.max(times)),
        "median_time_certified": float(np.median(ctimes)),
        # CPU seconds of this process: robust to other jobs sharing the machine
        "median_cpu_time": float(np.nanmedian([r.get("cpu_time", np.nan) for r in rows])),
        "max_resimulation_error": max(resim) if resim else float("nan"),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", default="two-region,four-region,ten-region")
    p.add_argument("--alphas", default="1,20")
    p.add_argument("--n", type=int, default=150, help="states per (case, alpha)")
    p.add_argument("--bvp-n", type=int, default=None,
                   help="states per (case, alpha) for the solve_bvp variants (default --n)")
    p.add_argument("--variants", default="shooting,solve_bvp,solve_bvp+cert")
    p.add_argument("--bvp-max-nodes", type=int, default=3000)
    p.add_argument("--journal", default="benchmarks/results/ground_truth.jsonl")
    p.add_argument("--out", default="benchmarks/results/ground_truth.json")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    cases = args.cases.split(",")
    alphas = [float(a) for a in args.alphas.split(",")]
    variants = args.variants.split(",")
    for v in variants:
        if v not in VARIANTS:
            p.error(f"unknown variant {v!r}; expected some of {list(VARIANTS)}")
    journal = Path(args.journal)
    journal.parent.mkdir(parents=True, exist_ok=True)
    done: dict[tuple, dict[str, Any]] = {}
    if journal.exists():
        for line in journal.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                done[(r["case"], r["alpha"], r["index"], r["variant"])] = r
    bvp_options = {"max_nodes": args.bvp_max_nodes}
    jobs = []
    for case in cases:
        M = get_case(case).n_vertices
        X1, X2 = sample_states(M, args.n, seed=0)
        for alpha in alphas:
            # interleaved (every variant on state i, then on state i + 1), so that a change
            # in the machine's load during the run affects all variants alike
            for i in range(args.n):
                for v in variants:
                    bvp = VARIANTS[v]["method"] == "solve_bvp"
                    if bvp and args.bvp_n is not None and i >= args.bvp_n:
                        continue
                    jobs.append((case, alpha, i, v, X1[i], X2[i]))
    todo = [j for j in jobs if j[:4] not in done]
    try:
        from tqdm import tqdm
        bar = tqdm(total=len(todo), disable=args.no_progress or not sys.stderr.isatty(),
                   file=sys.stderr)
    except ImportError:  # pragma: no cover
        bar = None
    with journal.open("a") as fh:
        for case, alpha, i, v, x1, x2 in todo:
            rec = _record(case, alpha, i, v, x1, x2, bvp_options)
            done[(case, alpha, i, v)] = rec
            fh.write(json.dumps(rec) + "\n")
            fh.flush()
            if bar is not None:
                bar.update()
                bar.set_postfix_str(f"{case} a={alpha:g} {v}")
    if bar is not None:
        bar.close()
    summary: dict[str, Any] = {"n": args.n, "bvp_n": args.bvp_n, "rows": []}
    header = (f"{'case':<12} {'alpha':>5} {'method':<20} {'n':>4} {'PMP':>6} {'cert':>6} "
              f"{'pure':>6} {'mixed':>6} {'J1':>8} {'J2':>8} {'med s':>7} {'max s':>7} "
              f"{'ratio':>6} {'cpu s':>6}  failures")
    print(header)
    print("-" * len(header))
    for case in cases:
        for alpha in alphas:
            stats = {}
            for v in variants:
                rows = [r for k, r in done.items() if k[0] == case and k[1] == alpha
                        and k[3] == v and k[2] < args.n]
                if rows:
                    stats[v] = _summary(rows)
            ref = stats.get("solve_bvp", {}).get("median_time")
            for v, s in stats.items():
                ratio = s["median_time"] / ref if ref else float("nan")
                s.update({"case": case, "alpha": alpha, "variant": v, "ratio_to_solve_bvp":
                          ratio})
                summary["rows"].append(s)
                fails = {k: c for k, c in s["statuses"].items() if not k.startswith("CERTIFIED")}
                J = s["mean_payoffs_certified"]
                print(f"{case:<12} {alpha:>5g} {v:<20} {s['n']:>4} {s['pmp_converged']:>6.1%} "
                      f"{s['certified']:>6.1%} {s['pure']:>6.1%} {s['mixed']:>6.1%} "
                      f"{J[0]:>8.4f} {J[1]:>8.4f} {s['median_time']:>7.3f} "
                      f"{s['max_time']:>7.2f} {ratio:>6.2f} {s['median_cpu_time']:>6.3f}  "
                      f"{fails or ''}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    summary["meta"] = run_metadata(seed=0, config=vars(args))
    out.write_text(json.dumps(summary, indent=1, default=float))
    print(f"\nsummary: {out}; per-state journal: {journal}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
