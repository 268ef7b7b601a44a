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


def _check_count(name: str, value: object, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"`{name}` must be an integer; got {value!r}")
    if value < low:
        raise ValueError(f"`{name}` must be at least {low}; got {value}")
    return int(value)


def _check_flag(name: str, value: object) -> None:
    if not isinstance(value, bool | np.bool_):
        raise TypeError(f"`{name}` must be True or False; got {value!r}")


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

    Use the constructors :meth:`from_edges`, :meth:`ring`, :meth:`bidirected`,
    :meth:`line`, :meth:`star` and :meth:`grid` rather than the raw initializer.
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

    def __hash__(self) -> int:
        # the fields' hash, computed once: memo keys of the ground truth hash the game (and
        # so its graph) thousands of times per solve (ints and floats hash the same in
        # every process, so a pickled copy's cached value stays right)
        h = self.__dict__.get("_hash")
        if h is None:
            h = hash((self.n_vertices, self.edges, self.u_min, self.u_max))
            object.__setattr__(self, "_hash", h)
        return h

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
        """Directed ring ``0 -> 1 -> ... -> M-1 -> 0`` (``E = M``)."""
        n_vertices = _check_count("n_vertices", n_vertices, 2)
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

    @classmethod
    def line(
        cls, n_vertices: int, *, bidirected: bool = True,
        u_min: float | Sequence[float] = 0.0, u_max: float | Sequence[float] = 1.0,
    ) -> Graph:
        """Path ``0 - 1 - ... - M-1``: both directions of each link, or ``0 -> 1 -> ... -> M-1``.

        Edges are ordered link by link: ``(v, v+1)`` then (when ``bidirected``)
        ``(v+1, v)``, for ``v = 0 .. M-2``; ``E = 2 (M - 1)`` or ``M - 1``.
        """
        n = _check_count("n_vertices", n_vertices, 2)
        _check_flag("bidirected", bidirected)
        pairs = [(v, v + 1) for v in range(n - 1)]
        if bidirected:
            return cls.bidirected(n, pairs, u_min=u_min, u_max=u_max)
        return cls.from_edges(n, pairs, u_min=u_min, u_max=u_max)

    @classmethod
    def star(
        cls, n_vertices: int, *, bidirected: bool = True,
        u_min: float | Sequence[float] = 0.0, u_max: float | Sequence[float] = 1.0,
    ) -> Graph:
        """Hub ``0`` joined to each leaf ``1 .. M-1``: both directions, or hub -> leaf only.

        Edges are ordered leaf by leaf: ``(0, k)`` then (when ``bidirected``)
        ``(k, 0)``; ``E = 2 (M - 1)`` or ``M - 1``.
        """
        n = _check_count("n_vertices", n_vertices, 2)
        _check_flag("bidirected", bidirected)
        pairs = [(0, k) for k in range(1, n)]
        if bidirected:
            return cls.bidirected(n, pairs, u_min=u_min, u_max=u_max)
        return cls.from_edges(n, pairs, u_min=u_min, u_max=u_max)

    @classmethod
    def grid(
        cls, rows: int, cols: int, *, u_min: float | Sequence[float] = 0.0,
        u_max: float | Sequence[float] = 1.0,
    ) -> Graph:
        """Bidirected ``rows x cols`` lattice: vertex ``r * cols + c`` is row ``r``, column ``c``.

        Each horizontal link ``(r, c) - (r, c+1)`` and each vertical link
        ``(r, c) - (r+1, c)`` carries both directions, so ``M = rows cols`` and
        ``E = 2 (rows (cols - 1) + cols (rows - 1))`` (3 x 3: 9 regions, 24
        edges). Links are listed vertex by vertex, right neighbour before the
        one below, each as ``(a, b), (b, a)`` (:meth:`bidirected`).
        """
        r_n = _check_count("rows", rows, 1)
        c_n = _check_count("cols", cols, 1)
        if r_n * c_n < 2:
            raise ValueError(f"a grid needs at least 2 vertices; got rows={r_n}, cols={c_n}")
        pairs: list[tuple[int, int]] = []
        for r in range(r_n):
            for c in range(c_n):
                v = r * c_n + c
                if c + 1 < c_n:
                    pairs.append((v, v + 1))
                if r + 1 < r_n:
                    pairs.append((v, v + c_n))
        return cls.bidirected(r_n * c_n, pairs, u_min=u_min, u_max=u_max)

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
