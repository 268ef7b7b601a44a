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
- ``shooting-noproof``: the defaults with ``prove=False`` (certified by the best
  response, no proved bound; not in the default ``--variants``, in the default
  ``--baseline-variants``),
- ``casadi`` and ``casadi-no-cert``: method ``"casadi"`` (CasADi multiple
  shooting of the smoothed BVP with a rootfinder, then exact shooting),
  with and without certification (not in the default ``--variants``),
- ``solve_bvp``: the paper's approach, without certification (its PMP
  candidate, judged by its Nash gap) and with certification (the same
  best-response iteration / double oracle as the default),
- ``paper``: the paper's method alone, the external yardstick: for each of the
  solver's initial guesses (``SolveOptions().guesses``, as method ``"solve_bvp"``
  tries them), scipy's ``solve_bvp`` on the smoothed PMP boundary-value problem
  with its sharpness continuation
  (:func:`swarmocp.groundtruth._collocation.collocate`), and nothing else: no
  rounding to exact controls, no best response, no certificate, no
  re-simulation. The time is that call's over all guesses; building the guess
  strategies is not timed (they are the method's input; turning them into the
  initial mesh is, inside the call). A
  state counts as converged when some guess's every continuation stage converged.

Per row: PMP convergence rate, certified rate (Nash gap <= tol), pure and
mixed rates, failure statuses, mean payoffs over certified states, median and
max wall time per solve (and median CPU time, robust to other jobs on the
machine), the median-time ratio to ``solve_bvp`` and (``/paper``) to ``paper``
on the states both ran (``ratio_to_paper``; below 1: faster than the paper's
method alone); then the same median
without the proved bound (``-proof``, the solve itself) and its ratio, the
fraction of certified states whose certificate is ``proved`` and the bound's
median cost (``proof s``; the solver proves where the payoff is convex,
``alpha <= 1``, and ``M <= 4``). Every
per-state record is appended to a JSONL journal, so an interrupted run resumes
where it stopped (``--journal``; a record is reused only for the same state, by a
digest of it, and for this code's variants only when solved by the same sources, by
a digest of the package; others stay in the journal, unused); the summary goes to
``--out`` (JSON) and a table to stdout. Every solve starts with empty result memos
(:func:`swarmocp.groundtruth._bestresponse.clear_memo`), so that a variant run after another
on the same state does not reuse its exact sweeps (the per-game direction bank
is kept: it is built once per game, as in any long run). One two-region
solve before the first timed one (``warm_up_s``; the baseline's worker does the
same) keeps the process's lazy imports and the loading of compiled kernels out
of the first state's time.

``--baseline REV`` (default ``037ed66``, the solver before its compiled
kernels; ``none`` skips it) times the ``--baseline-variants`` (default
``shooting,shooting-noproof``; this code runs them too) with the package at git
revision ``REV`` on the same states in the same run: a temporary ``git
worktree`` of ``REV`` imported through ``PYTHONPATH`` by one subprocess that
runs this script's ``--worker`` mode for the whole run (``_baseline.py``, shared
with ``bench_scaling.py``). Interleaved state by state: on each state, this
code's variants, then the baseline's, so that both see the same load. The
baseline's records go to the same journal, keyed by the revision's full commit
(a resumed run never mixes in another revision's). Per row of a baseline
variant: the baseline's summary (``baseline``) and, on the states both ran,
``comparison``: the ratio of the baseline's median to this code's (above 1:
this code is faster), the largest ``|payoff difference|`` where both certified,
and how many states agree on status, equilibrium kind and certificate kind.

    python benchmarks/bench_ground_truth.py                       # everything
    python benchmarks/bench_ground_truth.py --cases four-region --n 20
    python benchmarks/bench_ground_truth.py --bvp-n 10            # fewer solve_bvp/paper states
    python benchmarks/bench_ground_truth.py --audit 20            # + independent audit
    python benchmarks/bench_ground_truth.py --cases ten-region --alphas 1 --n 20 \
        --variants shooting,paper --baseline-variants shooting  # vs 037ed66 and the paper

``--audit N`` re-checks the certified results of the first ``N`` states of each
(case, alpha) of the ``--audit-variants`` with :func:`swarmocp.audit.audit_equilibrium`
(IPOPT multiple shooting from many starts, judged by exact re-simulation; no code
shared with the certificate's best response) and reports per row the audit's
largest gain beyond the reported Nash gap and how many states it beats by more
than 1e-5 (``audit`` in the JSON rows, per state in the journal).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import signal
import sys
import time
from collections import Counter
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING, Any

import _baseline
import numpy as np
from _baseline import DEFAULT_BASELINE
from _meta import run_metadata

# only what every revision compared with has: this module runs in the baseline's worker too
from swarmocp import get_case, sample_states, simulate, solve_open_loop

try:
    from swarmocp.groundtruth._bestresponse import clear_memo
except ImportError:  # a revision without result memos (or with them elsewhere)
    clear_memo = None

if TYPE_CHECKING:
    from swarmocp.audit import AuditOptions

VARIANTS = {
    "shooting": {"method": "shooting"},  # the defaults: 40 screened restarts where needed
    # without the seeded random restarts (the defaults before 2026-12-15)
    "shooting-no-restarts": {"method": "shooting", "restarts": 0},
    # the best response of before the global search (local starts only), never proved:
    # the search the sound-certificates issue replaced, timed in the same run
    "shooting-local": {"method": "shooting", "br_options": {"global_search": False},
                       "prove": False},
    # the defaults without the proved bound (certified by the best response alone)
    "shooting-noproof": {"method": "shooting", "prove": False},
    "casadi": {"method": "casadi"},
    "casadi-no-cert": {"method": "casadi", "certify": False},
    # the paper's method as it stands: its PMP candidate, judged, never proved
    "solve_bvp": {"method": "solve_bvp", "certify": False, "prove": False},
    "solve_bvp+cert": {"method": "solve_bvp"},
    # the paper's method alone (collocation from the guesses; not solve_open_loop): _paper
    "paper": {"method": "paper"},
}
#: Variants that use scipy's collocation (limited to the first ``--bvp-n`` states).
BVP_METHODS = ("solve_bvp", "paper")


#: A state is beaten when the audit's gain exceeds the reported Nash gap by more than this.
AUDIT_TOL = 1e-5


def _audit(game: Any, x1: np.ndarray, x2: np.ndarray, r: Any, options: AuditOptions
           ) -> dict[str, Any]:
    from swarmocp.audit import audit_equilibrium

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


def _state_digest(x1: np.ndarray, x2: np.ndarray) -> str:
    """A short digest of one joint initial state (which states a journal's record is of)."""
    return hashlib.sha256(np.asarray(x1, float).tobytes() + np.asarray(x2, float).tobytes()
                          ).hexdigest()[:16]


def _code_digest() -> str:
    """A short digest of the sources of the importable ``swarmocp`` (what solved a record)."""
    import swarmocp

    h = hashlib.sha256()
    root = Path(swarmocp.__file__).resolve().parent
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _record(case: str, alpha: float, i: int, variant: str, x1: np.ndarray, x2: np.ndarray,
            bvp_options: dict[str, Any], audit: AuditOptions | None = None
            ) -> dict[str, Any]:
    game = get_case(case, alpha=alpha)
    kw = dict(VARIANTS[variant])
    if kw["method"] == "paper":
        return {"case": case, "alpha": alpha, "index": i, "variant": variant,
                **_paper(game, x1, x2, bvp_options)}
    if kw["method"] == "solve_bvp":
        kw["bvp_options"] = bvp_options
    if clear_memo is not None:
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


def _paper(game: Any, x1: np.ndarray, x2: np.ndarray, bvp_options: dict[str, Any]
           ) -> dict[str, Any]:
    """The paper's method alone on one state: collocation from each of the solver's guesses.

    Times :func:`~swarmocp.groundtruth._collocation.collocate` per guess (what method
    ``"solve_bvp"`` does before rounding to exact controls and its best responses: scipy's
    ``solve_bvp`` through the sharpness continuation). The guess strategies are built
    untimed (they are the method's input).
    """
    from swarmocp.groundtruth import SolveOptions, _collocation
    from swarmocp.groundtruth._shooting import initial_guess

    opts = SolveOptions(collocation=bvp_options)
    guesses = []
    for g in opts.guesses:
        s1, s2 = initial_guess(game, x1, x2, g)
        t0, c0 = time.perf_counter(), time.process_time()
        c = _collocation.collocate(game, x1, x2, s1, s2, options=opts.collocation)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        guesses.append({"guess": str(g), "status": c.status.name,
                        "converged": bool(c.converged), "iterations": int(c.iterations),
                        "n_nodes": int(c.mesh.size), "sharpness": float(c.sharpness),
                        "wall_time": wall, "cpu_time": cpu, "message": c.message})
    converged = any(g["converged"] for g in guesses)
    return {"status": "CONVERGED" if converged else
            "+".join(sorted({g["status"] for g in guesses})),
            "success": False, "equilibrium": None, "certificate": None,
            "pmp_converged": converged,
            "n_guesses_converged": sum(g["converged"] for g in guesses),
            "wall_time": sum(g["wall_time"] for g in guesses),
            "cpu_time": sum(g["cpu_time"] for g in guesses), "guesses": guesses}


def _paper_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    times = np.array([r["wall_time"] for r in rows])
    n_guesses = sum(len(r["guesses"]) for r in rows)
    return {
        "n": len(rows),
        # states where some guess's every continuation stage converged
        "pmp_converged": sum(r["pmp_converged"] for r in rows) / len(rows),
        "guesses_converged": sum(r["n_guesses_converged"] for r in rows) / max(n_guesses, 1),
        # solve_bvp's outcome per guess (CONVERGED, NOT_CONVERGED, SOLVER_ERROR, ...)
        "statuses": dict(Counter(g["status"] for r in rows for g in r["guesses"])),
        "median_time": float(np.median(times)),
        "max_time": float(np.max(times)),
        "median_cpu_time": float(np.median([r["cpu_time"] for r in rows])),
    }


def _ratio_on_common(rows: list[dict[str, Any]], ref: list[dict[str, Any]]
                     ) -> tuple[float, int]:
    """Median wall time of ``rows`` over that of ``ref``, on the states both have."""
    a = {r["index"]: r["wall_time"] for r in rows}
    b = {r["index"]: r["wall_time"] for r in ref}
    common = sorted(set(a) & set(b))
    if not common:
        return float("nan"), 0
    return (float(np.median([a[i] for i in common])) / float(np.median([b[i] for i in common])),
            len(common))


def _warm_up() -> float:
    """One two-region solve before any timed one (in this process and in the baseline's
    worker), so that no state's time includes the process's lazy imports or the loading
    of compiled kernels; its seconds are returned (``warm_up_s``)."""
    t0 = time.perf_counter()
    solve_open_loop(get_case("two-region"), np.array([0.7, 0.3]), np.array([0.4, 0.6]))
    if clear_memo is not None:
        clear_memo()
    return time.perf_counter() - t0


_WORKER_WARM_UP: list[float] = []


def _serve(req: dict[str, Any]) -> dict[str, Any]:
    """The baseline worker's answer to one request: this script's record of one solve."""
    import swarmocp

    warm = {}
    if not _WORKER_WARM_UP:  # the worker's first request
        _WORKER_WARM_UP.append(_warm_up())
        warm["warm_up_s"] = _WORKER_WARM_UP[0]
    rec = _record(req["case"], req["alpha"], req["index"], req["variant"],
                  np.asarray(req["x1"], float), np.asarray(req["x2"], float),
                  req["bvp_options"])
    return {**rec, **warm, "memo_cleared": clear_memo is not None,
            "swarmocp_file": swarmocp.__file__}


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


def _fmt(v: float | None, spec: str) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def _table_row(s: dict[str, Any]) -> str:
    case, alpha, v = s["case"], s["alpha"], s["variant"]
    if VARIANTS[v]["method"] == "paper":  # no certificate: the convergence and the times only
        fails = {k: c for k, c in s["statuses"].items() if k != "CONVERGED"}
        return (f"{case:<12} {alpha:>5g} {v:<20} {s['n']:>4} {s['pmp_converged']:>6.1%} "
                f"{'-':>6} {'-':>6} {'-':>6} {'-':>8} {'-':>8} {s['median_time']:>7.3f} "
                f"{s['max_time']:>7.2f} {_fmt(s['ratio_to_solve_bvp'], '.2f'):>6} "
                f"{s['median_cpu_time']:>6.3f} {'-':>7} {'-':>6} {'-':>6} {'-':>7} "
                f"{_fmt(s['ratio_to_paper'], '.2f'):>6}  {fails or ''}")
    fails = {k: c for k, c in s["statuses"].items() if not k.startswith("CERTIFIED")}
    J = s["mean_payoffs_certified"]
    return (f"{case:<12} {alpha:>5g} {v:<20} {s['n']:>4} {s['pmp_converged']:>6.1%} "
            f"{s['certified']:>6.1%} {s['pure']:>6.1%} {s['mixed']:>6.1%} "
            f"{J[0]:>8.4f} {J[1]:>8.4f} {s['median_time']:>7.3f} "
            f"{s['max_time']:>7.2f} {_fmt(s['ratio_to_solve_bvp'], '.2f'):>6} "
            f"{s['median_cpu_time']:>6.3f} {s['median_time_without_proof']:>7.3f} "
            f"{_fmt(s['ratio_without_proof_to_solve_bvp'], '.2f'):>6} "
            f"{s['proved']:>6.1%} {s['median_proof_time']:>7.3f} "
            f"{_fmt(s['ratio_to_paper'], '.2f'):>6}  {fails or ''}")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--worker"]:  # the baseline revision's subprocess (_baseline.Worker)
        return _baseline.serve(_serve)
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", default="two-region,four-region,ten-region")
    p.add_argument("--alphas", default="1,20")
    p.add_argument("--n", type=int, default=150, help="states per (case, alpha)")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial states")
    p.add_argument("--bvp-n", type=int, default=None,
                   help="states per (case, alpha) for the solve_bvp and paper variants "
                   "(default --n)")
    p.add_argument("--variants", default="shooting,paper,solve_bvp,solve_bvp+cert",
                   help=f"comma-separated, of {list(VARIANTS)} (default "
                   "shooting,paper,solve_bvp,solve_bvp+cert)")
    p.add_argument("--bvp-max-nodes", type=int, default=3000)
    p.add_argument("--baseline", default=DEFAULT_BASELINE,
                   help="git revision whose --baseline-variants are timed on the same states "
                   f"in the same run (default {DEFAULT_BASELINE}); 'none': skip")
    p.add_argument("--baseline-variants", default="shooting,shooting-noproof",
                   help="variants timed at both revisions (added to --variants where missing; "
                   "default shooting,shooting-noproof)")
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
    audit_opts = None
    if args.audit > 0:
        from swarmocp.audit import AuditOptions
        audit_opts = AuditOptions(starts=args.audit_starts)

    def wants_audit(i: int, v: str) -> bool:
        return (audit_opts is not None and i < args.audit and v in audit_variants
                and VARIANTS[v]["method"] != "paper")

    cases = args.cases.split(",")
    alphas = [float(a) for a in args.alphas.split(",")]
    variants = list(dict.fromkeys(filter(None, args.variants.split(","))))
    for v in variants:
        if v not in VARIANTS:
            p.error(f"unknown variant {v!r}; expected some of {list(VARIANTS)}")
    rev = None if args.baseline == "none" else args.baseline
    base_variants: list[str] = []
    baseline = None
    if rev is not None:
        base_variants = list(dict.fromkeys(filter(None, args.baseline_variants.split(","))))
        for v in base_variants:
            if v not in VARIANTS or VARIANTS[v]["method"] == "paper":
                p.error(f"--baseline-variants: {v!r} is not a solve_open_loop variant; expected "
                        f"some of {[k for k, o in VARIANTS.items() if o['method'] != 'paper']}")
        variants += [v for v in base_variants if v not in variants]
        try:
            baseline = _baseline.Baseline(rev)
        except ValueError as exc:
            p.error(str(exc))
    commit = None if baseline is None else baseline.commit
    journal = Path(args.journal)
    journal.parent.mkdir(parents=True, exist_ok=True)
    done: dict[tuple, dict[str, Any]] = {}
    bdone: dict[tuple, dict[str, Any]] = {}  # the baseline's, of this --baseline's commit only
    code = _code_digest()
    states: dict[tuple[str, int], str] = {}  # (case, index) -> digest of this run's state
    for case in cases:
        X1, X2 = sample_states(get_case(case).n_vertices, args.n, seed=args.seed)
        for i in range(args.n):
            states[(case, i)] = _state_digest(X1[i], X2[i])
    stale = 0
    if journal.exists():
        for line in journal.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                if "certificate" not in r:  # written before certificates had kinds
                    continue
                key = (r["case"], r["alpha"], r["index"], r["variant"])
                # only a record of this run's state (seed, n) and, for this code's side,
                # of this code is resumed from: a journal of another run is not mixed in
                if r.get("state") != states.get((r["case"], r["index"])) or (
                        "baseline_commit" not in r and r.get("code") != code):
                    stale += 1
                elif "baseline_commit" not in r:
                    done[key] = r
                elif r["baseline_commit"] == commit:
                    bdone[key] = r
    if stale:
        print(f"bench_ground_truth: {stale} record(s) of {journal} are of other states or "
              "code (another --seed or --n, or changed sources): not reused", file=sys.stderr)
    bvp_options = {"max_nodes": args.bvp_max_nodes}
    jobs = []
    for case in cases:
        M = get_case(case).n_vertices
        X1, X2 = sample_states(M, args.n, seed=args.seed)
        for alpha in alphas:
            # interleaved (every variant on state i, then the baseline's on state i, then
            # state i + 1), so that a change in the machine's load during the run affects
            # all variants and both revisions alike
            for i in range(args.n):
                for side, vs in (("new", variants), ("baseline", base_variants)):
                    for v in vs:
                        bvp = VARIANTS[v]["method"] in BVP_METHODS
                        if bvp and args.bvp_n is not None and i >= args.bvp_n:
                            continue
                        jobs.append((case, alpha, i, v, side, X1[i], X2[i]))
    # a certified record without the audit it now needs is solved again (deterministic)
    todo = [j for j in jobs
            if (j[4] == "baseline" and j[:4] not in bdone)
            or (j[4] == "new" and (j[:4] not in done or (
                wants_audit(j[2], j[3]) and done[j[:4]]["success"]
                and "audit" not in done[j[:4]])))]
    try:
        from tqdm import tqdm
        bar = tqdm(total=len(todo), disable=args.no_progress or not sys.stderr.isatty(),
                   file=sys.stderr)
    except ImportError:  # pragma: no cover
        bar = None
    from swarmocp.cli.common import Terminated, raise_on_sigterm

    old_sigterm = signal.getsignal(signal.SIGTERM)
    raise_on_sigterm()  # a SIGTERM stops as Ctrl-C does: the worker and worktree are removed
    try:
        warm_up_s = _warm_up() if todo else None
        with journal.open("a") as fh, ExitStack() as stack:
            worker, base_warm_up_s = None, None
            for case, alpha, i, v, side, x1, x2 in todo:
                if side == "new":
                    rec = _record(case, alpha, i, v, x1, x2, bvp_options,
                                  audit_opts if wants_audit(i, v) else None)
                    done[(case, alpha, i, v)] = rec
                else:
                    assert baseline is not None
                    if worker is None:  # started at the first baseline solve still to do
                        stack.enter_context(baseline)
                        worker = stack.enter_context(baseline.worker(__file__, "--worker"))
                    rec = worker.request({"case": case, "alpha": alpha, "index": i,
                                          "variant": v, "x1": x1.tolist(), "x2": x2.tolist(),
                                          "bvp_options": bvp_options})
                    baseline.check_imported([rec["swarmocp_file"]])
                    base_warm_up_s = rec.pop("warm_up_s", base_warm_up_s)
                    rec.update(baseline_rev=rev, baseline_commit=commit)
                    bdone[(case, alpha, i, v)] = rec
                rec.update(state=states[(case, i)])
                if side == "new":
                    rec.update(code=code)
                fh.write(json.dumps(rec) + "\n")
                fh.flush()
                if bar is not None:
                    bar.update()
                    bar.set_postfix_str(f"{case} a={alpha:g} {v}"
                                        + (f" @{rev}" if side == "baseline" else ""))
    except KeyboardInterrupt as exc:
        kind = "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted"
        print(f"bench_ground_truth: {kind}; the solves finished so far are in {journal} (a "
              "rerun resumes from it); no summary written", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
    finally:
        try:
            signal.signal(signal.SIGTERM, old_sigterm)
        except ValueError:  # not the main thread: raise_on_sigterm changed nothing
            pass
        if bar is not None:
            bar.close()
    summary: dict[str, Any] = {
        "n": args.n, "bvp_n": args.bvp_n, "seed": args.seed, "warm_up_s": warm_up_s,
        "baseline": None if baseline is None else {"rev": rev, "commit": commit,
                                                   "variants": base_variants,
                                                   "warm_up_s": base_warm_up_s},
        "rows": []}
    header = (f"{'case':<12} {'alpha':>5} {'method':<20} {'n':>4} {'PMP':>6} {'cert':>6} "
              f"{'pure':>6} {'mixed':>6} {'J1':>8} {'J2':>8} {'med s':>7} {'max s':>7} "
              f"{'ratio':>6} {'cpu s':>6} {'-proof':>7} {'ratio':>6} {'proved':>6} "
              f"{'proof s':>7} {'/paper':>6}  failures")
    print(header)
    print("-" * len(header))
    for case in cases:
        for alpha in alphas:
            stats, by_v = {}, {}
            for v in variants:
                rows = [r for k, r in done.items() if k[0] == case and k[1] == alpha
                        and k[3] == v and k[2] < args.n]
                if not rows:
                    continue
                by_v[v] = rows
                if VARIANTS[v]["method"] == "paper":
                    stats[v] = _paper_summary(rows)
                    continue
                stats[v] = _summary(rows)
                if (aud := _audit_summary(rows)) is not None:
                    stats[v]["audit"] = aud
            ref = stats.get("solve_bvp", {}).get("median_time")
            for v, s in stats.items():
                ratio = s["median_time"] / ref if ref else float("nan")
                ratio_np = (s["median_time_without_proof"] / ref
                            if ref and "median_time_without_proof" in s else float("nan"))
                # this variant's median over the paper's, on the states both ran
                rp, n_rp = (_ratio_on_common(by_v[v], by_v["paper"]) if "paper" in by_v
                            else (float("nan"), 0))
                s.update({"case": case, "alpha": alpha, "variant": v, "ratio_to_solve_bvp":
                          ratio, "ratio_without_proof_to_solve_bvp": ratio_np,
                          "ratio_to_paper": rp, "n_common_paper": n_rp})
                brows = [r for k, r in bdone.items() if k[0] == case and k[1] == alpha
                         and k[3] == v and k[2] < args.n] if v in base_variants else []
                if brows:
                    s["baseline"] = {"rev": rev, "commit": commit, **_summary(brows)}
                    s["comparison"] = _baseline.compare_records(
                        {r["index"]: r for r in by_v[v]}, {r["index"]: r for r in brows},
                        "wall_time")
                summary["rows"].append(s)
                print(_table_row(s))
    compared = [s for s in summary["rows"] if "comparison" in s]
    if compared:
        print(f"\nbaseline {rev} ({commit[:12]}) on the same states, interleaved state by "
              f"state (ratio: {rev}'s median over this code's; max|dJ|: where both certified)")
        bh = (f"{'case':<12} {'alpha':>5} {'method':<20} {'n':>4} {'med s':>7} "
              f"{'base s':>7} {'ratio':>6} {'max|dJ|':>8} {'differ':>6} {'status':>6} "
              f"{'kind':>6} {'cert':>6}  baseline failures")
        print(bh)
        print("-" * len(bh))
        for s in compared:
            c, b = s["comparison"], s["baseline"]
            fails = {k: n for k, n in b["statuses"].items() if not k.startswith("CERTIFIED")}
            print(f"{s['case']:<12} {s['alpha']:>5g} {s['variant']:<20} {c['n_common']:>4} "
                  f"{s['median_time']:>7.3f} {b['median_time']:>7.3f} "
                  f"{_fmt(c['ratio'], '.2f'):>6} {_fmt(c['max_payoff_diff'], '.1e'):>8} "
                  f"{c['n_payoffs_differ']:>6} {c['same_status']:>6} "
                  f"{c['same_equilibrium_kind']:>6} {c['same_certificate']:>6}  {fails or ''}")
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
