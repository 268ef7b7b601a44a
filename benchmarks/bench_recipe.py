"""Run the default PINN recipe on a game and record its time and held-out accuracy.

    python benchmarks/bench_recipe.py --game examples/line-5.toml
    python benchmarks/bench_recipe.py --case four-region [--alpha 0.5] [--name four]
    python benchmarks/bench_recipe.py --game G.toml --n-train 300 --steps 5000   # reduced
    python benchmarks/bench_recipe.py --game G.toml --save-model m.pt            # keep the model

Writes ``benchmarks/results/recipe_<name>_<date>.json`` (or ``--out``): the
recipe (``pinn.default_recipe``, with any reduction given here, which makes it
``"custom"``), the kept seed and each seed's validation score, the held-out
``mean(V̂_i - V_i)`` per player with its standard error and state count, and
the wall and CPU seconds of every stage (ground truth, loading, training and
selection, held-out evaluation), the peak resident memory of this process and of
its largest worker process (``peak_rss_mb``), plus the run's metadata under
``"meta"``.
Add a row for the file to ``benchmarks/results/INDEX.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _meta import run_metadata


def _peak_rss_mb() -> dict[str, float]:
    """Peak resident set sizes (MiB, Linux ``ru_maxrss`` in KiB): this process, and the
    largest of its finished child processes (dataset workers, parallel seeds)."""
    return {"self": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "largest_child": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--game", help="game TOML file")
    g.add_argument("--case", help="preset case (two-region, four-region, ten-region)")
    p.add_argument("--alpha", type=float, help="with --case: the temperature")
    p.add_argument("--name", help="result name (default: the game's name)")
    p.add_argument("--cache-dir", help="ground-truth cache (default: the recipe's)")
    p.add_argument("--workers", type=int, help="dataset workers and seeds at once")
    p.add_argument("--n-train", type=int, help="reduce: training trajectories")
    p.add_argument("--n-validation", type=int, help="reduce: validation states")
    p.add_argument("--n-test", type=int, help="reduce: held-out states")
    p.add_argument("--steps", type=int, help="reduce: Adam steps")
    p.add_argument("--seeds", help="comma-separated training seeds")
    p.add_argument("--pool", help="an existing (possibly unfinished) dataset of the game, seed 0, "
                   "instead of the cache: its finished samples of each block count")
    p.add_argument("--out", help="result JSON (default: benchmarks/results/"
                   "recipe_<name>_<date>.json)")
    p.add_argument("--save-model", metavar="PATH", help="also save the kept model (for "
                   "benchmarks/pinn_diagnostics.py)")
    args = p.parse_args(argv)

    import swarmocp as so
    from pinn import default_recipe, train_recipe
    from swarmocp.cli.common import Terminated, raise_on_sigterm

    raise_on_sigterm()  # a SIGTERM stops as Ctrl-C does: the pools are stopped

    if args.game:
        game = so.SwarmGame.from_toml(args.game)
    else:
        game = so.get_case(args.case, **({"alpha": args.alpha} if args.alpha else {}))
    recipe = default_recipe(game)
    changes = {k: v for k, v in (("n_train", args.n_train), ("n_validation", args.n_validation),
                                 ("n_test", args.n_test)) if v is not None}
    if args.steps is not None:
        changes["config"] = {"steps": args.steps}
    if args.seeds:
        changes["seeds"] = tuple(int(s) for s in args.seeds.split(","))
    if changes:
        recipe = recipe.replace(**changes)
    print(recipe.describe(), file=sys.stderr)
    t0 = time.perf_counter()
    try:
        res = train_recipe(game, recipe, cache_dir=args.cache_dir, workers=args.workers,
                           pool=args.pool)
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM: the pools are stopped by now
        kind = "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted"
        print(f"bench_recipe: {kind}; a rerun with the same --cache-dir resumes the "
              "ground truth", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
    name = args.name or game.name
    out = Path(args.out) if args.out else (Path(__file__).parent / "results" /
                                           f"recipe_{name}_{time.strftime('%Y-%m-%d')}.json")
    record = {"game": name, "game_toml": game.to_toml(), **res.to_dict(),
              "total_wall_s": time.perf_counter() - t0,
              "load_average_at_end": list(os.getloadavg()),
              "peak_rss_mb": _peak_rss_mb(),
              "meta": run_metadata(seed=list(recipe.seeds), config=vars(args))}
    out.write_text(json.dumps(record, indent=2, default=str) + "\n")
    if args.save_model:
        res.model.save(args.save_model)
        print(f"saved the kept model to {args.save_model}")
    print(res.stage_table())
    print(res.accuracy_line())
    rss = record["peak_rss_mb"]
    print(f"peak resident memory: {rss['self']:.0f} MiB (this process), "
          f"{rss['largest_child']:.0f} MiB (largest worker process)")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
