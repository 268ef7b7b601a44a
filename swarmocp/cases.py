"""The paper's case studies as presets (docs/model.md, "Graph and controls")."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from .game import SwarmGame
from .graph import Graph

__all__ = ["CASES", "get_case", "load_game"]


def _two_region() -> Graph:
    return Graph.bidirected(2, [(0, 1)])


def _four_region() -> Graph:
    return Graph.ring(4)


def _ten_region() -> Graph:
    return Graph.ring(10)


#: Preset name -> (graph factory, one-line description).
CASES: dict[str, tuple[Callable[[], Graph], str]] = {
    "two-region": (_two_region, "bidirected 1<->2; closed-form value d* tanh(alpha d*)"),
    "four-region": (_four_region, "directed ring 1->2->3->4->1 (the paper's case 2)"),
    "ten-region": (_ten_region, "directed ring of 10 regions (the paper's 21-D case)"),
}


def get_case(name: str, *, horizon: float = 2.5, alpha: float = 1.0) -> SwarmGame:
    """The preset game ``name`` (see :data:`CASES`) with optional horizon and temperature."""
    if name not in CASES:
        raise ValueError(f"unknown case {name!r}; expected one of {sorted(CASES)}")
    factory, _ = CASES[name]
    return SwarmGame(graph=factory(), horizon=horizon, alpha=alpha, name=name)


def load_game(case: str | None = None, game_file: str | Path | None = None, *,
              horizon: float | None = None, alpha: float | None = None) -> SwarmGame:
    """A preset (``case``) or a TOML game file, with optional overrides.

    Exactly one of ``case`` and ``game_file`` must be given. This is what the
    CLI's ``--case`` / ``--game`` / ``--horizon`` / ``--alpha`` options call.
    """
    if (case is None) == (game_file is None):
        raise ValueError("give exactly one of --case NAME or --game FILE.toml")
    game = get_case(case) if case is not None else SwarmGame.from_toml(game_file)
    changes = {}
    if horizon is not None:
        changes["horizon"] = horizon
    if alpha is not None:
        changes["alpha"] = alpha
    return game.replace(**changes) if changes else game
