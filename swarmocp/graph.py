"""Directed graphs with per-edge control bounds (docs/model.md, "Graph and controls").

Vertices are numbered ``0 .. M-1`` in code and ``1 .. M`` in plots, docs and
TOML files. An edge ``e = (s, t)`` carries the transition rate ``u_e`` of the
mass in ``s`` towards ``t``, bounded by ``[u_min_e, u_max_e]``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

__all__ = ["Graph"]


def _as_bounds(value: float | Sequence[float], n_edges: int, name: str) -> tuple[float, ...]:
    if isinstance(value, int | float):
        values = [float(value)] * n_edges
    else:
        values = [float(v) for v in value]
        if len(values) != n_edges:
            raise ValueError(
                f"`{name}` must be a number or a list of one bound per edge ({n_edges}); "
                f"got {len(values)} values"
            )
    for e, v in enumerate(values):
        if not math.isfinite(v):
            raise ValueError(f"`{name}` of edge {e} must be finite; got {v}")
        if v < 0:
            raise ValueError(f"`{name}` of edge {e} must be non-negative (a rate); got {v}")
    return tuple(values)


@dataclass(frozen=True, kw_only=True)
class Graph:
    """A directed graph whose edges carry bounded transition rates.

    Parameters
    ----------
    n_vertices : int
        Number of vertices (regions) ``M >= 2``.
    edges : tuple of (int, int)
        Directed edges ``(source, target)``, 0-based, no self-loops and no
        duplicates.
    u_min, u_max : tuple of float
        Per-edge control bounds, ``0 <= u_min_e <= u_max_e``.

    Use the constructors :meth:`from_edges`, :meth:`ring` and
    :meth:`bidirected` rather than the raw initializer.
    """

    n_vertices: int
    edges: tuple[tuple[int, int], ...]
    u_min: tuple[float, ...] = field(default=())
    u_max: tuple[float, ...] = field(default=())

    def __post_init__(self) -> None:
        if isinstance(self.n_vertices, bool) or not isinstance(self.n_vertices, int | np.integer):
            raise TypeError(f"`n_vertices` must be an integer; got {self.n_vertices!r}")
        if self.n_vertices < 2:
            raise ValueError(f"`n_vertices` must be at least 2; got {self.n_vertices}")
        edges = tuple((int(s), int(t)) for s, t in self.edges)
        if not edges:
            raise ValueError("`edges` must contain at least one edge; got none")
        seen: set[tuple[int, int]] = set()
        for e, (s, t) in enumerate(edges):
            for v in (s, t):
                if not 0 <= v < self.n_vertices:
                    raise ValueError(
                        f"edge {e} ({s}, {t}): vertex {v} out of range 0..{self.n_vertices - 1}"
                    )
            if s == t:
                raise ValueError(f"edge {e} ({s}, {t}) is a self-loop; edges must join distinct "
                                 "vertices")
            if (s, t) in seen:
                raise ValueError(f"edge {e} ({s}, {t}) is a duplicate edge")
            seen.add((s, t))
        n_e = len(edges)
        u_min = _as_bounds(self.u_min if self.u_min != () else 0.0, n_e, "u_min")
        u_max = _as_bounds(self.u_max if self.u_max != () else 1.0, n_e, "u_max")
        for e, (lo, hi) in enumerate(zip(u_min, u_max, strict=True)):
            if lo > hi:
                raise ValueError(f"edge {e} {edges[e]}: u_min > u_max ({lo} > {hi})")
        object.__setattr__(self, "n_vertices", int(self.n_vertices))
        object.__setattr__(self, "edges", edges)
        object.__setattr__(self, "u_min", u_min)
        object.__setattr__(self, "u_max", u_max)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_edges(
        cls,
        n_vertices: int,
        edges: Iterable[tuple[int, int]],
        *,
        u_min: float | Sequence[float] = 0.0,
        u_max: float | Sequence[float] = 1.0,
    ) -> Graph:
        """Graph from a list of 0-based ``(source, target)`` edges."""
        edges = tuple(tuple(e) for e in edges)
        for e, pair in enumerate(edges):
            if len(pair) != 2:
                raise ValueError(f"edge {e} must be a pair (source, target); got {pair!r}")
        return cls(n_vertices=n_vertices, edges=edges, u_min=_as_bounds(u_min, len(edges), "u_min")
                   if edges else (), u_max=_as_bounds(u_max, len(edges), "u_max") if edges else ())

    @classmethod
    def ring(
        cls, n_vertices: int, *, u_min: float | Sequence[float] = 0.0,
        u_max: float | Sequence[float] = 1.0,
    ) -> Graph:
        """Directed ring ``0 -> 1 -> ... -> M-1 -> 0``."""
        edges = [(v, (v + 1) % n_vertices) for v in range(n_vertices)]
        return cls.from_edges(n_vertices, edges, u_min=u_min, u_max=u_max)

    @classmethod
    def bidirected(
        cls, n_vertices: int, pairs: Iterable[tuple[int, int]], *,
        u_min: float | Sequence[float] = 0.0, u_max: float | Sequence[float] = 1.0,
    ) -> Graph:
        """Both directions of each undirected pair ``{a, b}``: edges ``(a, b), (b, a)``."""
        edges: list[tuple[int, int]] = []
        for a, b in pairs:
            edges += [(a, b), (b, a)]
        return cls.from_edges(n_vertices, edges, u_min=u_min, u_max=u_max)

    # ------------------------------------------------------------------ derived data
    @property
    def n_edges(self) -> int:
        return len(self.edges)

    @cached_property
    def sources(self) -> np.ndarray:
        """Source vertex of each edge, shape ``(E,)``."""
        return np.array([s for s, _ in self.edges], dtype=np.int64)

    @cached_property
    def targets(self) -> np.ndarray:
        """Target vertex of each edge, shape ``(E,)``."""
        return np.array([t for _, t in self.edges], dtype=np.int64)

    @cached_property
    def source_matrix(self) -> np.ndarray:
        """Selection matrix ``S`` of shape ``(E, M)``: ``(S x)_e = x_{s(e)}``."""
        S = np.zeros((self.n_edges, self.n_vertices))
        S[np.arange(self.n_edges), self.sources] = 1.0
        return S

    @cached_property
    def incidence(self) -> np.ndarray:
        """Incidence matrix ``D`` of shape ``(M, E)``: ``+1`` at the target, ``-1`` at the source.

        With it, ``B_e x = D[:, e] x_{s(e)}`` and ``dx/dt = D (u * (S x))``.
        """
        D = np.zeros((self.n_vertices, self.n_edges))
        D[self.targets, np.arange(self.n_edges)] = 1.0
        D[self.sources, np.arange(self.n_edges)] = -1.0
        return D

    @cached_property
    def control_matrices(self) -> np.ndarray:
        """The paper's ``B_e``, shape ``(E, M, M)``: ``B_e = D[:, e] S[e, :]``."""
        return np.einsum("me,en->emn", self.incidence, self.source_matrix)

    @cached_property
    def u_min_array(self) -> np.ndarray:
        return np.asarray(self.u_min, dtype=float)

    @cached_property
    def u_max_array(self) -> np.ndarray:
        return np.asarray(self.u_max, dtype=float)

    def edge_label(self, e: int) -> str:
        """1-based label of edge ``e``, e.g. ``'1->2'``."""
        s, t = self.edges[e]
        return f"{s + 1}->{t + 1}"

    def generator(self, u: np.ndarray) -> np.ndarray:
        """Generator ``A(u) = sum_e u_e B_e``, shape ``(..., M, M)`` for ``u`` ``(..., E)``.

        ``dx/dt = A(u) x`` for column vectors ``x``.
        """
        return np.einsum("...e,emn->...mn", np.asarray(u, dtype=float), self.control_matrices)
