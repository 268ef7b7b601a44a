"""``swarmocp export-policy``: a trained PINN's value and feedback laws as CasADi functions."""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import CLIError, check_output_dir, cleanup_new_dir, print_json, require_torch


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export-policy", help="write a trained PINN as CasADi functions (needs torch)",
        description="Rebuild a trained PINN model as pure CasADi functions (weights as float64 "
        "constants) and write them to DIR: pinn_value, pinn_value_and_grad, pinn_policy "
        "(bang-bang) and pinn_policy_smooth (sharpness k) as serialized .casadi files, one "
        "generated C file and header, the game TOML and a manifest.json. See docs/pinn.md.")
    p.add_argument("model", metavar="MODEL", help="a model file written by train-pinn")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--json", action="store_true", help="print the manifest as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    check_output_dir(args.out, "--out")
    if not Path(args.model).is_file():
        raise CLIError(f"MODEL {args.model!r}: no such model file")
    require_torch("export-policy", "pinn")
    from pinn import load_model
    from pinn.casadi_model import export_policy

    model = load_model(args.model)  # ValueError (one line) if it is not a model
    with cleanup_new_dir(args.out):
        manifest = export_policy(model, args.out, model_path=args.model)
    if args.json:
        print_json(manifest)
    else:
        fns = manifest["functions"]
        print(f"wrote {len(fns)} functions to {args.out}: {', '.join(fns)}")
        print(f"C code: {args.out}/{manifest['c_source']} (symbols {manifest['c_prefix']}*)")
        print(f"manifest: {args.out}/manifest.json (model sha256 {manifest['model_sha256']})")
    return 0
