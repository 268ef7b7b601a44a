"""The two-player swarm game: a graph, a horizon and a temperature.

(docs/model.md, "Graph and controls")
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .algebra import GameAlgebra, NumpyOps
from .graph import Graph
from .states import validate_density

__all__ = ["SwarmGame"]


@dataclass(frozen=True, kw_only=True)
class SwarmGame:
    """Two swarms on one graph, both maximizing a Boltzmann terminal payoff.

    Player ``i`` steers its density ``x_i`` by ``dx_i/dt = sum_e u_{i,e} B_e x_i``
    and receives ``g_i = S_alpha(x_i(T) - x_{-i}(T))``.

    Parameters
    ----------
    graph : Graph
        Regions, edges and per-edge control bounds (shared by both players).
    horizon : float
        Final time ``T > 0`` (default 2.5, the paper's).
    alpha : float
        Boltzmann temperature ``a > 0`` (default 1; the paper also uses 20).
    name : str
        A label used in reports and file metadata.
    """

    graph: Graph
    horizon: float = 2.5
    alpha: float = 1.0
    name: str = "custom"

    def __post_init__(self) -> None:
        if not isinstance(self.graph, Graph):
            raise TypeError(f"`graph` must be a swarmocp.Graph; got {type(self.graph).__name__}")
        for key in ("horizon", "alpha"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
                raise TypeError(f"`{key}` must be a number; got {value!r}")
            value = float(value)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"`{key}` must be a finite number > 0; got {value}")
            object.__setattr__(self, key, value)
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"`name` must be a non-empty string; got {self.name!r}")

    # ------------------------------------------------------------------ sizes
    @property
    def n_vertices(self) -> int:
        """``M``, the number of regions."""
        return self.graph.n_vertices

    @property
    def n_edges(self) -> int:
        """``E``, the number of edges (controls per player)."""
        return self.graph.n_edges

    @property
    def state_dim(self) -> int:
        """Independent coordinates of the joint state, ``2 (M - 1)``."""
        return 2 * (self.n_vertices - 1)

    def replace(self, **changes: Any) -> SwarmGame:
        """A copy with some fields changed (validated again), e.g. ``game.replace(alpha=20)``."""
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------------ numerics
    @cached_property
    def algebra(self) -> GameAlgebra:
        """The game's formulas over numpy (batched over leading axes)."""
        return GameAlgebra(self, NumpyOps())

    def validate_state(self, x: Any, name: str = "x") -> np.ndarray:
        """Check a density (or a batch ``(N, M)``) is on the simplex; return it as floats."""
        return validate_density(x, self.n_vertices, name=name)

    def dynamics(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``f(x, u)`` for densities ``(..., M)`` and controls ``(..., E)``."""
        return self.algebra.dynamics(np.asarray(x, float), np.asarray(u, float))

    def payoffs(self, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
        """Terminal payoffs ``(g_1, g_2)`` stacked on the last axis, shape ``(..., 2)``."""
        g1, g2 = self.algebra.payoffs(np.asarray(x1, float), np.asarray(x2, float))
        return np.concatenate([g1, g2], axis=-1)

    def clip_control(self, u: np.ndarray) -> np.ndarray:
        """Clip controls ``(..., E)`` into the box ``[u_min, u_max]``."""
        return np.clip(u, self.graph.u_min_array, self.graph.u_max_array)

    # ------------------------------------------------------------------ TOML
    @classmethod
    def from_toml(cls, path: str | Path) -> SwarmGame:
        """Load a game from a TOML file (format: README, "Game files")."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ValueError(f"cannot read game file {str(path)!r}: {exc.strerror}") from None
        except UnicodeDecodeError as exc:
            raise ValueError(f"{path}: not a TOML text file (byte {exc.start} is not UTF-8)"
                             ) from None
        return cls.from_toml_string(text, source=str(path))

    @classmethod
    def from_toml_string(cls, text: str, *, source: str = "<string>") -> SwarmGame:
        """Parse the TOML game format; errors name the file and the offending key."""
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{source}: malformed TOML: {exc}") from None
        return cls.from_dict(data, source=source)

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str = "<dict>") -> SwarmGame:
        """Build from the parsed TOML structure (vertices numbered from 1)."""
        known_top = {"name", "horizon", "alpha", "graph"}
        extra = set(data) - known_top
        if extra:
            raise ValueError(f"{source}: unknown key(s) {sorted(extra)}; "
                             f"expected {sorted(known_top)}")
        graph = data.get("graph")
        if not isinstance(graph, dict):
            raise ValueError(f"{source}: missing table `[graph]`")
        known_graph = {"vertices", "edges", "u_min", "u_max"}
        extra = set(graph) - known_graph
        if extra:
            raise ValueError(f"{source}: unknown key(s) in [graph]: {sorted(extra)}; "
                             f"expected {sorted(known_graph)}")
        n = graph.get("vertices")
        if isinstance(n, bool) or not isinstance(n, int):
            raise ValueError(f"{source}: `graph.vertices` must be an integer; got {n!r}")
        edges_raw = graph.get("edges")
        if not isinstance(edges_raw, list) or not edges_raw:
            raise ValueError(f"{source}: `graph.edges` must be a non-empty list of [from, to] "
                             f"pairs; got {edges_raw!r}")
        if n < 2:
            raise ValueError(f"{source}: `graph.vertices` must be at least 2; got {n}")
        edges = []
        seen: dict[tuple[int, int], int] = {}
        for k, pair in enumerate(edges_raw):
            if (not isinstance(pair, list) or len(pair) != 2
                    or not all(isinstance(v, int) and not isinstance(v, bool) for v in pair)):
                raise ValueError(f"{source}: `graph.edges` entry {k + 1} must be a pair of "
                                 f"integer vertices [from, to]; got {pair!r}")
            # Game files number vertices and edges from 1: so do their messages.
            for v in pair:
                if not 1 <= v <= n:
                    raise ValueError(f"{source}: edge {k + 1} {pair}: vertex {v} is out of "
                                     f"range 1..{n}")
            if pair[0] == pair[1]:
                raise ValueError(f"{source}: edge {k + 1} {pair} is a self-loop; edges must "
                                 "join distinct vertices")
            if tuple(pair) in seen:
                raise ValueError(f"{source}: edge {k + 1} {pair} duplicates edge "
                                 f"{seen[tuple(pair)]}")
            seen[tuple(pair)] = k + 1
            edges.append((pair[0] - 1, pair[1] - 1))
        bounds = {}
        for key in ("u_min", "u_max"):
            if key in graph:
                v = graph[key]
                ok = isinstance(v, int | float) and not isinstance(v, bool)
                ok = ok or (isinstance(v, list) and all(
                    isinstance(b, int | float) and not isinstance(b, bool) for b in v))
                if not ok:
                    raise ValueError(f"{source}: `graph.{key}` must be a number or a list of "
                                     f"numbers; got {v!r}")
                values = [v] * len(edges) if not isinstance(v, list) else v
                if len(values) != len(edges):
                    raise ValueError(f"{source}: `graph.{key}` must be a number or a list of "
                                     f"one bound per edge ({len(edges)}); got {len(values)} "
                                     "values")
                for e, b in enumerate(values):
                    if not (math.isfinite(b) and b >= 0):
                        raise ValueError(f"{source}: `graph.{key}` of edge {e + 1} "
                                         f"{list(edges_raw[e])} must be a finite number >= 0; "
                                         f"got {b}")
                bounds[key] = v
        lo = bounds.get("u_min", 0.0)
        hi = bounds.get("u_max", 1.0)
        for e in range(len(edges)):
            a = lo[e] if isinstance(lo, list) else lo
            b = hi[e] if isinstance(hi, list) else hi
            if a > b:
                raise ValueError(f"{source}: edge {e + 1} {list(edges_raw[e])}: u_min > u_max "
                                 f"({a} > {b})")
        kwargs: dict[str, Any] = {}
        for key in ("horizon", "alpha"):
            if key in data:
                v = data[key]
                if isinstance(v, bool) or not isinstance(v, int | float):
                    raise ValueError(f"{source}: `{key}` must be a number; got {v!r}")
                if not (math.isfinite(v) and v > 0):
                    raise ValueError(f"{source}: `{key}` must be a finite number > 0; got {v}")
                kwargs[key] = float(v)
        if "name" in data:
            if not isinstance(data["name"], str):
                raise ValueError(f"{source}: `name` must be a string; got {data['name']!r}")
            kwargs["name"] = data["name"]
        try:
            g = Graph.from_edges(n, edges, **bounds)
            return cls(graph=g, **kwargs)
        except (ValueError, TypeError) as exc:  # checked above in the file's terms; a fallback
            raise ValueError(f"{source}: {exc}") from None

    def to_toml(self) -> str:
        """The game in the TOML format :meth:`from_toml_string` reads (round-trips exactly)."""
        g = self.graph
        edges = ", ".join(f"[{s + 1}, {t + 1}]" for s, t in g.edges)

        def fmt(values: tuple[float, ...]) -> str:
            if len(set(values)) == 1:
                return repr(values[0])
            return "[" + ", ".join(repr(v) for v in values) + "]"

        return (
            f"name = {json.dumps(self.name)}\n"
            + f"horizon = {self.horizon!r}\nalpha = {self.alpha!r}\n\n[graph]\n"
            + f"vertices = {g.n_vertices}\nedges = [{edges}]\n"
            + f"u_min = {fmt(g.u_min)}\nu_max = {fmt(g.u_max)}\n"
        )
