"""What choosing the best of K training seeds by a validation set buys (from saved results).

Reads, per seed, three ``bench_pinn.py --out`` JSON files of the same model —
on the validation states, on the evaluation states and on a larger held-out
set — and, for every group of K seeds, takes the seed that
``pinn.train_best_of`` would keep (smallest ``max_i |mean(V̂_i - V_i)|`` on the
validation states) and reports how that choice does on the other two sets.

    python benchmarks/pinn_selection.py --k 2 \\
        --validation 'benchmarks/results/pinn_four_region_validation1000_8k_seed{s}.json' \\
        --evaluation 'benchmarks/results/pinn_four_region_8k_seed{s}.json' \\
        --heldout 'benchmarks/results/pinn_four_region_heldout1500_8k_seed{s}.json' \\
        --seeds 0,1,2,3,4
"""

from __future__ import annotations

import argparse
import itertools
import json

import numpy as np


def mean_gap(path: str) -> np.ndarray:
    with open(path) as f:
        d = json.load(f)
    r = d["results"][0] if "results" in d else d
    return np.asarray(r["mean_gap_closed_loop_minus_truth"], float)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--k", type=int, default=2, help="seeds per group")
    p.add_argument("--seeds", required=True, help="comma-separated seeds")
    p.add_argument("--validation", required=True, help="path pattern with {s}")
    p.add_argument("--evaluation", required=True, help="path pattern with {s}")
    p.add_argument("--heldout", required=True, help="path pattern with {s}")
    p.add_argument("--target", type=float, default=0.005)
    args = p.parse_args(argv)
    seeds = [int(v) for v in args.seeds.split(",")]
    sets = {"validation": args.validation, "evaluation": args.evaluation,
            "heldout": args.heldout}
    m = {s: {k: mean_gap(v.format(s=s)) for k, v in sets.items()} for s in seeds}

    def score(v: np.ndarray) -> float:
        return float(np.max(np.abs(v)))

    for s in seeds:
        print(f"seed {s}: " + "  ".join(f"{k} {m[s][k][0]:+.4f} / {m[s][k][1]:+.4f}"
                                       for k in sets))
    groups = list(itertools.combinations(seeds, args.k))
    picks = [min(g, key=lambda s: score(m[s]["validation"])) for g in groups]
    for g, c in zip(groups, picks, strict=True):
        print(f"{g} -> seed {c}: evaluation {m[c]['evaluation'][0]:+.4f} / "
              f"{m[c]['evaluation'][1]:+.4f}, held-out {m[c]['heldout'][0]:+.4f} / "
              f"{m[c]['heldout'][1]:+.4f}")
    for key in ("evaluation", "heldout"):
        single = [score(m[s][key]) <= args.target for s in seeds]
        chosen = [score(m[c][key]) <= args.target for c in picks]
        ms = np.mean([m[s][key] for s in seeds], 0)
        mc = np.mean([m[c][key] for c in picks], 0)
        print(f"{key}: single seeds within {args.target} {sum(single)}/{len(seeds)} "
              f"(mean {ms[0]:+.4f} / {ms[1]:+.4f}); best of {args.k} by validation "
              f"{sum(chosen)}/{len(picks)} (mean {mc[0]:+.4f} / {mc[1]:+.4f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
