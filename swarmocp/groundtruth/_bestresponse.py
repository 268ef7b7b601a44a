"""Best responses and the Nash gap of open-loop strategy pairs.

(docs/model.md, "Nash gap and certificates")

The players couple only through the terminal state, so player ``i``'s best
response to any opponent control depends on the opponent's final density
``y = x_{-i}(T)`` alone:

.. math::

    BR_i(y) = \\max_{u_i(\\cdot)} \\; \\phi(x_i(T)), \\qquad
    \\phi(x) = \\sum_j w_j\\, S_a(x - y_j),

a single-player terminal-payoff optimal control problem with bilinear
dynamics (a mixture of opponent final states ``y_j`` with weights ``w_j``
gives the expected payoff against a mixed strategy).

It is solved by direct multiple shooting with exact transitions: controls
piecewise constant on a grid (a uniform grid of ``n_intervals`` merged with
the start's own boundaries, so every start is representable), states
propagated by matrix exponentials, the exact gradient
``d phi / d u_{k,e} = int_{t_k}^{t_{k+1}} sigma_e dt`` (adjoint sweep, the
integral by 3-point Gauss-Legendre on the exact flows), maximized by L-BFGS-B
from several starts. Each local solution is then *polished*: the exact
bang-bang sweep for its own terminal payoff gradient
(:func:`swarmocp.sweep.extremal_control`) refines the switching times off the
grid, and is kept whenever it is better.

What the gap means. ``BR_i`` is the best payoff *found*: every value is the
exact payoff of an admissible piecewise-constant control, so ``BR_i`` is a
lower bound on the true supremum, and the Nash gap ``max_i (BR_i - J_i)`` is a
lower bound on the true exploitability. It is exact when a global maximizer
lies in the basin of one of the starts (the starts are the candidate itself,
the bang-bang extremal for the candidate's payoff gradient, and the extremals
concentrating mass on each vertex).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.optimize import Bounds, minimize

from .._compiled import response as _response
from .._pwc import compress, merge_times, resample
from ..game import SwarmGame
from ..policy import OpenLoopSchedule
from ..simulate import simulate
from ._checks import sums_to_one
from ._costate import _plain, costate_search, direction_bank, mixture_objective
from ._sweep import _MEMO as _SWEEP_MEMO
from ._sweep import _max_switches, _memo_put, _n_steps, extremal_control, final_state, flow_table
from ._sweep import clear_memo as sweep_clear_memo

__all__ = ["BestResponse", "BestResponseOptions", "NashGap", "best_response", "clear_memo",
           "nash_gap", "response_objective"]

#: Starts polished besides the given ones when the global search runs (``n_polished=None``).
GLOBAL_POLISHED = 3

#: Fewest fixed-point basins of the default global search (``n_basins=None``).
MIN_BASINS = 4

#: Fixed-point basins per vertex of the default global search: ``max(MIN_BASINS, 2 M)``.
BASINS_PER_VERTEX = 2

#: Fixed-point basins per vertex where the grid stage runs (``n_basins=None``): ``4 M``. The
#: independent audit of 50 ring20 states found deviations 0.9e-6 .. 5.5e-6 above the
#: searched gap on 3 of them that 2 M basins missed, with or without the grid stage, and
#: 4 M found all three (docs/certificates.md §6); the grid stage makes them affordable.
GRID_BASINS_PER_VERTEX = 4

#: Basins refined with the exact sweep after the grid stage (``n_refined=None``, alpha <= 1).
REFINED_BASINS = 4

#: Fewest vertices for the default grid stage (``n_refined=None``): below, exact sweeps are
#: cheap (tabulated patterns, few switches) and the grid stage cost more than it saved
#: (four-region solves 15 % slower; five regions even, six and more faster).
GRID_STAGE_MIN_M = 5

#: Largest default direction bank (``bank_size = 0``).
BANK_MAX = 6000

#: The default bank also keeps ``size * M**3`` (the cost of its flow products per step)
#: below this, so that building it stays a few seconds on large graphs (M = 50: 1600).
BANK_FLOP_BUDGET = 2e8

_GL_NODES = np.array([0.5 - np.sqrt(0.15), 0.5, 0.5 + np.sqrt(0.15)])
_GL_WEIGHTS = np.array([5.0, 8.0, 5.0]) / 18.0


def _refined(game: SwarmGame, n_refined: int | None) -> int | None:
    """The basins refined exactly after the grid stage: ``n_refined``, or its default (see
    the options); None: no grid stage, every start refined exactly."""
    if n_refined is not None:
        return n_refined
    if game.alpha > 1 or game.n_vertices < GRID_STAGE_MIN_M:
        return None
    return REFINED_BASINS


def _check_int(name: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ValueError(f"`{name}` must be an integer >= {low}; got {value!r}")


@dataclass(frozen=True, kw_only=True)
class BestResponseOptions:
    """Settings of :func:`best_response` (validated at construction).

    Attributes
    ----------
    n_intervals : int, default 24
        Uniform grid intervals of the direct method (merged with each start's own grid).
    n_local : int, default 3
        Number of best starts optimized by L-BFGS-B.
    n_random : int, default 0
        Additional starts: extremals of random terminal costates (seeded by ``seed``).
    max_iter : int, default 60
        L-BFGS-B iterations per start (0: no local optimization, only the starts and
        their bang-bang polishing, a cheap lower bound).
    n_polish : int, default 4
        Rounds of exact bang-bang polishing of each start and each local solution.
    n_polished : int or None, default None
        Polish only the given starts and this many of the other starts (the best by
        payoff); None: all, or :data:`GLOBAL_POLISHED` when the global search runs.
    seed : int, default 0
        Seed of the random starts (results are deterministic).
    global_search : bool, default True
        Add the global search over terminal costates (:mod:`._costate`) to the
        starts whenever ``max_iter > 0``: the game's direction bank screens the
        reachable set, and the ``n_basins`` best distinct entries (plus the
        candidate's payoff gradient and the opponent's final density as
        directions) are refined by the fixed-point map ``c <- grad phi(X(c))``.
    bank_size : int, default 0
        Directions in the bank (at least; 0: ``bank_per_vertex_squared * M**2``,
        at most :data:`BANK_MAX` and ``BANK_FLOP_BUDGET / M**3``).
    bank_per_vertex_squared : int, default 30
        Bank directions per squared vertex count when ``bank_size`` is 0.
    n_basins : int or None, default None
        Distinct best bank entries refined by the fixed-point map; None:
        ``max(MIN_BASINS, BASINS_PER_VERTEX * M)`` (4 and 2), and ``4 M``
        (:data:`GRID_BASINS_PER_VERTEX`) where the grid stage runs. On 20-region rings
        four basins missed the global maximum (it lay in the 8th, 8th and 31st
        distinct screening maxima of three states, docs/certificates.md §6), and
        ``2 M`` missed deviations of up to 5.5e-6 on 3 of 50 audited states, so the
        default grows with the graph.
    n_fixed_point : int, default 40
        Iterations of the fixed-point map per basin with the exact sweep.
    n_refined : int or None, default None
        Starts refined with the exact sweep after a grid stage: all starts (the
        ``n_basins`` bank entries and the caller's directions) first go through the
        same map on a batched uniform step grid (switches on the grid,
        :class:`~swarmocp.groundtruth._costate.StepGrid`), and only the best
        ``n_refined`` distinct grid fixed points are refined exactly.
        None: :data:`REFINED_BASINS` where ``alpha <= 1`` (the payoff is convex and the
        plain map ascends) and ``M >= GRID_STAGE_MIN_M`` (5); every basin, no grid stage,
        where ``alpha > 1`` (there the grid stage lost up to 8e-5 on ten-region states at
        ``alpha = 20``: docs/ground_truth.md) or on smaller graphs.
    """

    n_intervals: int = 24
    n_local: int = 3
    n_random: int = 0
    max_iter: int = 60
    n_polish: int = 4
    n_polished: int | None = None
    seed: int = 0
    global_search: bool = True
    bank_size: int = 0
    bank_per_vertex_squared: int = 30
    n_basins: int | None = None
    n_fixed_point: int = 40
    n_refined: int | None = None

    def __post_init__(self) -> None:
        _check_int("n_intervals", self.n_intervals, 1)
        _check_int("n_local", self.n_local, 1)
        _check_int("n_random", self.n_random, 0)
        _check_int("max_iter", self.max_iter, 0)
        _check_int("n_polish", self.n_polish, 0)
        if self.n_polished is not None:
            _check_int("n_polished", self.n_polished, 0)
        _check_int("seed", self.seed, 0)
        if not isinstance(self.global_search, bool):
            raise ValueError(f"`global_search` must be True or False; got "
                             f"{self.global_search!r}")
        _check_int("bank_size", self.bank_size, 0)
        _check_int("bank_per_vertex_squared", self.bank_per_vertex_squared, 1)
        if self.n_basins is not None:
            _check_int("n_basins", self.n_basins, 1)
        _check_int("n_fixed_point", self.n_fixed_point, 1)
        if self.n_refined is not None:
            _check_int("n_refined", self.n_refined, 1)

    def replace(self, **changes: Any) -> BestResponseOptions:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def coerce(cls, value: BestResponseOptions | dict[str, Any] | None) -> BestResponseOptions:
        """``value`` as options: an instance, a dict of fields, or None (the defaults)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, dict):
            unknown = sorted(set(value) - {f.name for f in dataclasses.fields(cls)})
            if unknown:
                raise ValueError(f"unknown best-response option(s) {unknown}; expected some of "
                                 f"{sorted(f.name for f in dataclasses.fields(cls))}")
            return cls(**value)
        raise TypeError(f"best-response options must be BestResponseOptions, a dict or None; "
                        f"got {type(value).__name__}")


@dataclass(frozen=True, kw_only=True, eq=False)
class BestResponse:
    """Player ``player``'s best response found against fixed opponent final state(s).

    Attributes
    ----------
    player : int
        1 or 2.
    payoff : float
        Exact payoff of ``controls`` (expected payoff against a mixture).
    times : ndarray, shape (K+1,)
    controls : ndarray, shape (K, E)
        The best response, piecewise constant on ``times``.
    final_state : ndarray, shape (M,)
    start_values : list of float
        Payoff of each start before optimization (the first is the candidate if given).
    local_values : list of float
        Payoff after local optimization and polishing, per optimized start.
    """

    player: int
    payoff: float
    times: np.ndarray
    controls: np.ndarray
    final_state: np.ndarray
    start_values: list[float] = field(default_factory=list)
    local_values: list[float] = field(default_factory=list)

    @property
    def n_starts(self) -> int:
        return len(self.local_values)

    @property
    def schedule(self) -> OpenLoopSchedule:
        """The best response as an :class:`OpenLoopSchedule`.

        Only the player's own slot (``u1`` for player 1) is meaningful; the
        other slot repeats the same controls so the object is valid.
        """
        return OpenLoopSchedule(times=self.times, u1=self.controls, u2=self.controls)


@dataclass(frozen=True, kw_only=True, eq=False)
class NashGap:
    """Nash gap (exploitability) of a strategy pair.

    Attributes
    ----------
    gap : float
        ``max_i (BR_i - J_i)`` (>= 0 up to rounding; a lower bound on the true
        exploitability, see :mod:`swarmocp.bestresponse`).
    payoffs : ndarray, shape (2,)
        ``(J1, J2)`` of the pair, from the exact simulator.
    best_responses : ndarray, shape (2,)
        ``(BR1, BR2)``.
    gains : ndarray, shape (2,)
        ``BR_i - J_i``.
    responses : tuple of BestResponse
    deviations : tuple of OpenLoopSchedule
        ``deviations[i]``: the pair with player ``i+1`` switched to its best
        response (re-simulates to ``best_responses[i]``).
    """

    gap: float
    payoffs: np.ndarray
    best_responses: np.ndarray
    gains: np.ndarray
    responses: tuple[BestResponse, BestResponse]
    deviations: tuple[OpenLoopSchedule, OpenLoopSchedule]


# --------------------------------------------------------------------------- objective
@lru_cache(maxsize=64)
def _vertex_extremals(game: SwarmGame) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """Per vertex ``j``, the control gathering as much mass as possible in ``j`` (cached)."""
    out = []
    for j in range(game.n_vertices):
        t, u = extremal_control(game, np.eye(game.n_vertices)[j])
        t.setflags(write=False)
        u.setflags(write=False)
        out.append((t, u))
    return tuple(out)


def _padded(controls: list[tuple[np.ndarray, np.ndarray]], n_edges: int
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Controls ``(times (K+1,), u (K, E))`` as the kernels' padded arrays ``(n, Kmax + 1)``,
    ``(n, Kmax, E)`` and their arc counts ``(n,)``."""
    kmax = max((u.shape[0] for _, u in controls), default=0)
    PT = np.zeros((len(controls), kmax + 1))
    PU = np.zeros((len(controls), kmax, n_edges))
    PK = np.empty(len(controls), dtype=np.int64)
    for i, (t, u) in enumerate(controls):
        K = u.shape[0]
        PT[i, :K + 1] = t
        PU[i, :K] = u
        PK[i] = K
    return PT, PU, PK


class _NoRows(dict):
    """``_NO_ROWS[M]``: an empty (0, M) float array (no random directions), one per ``M``."""

    def __missing__(self, M: int) -> np.ndarray:
        self[M] = np.zeros((0, M))
        return self[M]


_NO_ROWS = _NoRows()


@lru_cache(maxsize=64)
def _vertex_table(game: SwarmGame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_vertex_extremals` as padded arrays (:func:`_padded`; cached per game)."""
    return _padded(list(_vertex_extremals(game)), game.n_edges)  # writeable: one signature


def _opponents(game: SwarmGame, y: np.ndarray, weights: np.ndarray | None
               ) -> tuple[np.ndarray, np.ndarray]:
    Y = np.atleast_2d(np.asarray(y, dtype=float))
    if Y.ndim != 2 or Y.shape[1] != game.n_vertices:
        raise ValueError(f"`opponent_final_state` must have shape (M,) or (n, M) with M = "
                         f"{game.n_vertices}; got shape {np.shape(y)}")
    if not np.all(np.isfinite(Y)):
        raise ValueError("`opponent_final_state` must be finite")
    if weights is None:
        w = np.full(Y.shape[0], 1.0 / Y.shape[0])
    else:
        w = np.asarray(weights, dtype=float).ravel()
        if w.shape != (Y.shape[0],) or np.any(w < 0) or not sums_to_one(w):
            raise ValueError(f"`weights` must be {Y.shape[0]} non-negative numbers summing to "
                             f"1; got {weights!r}")
    return Y, w


def response_objective(game: SwarmGame, x: np.ndarray, Y: np.ndarray, w: np.ndarray
                       ) -> tuple[float, np.ndarray]:
    """``phi(x) = sum_j w_j S_a(x - y_j)`` and its gradient (the terminal costate)."""
    v, G = mixture_objective(game, np.asarray(x, dtype=float)[None, :], Y, w)
    return float(v[0]), G[0]


def _negated(prob: _GridProblem) -> Any:
    def f(z: np.ndarray) -> tuple[float, np.ndarray]:
        v, gr = prob.evaluate(z)
        return -v, -gr
    return f


class _GridProblem:
    """``max phi(x(T))`` over piecewise-constant controls on a fixed grid, exact gradients."""

    def __init__(self, game: SwarmGame, x0: np.ndarray, Y: np.ndarray, w: np.ndarray,
                 times: np.ndarray):
        self.game = game
        self.x0 = _plain(x0)
        self.Y, self.w = _plain(Y), _plain(w)
        self.times = times
        self.h = _plain(np.diff(times))
        self.K, self.E = self.h.size, game.n_edges
        self.n_eval = 0

    def evaluate(self, uflat: np.ndarray) -> tuple[float, np.ndarray]:
        self.n_eval += 1
        g = self.game.graph
        u = _plain(np.reshape(uflat, (self.K, self.E)))
        val, grad = _response.grid_objective(g.sources, g.targets, self.h, u, self.x0, self.Y,
                                             self.w, float(self.game.alpha), _GL_NODES,
                                             _GL_WEIGHTS)
        return val, grad.ravel()


#: L-BFGS-B's tolerance on the projected gradient (its ``pgtol``).
LBFGS_GTOL = 1e-11


def _stops_at_start(prob: _GridProblem, z0: np.ndarray, lb: np.ndarray, ub: np.ndarray,
                    gtol: float) -> bool:
    """Whether L-BFGS-B, started at ``z0`` (inside the bounds), stops there at once.

    Its first test, before any step: the largest entry of the projected gradient of the
    minimized ``-phi`` (``g_i < 0``: ``max(z_i - ub_i, g_i)``, else ``min(z_i - lb_i, g_i)``)
    at most ``gtol``; then it returns ``z0`` unchanged. A polished bang-bang start, whose
    switching functions have the signs of its controls, nearly always passes (every start
    of the ten-region and four-region benchmark states did), and the test costs one
    objective evaluation instead of the optimizer's set-up.
    """
    v, grad = prob.evaluate(z0)
    gr = -grad
    if not (np.isfinite(v) and np.all(np.isfinite(gr))):
        return False
    pg = np.where(gr < 0, np.maximum(z0 - ub, gr), np.minimum(z0 - lb, gr))
    return bool(np.max(np.abs(pg), initial=0.0) <= gtol)


def _value(game: SwarmGame, x0: np.ndarray, Y: np.ndarray, w: np.ndarray, times: np.ndarray,
           u: np.ndarray) -> tuple[float, np.ndarray]:
    xT = final_state(game, times, u, x0)
    return _objective(game, xT, Y, w)[0], xT


def _objective(game: SwarmGame, x: np.ndarray, Y: np.ndarray, w: np.ndarray
               ) -> tuple[float, np.ndarray]:
    """:func:`response_objective`, memoized on the bytes of its inputs (exact reuse)."""
    key = (game, x.tobytes(), Y.tobytes(), w.tobytes())
    hit = _OBJ_MEMO.get(key)
    if hit is None:
        if len(_OBJ_MEMO) >= 20000:
            _OBJ_MEMO.clear()
        hit = response_objective(game, x, Y, w)
        hit[1].setflags(write=False)
        _OBJ_MEMO[key] = hit
    return hit


_OBJ_MEMO: dict[tuple, tuple[float, np.ndarray]] = {}


def clear_memo() -> None:
    """Forget memoized objectives and exact sweeps (:func:`swarmocp.sweep.clear_memo`)."""
    _OBJ_MEMO.clear()
    sweep_clear_memo()


def _polish(game: SwarmGame, x0: np.ndarray, Y: np.ndarray, w: np.ndarray, times: np.ndarray,
            u: np.ndarray, val: float, xT: np.ndarray, n_polish: int
            ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Replace ``u`` by the exact bang-bang extremal of its own payoff gradient if better
    (up to ``n_polish`` rounds; one compiled call, :func:`swarmocp._compiled.response.polish`)."""
    if n_polish <= 0:
        return val, times, u, xT
    times, u = _plain(times), _plain(u)
    key = ("polish", game, x0.tobytes(), Y.tobytes(), w.tobytes(), u.shape, times.tobytes(),
           u.tobytes(), float(val), int(n_polish))
    hit = _SWEEP_MEMO.get(key)
    if hit is None:
        g = game.graph
        v, t, u2, x = _response.polish(
            g.sources, g.targets, g.u_min_array, g.u_max_array, float(game.horizon),
            _n_steps(game, 128), _max_switches(game), _plain(x0), _plain(Y), _plain(w),
            float(game.alpha), times, u, float(val), _plain(xT), int(n_polish),
            *flow_table(game, _n_steps(game, 128)))
        hit = (np.array([v]), t, u2, x)
        _memo_put(key, hit)  # exact reuse: the kernel is deterministic
    return float(hit[0][0]), hit[1].copy(), hit[2].copy(), hit[3].copy()


def best_response(game: SwarmGame, player: int, x_own_0: np.ndarray,
                  opponent_final_state: np.ndarray, *, weights: np.ndarray | None = None,
                  starts: list[tuple[np.ndarray, np.ndarray]] | None = None,
                  options: BestResponseOptions | dict[str, Any] | None = None,
                  **fields: Any) -> BestResponse:
    """Player ``player``'s best response to the opponent's final density (or a mixture of them).

    Parameters
    ----------
    game : SwarmGame
    player : {1, 2}
        Only used to label the result: both players' payoffs are ``S_a(own - other)``.
    x_own_0 : ndarray, shape (M,)
        The player's initial density.
    opponent_final_state : ndarray, shape (M,) or (n, M)
        The opponent's final density; ``n`` rows with ``weights`` for a mixture.
    weights : ndarray, shape (n,), optional
        Probabilities of the rows of ``opponent_final_state`` (default uniform).
    starts : list of (times, u), optional
        Extra starting controls (e.g. the candidate's own), ``times`` (K+1,), ``u`` (K, E).
    options : BestResponseOptions or dict, optional
        Search settings (defaults: ``BestResponseOptions()``).
    **fields
        Individual fields of :class:`BestResponseOptions` (``n_intervals=...``), applied
        on top of ``options``.

    Returns
    -------
    BestResponse
        Never raises for numerical trouble; the candidate itself is the fallback.
    """
    if player not in (1, 2):
        raise ValueError(f"`player` must be 1 or 2; got {player!r}")
    x0 = game.validate_state(x_own_0, "x_own_0")
    if x0.ndim != 1:
        raise ValueError(f"`x_own_0` must be one density of shape (M,); got shape {x0.shape}")
    Y, w = _opponents(game, opponent_final_state, weights)
    opts = BestResponseOptions.coerce(options)
    if fields:
        opts = BestResponseOptions.coerce({**dataclasses.asdict(opts), **fields})
    return _best_response(game, player, _plain(x0), _plain(Y), _plain(w), starts or [], opts)


def _best_response(game: SwarmGame, player: int, x0: np.ndarray, Y: np.ndarray, w: np.ndarray,
                   starts: list[tuple[np.ndarray, np.ndarray]], opts: BestResponseOptions
                   ) -> BestResponse:
    """:func:`best_response` on validated inputs: ``x0`` (M,) a density, ``Y`` (J, M) and
    ``w`` (J,) the opponent's final states and probabilities, all C-contiguous float arrays
    (the solver's own loops call this, once their inputs are checked)."""
    n_intervals, n_local, n_random = opts.n_intervals, opts.n_local, opts.n_random
    max_iter, n_polish, n_polished, seed = (opts.max_iter, opts.n_polish, opts.n_polished,
                                            opts.seed)
    T = game.horizon
    g = game.graph
    M = game.n_vertices
    # ---- starts: the given controls, the extremals of their payoff gradients and of x0's,
    # the tabulated vertex extremals, random extremals and the global search's finds, valued
    # and the chosen ones polished in one compiled call (_compiled.response.screen_starts)
    given = [(np.asarray(t_s, dtype=float), np.asarray(u_s, dtype=float))
             for t_s, u_s in starts]
    n_given = len(given)
    # the same draws as n_random calls of size M (no generator where none is drawn)
    R = np.random.default_rng(seed).normal(size=(n_random, M)) if n_random else _NO_ROWS[M]
    found_controls: list[tuple[np.ndarray, np.ndarray]] = []
    if max_iter > 0 and opts.global_search:
        grads = [_objective(game, _value(game, x0, Y, w, t_s,
                                         np.clip(u_s, g.u_min_array, g.u_max_array))[1],
                            Y, w)[1] for t_s, u_s in given]
        grads.append(_objective(game, x0, Y, w)[1])
        size = opts.bank_size or min(opts.bank_per_vertex_squared * M * M, BANK_MAX,
                                     int(BANK_FLOP_BUDGET / M ** 3))
        bank = direction_bank(game, size, seed)
        refined = _refined(game, opts.n_refined)
        n_basins = opts.n_basins
        if n_basins is None:
            per = BASINS_PER_VERTEX if refined is None else GRID_BASINS_PER_VERTEX
            n_basins = max(MIN_BASINS, per * M)
        found = costate_search(game, x0, Y, w, bank=bank, n_basins=n_basins,
                               n_iter=opts.n_fixed_point, directions=[*grads, *Y],
                               n_refined=refined)
        found_controls = [(t_s, u_s) for _, t_s, u_s, _ in found]
    # polish the given starts and the best n_polished others (default: all; with the global
    # search, whose fixed-point refinement is the same map, the best GLOBAL_POLISHED others)
    if n_polished is None and max_iter > 0 and opts.global_search:
        n_polished = GLOBAL_POLISHED
    VT, VU, VK = _vertex_table(game)
    vals_a, pv, PX, PT, PU, PK = _response.screen_starts(
        g.sources, g.targets, g.u_min_array, g.u_max_array, float(T), _n_steps(game, 128),
        _max_switches(game), x0, Y, w, float(game.alpha), *_padded(given, g.n_edges), VT, VU,
        VK, R, *_padded(found_controls, g.n_edges),
        -1 if n_polished is None else int(n_polished), int(n_polish),
        *flow_table(game, _n_steps(game, 128)))
    vals = [float(v) for v in vals_a]
    polished = [(float(pv[k]), PT[k, :PK[k] + 1], PU[k, :PK[k]], PX[k])
                for k in range(pv.size)]
    limit = len(polished) if n_polished is None else n_given + n_polished
    rank = list(range(n_given)) + [int(k) for k in np.argsort(-vals_a[n_given:],
                                                                kind="stable") + n_given]
    chosen = set(rank[:limit])
    pv = np.array([p[0] for p in polished])
    best = polished[int(np.argmax(pv))]
    # local optimization from the given starts, then the best distinct polished others (an
    # unpolished start is not optimized: its polished neighbours are better starts)
    order = list(range(n_given))
    ranked = [int(k) for k in np.argsort(-pv, kind="stable") if int(k) in chosen]
    for k in ranked:
        if len(order) >= max(n_local, n_given):
            break
        if k in order or (order and bool(np.any(np.max(np.abs(PX[order] - PX[k]), axis=1)
                                                < 1e-9))):
            continue
        order.append(k)
    for k in ranked:  # fill up if final states coincide
        if len(order) >= max(n_local, n_given):
            break
        if k not in order:
            order.append(k)
    uniform = np.linspace(0.0, T, n_intervals + 1) if max_iter > 0 else None
    local_values = [] if max_iter > 0 else [float(pv[k]) for k in order]
    for k in order if max_iter > 0 else []:
        _, t_s, u_s, _ = polished[k]
        grid = merge_times(uniform, t_s)
        prob = _GridProblem(game, x0, Y, w, grid)
        u_init = resample(t_s, u_s, grid)
        lb = np.tile(g.u_min_array, prob.K)
        ub = np.tile(g.u_max_array, prob.K)
        try:
            if _stops_at_start(prob, u_init.ravel(), lb, ub, LBFGS_GTOL):
                u_opt = u_init  # what L-BFGS-B would return, without its set-up
            else:
                res = minimize(_negated(prob), u_init.ravel(),
                               jac=True, method="L-BFGS-B", bounds=Bounds(lb, ub),
                               options={"maxiter": max_iter, "ftol": 1e-15,
                                        "gtol": LBFGS_GTOL})
                u_opt = np.clip(res.x.reshape(prob.K, prob.E), g.u_min_array, g.u_max_array)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError):
            u_opt = u_init
        v_opt, x_opt = _value(game, x0, Y, w, grid, u_opt)
        if not np.isfinite(v_opt) or polished[k][0] > v_opt:
            v_opt, grid, u_opt, x_opt = polished[k]
        cand = _polish(game, x0, Y, w, grid, u_opt, v_opt, x_opt, n_polish)
        local_values.append(cand[0])
        if cand[0] > best[0]:
            best = cand
    val, times, u, xT = best
    times, u = compress(times, u)
    return BestResponse(player=player, payoff=float(val), times=times, controls=u,
                        final_state=xT, start_values=[float(v) for v in vals],
                        local_values=[float(v) for v in local_values])


# --------------------------------------------------------------------------- Nash gap
def _as_schedule(schedule: Any) -> OpenLoopSchedule:
    if isinstance(schedule, OpenLoopSchedule):
        return schedule
    if hasattr(schedule, "schedule") and callable(schedule.schedule):
        return schedule.schedule()  # a Trajectory
    raise TypeError(f"`schedule` must be an OpenLoopSchedule (e.g. trajectory.schedule()); got "
                    f"{type(schedule).__name__}")


def deviation(schedule: OpenLoopSchedule, player: int, times: np.ndarray, u: np.ndarray
              ) -> OpenLoopSchedule:
    """The pair ``schedule`` with player ``player``'s controls replaced by ``(times, u)``."""
    grid = merge_times(schedule.times, times)
    u1 = resample(schedule.times, schedule.u1, grid)
    u2 = resample(schedule.times, schedule.u2, grid)
    new = resample(times, u, grid)
    return OpenLoopSchedule(times=grid, u1=new if player == 1 else u1,
                            u2=new if player == 2 else u2)


def nash_gap(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray, schedule: OpenLoopSchedule,
             **options: Any) -> NashGap:
    """Nash gap ``max_i (BR_i - J_i)`` of an open-loop strategy pair.

    Parameters
    ----------
    game : SwarmGame
    x1_0, x2_0 : ndarray, shape (M,)
        Initial densities.
    schedule : OpenLoopSchedule
        Both players' controls (for a closed-loop rollout pass ``trajectory.schedule()``:
        the realized controls, judged as open-loop strategies).
    **options
        Passed to :func:`best_response` (``n_intervals``, ``n_local``, ``n_random``,
        ``max_iter``, ``n_polish``, ``seed``).

    Returns
    -------
    NashGap
    """
    sched = _as_schedule(schedule)
    x1 = game.validate_state(x1_0, "x1_0")
    x2 = game.validate_state(x2_0, "x2_0")
    if x1.ndim != 1 or x2.ndim != 1:
        raise ValueError("`x1_0` and `x2_0` must be single densities of shape (M,)")
    if sched.u1.shape[1] != game.n_edges:
        raise ValueError(f"`schedule` must have {game.n_edges} controls per interval (one per "
                         f"edge); got {sched.u1.shape[1]}")
    traj = simulate(game, sched, x1, x2)
    J = np.asarray(traj.payoffs, dtype=float)
    y1, y2 = traj.final_state
    r1 = best_response(game, 1, x1, y2, starts=[(sched.times, sched.u1)], **options)
    r2 = best_response(game, 2, x2, y1, starts=[(sched.times, sched.u2)], **options)
    br = np.array([r1.payoff, r2.payoff])
    gains = br - J
    return NashGap(gap=float(np.max(gains)), payoffs=J, best_responses=br, gains=gains,
                   responses=(r1, r2),
                   deviations=(deviation(sched, 1, r1.times, r1.controls),
                               deviation(sched, 2, r2.times, r2.controls)))
