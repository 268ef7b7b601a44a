"""``swarmocp show``: print the game's symbolic model."""

from __future__ import annotations

import argparse

from ..symbolic import readable_equations
from .common import add_game_options, game_from_args


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("show", help="print the model: graph, state, Hamiltonian, costate equations",
                       description="Print the game's graph, state equations, both Hamiltonians, "
                       "costate equations and switching functions, as CasADi builds them. "
                       "Regions and edges are numbered from 1.")
    add_game_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    game = game_from_args(args)
    g = game.graph
    print(f"game {game.name!r}: {g.n_vertices} regions, {g.n_edges} edges, horizon T = "
          f"{game.horizon:g}, temperature alpha = {game.alpha:g}")
    print("\nedges (rate u_e moves mass from source to target):")
    for e in range(g.n_edges):
        print(f"  e{e + 1}: {g.edge_label(e):>7}   u in [{g.u_min[e]:g}, {g.u_max[e]:g}]")
    eq = readable_equations(game)
    sections = [("state equations (both swarms)", "state"), ("Hamiltonians", "hamiltonian"),
                ("costate equations", "costate"),
                ("switching functions and bang-bang law", "switching"),
                ("terminal payoffs", "payoff")]
    for title, key in sections:
        print(f"\n{title}:")
        for line in eq[key]:
            print(f"  {line}")
    return 0
