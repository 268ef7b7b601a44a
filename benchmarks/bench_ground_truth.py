"""Benchmark of the open-loop Nash ground truth (issue 3).

For each preset and temperature, ``--n`` Dirichlet(1) initial states (seed 0,
:func:`swarmocp.sample_states`) are solved in this one process by

- ``shooting``: the default method and options (exact-sweep PMP shooting +
  certification; 40 screened random restarts on the states where no guess
  reaches a pure equilibrium),
- ``shooting-no-restarts``: the same with ``restarts=0`` (not in the default
  ``--variants``),
- ``shooting-local``: the defaults with the best response's global search off
  and no proof (the local search that certificates came from before; not in the
  default ``--variants``),
- ``casadi`` and ``casadi-no-cert``: method ``"casadi"`` (CasADi multiple
  shooting of the smoothed BVP with a rootfinder, then exact shooting),
  with and without certification (not in the default ``--variants``),
- ``solve_bvp``: the paper's approach, without certification (its PMP
  candidate, judged by its Nash gap) and with certification (the same
  best-response iteration / double oracle as the default).

Per row: PMP convergence rate, certified rate (Nash gap <= tol), pure and
mixed rates, failure statuses, mean payoffs over certified states, median and
max wall time per solve (and median CPU time, robust to other jobs on the
machine), and the median-time ratio to ``solve_bvp``; then the same median
without the proved bound (``-proof``, the solve itself) and its ratio, the
fraction of certified states whose certificate is ``proved`` and the bound's
median cost (``proof s``; the solver proves where the payoff is convex,
``alpha <= 1``, and ``M <= 4``). Every
per-state record is appended to a JSONL journal, so an interrupted run resumes
where it stopped (``--journal``); the summary goes to ``--out`` (JSON) and a
table to stdout. Every solve starts with empty result memos
(:func:`swarmocp.groundtruth._bestresponse.clear_memo`), so that a variant run after another
on the same state does not reuse its exact sweeps (the per-game pattern tables
are kept: they are built once per game, as in any long run).

    python benchmarks/bench_ground_truth.py                       # everything
    python benchmarks/bench_ground_truth.py --cases four-region --n 20
    python benchmarks/bench_ground_truth.py --bvp-n 10            # fewer solve_bvp states
    python benchmarks/bench_ground_truth.py --audit 20            # + independent audit

``--audit N`` re-checks the certified results of the first ``N`` states of each
(case, alpha) of the ``--audit-variants`` with :func:`swarmocp.audit.audit_equilibrium`
(IPOPT multiple shooting from many starts, judged by exact re-simulation; no code
shared with the certificate's best response) and reports per row the audit's
largest gain beyond the reported Nash gap and how many states it beats by more
than 1e-5 (``audit`` in the JSON rows, per state in the journal).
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
from swarmocp.audit import AuditOptions, audit_equilibrium
from swarmocp.groundtruth._bestresponse import clear_memo

VARIANTS = {
    "shooting": {"method": "shooting"},  # the defaults: 40 screened restarts where needed
    # without the seeded random restarts (the defaults before 2026-12-15)
    "shooting-no-restarts": {"method": "shooting", "restarts": 0},
    # the best response of before the global search (local starts only), never proved:
    # the search the sound-certificates issue replaced, timed in the same run
    "shooting-local": {"method": "shooting", "br_options": {"global_search": False},
                       "prove": False},
    "casadi": {"method": "casadi"},
    "casadi-no-cert": {"method": "casadi", "certify": False},
    # the paper's method as it stands: its PMP candidate, judged, never proved
    "solve_bvp": {"method": "solve_bvp", "certify": False, "prove": False},
    "solve_bvp+cert": {"method": "solve_bvp"},
}


#: A state is beaten when the audit's gain exceeds the reported Nash gap by more than this.
AUDIT_TOL = 1e-5


def _audit(game: Any, x1: np.ndarray, x2: np.ndarray, r: Any, options: AuditOptions
           ) -> dict[str, Any]:
    t0, c0 = time.perf_counter(), time.process_time()
    a = audit_equilibrium(game, x1, x2, r, options=options)
    return {"gains": a.gains.tolist(), "best_deviations": a.best_deviations.tolist(),
            "payoffs": a.payoffs.tolist(), "max_gain": a.max_gain,
            "excess": a.max_gain - float(r.nash_gap), "status": a.status.name,
            "wall_time": time.perf_counter() - t0, "cpu_time": time.process_time() - c0}


def _audit_summary(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    aud = [r["audit"] for r in rows if "audit" in r]
    if not aud:
        return None
    return {"n": len(aud), "max_gain": max(a["max_gain"] for a in aud),
            "max_excess": max(a["excess"] for a in aud),
            "n_beaten": sum(a["excess"] > AUDIT_TOL for a in aud),
            "n_gain_above_tol": sum(a["max_gain"] > AUDIT_TOL for a in aud),
            "not_converged": sum(a["status"] != "CONVERGED" for a in aud),
            "median_wall_time": float(np.median([a["wall_time"] for a in aud])),
            "median_cpu_time": float(np.median([a["cpu_time"] for a in aud]))}


def _record(case: str, alpha: float, i: int, variant: str, x1: np.ndarray, x2: np.ndarray,
            bvp_options: dict[str, Any], audit: AuditOptions | None = None
            ) -> dict[str, Any]:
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
    rec = {"case": case, "alpha": alpha, "index": i, "variant": variant,
           "status": r.status.name, "success": bool(r.success), "equilibrium": r.equilibrium,
            "payoffs": [float(v) for v in r.payoffs], "nash_gap": float(r.nash_gap),
            "wall_time": wall, "cpu_time": cpu,
            "pmp_converged": bool(r.diagnostics.get("pmp_converged", False)),
            # method "casadi": did any candidate's smoothed multiple-shooting solve converge
            "casadi_converged": any(c.get("casadi_converged", False)
                                    for c in r.diagnostics.get("candidates", [])),
            "n_equilibria": int(r.diagnostics.get("n_equilibria", int(r.success))),
            "certificate": r.certificate, "nash_gap_bound": float(r.nash_gap_bound),
            # seconds of the proved bound inside wall_time (0 where no proof was tried)
            "proof_time": float((r.diagnostics.get("proof") or {}).get("seconds", 0.0)),
            "resimulation_error": resim, "message": r.message}
    if audit is not None and r.success:
        rec["audit"] = _audit(game, x1, x2, r, audit)
    return rec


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
        # the solve without the proved bound, and the bound's own cost where it ran
        "median_time_without_proof": float(np.median(
            [r["wall_time"] - r.get("proof_time", 0.0) for r in rows])),
        "proved": sum(r.get("certificate") == "proved" for r in cert) / max(len(cert), 1),
        "proved_of_pure": (sum(r.get("certificate") == "proved" for r in cert
                               if r["equilibrium"] == "pure")
                           / max(sum(r["equilibrium"] == "pure" for r in cert), 1)),
        "max_proved_bound": max([r["nash_gap_bound"] for r in cert
                                 if r.get("certificate") == "proved"], default=float("nan")),
        "median_proof_time": float(np.median([r["proof_time"] for r in cert
                                              if r.get("proof_time", 0.0) > 0]
                                             or [float("nan")])),
        # CPU seconds of this process: robust to other jobs sharing the machine
        "median_cpu_time": float(np.nanmedian([r.get("cpu_time", np.nan) for r in rows])),
        "max_resimulation_error": max(resim) if resim else float("nan"),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", default="two-region,four-region,ten-region")
    p.add_argument("--alphas", default="1,20")
    p.add_argument("--n", type=int, default=150, help="states per (case, alpha)")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial states")
    p.add_argument("--bvp-n", type=int, default=None,
                   help="states per (case, alpha) for the solve_bvp variants (default --n)")
    p.add_argument("--variants", default="shooting,solve_bvp,solve_bvp+cert")
    p.add_argument("--bvp-max-nodes", type=int, default=3000)
    p.add_argument("--journal", default="benchmarks/results/ground_truth.jsonl")
    p.add_argument("--out", default="benchmarks/results/ground_truth.json")
    p.add_argument("--audit", type=int, default=0, metavar="N",
                   help="audit the certified results of the first N states of each (case, "
                   "alpha) independently (default 0: off)")
    p.add_argument("--audit-variants", default="shooting",
                   help="variants whose results --audit re-checks (default shooting)")
    p.add_argument("--audit-starts", type=int, default=8, help="random starts of the audit")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    audit_variants = set(args.audit_variants.split(","))
    audit_opts = AuditOptions(starts=args.audit_starts) if args.audit > 0 else None

    def wants_audit(i: int, v: str) -> bool:
        return audit_opts is not None and i < args.audit and v in audit_variants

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
                if "certificate" not in r:  # written before certificates had kinds
                    continue
                done[(r["case"], r["alpha"], r["index"], r["variant"])] = r
    bvp_options = {"max_nodes": args.bvp_max_nodes}
    jobs = []
    for case in cases:
        M = get_case(case).n_vertices
        X1, X2 = sample_states(M, args.n, seed=args.seed)
        for alpha in alphas:
            # interleaved (every variant on state i, then on state i + 1), so that a change
            # in the machine's load during the run affects all variants alike
            for i in range(args.n):
                for v in variants:
                    bvp = VARIANTS[v]["method"] == "solve_bvp"
                    if bvp and args.bvp_n is not None and i >= args.bvp_n:
                        continue
                    jobs.append((case, alpha, i, v, X1[i], X2[i]))
    # a certified record without the audit it now needs is solved again (deterministic)
    todo = [j for j in jobs if j[:4] not in done or (
        wants_audit(j[2], j[3]) and done[j[:4]]["success"] and "audit" not in done[j[:4]])]
    try:
        from tqdm import tqdm
        bar = tqdm(total=len(todo), disable=args.no_progress or not sys.stderr.isatty(),
                   file=sys.stderr)
    except ImportError:  # pragma: no cover
        bar = None
    with journal.open("a") as fh:
        for case, alpha, i, v, x1, x2 in todo:
            rec = _record(case, alpha, i, v, x1, x2, bvp_options,
                          audit_opts if wants_audit(i, v) else None)
            done[(case, alpha, i, v)] = rec
            fh.write(json.dumps(rec) + "\n")
            fh.flush()
            if bar is not None:
                bar.update()
                bar.set_postfix_str(f"{case} a={alpha:g} {v}")
    if bar is not None:
        bar.close()
    summary: dict[str, Any] = {"n": args.n, "bvp_n": args.bvp_n, "seed": args.seed,
                               "rows": []}
    header = (f"{'case':<12} {'alpha':>5} {'method':<20} {'n':>4} {'PMP':>6} {'cert':>6} "
              f"{'pure':>6} {'mixed':>6} {'J1':>8} {'J2':>8} {'med s':>7} {'max s':>7} "
              f"{'ratio':>6} {'cpu s':>6} {'-proof':>7} {'ratio':>6} {'proved':>6} "
              f"{'proof s':>7}  failures")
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
                    if (aud := _audit_summary(rows)) is not None:
                        stats[v]["audit"] = aud
            ref = stats.get("solve_bvp", {}).get("median_time")
            for v, s in stats.items():
                ratio = s["median_time"] / ref if ref else float("nan")
                ratio_np = s["median_time_without_proof"] / ref if ref else float("nan")
                s.update({"case": case, "alpha": alpha, "variant": v, "ratio_to_solve_bvp":
                          ratio, "ratio_without_proof_to_solve_bvp": ratio_np})
                summary["rows"].append(s)
                fails = {k: c for k, c in s["statuses"].items() if not k.startswith("CERTIFIED")}
                J = s["mean_payoffs_certified"]
                print(f"{case:<12} {alpha:>5g} {v:<20} {s['n']:>4} {s['pmp_converged']:>6.1%} "
                      f"{s['certified']:>6.1%} {s['pure']:>6.1%} {s['mixed']:>6.1%} "
                      f"{J[0]:>8.4f} {J[1]:>8.4f} {s['median_time']:>7.3f} "
                      f"{s['max_time']:>7.2f} {ratio:>6.2f} {s['median_cpu_time']:>6.3f} "
                      f"{s['median_time_without_proof']:>7.3f} {ratio_np:>6.2f} "
                      f"{s['proved']:>6.1%} {s['median_proof_time']:>7.3f}  {fails or ''}")
    audited = [s for s in summary["rows"] if "audit" in s]
    if audited:
        print(f"\nindependent audit (swarmocp.audit; beaten: gain > reported Nash gap + "
              f"{AUDIT_TOL:g})")
        print(f"{'case':<12} {'alpha':>5} {'method':<20} {'n':>4} {'max gain':>10} "
              f"{'max excess':>10} {'beaten':>6} {'>tol':>5} {'med s':>7} {'cpu s':>7}")
        for s in audited:
            a = s["audit"]
            print(f"{s['case']:<12} {s['alpha']:>5g} {s['variant']:<20} {a['n']:>4} "
                  f"{a['max_gain']:>10.2e} {a['max_excess']:>10.2e} {a['n_beaten']:>6} "
                  f"{a['n_gain_above_tol']:>5} {a['median_wall_time']:>7.1f} "
                  f"{a['median_cpu_time']:>7.1f}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    summary["meta"] = run_metadata(seed=0, config=vars(args))
    out.write_text(json.dumps(summary, indent=1, default=float))
    print(f"\nsummary: {out}; per-state journal: {journal}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
