"""``solve_open_loop``: certified open-loop Nash equilibria from one initial state.

Pipeline (docs/ground_truth.md):

1. **Candidates.** For each initial guess (:data:`~swarmocp.groundtruth._shooting.GUESSES`),
   a PMP point: method ``"shooting"`` (default) shoots on the terminal states
   with the exact hard bang-bang law (:mod:`~swarmocp.groundtruth._shooting`); method
   ``"casadi"`` solves the smoothed BVP by indirect multiple shooting with a
   CasADi rootfinder and sharpness continuation (:mod:`~swarmocp.groundtruth._multishoot`),
   then shoots the exact hard-law PMP point from its result; method
   ``"solve_bvp"`` is the paper's approach, scipy's collocation on the
   smoothed BVP with sharpness continuation (:mod:`~swarmocp.groundtruth._collocation`), its result
   made exact by the hard-law sweep of its terminal costates.
2. **Certification.** Best-response iteration from every distinct candidate
   (:func:`~swarmocp.groundtruth._iteration.iterate_best_responses`) until neither player
   gains more than ``tol``. If no candidate gives a pure equilibrium (cycles
   or the round limit): seeded random restarts (``restarts``, 40 by default;
   each a PMP point from a random bang-bang guess, kept only if it nearly is an
   equilibrium already), then a double-oracle search for a mixed equilibrium.
3. **Selection.** Among the distinct certified equilibria: pure before mixed,
   then the largest payoff sum ``J1 + J2`` (in two-region this is the closed
   form of docs/model.md, "Two-region closed form"), ties to the earliest guess.
   The others are returned
   as ``alternatives``.
4. **Exactness check.** The returned schedule is re-simulated with
   :func:`swarmocp.simulate` (exact); payoffs are those of the simulation, and
   a difference above 1e-8 from the solver's own value is a failure.

The function is deterministic, picklable-friendly (a plain function of
``(game, x1_0, x2_0, options)``) and never raises on numerical failure: the
status and message say what happened. Malformed input raises ``ValueError`` or
``TypeError``, and so does a bug in the package (only the numerical errors of
:data:`NUMERICAL_ERRORS` become a ``NUMERICAL_ERROR`` result).
"""


from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._pwc import merge_times, pair_schedule, resample, switching_times
from ..game import SwarmGame
from ..policy import OpenLoopSchedule
from ..simulate import costates, simulate
from ._bestresponse import BestResponseOptions, nash_gap
from ._bound import best_response_bound
from ._candidate import CandidateRecord
from ._iteration import IterationStatus, iterate_best_responses
from ._options import DEFAULT_RESTARTS, SolveOptions
from ._oracle import double_oracle
from ._result import STATUS_MESSAGES, OpenLoopResult, Status
from ._shooting import initial_guess, shoot
from ._strategy import Strategy

__all__ = ["DEFAULT_RESTARTS", "METHODS", "NUMERICAL_ERRORS", "restart_guesses",
           "solve_open_loop"]

METHODS = ("shooting", "casadi", "solve_bvp")

#: The exceptions a solve turns into a ``NUMERICAL_ERROR`` result: numpy's linear algebra
#: failures (e.g. an SVD that does not converge on non-finite data in the shooting's
#: Anderson step) and floating-point errors. The candidate methods catch their solvers'
#: own failures (solve_bvp's ValueError/LinAlgError, CasADi's RuntimeError) and report
#: them as a candidate status; anything else is a bug and raises.
NUMERICAL_ERRORS: tuple[type[Exception], ...] = (np.linalg.LinAlgError, ArithmeticError)

#: Re-simulation must reproduce the solver's payoffs to this (absolute).
RESIMULATION_ATOL = 1e-8

#: Best-response rounds from a restart's PMP point (one that needs more is dropped).
RESTART_ROUNDS = 3

#: Shooting iterations of a restart (most random guesses that reach a PMP point at all do
#: so within a few; at alpha = 20 most never do, and they are the cost of a restart).
RESTART_PMP_ITER = 15

#: Equilibria whose final states differ by less than this (max norm) count as one.
SAME_EQUILIBRIUM_ATOL = 5e-3

SELECTION_RULE = "pure before mixed, then largest J1 + J2, ties to the earliest guess"


def _check_options(game: SwarmGame, method: str, options: dict[str, Any]) -> SolveOptions:
    """The options of ``solve_open_loop(game, ..., method=method, **options)``, validated."""
    if method not in METHODS:
        raise ValueError(f"`method` must be one of {METHODS}; got {method!r}")
    opts = SolveOptions.coerce(None, **options)
    opts.check_guesses(game)
    return opts


# --------------------------------------------------------------------------- records
@dataclass(frozen=True, kw_only=True)
class IterationRecord:
    """One best-response iteration, as ``diagnostics["best_response_iteration"]`` lists it."""

    guess: str
    status: IterationStatus
    rounds: int
    gains: tuple[float, ...]
    message: str
    best_responses: int
    double_oracle: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"guess": self.guess, "status": self.status.value,
                               "rounds": self.rounds, "gains": list(self.gains),
                               "message": self.message, "best_responses": self.best_responses}
        if self.double_oracle is not None:
            out["double_oracle"] = dict(self.double_oracle)
        return out


@dataclass(frozen=True, kw_only=True, eq=False)
class _Point:
    """A candidate strategy pair and its diagnostics record."""

    s1: Strategy
    s2: Strategy
    record: CandidateRecord


@dataclass(frozen=True, kw_only=True, eq=False)
class _Equilibrium:
    """A certified equilibrium (pure: ``s1``, ``s2``; mixed: ``p``, ``q`` over the pools)."""

    kind: str
    gains: np.ndarray
    guess: str
    detail: str
    s1: Strategy | None = None
    s2: Strategy | None = None
    p: np.ndarray | None = None
    q: np.ndarray | None = None
    pool1: list[Strategy] = field(default_factory=list)
    pool2: list[Strategy] = field(default_factory=list)
    values: np.ndarray | None = None

    def payoffs(self, game: SwarmGame) -> np.ndarray:
        if self.kind == "pure":
            assert self.s1 is not None and self.s2 is not None
            return np.asarray(game.payoffs(self.s1.final, self.s2.final), float)
        return np.asarray(self.values, float)


@dataclass(frozen=True, kw_only=True, eq=False)
class _Failure:
    """A best-response iteration from a guess that certified nothing."""

    status: IterationStatus
    message: str
    s1: Strategy
    s2: Strategy
    gains: np.ndarray
    guess: str
    pool1: list[Strategy]
    pool2: list[Strategy]
    round_index: int


@dataclass(frozen=True, kw_only=True)
class SolveDiagnostics:
    """What a solve records (``OpenLoopResult.diagnostics`` is its :meth:`to_dict`).

    Fields left None did not happen on the solve's path and are left out of the dict.
    """

    method: str
    tol: float
    selection_rule: str = SELECTION_RULE
    candidates: tuple[CandidateRecord, ...] | None = None
    pmp_converged: bool | None = None
    time_candidates_s: float | None = None
    restarts_used: int | None = None
    best_response_iteration: tuple[IterationRecord, ...] | None = None
    time_total_s: float | None = None
    n_equilibria: int | None = None
    equilibria_payoffs: list[list[float]] | None = None
    selected: str | None = None
    resimulation_error: float | None = None
    proof: dict[str, Any] | None = None

    def replace(self, **changes: Any) -> SolveDiagnostics:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            if f.name in ("candidates", "best_response_iteration"):
                v = [r.to_dict() for r in v]
            out[f.name] = v
        return out


# --------------------------------------------------------------------------- helpers
def _same(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray],
          atol: float = SAME_EQUILIBRIUM_ATOL) -> bool:
    return bool(np.max(np.abs(a[0] - b[0])) <= atol and np.max(np.abs(a[1] - b[1])) <= atol)


def _pair(s1: Strategy, s2: Strategy) -> OpenLoopSchedule:
    return pair_schedule(s1.times, s1.u, s2.times, s2.u)


def _trajectory_fields(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray,
                       sched: OpenLoopSchedule, n_points: int) -> dict[str, Any]:
    grid = merge_times(sched.times, np.linspace(0.0, game.horizon, n_points))
    fine = OpenLoopSchedule(times=grid, u1=resample(sched.times, sched.u1, grid),
                            u2=resample(sched.times, sched.u2, grid))
    traj = simulate(game, fine, x1_0, x2_0)
    lam1, lam2 = costates(game, traj)
    return {"times": traj.times, "x1": traj.x1, "x2": traj.x2, "lam1": lam1, "lam2": lam2,
            "u1": traj.u1, "u2": traj.u2}


def _failure(status: Status, detail: str, t0: float, diagnostics: SolveDiagnostics,
             **fields: Any) -> OpenLoopResult:
    msg = STATUS_MESSAGES[status] + (f": {detail}" if detail else "")
    return OpenLoopResult(success=False, status=status, message=msg,
                          diagnostics=diagnostics.to_dict(),
                          wall_time=time.perf_counter() - t0, **fields)


def _prove(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray,
           opponents: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
           J: np.ndarray, opts: SolveOptions) -> tuple[float, str, dict[str, Any] | None]:
    """The proved Nash-gap bound of a certified pair: ``(bound, certificate, record)``.

    ``opponents[i]`` is ``(Y, w)``, the final states (and probabilities) player ``i+1``
    faces. Each player's best response is bounded by :func:`best_response_bound`; the
    bound is ``max_i (upper_i - J_i)`` and the certificate ``"proved"`` when it is at
    most ``tol``. A reachable point that beats ``J_i`` by more than ``tol`` (found by the
    proof's cuts) is reported in the record; the caller decides.
    """
    if not opts.prove_for(game):
        return float("nan"), "searched", None
    t0 = time.perf_counter()
    uppers, lowers, reasons, cuts = [], [], [], []
    for x0, (Y, w), Ji in zip((x1_0, x2_0), opponents, J, strict=True):
        b = best_response_bound(game, x0, Y, weights=w, lower=float(Ji), tol=opts.tol,
                                max_seconds=opts.prove_max_seconds)
        uppers.append(b.upper)
        lowers.append(b.lower)
        reasons.append(b.reason)
        cuts.append(b.n_cuts)
    bound = float(np.max(np.asarray(uppers) - J))
    record = {"seconds": time.perf_counter() - t0, "upper": uppers, "lower": lowers,
              "cuts": cuts, "reasons": reasons,
              "deviation_found": float(np.max(np.asarray(lowers) - J))}
    if not np.isfinite(bound):
        return float("nan"), "searched", record
    return bound, ("proved" if bound <= opts.tol else "searched"), record


def _pure_proof(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray, s1: Strategy,
                s2: Strategy, J: np.ndarray, opts: SolveOptions,
                proofs: dict[tuple[bytes, ...], tuple[float, str, dict[str, Any] | None]] | None
                = None) -> tuple[float, str, dict[str, Any] | None]:
    """:func:`_prove` of a pure pair with payoffs ``J``, memoized in ``proofs`` (one solve's:
    the iteration's proof of a pair is its result's)."""
    key = (s1.final.tobytes(), s2.final.tobytes(), np.asarray(J, dtype=float).tobytes())
    if proofs is not None and key in proofs:
        return proofs[key]
    one = np.ones(1)
    out = _prove(game, x1_0, x2_0, ((s2.final[None, :], one), (s1.final[None, :], one)), J,
                 opts)
    if proofs is not None:
        proofs[key] = out
    return out


def _pure_result(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray, s1: Strategy,
                 s2: Strategy, gains: np.ndarray, detail: str, opts: SolveOptions, t0: float,
                 diagnostics: SolveDiagnostics, status: Status,
                 alternatives: list[OpenLoopResult] | None = None,
                 proofs: dict[tuple[bytes, ...], tuple[float, str, dict[str, Any] | None]] | None
                 = None) -> OpenLoopResult:
    sched = _pair(s1, s2)
    traj = simulate(game, sched, x1_0, x2_0)
    J = np.asarray(traj.payoffs, dtype=float)
    J_solver = np.asarray(game.payoffs(s1.final, s2.final), dtype=float)
    diff = float(np.max(np.abs(J - J_solver)))
    diagnostics = diagnostics.replace(resimulation_error=diff)
    fields = _trajectory_fields(game, x1_0, x2_0, sched, opts.output_points)
    sw = [switching_times(sched.times, sched.u1), switching_times(sched.times, sched.u2)]
    gap = float(np.max(gains))
    common = dict(equilibrium="pure" if status == Status.CERTIFIED_PURE else "none", payoffs=J,
                  nash_gap=gap, schedule=sched, switching_times=sw,
                  alternatives=list(alternatives or []), **fields)
    if status != Status.CERTIFIED_PURE:
        return _failure(status, detail, t0, diagnostics, **common)
    if not (diff <= RESIMULATION_ATOL and np.all(np.isfinite(J))):
        return _failure(Status.NUMERICAL_ERROR, f"re-simulation differs by {diff:.2e}", t0,
                        diagnostics, **common)
    bound, certificate, proof = _pure_proof(game, x1_0, x2_0, s1, s2, J, opts, proofs)
    diagnostics = diagnostics.replace(proof=proof)
    if proof is not None and proof["deviation_found"] > opts.tol:
        return _failure(Status.NOT_CERTIFIED, f"the proof's cuts reached a deviation gaining "
                        f"{proof['deviation_found']:.2e} ({detail})", t0, diagnostics,
                        **{**common, "equilibrium": "none",
                           "nash_gap": max(gap, proof["deviation_found"])})
    return OpenLoopResult(success=True, status=status, message=f"{STATUS_MESSAGES[status]}: "
                          f"{detail}", certificate=certificate, nash_gap_bound=bound,
                          diagnostics=diagnostics.to_dict(),
                          wall_time=time.perf_counter() - t0, **common)


def _mixed_result(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray, eq: _Equilibrium,
                  opts: SolveOptions, t0: float, diagnostics: SolveDiagnostics,
                  alternatives: list[OpenLoopResult] | None = None) -> OpenLoopResult:
    assert eq.p is not None and eq.q is not None and eq.values is not None
    sup1 = [k for k in range(len(eq.p)) if eq.p[k] > 1e-12]
    sup2 = [k for k in range(len(eq.q)) if eq.q[k] > 1e-12]
    S1 = [eq.pool1[k] for k in sup1]
    S2 = [eq.pool2[k] for k in sup2]
    p = np.asarray(eq.p)[sup1] / np.sum(np.asarray(eq.p)[sup1])
    q = np.asarray(eq.q)[sup2] / np.sum(np.asarray(eq.q)[sup2])
    grid = merge_times(*[s.times for s in S1 + S2])
    U1 = [resample(s.times, s.u, grid) for s in S1]
    U2 = [resample(s.times, s.u, grid) for s in S2]
    # exact expected payoffs of the mixture, by re-simulating every support pair
    E = np.zeros(2)
    for a, pa in zip(U1, p, strict=True):
        for b, qb in zip(U2, q, strict=True):
            traj = simulate(game, OpenLoopSchedule(times=grid, u1=a, u2=b), x1_0, x2_0)
            E += pa * qb * np.asarray(traj.payoffs)
    diff = float(np.max(np.abs(E - eq.values)))
    diagnostics = diagnostics.replace(resimulation_error=diff)
    i1, i2 = int(np.argmax(p)), int(np.argmax(q))
    sched = OpenLoopSchedule(times=grid, u1=U1[i1], u2=U2[i2])
    fields = _trajectory_fields(game, x1_0, x2_0, sched, opts.output_points)
    sw = [switching_times(grid, U1[i1]), switching_times(grid, U2[i2])]
    common = dict(payoffs=E, nash_gap=float(np.max(eq.gains)), schedule=sched,
                  switching_times=sw, strategies1=U1, strategies2=U2, probabilities1=p,
                  probabilities2=q, alternatives=list(alternatives or []), **fields)
    if not diff <= RESIMULATION_ATOL:
        return _failure(Status.NUMERICAL_ERROR, f"re-simulation differs by {diff:.2e}", t0,
                        diagnostics, equilibrium="none", **common)
    Y1 = np.stack([s.final for s in S1])  # what player 2 faces
    Y2 = np.stack([s.final for s in S2])
    bound, certificate, proof = _prove(game, x1_0, x2_0, ((Y2, q), (Y1, p)), E, opts)
    diagnostics = diagnostics.replace(proof=proof)
    if proof is not None and proof["deviation_found"] > opts.tol:
        return _failure(Status.NOT_CERTIFIED, f"the proof's cuts reached a deviation gaining "
                        f"{proof['deviation_found']:.2e} ({eq.detail})", t0, diagnostics,
                        equilibrium="none", **common)
    msg = f"{STATUS_MESSAGES[Status.CERTIFIED_MIXED]}: {eq.detail}"
    return OpenLoopResult(success=True, status=Status.CERTIFIED_MIXED, message=msg,
                          equilibrium="mixed", certificate=certificate, nash_gap_bound=bound,
                          diagnostics=diagnostics.to_dict(),
                          wall_time=time.perf_counter() - t0, **common)


# --------------------------------------------------------------------------- candidates
def _candidate(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray,
               spec: str | OpenLoopSchedule, guess: str, method: str, opts: SolveOptions
               ) -> _Point:
    """One PMP candidate from one initial guess, with its diagnostics record."""
    s1, s2 = initial_guess(game, x1_0, x2_0, spec)
    smoothed = None
    if method == "shooting":
        converged, iterations, residual = False, 0, float("nan")
    elif method == "casadi":
        from ._multishoot import multiple_shooting_candidate
        smoothed = multiple_shooting_candidate(game, x1_0, x2_0, s1, s2, options=opts.casadi)
        s1, s2 = smoothed.s1, smoothed.s2
        converged, iterations, residual = False, 0, smoothed.residual
    else:
        from ._collocation import bvp_candidate
        smoothed = bvp_candidate(game, x1_0, x2_0, s1, s2, options=opts.collocation)
        s1, s2 = smoothed.s1, smoothed.s2
        converged, iterations, residual = (smoothed.converged, smoothed.iterations,
                                           smoothed.residual)
    if method != "solve_bvp" and opts.pmp_max_iter > 0:
        # the exact PMP point of the hard law (for "casadi": from the smoothed solution)
        sh = shoot(game, x1_0, x2_0, s1, s2, max_iter=opts.pmp_max_iter)
        s1, s2 = sh.s1, sh.s2
        converged, iterations, residual = sh.converged, sh.iterations, sh.residual
    record = CandidateRecord(
        guess=guess, method=method, pmp_converged=converged, pmp_iterations=iterations,
        pmp_residual=residual, smoothed=smoothed,
        pmp_payoffs=tuple(np.asarray(game.payoffs(s1.final, s2.final), float).tolist()))
    return _Point(s1=s1, s2=s2, record=record)


def _candidates(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray, method: str,
                opts: SolveOptions) -> tuple[list[_Point], list[CandidateRecord]]:
    """The distinct candidates of the guesses, and every guess's record."""
    out: list[_Point] = []
    records: list[CandidateRecord] = []
    for k, spec in enumerate(opts.guesses):
        # a schedule guess is e.g. a PINN's closed-loop controls
        guess = spec if isinstance(spec, str) else f"schedule {k}"
        cand = _candidate(game, x1_0, x2_0, spec, guess, method, opts)
        if any(_same((c.s1.final, c.s2.final), (cand.s1.final, cand.s2.final)) for c in out):
            records.append(cand.record.replace(duplicate=True))
            continue
        records.append(cand.record)
        out.append(cand)
    return out, records


def restart_guesses(game: SwarmGame, n: int, seed: int = 0) -> list[OpenLoopSchedule]:
    """``n`` random two-arc bang-bang schedules (seeded): the restarts of :func:`solve_open_loop`.

    Each player's control is at ``u_min`` or ``u_max`` on every edge (a fair
    coin per edge and arc), with the switch at a uniform time in ``[0.2 T, 0.8 T]``.
    """
    rng = np.random.default_rng(seed)
    lo, hi = game.graph.u_min_array, game.graph.u_max_array
    T, E = game.horizon, game.n_edges
    out = []
    for _ in range(n):
        times = np.array([0.0, rng.uniform(0.2, 0.8) * T, T])
        u1 = np.where(rng.random((2, E)) < 0.5, lo, hi)
        u2 = np.where(rng.random((2, E)) < 0.5, lo, hi)
        out.append(OpenLoopSchedule(times=times, u1=u1, u2=u2))
    return out


def solve_open_loop(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray, *,
                    method: str = "shooting", options: SolveOptions | None = None,
                    **fields: Any) -> OpenLoopResult:
    """A certified open-loop Nash equilibrium from ``(x1_0, x2_0)`` (see module docstring).

    Parameters
    ----------
    game : SwarmGame
    x1_0, x2_0 : ndarray, shape (M,)
        Initial densities.
    method : {"shooting", "casadi", "solve_bvp"}
        How PMP candidates are computed (certification is the same): exact
        shooting on the terminal states (default, the fastest); CasADi
        multiple shooting of the smoothed BVP, then exact shooting from it; or
        scipy's ``solve_bvp`` (the paper's method, a cross-check).
    options : SolveOptions, optional
        All settings as one record (the defaults when omitted); ``**fields`` below
        are applied on top of it.
    **fields
        Individual settings, the fields of :class:`SolveOptions` under these names:

    tol : float, default 1e-5
        Nash-gap tolerance of the certificate.
    guesses : sequence of {"gradient", "hold", "reverse"} or OpenLoopSchedule
        Initial guesses, in order of preference (default ``("gradient", "reverse")``).
        A schedule (e.g. ``trajectory.schedule()`` of a policy rollout) starts
        from its controls, clipped into the box; labelled ``"schedule k"``.
    certify : bool, default True
        False: no best-response iteration; the first candidate's Nash gap is
        computed and the status says whether it happens to be below ``tol``.
    max_rounds : int, default 30
        Best-response rounds per candidate.
    restarts : int, default 40 (method ``"shooting"``), 0 (``"casadi"``, ``"solve_bvp"``)
        When no guess leads to a certified pure equilibrium: up to this many
        seeded random two-arc bang-bang guesses (:func:`restart_guesses`),
        stopping at the first certified pure one, before the double oracle.
        Each restart shoots a PMP point from its guess (at most
        :data:`RESTART_PMP_ITER` iterations); the point is screened
        by cheap best responses (a lower bound of its Nash gap, which must be
        at most ``tol``) and only then iterated, for at most
        :data:`RESTART_ROUNDS` rounds. So a restart costs a shooting solve and
        a cheap gap (0.05-0.15 s in ten-region on a slow 2-core machine)
        unless its point nearly is an equilibrium. On ten-region state 12 of
        the benchmark the pure equilibrium is the 30th restart's point. At
        alpha = 20, where most states have no pure equilibrium, restarts add
        ~20% to those states' time. 0 disables them; with
        methods ``"casadi"`` and ``"solve_bvp"`` they are off by default, since
        each of their restarts is a continuation of smoothed solves.
    seed : int, default 0
        Seed of the restarts (the result is deterministic).
    double_oracle : bool, default True
        Search for a mixed equilibrium when no pure one was certified (over the
        strategies visited by the first candidate that cycled or hit the limit).
    max_oracle : int, default 50
        Double-oracle iterations.
    pmp_max_iter : int, default 40
        Shooting iterations (0: skip the PMP stage and iterate best responses
        from the raw guess).
    output_points : int, default 101
        Uniform points merged into the returned trajectory's grid.
    br_options : BestResponseOptions or dict, optional
        Best-response settings (:func:`swarmocp.best_response`; field ``best_response``).
    bvp_options : CollocationOptions or dict, optional
        Method ``"solve_bvp"`` settings (field ``collocation``).
    casadi_options : CasadiOptions or dict, optional
        Method ``"casadi"`` settings: ``n_intervals``, ``substeps``, ``solver``,
        ``sharpness``, ... (field ``casadi``).

    Returns
    -------
    OpenLoopResult
        ``success`` iff certified; the diagnostics hold the candidates (PMP
        convergence, residuals), best-response rounds, the selection and timings.

    Raises
    ------
    ValueError
        An unknown method or option, a bad option value, a malformed state or guess.
    TypeError
        ``game`` is not a SwarmGame.
    """
    t0 = time.perf_counter()
    if not isinstance(game, SwarmGame):
        raise TypeError(f"`game` must be a SwarmGame; got {type(game).__name__}")
    x1 = game.validate_state(x1_0, "x1_0")
    x2 = game.validate_state(x2_0, "x2_0")
    if x1.ndim != 1 or x2.ndim != 1:
        raise ValueError(f"`x1_0` and `x2_0` must be single densities of shape "
                         f"({game.n_vertices},); got {x1.shape} and {x2.shape}")
    if method not in METHODS:
        raise ValueError(f"`method` must be one of {METHODS}; got {method!r}")
    opts = SolveOptions.coerce(options, **fields)
    opts.check_guesses(game)
    diagnostics = SolveDiagnostics(method=method, tol=float(opts.tol))
    try:
        cands, records = _candidates(game, x1, x2, method, opts)
        diagnostics = diagnostics.replace(
            candidates=tuple(records), pmp_converged=any(r.pmp_converged for r in records),
            time_candidates_s=time.perf_counter() - t0)
        if not opts.certify:
            return _uncertified(game, x1, x2, cands[0], opts, t0, diagnostics)
        return _certify(game, x1, x2, cands, records, opts, t0, diagnostics, method)
    except NUMERICAL_ERRORS as exc:  # numerical failure is data, never an exception
        return _failure(Status.NUMERICAL_ERROR, f"{type(exc).__name__}: {exc}", t0, diagnostics)


def _uncertified(game: SwarmGame, x1: np.ndarray, x2: np.ndarray, cand: _Point,
                 opts: SolveOptions, t0: float, diagnostics: SolveDiagnostics
                 ) -> OpenLoopResult:
    ng = nash_gap(game, x1, x2, _pair(cand.s1, cand.s2), options=opts.best_response)
    guess = cand.record.guess
    detail = (f"candidate from guess {guess!r} (no best-response iteration), "
              f"Nash gap {ng.gap:.2e}")
    status = Status.CERTIFIED_PURE if ng.gap <= opts.tol else Status.NOT_CERTIFIED
    return _pure_result(game, x1, x2, cand.s1, cand.s2, ng.gains, detail, opts, t0,
                        diagnostics.replace(selected=guess), status)


def _certify(game: SwarmGame, x1: np.ndarray, x2: np.ndarray, cands: list[_Point],
             records: list[CandidateRecord], opts: SolveOptions, t0: float,
             diagnostics: SolveDiagnostics, method: str = "shooting") -> OpenLoopResult:
    tol = float(opts.tol)
    br_opts: BestResponseOptions = opts.best_response
    found: list[_Equilibrium] = []
    failures: list[_Failure] = []
    rounds: list[IterationRecord] = []
    records = list(records)
    proofs: dict[tuple[bytes, ...], tuple[float, str, dict[str, Any] | None]] = {}

    def verify(s1: Strategy, s2: Strategy) -> tuple[np.ndarray, float] | None:
        """The proof in place of the full round (where this game proves): ``(gains, bound)``
        when the pair's bound is proved, the search's lower bounds as the gains."""
        J = np.asarray(simulate(game, _pair(s1, s2), x1, x2).payoffs, dtype=float)
        bound, certificate, proof = _pure_proof(game, x1, x2, s1, s2, J, opts, proofs)
        if certificate != "proved" or proof is None or not proof["deviation_found"] <= tol:
            return None
        return np.asarray(proof["lower"], dtype=float) - J, bound

    def pure_found() -> bool:
        return any(e.kind == "pure" for e in found)

    def known_pure() -> list[tuple[np.ndarray, np.ndarray]]:
        return [(e.s1.final, e.s2.final) for e in found
                if e.kind == "pure" and e.s1 is not None and e.s2 is not None]

    def iterate(cand: _Point, restart: bool = False) -> CandidateRecord:
        """Iterate best responses from ``cand``; returns its record (with the screen)."""
        record = cand.record
        known = known_pure()
        if any(_same(k, (cand.s1.final, cand.s2.final)) for k in known):
            return record
        rounds_limit = opts.max_rounds
        if restart:
            # a restart is tried only if its PMP point survives the cheap best responses
            # (a lower bound of the gap) and is iterated only briefly
            screen = nash_gap(game, x1, x2, _pair(cand.s1, cand.s2),
                              options=br_opts.replace(max_iter=0, n_polished=0))
            record = record.replace(screen_gap=screen.gap)
            if not screen.gap <= tol:
                return record
            rounds_limit = min(rounds_limit, RESTART_ROUNDS)
        guess = record.guess
        it = iterate_best_responses(game, x1, x2, cand.s1, cand.s2, tol=tol,
                                    max_rounds=rounds_limit, br_options=br_opts,
                                    known=known, known_atol=SAME_EQUILIBRIUM_ATOL,
                                    verify=verify if opts.prove_for(game) else None)
        rounds.append(IterationRecord(guess=guess, status=it.status, rounds=it.rounds,
                                      gains=tuple(it.gains.tolist()), message=it.message,
                                      best_responses=it.n_best_responses))
        if it.status == IterationStatus.CERTIFIED:
            if not any(_same(k, (it.s1.final, it.s2.final)) for k in known):
                found.append(_Equilibrium(kind="pure", s1=it.s1, s2=it.s2, gains=it.gains,
                                          guess=guess,
                                          detail=f"{it.message}, from guess {guess!r}"))
        elif it.status != IterationStatus.KNOWN and not restart:  # restarts: diagnostics only
            failures.append(_Failure(status=it.status, message=it.message, s1=it.s1, s2=it.s2,
                                     gains=it.gains, guess=guess, pool1=it.pool1,
                                     pool2=it.pool2, round_index=len(rounds) - 1))
        return record

    for cand in cands:
        iterate(cand)
    # no pure equilibrium from the guesses: seeded random restarts, first pure one wins
    n_restarts = 0
    n_allowed = opts.restarts_for(method)
    if not pure_found() and n_allowed > 0:
        restart_opts = opts.replace(pmp_max_iter=min(opts.pmp_max_iter, RESTART_PMP_ITER))
        for k, spec in enumerate(restart_guesses(game, n_allowed, opts.seed)):
            cand = _candidate(game, x1, x2, spec, f"restart {k}", method, restart_opts)
            n_restarts += 1
            records.append(iterate(cand, restart=True))
            if pure_found():
                break
    restart_note = (f"; {n_restarts} random restart(s) found no pure equilibrium"
                    if n_restarts and not pure_found() else "")
    # still none: a mixed equilibrium by the double oracle over the first cycle's pools
    cyc = [f for f in failures if f.status in (IterationStatus.CYCLE, IterationStatus.LIMIT)]
    if not pure_found() and cyc:
        f = cyc[0]
        if opts.double_oracle:
            do = double_oracle(game, x1, x2, f.pool1, f.pool2, tol=tol,
                               max_iter=opts.max_oracle, br_options=br_opts)
            rounds[f.round_index] = dataclasses.replace(
                rounds[f.round_index], double_oracle={"certified": do.certified,
                                                      "message": do.message,
                                                      "iterations": do.iterations})
            detail = f"{f.message}{restart_note}; then {do.message}"
            if do.certified:
                pure = int(np.sum(do.p > 1e-12)) == 1 and int(np.sum(do.q > 1e-12)) == 1
                if pure:
                    i, j = int(np.argmax(do.p)), int(np.argmax(do.q))
                    found.append(_Equilibrium(kind="pure", s1=do.pool1[i], s2=do.pool2[j],
                                              gains=do.gains, guess=f.guess, detail=detail))
                else:
                    found.append(_Equilibrium(kind="mixed", p=do.p, q=do.q, pool1=do.pool1,
                                              pool2=do.pool2, values=do.values,
                                              gains=do.gains, guess=f.guess, detail=detail))
            else:
                f = dataclasses.replace(f, message=f"{f.message}{restart_note}; {do.message}")
        else:
            f = dataclasses.replace(f, message=f"{f.message}{restart_note}; double oracle "
                                    f"disabled")
        failures = [f] + [g for g in failures if g is not cyc[0]]
    diagnostics = diagnostics.replace(
        candidates=tuple(records), restarts_used=n_restarts,
        best_response_iteration=tuple(rounds), time_total_s=time.perf_counter() - t0)
    if not found:
        f = failures[0]
        status = {IterationStatus.CYCLE: Status.BEST_RESPONSE_CYCLE,
                  IterationStatus.LIMIT: Status.ITERATION_LIMIT}.get(f.status,
                                                                     Status.NUMERICAL_ERROR)
        return _pure_result(game, x1, x2, f.s1, f.s2, f.gains,
                            f"{f.message} (from guess {f.guess!r})", opts, t0, diagnostics,
                            status)
    order = sorted(range(len(found)), key=lambda k: (
        found[k].kind != "pure", -round(float(np.sum(found[k].payoffs(game))), 10), k))
    diagnostics = diagnostics.replace(
        n_equilibria=len(found),
        equilibria_payoffs=[list(map(float, e.payoffs(game))) for e in found])

    def result(e: _Equilibrium, alternatives: list[OpenLoopResult] | None = None
               ) -> OpenLoopResult:
        diag = diagnostics.replace(selected=e.guess)
        if e.kind == "pure":
            assert e.s1 is not None and e.s2 is not None
            return _pure_result(game, x1, x2, e.s1, e.s2, e.gains, e.detail, opts, t0, diag,
                                Status.CERTIFIED_PURE, alternatives, proofs)
        return _mixed_result(game, x1, x2, e, opts, t0, diag, alternatives)

    others = [result(found[k]) for k in order[1:]]
    return result(found[order[0]], [r for r in others if r.success])
