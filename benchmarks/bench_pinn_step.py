"""Cost of one PINN training step of the default recipe, per game (no training data).

The default recipe's rule (docs/pinn.md) keeps the Adam step count constant from
five regions on because a step costs about the same there; this script measures
that: for each ``--game`` it builds :func:`pinn.default_recipe`'s config, trains
20 warm-up steps, then times ``--steps`` steps (HJI loss only, seed 0) with
``--threads`` torch threads, and prints milliseconds per step.

    python benchmarks/bench_pinn_step.py --game examples/line-5.toml \
        --game examples/star-7.toml --game examples/grid-3x3.toml --threads 1
"""

from __future__ import annotations

import argparse
import json
import time

from _meta import run_metadata


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--game", action="append", required=True, help="game TOML (repeatable)")
    ap.add_argument("--steps", type=int, default=300, help="timed Adam steps per game")
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    ap.add_argument("--out", help="write the results as JSON here")
    args = ap.parse_args()
    if args.steps < 1 or args.threads < 1:
        ap.error(f"--steps and --threads must be >= 1; got {args.steps}, {args.threads}")
    import torch

    import swarmocp as so
    from pinn import default_recipe
    from pinn.train import train

    torch.set_num_threads(args.threads)
    rows = []
    for path in args.game:
        game = so.SwarmGame.from_toml(path)
        cfg = default_recipe(game).config.replace(seed=0)
        train(game, cfg.replace(steps=20), progress=False)
        t0 = time.perf_counter()
        train(game, cfg.replace(steps=args.steps), progress=False)
        ms = (time.perf_counter() - t0) / args.steps * 1000
        rows.append({"game": path, "M": game.n_vertices, "E": game.n_edges,
                     "network": f"{cfg.width}x{cfg.depth}", "ms_per_step": ms})
        print(f"{path}: M = {game.n_vertices}, E = {game.n_edges}, {cfg.width}x{cfg.depth}, "
              f"{args.threads} thread(s): {ms:.1f} ms per step")
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"rows": rows, "meta": run_metadata(seed=0, config=vars(args))}, f,
                      indent=2)


if __name__ == "__main__":
    main()
