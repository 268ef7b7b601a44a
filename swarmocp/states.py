"""Densities on the simplex: validation and seeded samplers of initial states."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

__all__ = ["SAMPLERS", "sample_states", "validate_density"]

#: Tolerance on ``|sum(x) - 1|`` accepted by :func:`validate_density`.
SIMPLEX_ATOL = 1e-8

SAMPLERS = ("dirichlet", "lhs", "grid")


def validate_density(x: Any, n_vertices: int, *, name: str = "x",
                     atol: float = SIMPLEX_ATOL) -> np.ndarray:
    """Return ``x`` as a float array ``(M,)`` or ``(N, M)`` after checking it is a density.

    Raises
    ------
    ValueError
        If ``x`` has the wrong length, contains NaN/inf or negative entries,
        or does not sum to 1 (to ``atol``). The message names ``name``, the
        expectation and the actual value.
    """
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"`{name}` must be an array of numbers; got {x!r}") from None
    if arr.ndim not in (1, 2) or arr.shape[-1] != n_vertices:
        raise ValueError(f"`{name}` must have {n_vertices} entries (one per region); "
                         f"got shape {arr.shape}")
    # the common case in three reductions (NaN or inf fail it: they reach min or the sums);
    # otherwise the checks below find what is wrong and say so
    low = float(arr.min()) if arr.size else 0.0
    if low >= -atol and bool(np.all(np.abs(arr.sum(axis=-1) - 1.0) <= atol)):
        return np.maximum(arr, 0.0)  # as np.clip(arr, 0, None), faster
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"`{name}` must be finite; got {np.array2string(arr, precision=4)}")
    if np.any(arr < -atol):
        raise ValueError(f"`{name}` must be non-negative; got min {arr.min():.6g} in "
                         f"{np.array2string(arr, precision=4)}")
    sums = arr.sum(axis=-1)
    bad = np.abs(sums - 1.0) > atol
    if np.any(bad):
        worst = float(np.atleast_1d(sums)[np.atleast_1d(bad)][0])
        raise ValueError(f"`{name}` must sum to 1 (a density on the simplex); got sum {worst:.10g}")
    return np.clip(arr, 0.0, None)


def _lhs(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    """Latin hypercube sample of ``n`` points in ``[0, 1]^d``."""
    u = (rng.random((n, d)) + np.arange(n)[:, None]) / n
    for j in range(d):
        u[:, j] = u[rng.permutation(n), j]
    return u


def _simplex_lattice(m: int, r: int) -> np.ndarray:
    """All points of the simplex with coordinates in ``{0, 1/r, ..., 1}``."""
    pts = [c for c in itertools.product(range(r + 1), repeat=m - 1) if sum(c) <= r]
    arr = np.array([[*c, r - sum(c)] for c in pts], dtype=float) / r
    return arr


def sample_states(n_vertices: int, n: int, *, seed: int | np.random.Generator = 0,
                  method: str = "dirichlet") -> tuple[np.ndarray, np.ndarray]:
    """Sample ``n`` joint initial states ``(x1, x2)``, each ``(n, M)``.

    Parameters
    ----------
    n_vertices : int
        ``M``, the number of regions.
    n : int
        Number of joint states.
    seed : int or numpy.random.Generator
        Seed (reproducible) or generator.
    method : {"dirichlet", "lhs", "grid"}
        ``"dirichlet"``: uniform on the simplex (Dirichlet(1)), independently
        per swarm. ``"lhs"``: a Latin hypercube in ``[0, 1]^{2M}`` normalized
        by each swarm's sum (what the paper's authors' code used; not uniform
        on the simplex). ``"grid"``: a regular simplex lattice per swarm and
        their product, the coarsest with at least ``n`` points, thinned evenly
        to ``n`` (deterministic; ``seed`` unused).
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"`n` must be a positive integer; got {n!r}")
    if method not in SAMPLERS:
        raise ValueError(f"`method` must be one of {SAMPLERS}; got {method!r}")
    m = int(n_vertices)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    if method == "dirichlet":
        x = rng.dirichlet(np.ones(m), size=(2, n))
        return x[0], x[1]
    if method == "lhs":
        u = _lhs(rng, n, 2 * m) + 1e-12
        x1, x2 = u[:, :m], u[:, m:]
        return x1 / x1.sum(1, keepdims=True), x2 / x2.sum(1, keepdims=True)
    r = 1
    while len(_simplex_lattice(m, r)) ** 2 < n:
        r += 1
    lat = _simplex_lattice(m, r)
    pairs = np.array(list(itertools.product(range(len(lat)), repeat=2)))
    pick = np.round(np.linspace(0, len(pairs) - 1, n)).astype(int)
    return lat[pairs[pick, 0]], lat[pairs[pick, 1]]
