"""Independent best-response audit: many-start IPOPT multiple shooting, judged exactly.

Nothing here comes from :mod:`swarmocp.groundtruth` (the project's own best
response and certificate): the search is :mod:`swarmocp.audit._nlp` (CasADi,
IPOPT) and every candidate, the starts included, is judged only by its exact
payoff, re-simulated with :func:`swarmocp.simulate` (matrix exponentials).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np

from ..game import SwarmGame
from ..policy import OpenLoopSchedule
from ..simulate import simulate
from ._nlp import CONVERGED_STATUSES, ShootingNLP, shooting_nlp

__all__ = ["AuditOptions", "AuditResult", "AuditStatus", "EquilibriumAudit",
           "audit_best_response", "audit_equilibrium"]


def _check_int(name: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ValueError(f"`{name}` must be an integer >= {low}; got {value!r}")


@dataclass(frozen=True, kw_only=True)
class AuditOptions:
    """Settings of the audit's search.

    Parameters
    ----------
    n_intervals : int
        Piecewise-constant control intervals ``N`` of the multiple-shooting NLP.
    starts : int
        Seeded random starts, besides the candidate's own controls, ``u_min``,
        ``u_max`` and the midpoint.
    seed : int
        Seed of the random starts.
    max_iter : int
        IPOPT iterations per start.
    tol : float
        IPOPT's convergence tolerance.
    substeps : int
        Steps per interval of the NLP's integrator (it only guides IPOPT).
    order : int
        Order of the truncated exponential series of each step (4: RK4).
    refine : int
        After the uniform-grid solves, this many of the best distinct solutions
        (and the given schedules) are solved again with free interval lengths (in
        ``[0, stretch T / N]``, summing to ``T``), so that switching times need
        not lie on the grid; 0 skips this phase.
    stretch : float
        Longest interval of the refinement, in units of ``T / N``.
    """

    n_intervals: int = 50
    starts: int = 8
    seed: int = 0
    max_iter: int = 300
    tol: float = 1e-10
    substeps: int = 1
    order: int = 8
    refine: int = 3
    stretch: float = 4.0

    def __post_init__(self) -> None:
        _check_int("n_intervals", self.n_intervals, 1)
        _check_int("starts", self.starts, 0)
        _check_int("seed", self.seed, 0)
        _check_int("max_iter", self.max_iter, 1)
        _check_int("substeps", self.substeps, 1)
        _check_int("refine", self.refine, 0)
        _check_int("order", self.order, 1)
        for name, low in (("tol", 0.0), ("stretch", 1.0)):
            v = getattr(self, name)
            if (isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)
                    or v < low or (low == 0.0 and v <= 0)):
                bound = "> 0" if low == 0.0 else f">= {low:g}"
                raise ValueError(f"`{name}` must be a finite number {bound}; got {v!r}")
            object.__setattr__(self, name, float(v))
        for name in ("n_intervals", "starts", "seed", "max_iter", "substeps", "order",
                     "refine"):
            object.__setattr__(self, name, int(getattr(self, name)))


class AuditStatus(IntEnum):
    """Outcome of one best-response audit; ``success`` iff ``CONVERGED``."""

    CONVERGED = 0  # at least one IPOPT start converged
    NOT_CONVERGED = 1  # no IPOPT start converged: the payoff is the best start's or iterate's
    NUMERICAL_ERROR = 2  # no candidate could be evaluated


@dataclass(frozen=True, kw_only=True, eq=False)
class AuditResult:
    """One player's best deviation found by the audit.

    Attributes
    ----------
    player : int
        1 or 2.
    payoff : float
        Exact payoff of ``controls`` (expected payoff against a mixed opponent).
    times : ndarray, shape (K+1,)
    controls : ndarray, shape (K, E)
        The best deviation found, piecewise constant on ``times``.
    final_state : ndarray, shape (M,)
        The player's exact final density under ``controls``.
    best_start : str
        Label of the start that led to ``controls``.
    start_labels : tuple of str
        One per start: ``"candidate"`` (``"candidate-k"`` for a mixture's
        supports), ``"u_min"``, ``"u_max"``, ``"midpoint"``, ``"random-r"``.
    start_payoffs, local_payoffs : tuple of float
        Exact payoff of each start and of IPOPT's solution from it.
    ipopt_statuses : tuple of str
        IPOPT's return status per start.
    iterations : tuple of int
        IPOPT iterations per start.
    wall_time : float
        Seconds.
    success : bool
    status : AuditStatus
    message : str
    """

    player: int
    payoff: float
    times: np.ndarray
    controls: np.ndarray
    final_state: np.ndarray
    best_start: str
    start_labels: tuple[str, ...]
    start_payoffs: tuple[float, ...]
    local_payoffs: tuple[float, ...]
    ipopt_statuses: tuple[str, ...]
    iterations: tuple[int, ...]
    wall_time: float
    success: bool
    status: AuditStatus
    message: str

    @property
    def n_starts(self) -> int:
        return len(self.start_labels)

    @property
    def n_converged(self) -> int:
        return sum(s in CONVERGED_STATUSES for s in self.ipopt_statuses)


@dataclass(frozen=True, kw_only=True, eq=False)
class EquilibriumAudit:
    """Audit of a strategy pair: each player's best unilateral deviation found.

    Attributes
    ----------
    equilibrium : {"pure", "mixed"}
    payoffs : ndarray, shape (2,)
        ``(J1, J2)`` of the audited pair, re-simulated exactly (expected payoffs if mixed).
    best_deviations : ndarray, shape (2,)
        Exact (expected) payoff of each player's best deviation found.
    gains : ndarray, shape (2,)
        ``best_deviations - payoffs``: a lower bound on each player's gain.
    max_gain : float
        ``max(gains)``: a lower bound on the pair's Nash gap.
    responses : tuple of AuditResult
    deviations : tuple of OpenLoopSchedule
        ``deviations[i]``: player ``i+1`` plays its best deviation, the other
        player its controls of the audited schedule (for a mixed pair: of its
        most probable pure pair).
    wall_time : float
    success : bool
        Both players' audits converged.
    status : AuditStatus
        The worse of the two players' statuses.
    message : str
    """

    equilibrium: str
    payoffs: np.ndarray
    best_deviations: np.ndarray
    gains: np.ndarray
    max_gain: float
    responses: tuple[AuditResult, AuditResult]
    deviations: tuple[OpenLoopSchedule, OpenLoopSchedule]
    wall_time: float
    success: bool
    status: AuditStatus
    message: str


# ----------------------------------------------------------------------------- grids
def _merge(a: np.ndarray, b: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """Union of two partitions of ``[0, T]`` (boundaries closer than ``tol`` merged)."""
    t = np.unique(np.concatenate([a, b]))
    t = t[np.concatenate([[True], np.diff(t) > tol])]
    t[-1] = max(a[-1], b[-1])
    return t


def _on_grid(times: np.ndarray, u: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Piecewise-constant ``u`` (K, E) on ``times`` evaluated on the intervals of ``grid``."""
    mid = 0.5 * (grid[:-1] + grid[1:])
    k = np.clip(np.searchsorted(times, mid, side="right") - 1, 0, len(times) - 2)
    return np.asarray(u, float)[k]


def _schedule_from_lengths(game: SwarmGame, h: np.ndarray, U: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray]:
    """``(times, u)`` from interval lengths (rescaled to sum to ``T``; empty ones dropped)."""
    T = game.horizon
    h = np.clip(np.asarray(h, float), 0.0, None)
    keep = h > 1e-12 * T
    if not np.any(keep):
        keep[:] = True
        h = np.full(h.size, T / h.size)
    h, U = h[keep], U[keep]
    t = np.concatenate([[0.0], np.cumsum(h)]) * (T / h.sum())
    t[-1] = T
    ok = np.diff(t) > 0  # lengths that rounding left positive
    t = np.concatenate([[0.0], t[1:][ok]])
    t[-1] = T
    return t, game.clip_control(U[ok])


def _snap(game: SwarmGame, u: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """Controls within ``tol`` (relative to the span) of a bound moved onto it."""
    lo, hi = game.graph.u_min_array, game.graph.u_max_array
    span = np.maximum(hi - lo, 1e-300)
    out = np.where(np.abs(u - lo) <= tol * span, lo, u)
    return np.where(np.abs(out - hi) <= tol * span, hi, out)


# ----------------------------------------------------------------------------- starts
def _start_lengths(T: float, N: int, times: np.ndarray, h_max: float) -> np.ndarray:
    """Interval lengths placing ``N`` intervals on a schedule's arcs (boundaries kept)."""
    d = np.diff(times)
    K = d.size
    if K > N:
        return np.full(N, T / N)
    n = np.ones(K, dtype=int)
    # the remaining intervals go, one at a time, to the arc with the longest pieces
    for _ in range(N - K):
        n[int(np.argmax(d / n))] += 1
    h = np.repeat(d / n, n)
    return h if np.all(d / n <= h_max) else np.full(N, T / N)


def _starts(game: SwarmGame, nlp: ShootingNLP, given: list[tuple[str, np.ndarray, np.ndarray]],
            opts: AuditOptions, player: int, given_only: bool = False
            ) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``(label, h (N,), U (N, E))`` for every start (only the given ones if ``given_only``)."""
    T, N, E = game.horizon, opts.n_intervals, game.n_edges
    lo, hi = game.graph.u_min_array, game.graph.u_max_array
    uniform = np.full(N, T / N)
    out = []
    for label, times, u in given:
        h = _start_lengths(T, N, times, nlp.h_max) if nlp.free_times else uniform
        grid = np.concatenate([[0.0], np.cumsum(h)])
        grid[-1] = times[-1]
        out.append((label, h, _on_grid(times, u, grid)))
    if given_only:
        return out
    for label, level in (("u_min", lo), ("u_max", hi), ("midpoint", 0.5 * (lo + hi))):
        out.append((label, uniform, np.tile(level, (N, 1))))
    rng = np.random.default_rng([opts.seed, player])
    for r in range(opts.starts):
        if r % 2 == 0:  # independent uniform levels per interval and edge
            U = lo + (hi - lo) * rng.random((N, E))
        else:  # bang-bang with up to two switches per edge
            U = np.empty((N, E))
            for e in range(E):
                cuts = np.sort(rng.integers(0, N + 1, size=2))
                first = rng.random() < 0.5
                level = np.where((np.arange(N) >= cuts[0]) & (np.arange(N) < cuts[1]),
                                 not first, first)
                U[:, e] = np.where(level, hi[e], lo[e])
        out.append((f"random-{r}", uniform, U))
    return out


# ----------------------------------------------------------------------------- search
def _search(game: SwarmGame, player: int, x0: np.ndarray, Y: np.ndarray, w: np.ndarray,
            given: list[tuple[str, np.ndarray, np.ndarray]], opts: AuditOptions,
            judge: Any) -> AuditResult:
    """Run IPOPT from every start; judge starts and solutions by ``judge(times, u) -> float``.

    Phase 1 solves on the uniform grid from every start; phase 2 (``opts.refine`` > 0)
    frees the interval lengths, warm-started from the given schedules (their own
    boundaries kept) and from the ``refine`` best distinct phase-1 solutions.
    """
    t0 = time.perf_counter()
    N, T = opts.n_intervals, game.horizon
    uniform = np.full(N, T / N)
    best: tuple[float, np.ndarray, np.ndarray, str] | None = None
    labels, s_vals, l_vals, statuses, iters = [], [], [], [], []

    def consider(value: float, t: np.ndarray, u: np.ndarray, label: str) -> None:
        nonlocal best
        if math.isfinite(value) and (best is None or value > best[0]):
            best = (value, t, u, label)

    def evaluate(t: np.ndarray, u: np.ndarray) -> float:
        try:
            return float(judge(t, u))
        except (ValueError, FloatingPointError, np.linalg.LinAlgError):
            return float("nan")

    def solve(nlp: ShootingNLP, label: str, h: np.ndarray, U: np.ndarray
              ) -> tuple[float, np.ndarray, np.ndarray]:
        """One IPOPT run; returns the exact value of its solution and the solution."""
        lbx, ubx, lbg, ubg = nlp.bounds(game)
        p = nlp.parameters(x0, Y.T, w, h)
        X = np.asarray(nlp.rollout(x0, U.T, h)).T  # (N, M): the start is feasible
        z0 = np.clip(nlp.pack(h, U, X), lbx, ubx)
        status, n_it, v1, hs, Us = "not run", 0, float("nan"), h, U
        try:
            sol = nlp.solver(x0=z0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            stats = nlp.solver.stats()
            status = str(stats.get("return_status", "unknown"))
            n_it = int(stats.get("iter_count", 0) or 0)
            z = np.asarray(sol["x"]).ravel()
            if np.all(np.isfinite(z)):
                hs, Us = nlp.unpack(z, h)
                for uu in (Us, _snap(game, Us)):
                    ts, us = _schedule_from_lengths(game, hs, uu)
                    v = evaluate(ts, us)
                    consider(v, ts, us, label)
                    v1 = v if not math.isfinite(v1) or v > v1 else v1
        except RuntimeError as exc:  # CasADi raises for evaluation errors inside IPOPT
            status = f"error: {str(exc).splitlines()[0][:80]}"
        labels.append(label)
        l_vals.append(v1)
        statuses.append(status)
        iters.append(n_it)
        return v1, hs, Us

    common_nlp = dict(n_intervals=N, n_mix=Y.shape[0], substeps=opts.substeps,
                      order=opts.order, stretch=opts.stretch, max_iter=opts.max_iter, tol=opts.tol)
    fixed = shooting_nlp(game, free_times=False, **common_nlp)
    phase1 = []
    for label, t_given, u_given in given:  # the given schedules, judged on their own grids
        consider(evaluate(t_given, u_given), t_given, u_given, label)
    for label, h, U in _starts(game, fixed, given, opts, player):
        t, u = _schedule_from_lengths(game, h, U)
        s_vals.append(evaluate(t, u))
        consider(s_vals[-1], t, u, label)
        v1, _, Us = solve(fixed, label, h, U)
        phase1.append((v1, label, Us))
    if opts.refine > 0:
        free = shooting_nlp(game, free_times=True, **common_nlp)
        warm = _starts(game, free, given, opts, player, given_only=True)
        kept: list[float] = []
        for v1, label, Us in sorted((r for r in phase1 if math.isfinite(r[0])),
                                    key=lambda r: -r[0]):
            if len(kept) >= opts.refine:
                break
            if all(abs(v1 - k) > 1e-7 for k in kept):
                kept.append(v1)
                warm.append((label, uniform, Us))
        for label, h, U in warm:
            t, u = _schedule_from_lengths(game, h, U)
            s_vals.append(evaluate(t, u))
            solve(free, f"refine:{label}", h, U)
    n_conv = sum(s in CONVERGED_STATUSES for s in statuses)
    wall = time.perf_counter() - t0
    common = dict(player=player, start_labels=tuple(labels), start_payoffs=tuple(s_vals),
                  local_payoffs=tuple(l_vals), ipopt_statuses=tuple(statuses),
                  iterations=tuple(iters), wall_time=wall)
    if best is None:
        E = game.n_edges
        return AuditResult(payoff=float("nan"), times=np.array([0.0, game.horizon]),
                           controls=np.zeros((1, E)), final_state=np.full(x0.size, np.nan),
                           best_start="", success=False, status=AuditStatus.NUMERICAL_ERROR,
                           message="no start or IPOPT solution could be evaluated", **common)
    value, t, u, label = best
    xT = simulate(game, OpenLoopSchedule(times=t, u1=u, u2=u), x0, x0).final_state[0]
    if n_conv:
        status_, msg = AuditStatus.CONVERGED, (f"{n_conv} of {len(labels)} IPOPT runs "
                                               f"converged; best from {label!r}")
    else:
        status_, msg = AuditStatus.NOT_CONVERGED, (f"no IPOPT run of {len(labels)} "
                                                   f"converged; best from {label!r}")
    return AuditResult(payoff=value, times=t, controls=u, final_state=xT, best_start=label,
                       success=bool(n_conv), status=status_, message=msg, **common)


# ----------------------------------------------------------------------------- inputs
def _check_game(game: Any) -> None:
    if not isinstance(game, SwarmGame):
        raise TypeError(f"`game` must be a SwarmGame; got {type(game).__name__}")


def _options(options: Any) -> AuditOptions:
    if options is None:
        return AuditOptions()
    if not isinstance(options, AuditOptions):
        raise TypeError(f"`options` must be an AuditOptions; got {type(options).__name__}")
    return options


def _one_state(game: SwarmGame, x: Any, name: str) -> np.ndarray:
    v = game.validate_state(x, name)
    if v.ndim != 1:
        raise ValueError(f"`{name}` must be one density of shape ({game.n_vertices},); got "
                         f"shape {v.shape}")
    return v


def _opponent(game: SwarmGame, y: Any, weights: Any) -> tuple[np.ndarray, np.ndarray]:
    Y = np.atleast_2d(np.asarray(y, dtype=float))
    if Y.ndim != 2 or Y.shape[1] != game.n_vertices or Y.shape[0] < 1:
        raise ValueError(f"`opponent_final_state` must have shape (M,) or (n, M) with M = "
                         f"{game.n_vertices}; got shape {np.shape(y)}")
    if not np.all(np.isfinite(Y)):
        raise ValueError("`opponent_final_state` must be finite")
    if weights is None:
        return Y, np.full(Y.shape[0], 1.0 / Y.shape[0])
    w = np.asarray(weights, dtype=float).ravel()
    if (w.shape != (Y.shape[0],) or not np.all(np.isfinite(w)) or np.any(w < 0)
            or not np.isclose(w.sum(), 1.0)):
        raise ValueError(f"`weights` must be {Y.shape[0]} non-negative numbers summing to 1; "
                         f"got {weights!r}")
    return Y, w / w.sum()


def _check_schedule(game: SwarmGame, s: OpenLoopSchedule, name: str) -> None:
    if s.u1.shape[1] != game.n_edges:
        raise ValueError(f"`{name}` must have {game.n_edges} controls per interval (one per "
                         f"edge); got {s.u1.shape[1]}")
    if abs(s.times[0]) > 1e-12 or abs(s.times[-1] - game.horizon) > 1e-9:
        raise ValueError(f"`{name}` must span [0, T] = [0, {game.horizon}]; got "
                         f"[{s.times[0]}, {s.times[-1]}]")


def _own_payoff(game: SwarmGame, x: np.ndarray, Y: np.ndarray, w: np.ndarray) -> float:
    """``sum_j w_j S_a(x - y_j)``: a player's (expected) payoff from its final density."""
    S = game.algebra.boltzmann(np.asarray(x, float)[None, :] - Y)
    return float(w @ S[:, 0])


# ----------------------------------------------------------------------------- public API
def audit_best_response(game: SwarmGame, player: int, x_own_0: Any, opponent_final_state: Any,
                        *, weights: Any = None, options: AuditOptions | None = None,
                        candidate: OpenLoopSchedule | None = None) -> AuditResult:
    """Player ``player``'s best response to fixed opponent final density(ies), audited.

    Parameters
    ----------
    game : SwarmGame
    player : {1, 2}
        Labels the result (both payoffs are ``S_a(own - other)``) and seeds its starts.
    x_own_0 : ndarray, shape (M,)
        The player's initial density.
    opponent_final_state : ndarray, shape (M,) or (n, M)
        The opponent's final density, or ``n`` of them for a mixed opponent.
    weights : ndarray, shape (n,), optional
        Probabilities of the rows of ``opponent_final_state`` (default uniform).
    options : AuditOptions, optional
    candidate : OpenLoopSchedule, optional
        Extra start: the player's own slot (``u1`` for player 1) of this schedule.

    Returns
    -------
    AuditResult
        ``payoff`` is ``sum_j w_j S_a(x(T) - y_j)`` with ``x(T)`` re-simulated
        exactly. Never raises for numerical trouble (see ``status``).
    """
    _check_game(game)
    if player not in (1, 2) or isinstance(player, bool):
        raise ValueError(f"`player` must be 1 or 2; got {player!r}")
    opts = _options(options)
    x0 = _one_state(game, x_own_0, "x_own_0")
    Y, w = _opponent(game, opponent_final_state, weights)
    given = []
    if candidate is not None:
        if not isinstance(candidate, OpenLoopSchedule):
            raise TypeError(f"`candidate` must be an OpenLoopSchedule; got "
                            f"{type(candidate).__name__}")
        _check_schedule(game, candidate, "candidate")
        given.append(("candidate", candidate.times, (candidate.u1, candidate.u2)[player - 1]))

    def judge(t: np.ndarray, u: np.ndarray) -> float:
        traj = simulate(game, OpenLoopSchedule(times=t, u1=u, u2=u), x0, x0)
        return _own_payoff(game, traj.final_state[0], Y, w)

    return _search(game, player, x0, Y, w, given, opts, judge)


def _pair_from(schedule_or_result: Any, game: SwarmGame
               ) -> tuple[str, OpenLoopSchedule, list[list[np.ndarray]], list[np.ndarray]]:
    """``(kind, schedule, supports per player (controls on schedule.times), probabilities)``."""
    obj = schedule_or_result
    if isinstance(obj, OpenLoopSchedule):
        sched = obj
    elif hasattr(obj, "equilibrium") and hasattr(obj, "schedule"):  # an OpenLoopResult
        sched = obj.schedule
        if not isinstance(sched, OpenLoopSchedule):
            raise ValueError("`schedule_or_result` has no schedule (the solve found no "
                             "equilibrium to audit)")
        if obj.equilibrium == "mixed":
            _check_schedule(game, sched, "schedule_or_result")
            sup = [[np.asarray(u, float) for u in obj.strategies1],
                   [np.asarray(u, float) for u in obj.strategies2]]
            prob = [np.asarray(obj.probabilities1, float), np.asarray(obj.probabilities2, float)]
            for i in (0, 1):
                if len(sup[i]) != prob[i].size or not sup[i]:
                    raise ValueError(f"`schedule_or_result` player {i + 1}: {len(sup[i])} "
                                     f"strategies but {prob[i].size} probabilities")
            return "mixed", sched, sup, [p / p.sum() for p in prob]
    elif hasattr(obj, "schedule") and callable(obj.schedule):  # a Trajectory
        sched = obj.schedule()
    else:
        raise TypeError(f"`schedule_or_result` must be an OpenLoopSchedule, an OpenLoopResult "
                        f"or a Trajectory; got {type(obj).__name__}")
    _check_schedule(game, sched, "schedule_or_result")
    return "pure", sched, [[sched.u1], [sched.u2]], [np.ones(1), np.ones(1)]


def audit_equilibrium(game: SwarmGame, x1_0: Any, x2_0: Any, schedule_or_result: Any, *,
                      options: AuditOptions | None = None) -> EquilibriumAudit:
    """Audit a strategy pair: each player's best unilateral deviation, judged exactly.

    Parameters
    ----------
    game : SwarmGame
    x1_0, x2_0 : ndarray, shape (M,)
        Initial densities.
    schedule_or_result : OpenLoopSchedule, OpenLoopResult or Trajectory
        The pair: a schedule (both players' controls), a
        :func:`swarmocp.solve_open_loop` result (pure: its schedule; mixed: its
        supports and probabilities) or a rollout (its realized controls).
    options : AuditOptions, optional

    Returns
    -------
    EquilibriumAudit
        Each deviation replaces one player's controls, the opponent keeps its
        own (each of its supports, if mixed), and the pair is re-simulated with
        :func:`swarmocp.simulate`. Never raises for numerical trouble.
    """
    _check_game(game)
    opts = _options(options)
    x0 = (_one_state(game, x1_0, "x1_0"), _one_state(game, x2_0, "x2_0"))
    kind, sched, sup, prob = _pair_from(schedule_or_result, game)
    t0 = time.perf_counter()
    T = sched.times

    def joint(player: int, t: np.ndarray, u: np.ndarray, opp_t: np.ndarray,
              opp_u: np.ndarray) -> float:
        grid = _merge(t, opp_t)
        own, other = _on_grid(t, u, grid), _on_grid(opp_t, opp_u, grid)
        u1, u2 = (own, other) if player == 1 else (other, own)
        s = OpenLoopSchedule(times=grid, u1=u1, u2=u2)
        return float(simulate(game, s, x0[0], x0[1]).payoffs[player - 1])

    # the audited pair's exact (expected) payoffs and the opponents' exact final densities
    J = np.zeros(2)
    for a, pa in zip(sup[0], prob[0], strict=True):
        for b, pb in zip(sup[1], prob[1], strict=True):
            pay = simulate(game, OpenLoopSchedule(times=T, u1=a, u2=b), x0[0], x0[1]).payoffs
            J += pa * pb * np.asarray(pay, float)
    responses = []
    for player in (1, 2):
        i, o = player - 1, 2 - player
        Y = np.stack([simulate(game, OpenLoopSchedule(times=T, u1=u, u2=u), x0[o], x0[o])
                      .final_state[0] for u in sup[o]])
        w = prob[o]
        labels = ["candidate"] if len(sup[i]) == 1 else [f"candidate-{k}"
                                                         for k in range(len(sup[i]))]
        given = [(lab, T, u) for lab, u in zip(labels, sup[i], strict=True)]

        def judge(t: np.ndarray, u: np.ndarray, player: int = player, o: int = o,
                  w: np.ndarray = w) -> float:
            return float(sum(wj * joint(player, t, u, T, uo)
                             for wj, uo in zip(w, sup[o], strict=True)))

        responses.append(_search(game, player, x0[i], Y, w, given, opts, judge))
    br = np.array([r.payoff for r in responses])
    gains = br - J
    deviations = []
    for player, r in zip((1, 2), responses, strict=True):
        grid = _merge(r.times, T)
        own = _on_grid(r.times, r.controls, grid)
        u1, u2 = _on_grid(T, sched.u1, grid), _on_grid(T, sched.u2, grid)
        deviations.append(OpenLoopSchedule(times=grid, u1=own if player == 1 else u1,
                                           u2=own if player == 2 else u2))
    status = max((r.status for r in responses), key=int)
    max_gain = float(np.max(gains))
    msg = (f"{kind} pair: largest deviation gain {max_gain:.3e} (player "
           f"{int(np.argmax(gains)) + 1}); player 1: {responses[0].message}; player 2: "
           f"{responses[1].message}")
    return EquilibriumAudit(equilibrium=kind, payoffs=J, best_deviations=br, gains=gains,
                            max_gain=max_gain, responses=(responses[0], responses[1]),
                            deviations=(deviations[0], deviations[1]),
                            wall_time=time.perf_counter() - t0,
                            success=all(r.success for r in responses), status=status,
                            message=msg)
