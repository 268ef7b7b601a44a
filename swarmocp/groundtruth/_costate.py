"""Global best-response search over terminal costates (docs/ground_truth.md, "Best response").

With the hard bang-bang law the costate equation does not involve the state, so
the control :func:`~swarmocp.groundtruth._sweep.extremal_control` returns for a
terminal costate ``c`` is the same from every initial density: its flow is one
matrix ``Phi(c)`` (shape ``(M, M)``) and the final state is ``X(c) = Phi(c) x0``,
the point of the reachable set exposed by ``c``. Any optimal best response
satisfies the PMP with ``lam(T) = grad phi(x*(T))``, so its final state is a
fixed point ``x = X(grad phi(x))``: the best response is the maximum of
``phi(X(c))`` over terminal costates ``c``, a search in ``M - 1`` dimensions
(``c`` matters modulo the all-ones direction and a positive scale) instead of
over hundreds of control values.

The search has two stages.

1. **Screening with a direction bank.** For a fixed, seeded set of directions
   (each vertex ``e_j``, its negative ``-e_j``, each difference ``e_i - e_j`` of
   neighbours in the graph, and random Gaussian directions) the flows ``Phi(c)``
   are computed once per game (:func:`direction_bank`, cached in memory). For any
   initial density and opponent, ``phi(Phi x0)`` over the whole bank is then one
   batched product: every bank entry is an exact admissible control, so each value
   is an exact lower bound on the best response.
2. **Fixed-point refinement.** From the best distinct bank entries (and from
   directions the caller knows: the candidate's payoff gradient, the opponent's
   final density), the map ``c <- grad phi(X(c))`` is iterated with the exact
   sweep until the final state stops moving, a visited state recurs, or the
   iteration limit; the best exact value seen is kept. Basins that reach a state
   another basin visited are stopped early (they would follow the same path).
   When there are more starts than ``n_refined`` (by default where ``alpha <= 1`` and
   ``M >= 5``, see ``BestResponseOptions.n_refined``),
   all of them first iterate the same map on a batched uniform step grid
   (:class:`StepGrid`: switches on the grid, every control exact and admissible, one
   batched sweep per iteration for all starts), and only the best ``n_refined``
   distinct grid fixed points go on to the exact sweep. On 20- and 30-region rings
   and 4x4/5x5 grids this made the search 5-10x cheaper with the same maxima
   (docs/ground_truth.md, "Best response").

Every value returned is the exact payoff of an admissible control, so the search
is a lower bound on the supremum; it finds the global maximum when one of its
basins contains it. The independent audit (:mod:`swarmocp.audit`) and, for convex
payoffs, the proved bound (:mod:`swarmocp.groundtruth._bound`) check it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .._compiled import payoff as _payoff
from .._compiled import response as _response
from .._compiled.grid import grid_final_states, grid_flows, grid_forward, grid_stage, grid_sweep
from .._compiled.screen import distinct_rows
from .._pwc import compress
from ..game import SwarmGame
from ._sweep import _max_switches, _n_steps, flow_table

__all__ = ["DirectionBank", "StepGrid", "costate_search", "direction_bank", "step_grid"]


@dataclass(frozen=True, eq=False)
class DirectionBank:
    """Terminal costates and the exact flows of their extremal controls.

    Attributes
    ----------
    directions : ndarray, shape (N, M)
    flows : ndarray, shape (N, M, M)
        ``flows[k] @ x0`` is the final state from ``x0`` under the (step-wise) extremal
        control of ``directions[k]``, for every initial density ``x0``.
    """

    directions: np.ndarray
    flows: np.ndarray


_BANKS: dict[tuple[SwarmGame, int, int], DirectionBank] = {}


def _bank_directions(game: SwarmGame, size: int, seed: int) -> np.ndarray:
    M = game.n_vertices
    eye = np.eye(M)
    rows = [eye, -eye]
    src, dst = game.graph.sources, game.graph.targets
    rows.append(eye[dst] - eye[src])
    rows.append(eye[src] - eye[dst])
    c = np.concatenate(rows)
    n_random = max(size - c.shape[0], 0)
    rng = np.random.default_rng(seed)
    return np.concatenate([c, rng.normal(size=(n_random, M))])


def direction_bank(game: SwarmGame, size: int = 0, seed: int = 0) -> DirectionBank:
    """The game's bank of directions with the flows of their controls (cached per game, size, seed).

    The bank's controls come from a batched sweep on a uniform grid of steps
    (:func:`_batched_flows`): each is bang-bang with switches on the grid, an
    exact admissible control whose flow is exact, so ``flows[k] @ x0`` is a
    reachable final state (a screening value and a lower bound); the fixed-point
    refinement then uses the exact sweep.

    Parameters
    ----------
    game : SwarmGame
    size : int
        At least this many directions: the structured ones (vertices, their
        negatives, both signs of every edge's difference) and random ones to fill up.
    seed : int
        Seed of the random directions.
    """
    key = (game, int(size), int(seed))
    bank = _BANKS.get(key)
    if bank is not None:
        return bank
    dirs = _bank_directions(game, size, seed)
    flows = _batched_flows(game, dirs)
    dirs.setflags(write=False)
    flows.setflags(write=False)
    if len(_BANKS) >= 32:
        _BANKS.clear()
    bank = _BANKS[key] = DirectionBank(directions=dirs, flows=flows)
    return bank


#: Steps of the bank's batched sweep (at least; more where the rates need them).
BANK_STEPS = 32

#: Steps of the batched fixed-point stage (at least; more where the rates need them).
GRID_STEPS = 64


def _plain(a: np.ndarray, dtype: type = float) -> np.ndarray:
    """``a`` as a C-contiguous, writeable array of ``dtype`` (the kernels' one signature; a
    read-only array would compile another)."""
    return np.require(a, dtype=dtype, requirements=("C", "W"))


class StepGrid:
    """Batched step-wise bang-bang sweeps of many terminal costates at once.

    Backward from ``lam(T) = c``, each of ``n`` uniform steps of length ``delta`` takes
    the bang-bang pattern of the costate at its end (``u_e = u_max`` where ``lam_t >
    lam_s``) and moves ``lam`` by the transpose of the pattern's exact flow ``expm(delta
    A(u))``; the forward pass takes ``x0`` through the same flows. The compiled kernels
    (:mod:`swarmocp._compiled.grid`) apply each flow to the vector by uniformization on
    the sparse generator, truncated below rounding, without forming it. Each row's
    control is bang-bang with switches on the grid: an exact admissible control with an
    exact flow, so its final state is reachable and its payoff an exact lower bound.

    A sweep's result (``steps`` below) is the rows' patterns, a bool array ``(n, N, E)``
    in forward time order: ``steps[k, i]`` is row ``i``'s pattern on ``[k delta, (k + 1)
    delta]``.
    """

    def __init__(self, game: SwarmGame, n: int):
        g = game.graph
        self.game = game
        self.n = int(n)
        self.delta = game.horizon / self.n
        self.src = _plain(g.sources, np.int64)
        self.dst = _plain(g.targets, np.int64)
        self.lo = _plain(g.u_min_array)
        self.hi = _plain(g.u_max_array)
        self.active = self.hi > self.lo

    def _edges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        return self.src, self.dst, self.lo, self.hi, self.delta

    def sweep(self, C: np.ndarray) -> np.ndarray:
        """The patterns ``(n, N, E)`` (forward in time) of the backward sweeps of the rows of
        ``C`` (N, M)."""
        return grid_sweep(*self._edges(), self.n, _plain(C))

    def flows(self, steps: np.ndarray) -> np.ndarray:
        """The rows' flows ``Phi`` (N, M, M) over the horizon."""
        return grid_flows(*self._edges(), _plain(steps, np.bool_), self.game.n_vertices)

    def final_states(self, steps: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """The rows' final states (N, M) from the initial density ``x0``."""
        return grid_forward(*self._edges(), _plain(steps, np.bool_), _plain(x0))

    def sweep_final_states(self, C: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """``final_states(sweep(C), x0)``, the same numbers, without keeping the patterns."""
        return grid_final_states(*self._edges(), self.n, _plain(C), _plain(x0))

    def control(self, steps: np.ndarray, row: int) -> tuple[np.ndarray, np.ndarray]:
        """Row ``row``'s control as ``(times (K+1,), u (K, E))``, arcs merged."""
        times = np.linspace(0.0, self.game.horizon, self.n + 1)
        return compress(times, np.where(steps[:, row, :], self.hi, self.lo))


def _grid_steps(game: SwarmGame, at_least: int) -> int:
    """Steps of a batched sweep: ``at_least``, more where ``delta |A(u_max)|_1 > 1/2``."""
    g = game.graph
    rate = float(np.max(np.abs(g.generator(g.u_max_array)).sum(axis=0)))
    return max(at_least, int(np.ceil(game.horizon * rate / 0.5)))


@lru_cache(maxsize=64)
def step_grid(game: SwarmGame, n_steps: int = GRID_STEPS) -> StepGrid:
    """The game's :class:`StepGrid` of (at least) ``n_steps`` steps (cached per game)."""
    return StepGrid(game, _grid_steps(game, n_steps))


def _batched_flows(game: SwarmGame, C: np.ndarray) -> np.ndarray:
    """Flows ``(N, M, M)`` of the step-wise bang-bang controls of terminal costates ``C`` (N, M)
    on :data:`BANK_STEPS` steps (:class:`StepGrid`)."""
    grid = StepGrid(game, _grid_steps(game, BANK_STEPS))
    return grid.flows(grid.sweep(C))


def mixture_objective(game: SwarmGame, X: np.ndarray, Y: np.ndarray, w: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """``phi(x) = sum_j w_j S_a(x - y_j)`` and its gradient at each row of ``X`` (N, M):
    values (N,), gradients (N, M) (one compiled call, :func:`swarmocp._compiled.payoff.mixture`)."""
    return _payoff.mixture(np.ascontiguousarray(X, dtype=float),
                           np.ascontiguousarray(Y, dtype=float),
                           np.ascontiguousarray(w, dtype=float), float(game.alpha))


#: Plain fixed-point iterations of the batched stage (at most; converged rows stop).
GRID_ITER = 30


def _grid_stage(game: SwarmGame, x0: np.ndarray, Y: np.ndarray, w: np.ndarray,
                C: np.ndarray, n_iter: int) -> tuple[np.ndarray, np.ndarray]:
    """Every row of ``C`` iterated by ``c <- grad phi(X(c))`` on the batched step grid.

    Returns each row's best value seen (the first, where several are equal) and its
    final state (the values are exact payoffs of the grid's admissible controls). Rows
    whose final state stops moving leave the batch. A moving row whose final state
    equals (bit for bit) that of an earlier moving row leaves it too: from there its
    path *is* that row's (the map depends on the state alone, and the kernel treats rows
    independently), so it takes that row's later values instead of recomputing them.
    One compiled call (:func:`swarmocp._compiled.grid.grid_stage`).
    """
    grid = step_grid(game)
    return grid_stage(*grid._edges(), grid.n, _plain(C), _plain(x0), _plain(Y), _plain(w),
                      float(game.alpha), int(n_iter))


def costate_search(game: SwarmGame, x0: np.ndarray, Y: np.ndarray, w: np.ndarray, *,
                   bank: DirectionBank, n_basins: int = 4, n_iter: int = 40,
                   directions: list[np.ndarray] | None = None, same_atol: float = 1e-7,
                   anderson: int = 3, n_refined: int | None = None,
                   grid_iter: int = GRID_ITER
                   ) -> list[tuple[float, np.ndarray, np.ndarray, np.ndarray]]:
    """Local maxima of ``phi(X(c))`` found from the bank's best entries by the fixed-point map.

    Each path iterates ``z <- G(z) = X(grad phi(z))`` on the final state ``z`` with
    Anderson acceleration of depth ``anderson`` (0: the plain map): only the point
    ``z`` at which the payoff gradient is taken is extrapolated, every value recorded is
    that of an exact extremal ``X(c)`` (an admissible control). A step whose exact value
    falls below the path's best restarts the acceleration from the best point.

    With ``n_refined`` smaller than the number of starts, every start first goes
    through the plain map on the batched step grid (:func:`_grid_stage`, at most
    ``grid_iter`` iterations), and only the ``n_refined`` distinct grid fixed points
    of largest value start exact paths, from their payoff gradients.

    Parameters
    ----------
    game : SwarmGame
    x0 : ndarray, shape (M,)
        The player's initial density.
    Y : ndarray, shape (n, M); w : ndarray, shape (n,)
        Opponent final states and their probabilities (``phi = sum_j w_j S_a(x - y_j)``).
    bank : DirectionBank
    n_basins : int
        Distinct best bank entries (by final state) refined by the fixed-point map.
    n_iter : int
        Exact sweeps per basin.
    directions : list of ndarray, optional
        Extra starting costates, refined first.
    n_refined : int or None
        Exact paths after the grid stage (None: no grid stage, every start exactly).
    grid_iter : int
        Iterations of the grid stage.
    same_atol : float
        Final states closer than this (max norm) are the same point.
    anderson : int
        Depth of the Anderson acceleration (0: plain fixed-point iteration).

    Returns
    -------
    list of (value, times, u, final_state)
        One entry per refined basin, each the best exact point of its path.
    """
    M = x0.shape[0]
    X = (bank.flows.reshape(-1, M) @ x0).reshape(-1, M)  # (N, M), one matrix-vector product
    vals, grads = mixture_objective(game, X, Y, w)
    order = np.argsort(-vals, kind="stable")
    starts: list[np.ndarray] = [np.asarray(c, dtype=float) for c in directions or []]
    # the first fixed-point step from each of the n_basins best distinct entries
    for k in distinct_rows(np.ascontiguousarray(X), order.astype(np.int64), int(n_basins),
                           float(same_atol)):
        starts.append(grads[k])
    if n_refined is not None and len(starts) > n_refined:
        # the batched stage takes every start (the caller's directions and the bank's
        # basins) to its grid fixed point; the exact sweeps then refine the best
        # n_refined distinct of them
        gv, gx = _grid_stage(game, x0, Y, w, np.array(starts), grid_iter)
        kept: list[np.ndarray] = []
        exact_starts = []
        for k in np.argsort(-gv, kind="stable"):
            if len(kept) >= n_refined:
                break
            if any(np.max(np.abs(gx[k] - p)) <= same_atol for p in kept):
                continue
            kept.append(gx[k])
            exact_starts.append(mixture_objective(game, gx[k][None, :], Y, w)[1][0])
        starts = exact_starts
    if not starts:
        return []
    g = game.graph
    vals, _, states, PT, PU, PK = _response.fixed_point_paths(
        g.sources, g.targets, g.u_min_array, g.u_max_array, float(game.horizon),
        _n_steps(game, 128), _max_switches(game), _plain(x0), _plain(Y), _plain(w),
        float(game.alpha), _plain(np.array(starts)), int(n_iter), int(anderson),
        float(same_atol), *flow_table(game, _n_steps(game, 128)))
    return [(float(vals[k]), PT[k, :PK[k] + 1], PU[k, :PK[k]], states[k])
            for k in range(vals.size)]
