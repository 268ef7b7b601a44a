"""``swarmocp train-pinn``: train the HJI value network of a game and save it as a model file."""

from __future__ import annotations

import argparse

from .common import (
    add_game_options,
    check_training_outputs,
    game_from_args,
    print_json,
    require_torch,
)

#: ``--threads`` help (the rule is :func:`swarmocp._torch.auto_threads`; kept here so that
#: building the parser does not import torch).
THREADS_HELP = ("torch intra-op CPU threads: N >= 1, or auto = $OMP_NUM_THREADS if set, else 1 "
                "on machines with at most 4 usable cores and min(cores // 2, 8) on larger ones; "
                "torch's own default (one per core) oversubscribes a small shared machine "
                "(default: the config's, auto)")


def parse_threads(text: str) -> int | str:
    """``--threads`` value: ``"auto"`` or a positive integer (argparse ``type``)."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer or auto; got {text!r}")
    return n


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train-pinn", help="train a PINN for both players' feedback Nash values (needs torch)",
        description="Train a physics-informed network for the HJI values V1, V2 of a game and "
        "save it (weights, game and config in one safe file) for use as a policy. See "
        "docs/pinn.md.")
    add_game_options(p)
    p.add_argument("--recipe", choices=("default",),
                   help="the default recipe (what runs when no --config is given): certified "
                   "ground truth from the project's solver, cached by content, sized by the "
                   "graph; hybrid HJI + data loss; the better of two seeds on validation "
                   "states; prints the held-out accuracy (docs/pinn.md, 'The default recipe')")
    p.add_argument("--config", default=None, metavar="PRESET|FILE.toml",
                   help="expert mode: a preset (quick, paper) or a TOML file overriding a "
                   "preset, trained as given (no ground truth unless --data)")
    p.add_argument("--cache-dir", metavar="DIR",
                   help="recipe ground-truth cache (default: $SWARMOCP_CACHE, else "
                   "~/.cache/swarmocp)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="recipe: dataset worker processes and seeds trained at once "
                   "(default: the usable cores)")
    p.add_argument("--data", metavar="DATASET.h5", action="append",
                   help="ground-truth dataset for the supervised/hybrid loss terms "
                   "(repeat to concatenate several datasets of the same game)")
    p.add_argument("--out", required=True, metavar="MODEL.pt", help="model file to write")
    p.add_argument("--device", default=None,
                   help="auto, cpu, cuda or cuda:N (default: the config's, auto)")
    p.add_argument("--threads", type=parse_threads, metavar="N|auto", help=THREADS_HELP)
    p.add_argument("--steps", type=int, help="override the config's Adam steps")
    p.add_argument("--seed", type=int, help="override the config's seed")
    p.add_argument("--seeds", metavar="S1,S2,...",
                   help="train once per seed and keep the model whose closed loop does best "
                   "on --validation (max over players of |mean(V̂ - V)|); the time is that "
                   "of all the trainings")
    p.add_argument("--validation", metavar="DATASET.h5",
                   help="certified states of the same game for --seeds (keep them disjoint "
                   "from the states you evaluate on)")
    p.add_argument("--validation-n", type=int, metavar="N",
                   help="use the first N certified validation states (default all)")
    p.add_argument("--checkpoint", metavar="FILE", help="checkpoint file (default: MODEL.ckpt)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint")
    p.add_argument("--log", metavar="FILE.csv", help="CSV log of every loss term")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    p.set_defaults(func=run)


def _seeds(text: str) -> list[int]:
    try:
        seeds = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"--seeds must be comma-separated integers; got {text!r}") from None
    if not seeds:
        raise ValueError(f"--seeds must name at least one seed; got {text!r}")
    return seeds


def _recipe_conflicts(args: argparse.Namespace) -> None:
    """Options of the expert path that the recipe does not take (refused before any work)."""
    if args.config is not None:
        raise ValueError("give --recipe or --config, not both")
    for flag, value in (("--data", args.data), ("--seeds", args.seeds),
                        ("--validation", args.validation), ("--validation-n", args.validation_n),
                        ("--log", args.log)):
        if value is not None:
            raise ValueError(f"{flag} belongs to --config training; the recipe makes its own "
                             "ground truth, seeds and validation (drop it, or give --config)")


def run(args: argparse.Namespace) -> int:
    check_training_outputs(args)  # writable --out/--checkpoint/--log, --steps >= 1: before work
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be an integer >= 1; got {args.workers}")
    use_recipe = args.recipe is not None or (args.config is None and args.data is None
                                             and args.seeds is None)
    if use_recipe:
        _recipe_conflicts(args)
    elif args.cache_dir is not None or args.workers is not None:
        raise ValueError("--cache-dir and --workers apply to the recipe, not to --config "
                         "training")
    require_torch("train-pinn", "pinn")
    if use_recipe:
        return _run_recipe(args)
    if args.config is None:
        args.config = "quick"
    from pinn import load_config, supervision_from_dataset, train
    from swarmocp._torch import apply_threads

    if args.seeds is not None:
        if args.seed is not None:
            raise ValueError("give --seed or --seeds, not both")
        if args.validation is None:
            raise ValueError("--seeds needs --validation DATASET.h5 to choose between the seeds")
        if args.log is not None:
            raise ValueError("--log records one training; it cannot be combined with --seeds")
        seeds = _seeds(args.seeds)
    elif args.validation is not None or args.validation_n is not None:
        raise ValueError("--validation and --validation-n only apply with --seeds")
    game = game_from_args(args)
    config = load_config(args.config, game)
    changes = {k: getattr(args, k) for k in ("steps", "seed", "threads")
               if getattr(args, k) is not None}
    if args.device is not None:
        changes["device"] = args.device
    if changes:
        config = config.replace(**changes)
    apply_threads(config.threads)  # for the whole command: loading, training, selection, saving
    data = supervision_from_dataset(args.data, game) if args.data else None
    ckpt = args.checkpoint or (args.out + ".ckpt")
    progress = False if args.no_progress else None
    if args.seeds is not None:
        from pinn.select import train_best_of

        sel = train_best_of(game, config, seeds, validation=args.validation,
                            n_validation=args.validation_n, data=data, checkpoint=ckpt,
                            resume=args.resume, progress=progress)
        sel.model.save(args.out)
        summary = {"model": args.out, "game": game.name, "seed": sel.seed,
                   "wall_time_s": sel.wall_time_s, "selection": sel.to_dict(),
                   "config": sel.model.config.to_dict()}
        if args.json:
            print_json(summary)
            return 0
        for sc in sel.scores:
            print(f"seed {sc.seed}: validation mean(V̂ - V) {sc.mean_gap[0]:+.4f} / "
                  f"{sc.mean_gap[1]:+.4f} (+-{max(sc.stderr):.4f}), trained in "
                  f"{sc.train_time_s:.1f} s")
        print(f"kept seed {sel.seed} ({sel.wall_time_s:.1f} s in all); model written to "
              f"{args.out}")
        return 0
    result = train(game, config, data=data, checkpoint=ckpt, resume=args.resume,
                   log_csv=args.log, progress=progress)
    model = result.model()
    model.save(args.out)
    last = next((h for h in reversed(result.history) if h.get("phase") != "lbfgs"), {})
    summary = {"model": args.out, "game": game.name, "device": result.device,
               "steps": result.steps, "wall_time_s": result.wall_time_s,
               "final_loss": last.get("loss"), "lbfgs_loss": result.lbfgs_loss,
               "config": config.to_dict()}
    if args.json:
        print_json(summary)
    else:
        print(f"trained {game.name!r} for {result.steps} steps on {result.device} in "
              f"{result.wall_time_s:.1f} s (final loss {summary['final_loss']:.3g}); "
              f"model written to {args.out}")
    return 0


def _run_recipe(args: argparse.Namespace) -> int:
    import sys

    from pinn.recipe import default_recipe, train_recipe
    from swarmocp._torch import apply_threads

    game = game_from_args(args)
    recipe = default_recipe(game)
    changes = {k: getattr(args, k) for k in ("steps", "threads") if getattr(args, k) is not None}
    if args.device is not None:
        changes["device"] = args.device
    if args.seed is not None:
        recipe = recipe.replace(seeds=(args.seed,))
    if changes:
        recipe = recipe.replace(config=changes)
    print(recipe.describe(), file=sys.stderr)
    print(f"rule: {recipe.rule}", file=sys.stderr)
    apply_threads(recipe.config.threads)
    ckpt = args.checkpoint or (args.out + ".ckpt")
    progress = False if args.no_progress else None
    res = train_recipe(game, recipe, cache_dir=args.cache_dir, workers=args.workers,
                       checkpoint=ckpt, resume=args.resume, progress=progress)
    res.model.save(args.out)
    if args.json:
        print_json({"model": args.out, "game": game.name, **res.to_dict()})
        return 0
    print(res.stage_table())
    print(f"model written to {args.out} (recipe {recipe.name!r}, seed {res.seed})")
    print(res.accuracy_line())
    return 0
