"""Options and helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..cases import CASES, load_game
from ..game import SwarmGame

__all__ = ["CLIError", "Terminated", "add_game_options", "check_output_dir", "check_output_file",
           "check_training_outputs", "cleanup_new_dir", "game_from_args", "interrupt_code",
           "nonneg_int", "parse_density", "positive_float", "positive_int", "print_json",
           "raise_on_sigterm", "require_torch"]


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised by the CLI's handler where the program is, so that it stops as on
    Ctrl-C: pools stopped, files closed, the interrupt's message printed (exit code 143)."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise Terminated()


def raise_on_sigterm() -> None:
    """Make SIGTERM raise :class:`Terminated` where the program is (main thread only), so
    that ``except``/``finally`` blocks run: worker pools stopped, files closed. Without it
    the process dies at once and its pool's workers are left running."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _on_sigterm)


def interrupt_code(exc: KeyboardInterrupt) -> int:
    """The exit code of an interrupt: 143 for SIGTERM, 130 for Ctrl-C."""
    return 143 if isinstance(exc, Terminated) else 130


class CLIError(Exception):
    """Bad command-line input; printed as one line, exit code 2."""


def add_game_options(p: argparse.ArgumentParser, *, overrides: bool = True) -> None:
    """``--case NAME | --game FILE.toml`` and, optionally, ``--alpha`` / ``--horizon``."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--case", choices=sorted(CASES), help="a preset game (see `swarmocp cases`)")
    g.add_argument("--game", metavar="FILE.toml", help="a game file (format: README)")
    if overrides:
        p.add_argument("--alpha", type=positive_float,
                       help="Boltzmann temperature (default: the game's)")
        p.add_argument("--horizon", type=positive_float,
                       help="horizon T (default: the game's)")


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


# ---------------------------------------------------------------------- argument types
def _number_type(kind: type, low: float, strict: bool, what: str):
    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what}; got {text!r}") from None
        if not math.isfinite(v) or (v <= low if strict else v < low):
            raise argparse.ArgumentTypeError(f"must be {what}; got {text}")
        return v

    parse.__name__ = what  # argparse names the type in its own messages
    return parse


#: argparse ``type=`` for options that must be positive / non-negative; argparse's
#: message then names the option: ``argument --seed: must be an integer >= 0; got -3``.
positive_int = _number_type(int, 0, True, "an integer >= 1")
nonneg_int = _number_type(int, 0, False, "an integer >= 0")
positive_float = _number_type(float, 0.0, True, "a finite number > 0")
nonneg_float = _number_type(float, 0.0, False, "a finite number >= 0")


# ---------------------------------------------------------------------- output paths
def check_output_file(path: str | None, option: str, *, suffixes: tuple[str, ...] = ()
                      ) -> Path | None:
    """Refuse, before any work, an output file that cannot be written (``None`` passes)."""
    if path is None:
        return None
    p = Path(path)
    if p.is_dir():
        raise CLIError(f"{option} {path!r} is a directory; give a file path")
    parent = p.parent
    if not parent.is_dir():
        raise CLIError(f"{option} {path!r}: directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise CLIError(f"{option} {path!r}: not writable")
    if suffixes and p.suffix.lower() not in suffixes:
        raise CLIError(f"{option} must end in {' or '.join(suffixes)}; got {path!r}")
    return p


def check_output_dir(path: str, option: str) -> Path:
    """Refuse, before any work, an output directory that cannot be created or written."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise CLIError(f"{option} {path!r} exists and is not a directory")
    existing = p
    while not existing.exists():  # the nearest existing ancestor must be writable
        existing = existing.parent
    if not existing.is_dir():
        raise CLIError(f"{option} {path!r}: {str(existing)!r} is not a directory")
    if not os.access(existing, os.W_OK):
        raise CLIError(f"{option} {path!r}: {str(existing)!r} is not writable")
    return p


@contextmanager
def cleanup_new_dir(path: str | Path) -> Iterator[Path]:
    """Run a command that creates ``path``; if it fails, remove the directories it created
    that are still empty (a failed command leaves no empty directories)."""
    p = Path(path)
    new: list[Path] = []
    q = p
    while not q.exists():
        new.append(q)
        q = q.parent
    try:
        yield p
    except BaseException:
        for d in new:  # deepest first
            try:
                d.rmdir()
            except OSError:
                break  # not empty (something was written) or already gone
        raise


def check_training_outputs(args: argparse.Namespace, *, model: str = "out",
                           extra: tuple[str, ...] = ("checkpoint", "log")) -> None:
    """The checks train-pinn / train-nashq make before training starts.

    ``args.<model>`` (``--out``) and the optional files ``args.<extra>`` must be
    writable; ``args.steps``, when given, must be >= 1.
    """
    check_output_file(getattr(args, model), f"--{model.replace('_', '-')}")
    for name in extra:
        check_output_file(getattr(args, name, None), f"--{name.replace('_', '-')}")
    steps = getattr(args, "steps", None)
    if steps is not None and (isinstance(steps, bool) or steps < 1):
        raise CLIError(f"--steps must be an integer >= 1; got {steps}")


def remove_if_created(path: Path, existed: bool) -> None:
    """Remove ``path`` (file or tree) if this command created it."""
    if not existed and path.exists():
        shutil.rmtree(path, ignore_errors=True) if path.is_dir() else path.unlink()


def _default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.floating | np.integer | np.bool_):
        return o.item()
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


def _nan_to_none(o: Any) -> Any:
    if isinstance(o, float | np.floating) and not math.isfinite(float(o)):
        return None
    if isinstance(o, dict):
        return {k: _nan_to_none(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_nan_to_none(v) for v in o]
    if isinstance(o, np.ndarray):
        return _nan_to_none(o.tolist())
    return o


def json_text(obj: Any, *, indent: int | None = None) -> str:
    """Strict JSON (NaN and infinities written as null), numpy values converted."""
    return json.dumps(_nan_to_none(obj), default=_default, allow_nan=False, indent=indent)


def print_json(obj: Any) -> None:
    """One JSON object on stdout (NaN written as null)."""
    sys.stdout.write(json_text(obj) + "\n")


def require_torch(command: str, extra: str) -> None:
    """Raise :class:`CLIError` with an install hint if torch is missing."""
    try:
        import torch  # noqa: F401
    except ImportError:
        raise CLIError(f"{command} needs torch: pip install 'swarmocp[{extra}]'") from None
