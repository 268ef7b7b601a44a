"""Benchmark the PINN: train with a preset, play its closed-loop policy, compare with ground truth.

Reports, per case, the paper's Table I columns (mean ``V̂_i - V_i``, with its
standard error over the evaluation states), the mean
``|V_NN(z0, 0) - V_i|`` (the paper's Fig. 2), the Nash gap of the closed-loop
outcome (swarmocp's best response against the realized controls), the HJI
residual on held-out points and the training wall time and steps.

Ground truth: the closed form ``d* tanh(alpha d*)`` for two regions; otherwise
a ground-truth dataset (``--truth FILE.h5``) or, without one,
``swarmocp.solve_open_loop`` on the fly (certified samples only; the
``solve_bvp`` method gives the paper's uncertified PMP comparison).

    python benchmarks/bench_pinn.py --case two-region --config quick --json
    python benchmarks/bench_pinn.py --case four-region --n 150 --truth four.h5
    python benchmarks/bench_pinn.py --case four-region --model M.pt --truth BIG.h5 --n 1500 \
        --gap-states 0      # a saved model on a larger held-out set
    python benchmarks/bench_pinn.py --case four-region --config FILE.toml --data TRAIN.h5 \
        --train-seeds 0,1 --validation VAL.h5 --truth EVAL.h5   # best of two seeds
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from _meta import run_metadata

import swarmocp as so


def closed_form_two_region(game: so.SwarmGame, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """``d* tanh(alpha d*)``, ``d* = 1 - exp(-T u_max) (1 - |x0 - y0|)`` for both players."""
    u_max = game.graph.u_max[0]
    d = 1.0 - np.exp(-game.horizon * u_max) * (1.0 - np.abs(x1[:, 0] - x2[:, 0]))
    v = d * np.tanh(game.alpha * d)
    return np.stack([v, v], -1)


def ground_truth(game: so.SwarmGame, n: int, seed: int, truth: str | None, method: str,
                 progress: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
    """Initial states ``(k, M)`` x2 and their equilibrium values ``(k, 2)`` (certified only)."""
    two = game.n_vertices == 2 and game.graph.u_min == (0.0, 0.0) and len(
        set(game.graph.u_max)) == 1
    if truth is None and two:
        x1, x2 = so.sample_states(2, n, seed=seed)
        return x1, x2, closed_form_two_region(game, x1, x2), {"source": "closed form", "n": n}
    if truth is not None:
        from swarmocp.dataset import load_dataset

        ds = load_dataset(truth)
        if ds.game.to_toml() != game.to_toml():
            raise ValueError(f"--truth {truth!r} holds game {ds.game.name!r}, not {game.name!r}")
        keep = np.flatnonzero(ds.done & ds.certified)[:n]
        return (ds.x1_0[keep], ds.x2_0[keep], ds.payoffs[keep],
                {"source": f"dataset {truth}", "n": int(ds.n), "certified": int(keep.size)})
    import importlib

    from tqdm.auto import tqdm

    solve_open_loop = getattr(so, "solve_open_loop", None) or importlib.import_module(
        "swarmocp.groundtruth").solve_open_loop

    x1, x2 = so.sample_states(game.n_vertices, n, seed=seed)
    vals = np.full((n, 2), np.nan)
    ok = np.zeros(n, bool)
    t0 = time.perf_counter()
    for i in tqdm(range(n), desc=f"ground truth ({method})", file=sys.stderr,
                  disable=not progress):
        if method == "solve_bvp":
            # the paper's comparison: the converged smoothed PMP solution as it stands
            # (made exact by the hard-law sweep), no best responses, equilibrium or not
            r = solve_open_loop(game, x1[i], x2[i], method="solve_bvp", certify=False,
                                guesses=("gradient",))
            ok[i] = bool(r.diagnostics.get("pmp_converged")) and bool(
                np.all(np.isfinite(r.payoffs)))
        else:
            r = solve_open_loop(game, x1[i], x2[i],
                                method="solve_bvp" if method == "solve_bvp+cert" else method)
            ok[i] = bool(r.success)
        vals[i] = r.payoffs
    source = ("solve_open_loop(method='solve_bvp', certify=False)" if method == "solve_bvp"
              else f"solve_open_loop(method={method!r})")
    info = {"source": source, "n": n,
            "accepted (converged PMP solutions)" if method == "solve_bvp" else "certified":
            int(ok.sum()),
            "wall_time_s": time.perf_counter() - t0}
    return x1[ok], x2[ok], vals[ok], info


def heldout_residual(model: Any, game: so.SwarmGame, n: int, seed: int) -> dict[str, Any]:
    x1, x2 = so.sample_states(game.n_vertices, n, seed=seed)
    t = np.random.default_rng(seed).uniform(0.0, game.horizon, n)
    r = model.residual(t, x1, x2)
    out = {"n": n, "rms": np.sqrt((r ** 2).mean(0)).tolist(),
           "mean_abs": np.abs(r).mean(0).tolist()}
    if game.n_vertices == 2:  # away from the value's kink at x = y
        far = np.abs(x1[:, 0] - x2[:, 0]) > 0.02
        out["rms_away_from_kink"] = np.sqrt((r[far] ** 2).mean(0)).tolist()
    return out


def run_case(case: str, args: argparse.Namespace) -> dict[str, Any]:
    from pinn import load_config, load_model, supervision_from_dataset, train
    from swarmocp.evaluate import evaluate_policy

    game = so.get_case(case, alpha=args.alpha) if args.alpha else so.get_case(case)
    progress = not args.no_progress and sys.stderr.isatty()
    n = args.n or (1000 if game.n_vertices == 2 else 150)
    x1, x2, V, truth_info = ground_truth(game, n, args.seed, args.truth, args.truth_method,
                                         progress)
    if args.model:
        model, train_info = load_model(args.model), {"loaded": args.model}
    else:
        cfg = load_config(args.config, game)
        if args.steps is not None:
            cfg = cfg.replace(steps=args.steps)
        if args.device is not None:
            cfg = cfg.replace(device=args.device)
        if args.train_seed is not None:
            cfg = cfg.replace(seed=args.train_seed)
        data = (supervision_from_dataset(args.data.split(","), game) if args.data
                else None)
        if args.train_seeds:
            from pinn import train_best_of

            if not args.validation:
                raise SystemExit("--train-seeds needs --validation DATASET.h5")
            sel = train_best_of(game, cfg, [int(v) for v in args.train_seeds.split(",")],
                                validation=args.validation, n_validation=args.validation_n,
                                data=data, dt=args.dt, progress=progress)
            model = sel.model
            train_info = {"preset": args.config, "steps": cfg.total_steps,
                          # every seed's training and validation rollout, one after the other
                          "wall_time_s": sel.wall_time_s, "selection": sel.to_dict(),
                          "device": sel.result.device if sel.result is not None else cfg.device,
                          "validation": args.validation, "config": cfg.to_dict()}
        else:
            res = train(game, cfg, data=data, progress=progress)
            model = res.model()
            last = next(h for h in reversed(res.history) if h["phase"] != "lbfgs")
            train_info = {"preset": args.config, "steps": res.steps,
                          "wall_time_s": res.wall_time_s, "device": res.device,
                          "final_loss": last["loss"], "lbfgs_steps": cfg.lbfgs_steps,
                          "lbfgs_loss": res.lbfgs_loss, "config": cfg.to_dict()}
        if args.save_model:
            model.save(args.save_model)
    k = x1.shape[0]
    n_gap = min(args.gap_states, k)
    ev = evaluate_policy(game, model, x1, x2, dt=args.dt, nash_gaps=False)
    gaps = evaluate_policy(game, model, x1[:n_gap], x2[:n_gap], dt=args.dt,
                           nash_gaps=n_gap > 0, progress=progress) if n_gap else None
    diff = ev.payoffs - V
    v_nn = model.value(0.0, x1, x2)
    out = {
        "case": case, "alpha": game.alpha, "horizon": game.horizon, "states": k,
        "truth": truth_info, "train": train_info,
        "dt": args.dt, "rollout": ev.method,
        "mean_truth": V.mean(0).tolist(), "mean_closed_loop": ev.payoffs.mean(0).tolist(),
        "mean_gap_closed_loop_minus_truth": diff.mean(0).tolist(),
        # sampling error of that mean over the evaluation states (losses are concentrated
        # on few states, so a 150-state mean is uncertain by about +-0.002 in four-region)
        "stderr_gap_closed_loop_minus_truth": (diff.std(0, ddof=1) / np.sqrt(k)).tolist()
        if k > 1 else [float("nan")] * 2,
        "median_gap_closed_loop_minus_truth": np.median(diff, 0).tolist(),
        "min_gap_closed_loop_minus_truth": diff.min(0).tolist(),
        "mean_abs_value_error_t0": np.abs(v_nn - V).mean(0).tolist(),
        "heldout_residual": heldout_residual(model, game, 4096, args.seed + 99),
        "rollout_s": ev.rollout_s,
    }
    if gaps is not None:
        out["nash_gap"] = {"states": n_gap, "mean": float(np.nanmean(gaps.nash_gap)),
                           "max": float(np.nanmax(gaps.nash_gap)),
                           "mean_gain_per_player": np.nanmean(gaps.gains, 0).tolist(),
                           "wall_time_s": gaps.gap_s}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", action="append", choices=sorted(so.CASES),
                   help="case(s) to run (repeatable; default two-region)")
    p.add_argument("--config", default="quick", help="preset or TOML file (default quick)")
    p.add_argument("--steps", type=int, help="override the preset's Adam steps")
    p.add_argument("--train-seed", type=int, help="override the preset's training seed")
    p.add_argument("--train-seeds", help="train once per seed (comma-separated) and keep the "
                   "best on --validation (pinn.train_best_of)")
    p.add_argument("--validation", help="certified validation dataset for --train-seeds "
                   "(disjoint from --truth)")
    p.add_argument("--validation-n", type=int, help="validation states (default all)")
    p.add_argument("--device", help="auto, cpu, cuda (default: the config's)")
    p.add_argument("--alpha", type=float, help="temperature (default: the case's)")
    p.add_argument("--n", type=int, help="evaluation states (default 1000 / 150)")
    p.add_argument("--seed", type=int, default=2024, help="seed of the evaluation states")
    p.add_argument("--dt", type=float, default=0.01, help="closed-loop simulator step")
    p.add_argument("--gap-states", type=int, default=50,
                   help="states whose Nash gap is computed (0: none)")
    p.add_argument("--truth", help="ground-truth dataset file (default: closed form or "
                   "solve_open_loop on the fly)")
    p.add_argument("--truth-method", default="shooting",
                   choices=("shooting", "solve_bvp", "solve_bvp+cert"),
                   help="without --truth: certified equilibria from the default method "
                   "(shooting), the paper's uncertified solve_bvp PMP solutions (solve_bvp: "
                   "the converged ones, whether equilibria or not), or solve_bvp candidates "
                   "certified by best responses (solve_bvp+cert)")
    p.add_argument("--data", help="dataset(s) for the supervised/hybrid loss "
                   "(comma-separated paths are concatenated)")
    p.add_argument("--model", help="evaluate this saved model instead of training")
    p.add_argument("--save-model", help="write the trained model here")
    p.add_argument("--out", help="also write the JSON results to this file")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", action="store_true", help="print JSON only")
    args = p.parse_args(argv)
    results = [run_case(c, args) for c in (args.case or ["two-region"])]
    meta = run_metadata(seed={"evaluation": args.seed, "train": args.train_seed,
                              "train_seeds": args.train_seeds}, config=vars(args))
    if len(results) == 1:
        results[0]["meta"] = meta
    text = json.dumps({"results": results, "meta": meta} if len(results) > 1 else results[0],
                      indent=2)
    if args.out:
        Path(args.out).write_text(text + "\n", encoding="utf-8")
    if args.json:
        print(text)
        return 0
    for r in results:
        tr = r["train"]
        print(f"{r['case']} (alpha={r['alpha']:g}, {r['states']} states, truth: "
              f"{r['truth']['source']}, rollout {r['rollout']} dt={r['dt']})")
        if "steps" in tr:
            print(f"  training: {tr['steps']} steps in {tr['wall_time_s']:.1f} s on "
                  f"{tr['device']}")
        for sc in tr.get("selection", {}).get("scores", []):
            print(f"    seed {sc['seed']}: validation mean(V̂_i - V_i) {sc['mean_gap'][0]:+.5f} / "
                  f"{sc['mean_gap'][1]:+.5f}, trained in {sc['train_time_s']:.1f} s")
        if "selection" in tr:
            print(f"    kept seed {tr['selection']['seed']} (time above: all seeds)")
        g = r["mean_gap_closed_loop_minus_truth"]
        print(f"  mean V_i: truth {r['mean_truth'][0]:.4f} / {r['mean_truth'][1]:.4f}, "
              f"closed loop {r['mean_closed_loop'][0]:.4f} / {r['mean_closed_loop'][1]:.4f}")
        se = r["stderr_gap_closed_loop_minus_truth"]
        print(f"  mean(V̂_i - V_i): {g[0]:+.5f} / {g[1]:+.5f} (standard error over the states "
              f"{se[0]:.5f} / {se[1]:.5f})")
        e = r["mean_abs_value_error_t0"]
        print(f"  mean |V_NN(z0,0) - V_i|: {e[0]:.5f} / {e[1]:.5f}")
        h = r["heldout_residual"]
        print(f"  held-out HJI residual RMS: {h['rms'][0]:.4f} / {h['rms'][1]:.4f}")
        if "nash_gap" in r:
            ng = r["nash_gap"]
            print(f"  Nash gap over {ng['states']} states: mean {ng['mean']:.5f}, "
                  f"max {ng['max']:.5f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
