"""``swarmocp export``: write the CasADi functions as serialized files and C code."""

from __future__ import annotations

import argparse

from ..export import export_model
from .common import (
    add_game_options,
    check_output_dir,
    cleanup_new_dir,
    game_from_args,
    print_json,
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="write the CasADi functions (serialized and as C code)",
                       description="Write every CasADi function of the game to DIR as a "
                       "serialized .casadi file, plus one generated C file and header, the game "
                       "TOML and a manifest.json.")
    add_game_options(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--json", action="store_true", help="print the manifest as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    game = game_from_args(args)
    check_output_dir(args.out, "--out")
    with cleanup_new_dir(args.out):
        manifest = export_model(game, args.out)
    if args.json:
        print_json(manifest)
    else:
        fns = manifest["functions"]
        print(f"wrote {len(fns)} functions to {args.out}: {', '.join(fns)}")
        print(f"C code: {args.out}/{manifest['c_source']} (symbols {manifest['c_prefix']}*)")
    return 0
