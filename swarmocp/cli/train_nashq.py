"""``swarmocp train-nashq``: train the Nash double-DQN baseline and save it as a model."""

from __future__ import annotations

import argparse

from .common import add_game_options, game_from_args, print_json, require_torch
from .train_pinn import THREADS_HELP, parse_threads


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train-nashq", help="train the paper's Nash double-DQN baseline (needs torch)",
        description="Train two Q-networks over the joint action space (Nash Q-learning with "
        "double DQN, the paper's Algorithm 1) and save the model directory (tensors, game "
        "TOML, config JSON) for use as a policy. See docs/nashq.md.")
    add_game_options(p)
    p.add_argument("--config", default="quick", metavar="PRESET|FILE.toml",
                   help="preset (quick, paper) or a TOML file (optional `preset = ...`, then "
                   "overrides) (default: quick)")
    p.add_argument("--out", required=True, metavar="MODEL", help="model directory to write")
    p.add_argument("--episodes", type=int, help="override the config's episodes")
    p.add_argument("--seed", type=int, help="override the config's seed")
    p.add_argument("--device", help="torch device: cpu, cuda, cuda:N or auto (default: the "
                   "config's, cpu)")
    p.add_argument("--threads", type=parse_threads, metavar="N|auto", help=THREADS_HELP)
    p.add_argument("--resume", action="store_true",
                   help="continue from MODEL/checkpoint.pt (same config)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    require_torch("train-nashq", "nashq")
    from nashq import load_config, train
    from swarmocp._torch import apply_threads

    game = game_from_args(args)
    config = load_config(args.config)
    changes = {k: getattr(args, k) for k in ("episodes", "seed", "device", "threads")
               if getattr(args, k) is not None}
    if changes:
        config = config.replace(**changes)
    apply_threads(config.threads)  # for the whole command, saving the model included
    result = train(game, config, out=args.out, resume=args.resume,
                   progress=False if args.no_progress else None)
    last = result.history[-1] if result.history else {}
    summary = {"model": args.out, "game": game.name, "episodes": result.episodes,
               "env_steps": result.env_steps, "updates": result.updates,
               "wall_time_s": result.wall_time, "final_return1": last.get("return1"),
               "final_return2": last.get("return2"), "config": config.to_dict()}
    if args.json:
        print_json(summary)
    else:
        print(f"trained {game.name!r} for {result.episodes} episodes ({result.updates} "
              f"updates) in {result.wall_time:.1f} s; model written to {args.out}")
    return 0
