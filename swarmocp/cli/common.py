"""Options and helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import numpy as np

from ..cases import CASES, load_game
from ..game import SwarmGame

__all__ = ["CLIError", "add_game_options", "game_from_args", "parse_density", "print_json",
           "require_torch"]


class CLIError(Exception):
    """Bad command-line input; printed as one line, exit code 2."""


def add_game_options(p: argparse.ArgumentParser, *, overrides: bool = True) -> None:
    """``--case NAME | --game FILE.toml`` and, optionally, ``--alpha`` / ``--horizon``."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--case", choices=sorted(CASES), help="a preset game (see `swarmocp cases`)")
    g.add_argument("--game", metavar="FILE.toml", help="a game file (format: README)")
    if overrides:
        p.add_argument("--alpha", type=float, help="Boltzmann temperature (default: the game's)")
        p.add_argument("--horizon", type=float, help="horizon T (default: the game's)")


def game_from_args(args: argparse.Namespace) -> SwarmGame:
    if args.case is None and args.game is None:
        raise CLIError("give --case NAME or --game FILE.toml")
    return load_game(args.case, args.game, horizon=getattr(args, "horizon", None),
                     alpha=getattr(args, "alpha", None))


def parse_density(text: str, name: str) -> np.ndarray:
    """Parse ``"0.2,0.3,0.5"`` into an array (the game validates it)."""
    try:
        return np.array([float(v) for v in text.split(",")], dtype=float)
    except ValueError:
        raise CLIError(f"{name} must be comma-separated numbers; got {text!r}") from None


def _default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.floating | np.integer | np.bool_):
        return o.item()
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


def print_json(obj: Any) -> None:
    """One JSON object on stdout (NaN written as null)."""
    text = json.dumps(obj, default=_default, allow_nan=True)
    sys.stdout.write(text.replace("NaN", "null") + "\n")


def require_torch(command: str, extra: str) -> None:
    """Raise :class:`CLIError` with an install hint if torch is missing."""
    try:
        import torch  # noqa: F401
    except ImportError:
        raise CLIError(f"{command} needs torch: pip install 'swarmocp[{extra}]'") from None
