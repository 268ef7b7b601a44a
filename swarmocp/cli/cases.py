"""``swarmocp cases``: list the preset games and their dimensions."""

from __future__ import annotations

import argparse

from ..cases import CASES, get_case
from .common import print_json

#: Version of the ``cases --json`` object (docs/outputs.md).
CASES_JSON_VERSION = 1


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("cases", help="list preset games and their dimensions",
                       description="List the preset games (docs/model.md, 'Graph and "
                       "controls') and their dimensions.")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    rows = []
    for name, (_, desc) in CASES.items():
        g = get_case(name)
        rows.append({"name": name, "regions": g.n_vertices, "edges": g.n_edges,
                     "state_dim": g.state_dim, "horizon": g.horizon, "alpha": g.alpha,
                     "description": desc})
    if args.json:
        print_json({"version": CASES_JSON_VERSION, "cases": rows})
        return 0
    print(f"{'name':<13} {'regions':>7} {'edges':>5} {'state dim':>9}  description")
    for r in rows:
        print(f"{r['name']:<13} {r['regions']:>7} {r['edges']:>5} {r['state_dim']:>9}  "
              f"{r['description']}")
    print("\nstate dim = 2 (M - 1) independent density coordinates (+1 for time in the PINN).")
    return 0
