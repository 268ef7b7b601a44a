"""The ``swarmocp`` command line (docs/model.md, "Contracts").

Each subcommand lives in its own module of this package with two functions:
``add_parser(subparsers)`` that declares its arguments and ``run(args) -> int``
that builds a config object and calls the library (no logic of its own).
Bad input raises :class:`ValueError` (or :class:`CLIError`); :func:`main`
turns it into one line on stderr and exit code 2, without a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from .common import CLIError, Terminated, raise_on_sigterm

__all__ = ["CLIError", "build_parser", "entry_point", "main"]

#: Subcommand modules, in ``--help`` order. Optional-dependency commands
#: import torch and friends inside ``run`` only.
COMMANDS = ("cases", "show", "export", "export_policy", "solve", "dataset", "train_pinn",
            "train_nashq", "validate", "reproduce", "audit")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit code 2 (argparse's convention)
        raise CLIError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    from .._version import __version__

    parser = _Parser(
        prog="swarmocp",
        description="Two-player general-sum differential games between swarms on a graph: "
        "symbolic model, certified open-loop Nash ground truth, PINN and Nash-DQN solvers, "
        "validation reports.",
    )
    parser.add_argument("--version", action="version", version=f"swarmocp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        module = importlib.import_module(f".{name}", __name__)
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; return the exit code (0 success, 1 failed run, 2 bad input, 130 interrupted,
    143 terminated by SIGTERM)."""
    parser = build_parser()
    raise_on_sigterm()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 0
        return int(args.func(args) or 0)
    except BrokenPipeError:
        return _broken_pipe()
    except CLIError as exc:
        print(f"swarmocp: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, TypeError, OSError) as exc:
        print(f"swarmocp: error: {exc}", file=sys.stderr)
        return 2
    except Terminated:
        print("swarmocp: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("swarmocp: interrupted", file=sys.stderr)
        return 130


def _broken_pipe() -> int:
    """The reader of stdout went away (``swarmocp show | head``): stop quietly, exit 0.

    stdout is pointed at /dev/null so the interpreter's final flush cannot fail again.
    """
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass
    return 0


def entry_point() -> None:
    code = main()
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        code = _broken_pipe()
    raise SystemExit(code)
