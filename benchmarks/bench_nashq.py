"""Benchmark the Nash double-DQN baseline: stage-game solvers, training time, Table I.

Parts (``--parts``, comma-separated; default all):

* ``stage``: stage games solved per second, nashpy's support enumeration one
  game at a time vs :func:`nashq.solve_stage_batch` (4x4), agreement of the
  selected equilibria; the batched Lemke-Howson method on 16x16 games.
* ``two-region``: train (``--config``, default ``paper``), then the paper's
  Table I column: mean ``V̂_i - V_i`` over ``--n2`` (1000) uniform states against
  the closed form ``d* tanh(alpha d*)``; closed-loop Nash gaps
  (:func:`swarmocp.nash_gap` of the realized controls) on ``--gap-states``
  of them; a uniformly random policy for scale.
* ``four-region``: the same on ``--n4`` (150) states against certified
  open-loop Nash ground truth from :func:`swarmocp.solve_open_loop` (or a
  dataset, ``--truth4 FILE.h5``). The paper did not run this case.

    python benchmarks/bench_nashq.py --json --out /tmp/bench_nashq
    python benchmarks/bench_nashq.py --parts stage
    python benchmarks/bench_nashq.py --parts four-region --config quick --episodes4 600
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from _meta import run_metadata

import swarmocp as so

PAPER_TABLE_I = {"two-region": {"V": [0.697, 0.697], "nash_dqn_gap": [-0.162, -0.281]}}


def bench_stage(n_games: int, seed: int) -> dict[str, Any]:
    import nashpy

    from nashq import is_equilibrium, solve_stage, solve_stage_batch

    rng = np.random.default_rng(seed)
    A, B = rng.normal(size=(2, n_games, 4, 4))
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        found = [len(list(nashpy.Game(A[k], B[k]).support_enumeration(tol=1e-12)))
                 for k in range(n_games)]
    nashpy_s = (time.perf_counter() - t) / n_games
    solve_stage_batch(A[:8], B[:8])  # warm caches
    t = time.perf_counter()
    batch = solve_stage_batch(A, B, method="support")
    batch_s = (time.perf_counter() - t) / n_games
    mb = []
    for k in range(0, n_games - 63, 64):
        t = time.perf_counter()
        solve_stage_batch(A[k:k + 64], B[k:k + 64], method="support")
        mb.append((time.perf_counter() - t) / 64)
    same = 0
    for k in range(n_games):
        one = solve_stage(A[k], B[k], method="support")
        same += int(np.allclose(one.sigma1, batch.sigma1[k], atol=1e-12)
                    and np.allclose(one.sigma2, batch.sigma2[k], atol=1e-12)
                    and one.status == batch.status[k])
    status = np.bincount(batch.status, minlength=5).tolist()
    A16, B16 = rng.normal(size=(2, n_games, 16, 16))
    t = time.perf_counter()
    sol16 = solve_stage_batch(A16, B16)
    lh_s = (time.perf_counter() - t) / n_games
    pure16 = float(np.mean((sol16.sigma1.max(1) == 1) & (sol16.sigma2.max(1) == 1)))
    return {
        "n_games": n_games,
        "4x4": {"nashpy_support_enumeration_games_per_s": 1.0 / nashpy_s,
                "batched_games_per_s": 1.0 / batch_s,
                "batched_minibatch64_games_per_s": 1.0 / float(np.mean(mb)) if mb else None,
                "speedup": nashpy_s / batch_s,
                "speedup_minibatch64": nashpy_s / float(np.mean(mb)) if mb else None,
                "same_selected_equilibrium": same,
                "nashpy_equilibria_found_histogram": np.bincount(found).tolist(),
                "status_counts": dict(zip(["unique", "multiple", "even", "fallback",
                                           "approximate"], status, strict=True)),
                "verified": int(np.sum(is_equilibrium(A, B, batch.sigma1, batch.sigma2)))},
        "16x16": {"method": sol16.method, "batched_games_per_s": 1.0 / lh_s,
                  "fraction_pure": pure16,
                  "verified": int(np.sum(is_equilibrium(A16, B16, sol16.sigma1,
                                                        sol16.sigma2))),
                  "support_pairs": 601080389,
                  "note": "support enumeration intractable (6e8 support pairs); nashpy's "
                          "lemke_howson mis-sizes results / does not terminate on float 16x16 "
                          "games, so it is not timed"},
    }


def closed_form(game: so.SwarmGame, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    u_max = game.graph.u_max[0]
    d = 1.0 - np.exp(-game.horizon * u_max) * (1.0 - np.abs(x1[:, 0] - x2[:, 0]))
    v = d * np.tanh(game.alpha * d)
    return np.stack([v, v], -1)


def open_loop_truth(game: so.SwarmGame, n: int, seed: int, truth: str | None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
    if truth is not None:
        from swarmocp.dataset import load_dataset

        ds = load_dataset(truth)
        if ds.game.to_toml() != game.to_toml():
            raise ValueError(f"--truth4 {truth!r} holds game {ds.game.name!r} (alpha "
                             f"{ds.game.alpha}), not {game.name!r} (alpha {game.alpha})")
        keep = np.flatnonzero(ds.done & ds.certified)[:n]
        return (ds.x1_0[keep], ds.x2_0[keep], ds.payoffs[keep],
                {"source": f"dataset {truth}", "certified": int(keep.size)})
    x1, x2 = so.sample_states(game.n_vertices, n, seed=seed)
    t = time.perf_counter()
    res = [so.solve_open_loop(game, x1[i], x2[i]) for i in range(n)]
    ok = np.array([r.success for r in res])
    V = np.array([r.payoffs for r in res])
    return (x1[ok], x2[ok], V[ok],
            {"source": "swarmocp.solve_open_loop (certified only)", "n": n,
             "certified": int(ok.sum()), "solve_s": time.perf_counter() - t})


def random_policy(game: so.SwarmGame, seed: int) -> so.FeedbackPolicy:
    from nashq import control_vertices

    acts = control_vertices(game)
    rng = np.random.default_rng(seed)

    def fn(t: float, x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        shape = np.shape(x1)[:-1]
        return acts[rng.integers(0, len(acts), shape)], acts[rng.integers(0, len(acts), shape)]

    return so.FeedbackPolicy(fn, name="uniform-random")


def bench_case(case: str, alpha: float, config: str, episodes: int | None, n: int,
               gap_states: int, seed: int, truth: str | None, out: Path | None,
               progress: bool) -> dict[str, Any]:
    from nashq import load_config, train
    from swarmocp.evaluate import evaluate_policy

    game = so.get_case(case, alpha=alpha)
    cfg = load_config(config)
    if episodes is not None:
        cfg = cfg.replace(episodes=episodes)
    outdir = out / f"{case}-a{alpha:g}" if out is not None else None
    result = train(game, cfg, out=outdir, progress=progress)
    policy = result.policy()
    if case == "two-region":
        x1, x2 = so.sample_states(2, n, seed=seed)
        V, truth_meta = closed_form(game, x1, x2), {"source": "closed form", "n": n}
    else:
        x1, x2, V, truth_meta = open_loop_truth(game, n, seed, truth)
    gap_idx = np.arange(min(gap_states, len(x1)))
    ev = evaluate_policy(game, policy, x1, x2, dt=policy.dt, nash_gaps=gap_states > 0,
                         gap_indices=gap_idx, progress=progress)
    rnd = so.simulate(game, random_policy(game, seed), x1, x2, dt=policy.dt).payoffs
    diff = ev.payoffs - V
    gaps = ev.nash_gap[gap_idx] if gap_states > 0 else np.array([np.nan])
    report = {
        "case": case, "alpha": alpha, "config": config, "config_values": cfg.to_dict(),
        "train_wall_s": result.wall_time, "episodes": result.episodes,
        "env_steps": result.env_steps, "updates": result.updates,
        "truth": truth_meta, "n_states": len(x1),
        "mean_V": V.mean(0).tolist(), "mean_V_hat": ev.payoffs.mean(0).tolist(),
        "mean_V_hat_minus_V": diff.mean(0).tolist(),
        "median_V_hat_minus_V": np.median(diff, 0).tolist(),
        "random_policy_mean_payoff": rnd.mean(0).tolist(),
        "nash_gap_states": len(gap_idx) if gap_states > 0 else 0,
        "nash_gap_mean": float(np.nanmean(gaps)), "nash_gap_median": float(np.nanmedian(gaps)),
        "nash_gap_max": float(np.nanmax(gaps)), "rollout_s": ev.rollout_s, "gap_s": ev.gap_s,
    }
    if case in PAPER_TABLE_I:
        report["paper"] = PAPER_TABLE_I[case]
    return report


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--parts", default="stage,two-region,four-region")
    p.add_argument("--config", default="paper", help="nashq preset or TOML (default: paper)")
    p.add_argument("--config4", help="config for four-region (default: --config)")
    p.add_argument("--episodes2", type=int, help="override the two-region config's episodes")
    p.add_argument("--episodes4", type=int, help="override the four-region config's episodes")
    p.add_argument("--n2", type=int, default=1000)
    p.add_argument("--n4", type=int, default=150)
    p.add_argument("--alpha2", type=float, default=1.0)
    p.add_argument("--alpha4", type=float, default=1.0)
    p.add_argument("--gap-states", type=int, default=100,
                   help="states (first k) that get a closed-loop Nash gap")
    p.add_argument("--stage-games", type=int, default=256)
    p.add_argument("--truth4", help="ground-truth dataset (HDF5) for four-region")
    p.add_argument("--seed", type=int, default=2024, help="evaluation-state seed")
    p.add_argument("--out", type=Path, help="directory for models and logs")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    parts = [s.strip() for s in args.parts.split(",") if s.strip()]
    unknown = set(parts) - {"stage", "two-region", "four-region"}
    if unknown:
        p.error(f"unknown part(s) {sorted(unknown)}")
    progress = not args.no_progress and sys.stderr.isatty()
    report: dict[str, Any] = {"machine_note": "timings on a shared 2-core CPU unless stated"}
    if "stage" in parts:
        report["stage"] = bench_stage(args.stage_games, args.seed)
        if not args.json:
            print(json.dumps(report["stage"], indent=2), flush=True)
    if "two-region" in parts:
        report["two-region"] = bench_case("two-region", args.alpha2, args.config, args.episodes2,
                                          args.n2, args.gap_states, args.seed, None, args.out,
                                          progress)
        if not args.json:
            print(json.dumps(report["two-region"], indent=2), flush=True)
    if "four-region" in parts:
        report["four-region"] = bench_case("four-region", args.alpha4,
                                           args.config4 or args.config, args.episodes4,
                                           args.n4,
                                           args.gap_states, args.seed, args.truth4, args.out,
                                           progress)
        if not args.json:
            print(json.dumps(report["four-region"], indent=2), flush=True)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        report["meta"] = run_metadata(seed=args.seed, config=vars(args))
        (args.out / "bench_nashq.json").write_text(json.dumps(report, indent=2))
    if args.json:
        print(json.dumps(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
