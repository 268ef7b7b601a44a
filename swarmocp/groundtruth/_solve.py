"""``solve_open_loop``: certified open-loop Nash equilibria from one initial state.

Pipeline (docs/ground_truth.md):

1. **Candidates.** For each initial guess (:data:`swarmocp.shooting.GUESSES`),
   a PMP point: method ``"shooting"`` (default) shoots on the terminal states
   with the exact hard bang-bang law (:mod:`swarmocp.shooting`); method
   ``"casadi"`` solves the smoothed BVP by indirect multiple shooting with a
   CasADi rootfinder and sharpness continuation (:mod:`swarmocp.multishoot`),
   then shoots the exact hard-law PMP point from its result; method
   ``"solve_bvp"`` is the paper's approach, scipy's collocation on the
   smoothed BVP with sharpness continuation (:mod:`swarmocp.bvp`), its result
   made exact by the hard-law sweep of its terminal costates.
2. **Certification.** Best-response iteration from every distinct candidate
   (:func:`swarmocp.equilibrium.iterate_best_responses`) until neither player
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
``(game, x1_0, x2_0, options)``) and never raises on solver failure: the
status and message say what happened.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from .._pwc import merge_times, resample, switching_times
from ..game import SwarmGame
from ..policy import OpenLoopSchedule
from ..simulate import costates, simulate
from ._bestresponse import nash_gap
from ._equilibrium import double_oracle, iterate_best_responses
from ._result import STATUS_MESSAGES, OpenLoopResult, Status
from ._shooting import GUESSES, initial_guess, shoot
from ._strategy import Strategy

__all__ = ["METHODS", "restart_guesses", "solve_open_loop"]

METHODS = ("shooting", "casadi", "solve_bvp")

#: Re-simulation must reproduce the solver's payoffs to this (absolute).
RESIMULATION_ATOL = 1e-8

_DEFAULTS: dict[str, Any] = {
    "tol": 1e-5,
    "guesses": ("gradient", "reverse"),
    "certify": True,
    "max_rounds": 30,
    "restarts": None,  # 40 for method "shooting", 0 for "casadi" and "solve_bvp"
    "seed": 0,
    "double_oracle": True,
    "max_oracle": 25,
    "pmp_max_iter": 40,
    "output_points": 101,
    "br_options": None,
    "bvp_options": None,
    "casadi_options": None,
}


def _check_options(game: SwarmGame, method: str, options: dict[str, Any]) -> dict[str, Any]:
    if method not in METHODS:
        raise ValueError(f"`method` must be one of {METHODS}; got {method!r}")
    unknown = set(options) - set(_DEFAULTS)
    if unknown:
        raise ValueError(f"unknown option(s) {sorted(unknown)}; expected some of "
                         f"{sorted(_DEFAULTS)}")
    opts = {**_DEFAULTS, **options}
    tol = opts["tol"]
    if isinstance(tol, bool) or not isinstance(tol, int | float) or not (
            math.isfinite(tol) and tol > 0):
        raise ValueError(f"`tol` must be a positive number; got {tol!r}")
    guesses = opts["guesses"]
    if isinstance(guesses, str):
        guesses = (guesses,)
    guesses = tuple(guesses)
    if not guesses or any(not isinstance(g, OpenLoopSchedule) and g not in GUESSES
                          for g in guesses):
        raise ValueError(f"`guesses` must be a non-empty sequence of {GUESSES} or "
                         f"OpenLoopSchedule objects; got {opts['guesses']!r}")
    for g in guesses:
        if isinstance(g, OpenLoopSchedule):
            T = game.horizon
            if g.u1.shape[1] != game.n_edges:
                raise ValueError(f"a guess schedule must have {game.n_edges} controls per "
                                 f"interval (one per edge); got {g.u1.shape[1]}")
            if abs(g.times[0]) > 1e-9 or abs(g.times[-1] - T) > 1e-9 * max(1.0, T):
                raise ValueError(f"a guess schedule must span [0, T] = [0, {T}]; got "
                                 f"[{g.times[0]}, {g.times[-1]}]")
    opts["guesses"] = guesses
    if opts["restarts"] is None:
        opts["restarts"] = DEFAULT_RESTARTS if method == "shooting" else 0
    for key, low in (("max_rounds", 1), ("max_oracle", 1), ("pmp_max_iter", 0),
                     ("output_points", 2), ("restarts", 0), ("seed", 0)):
        v = opts[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            raise ValueError(f"`{key}` must be an integer >= {low}; got {v!r}")
    for key in ("br_options", "bvp_options", "casadi_options"):
        if opts[key] is not None and not isinstance(opts[key], dict):
            raise ValueError(f"`{key}` must be a dict or None; got {opts[key]!r}")
    if method == "casadi" and opts["casadi_options"]:
        from ._multishoot import check_options
        check_options(opts["casadi_options"])
    return opts


#: Default ``restarts`` of method ``"shooting"`` (``"casadi"``, ``"solve_bvp"``: 0, each
#: restart would be a continuation of smoothed solves).
DEFAULT_RESTARTS = 40

#: Best-response rounds from a restart's PMP point (one that needs more is dropped).
RESTART_ROUNDS = 3

#: Shooting iterations of a restart (most random guesses that reach a PMP point at all do
#: so within a few; at alpha = 20 most never do, and they are the cost of a restart).
RESTART_PMP_ITER = 15

#: Equilibria whose final states differ by less than this (max norm) count as one.
SAME_EQUILIBRIUM_ATOL = 5e-3


def _same(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray],
          atol: float = SAME_EQUILIBRIUM_ATOL) -> bool:
    return bool(np.max(np.abs(a[0] - b[0])) <= atol and np.max(np.abs(a[1] - b[1])) <= atol)


def _pair_schedule(s1: Strategy, s2: Strategy) -> OpenLoopSchedule:
    grid = merge_times(s1.times, s2.times)
    return OpenLoopSchedule(times=grid, u1=resample(s1.times, s1.u, grid),
                            u2=resample(s2.times, s2.u, grid))


def _trajectory_fields(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray,
                       sched: OpenLoopSchedule, n_points: int) -> dict[str, Any]:
    grid = merge_times(sched.times, np.linspace(0.0, game.horizon, n_points))
    fine = OpenLoopSchedule(times=grid, u1=resample(sched.times, sched.u1, grid),
                            u2=resample(sched.times, sched.u2, grid))
    traj = simulate(game, fine, x1_0, x2_0)
    lam1, lam2 = costates(game, traj)
    return {"times": traj.times, "x1": traj.x1, "x2": traj.x2, "lam1": lam1, "lam2": lam2,
            "u1": traj.u1, "u2": traj.u2}


def _failure(status: Status, detail: str, t0: float, diagnostics: dict[str, Any],
             **fields: Any) -> OpenLoopResult:
    msg = STATUS_MESSAGES[status] + (f": {detail}" if detail else "")
    return OpenLoopResult(success=False, status=status, message=msg, diagnostics=diagnostics,
                          wall_time=time.perf_counter() - t0, **fields)


def _pure_result(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray, eq: dict[str, Any],
                 opts: dict[str, Any], t0: float, diagnostics: dict[str, Any],
                 status: Status) -> OpenLoopResult:
    sched = _pair_schedule(eq["s1"], eq["s2"])
    traj = simulate(game, sched, x1_0, x2_0)
    J = np.asarray(traj.payoffs, dtype=float)
    J_solver = np.asarray(game.payoffs(eq["s1"].final, eq["s2"].final), dtype=float)
    diff = float(np.max(np.abs(J - J_solver)))
    diagnostics = {**diagnostics, "resimulation_error": diff}
    fields = _trajectory_fields(game, x1_0, x2_0, sched, opts["output_points"])
    sw = [switching_times(sched.times, sched.u1), switching_times(sched.times, sched.u2)]
    gap = float(np.max(eq["gains"]))
    common = dict(equilibrium="pure" if status == Status.CERTIFIED_PURE else "none", payoffs=J,
                  nash_gap=gap, schedule=sched, switching_times=sw, **fields)
    if status != Status.CERTIFIED_PURE:
        return _failure(status, eq.get("detail", ""), t0, diagnostics, **common)
    if not (diff <= RESIMULATION_ATOL and np.all(np.isfinite(J))):
        return _failure(Status.NUMERICAL_ERROR, f"re-simulation differs by {diff:.2e}", t0,
                        diagnostics, **common)
    msg = f"{STATUS_MESSAGES[status]}: {eq.get('detail', '')}"
    return OpenLoopResult(success=True, status=status, message=msg, diagnostics=diagnostics,
                          wall_time=time.perf_counter() - t0, **common)


def _mixed_result(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray, eq: dict[str, Any],
                  opts: dict[str, Any], t0: float, diagnostics: dict[str, Any]
                  ) -> OpenLoopResult:
    sup1 = [k for k in range(len(eq["p"])) if eq["p"][k] > 1e-12]
    sup2 = [k for k in range(len(eq["q"])) if eq["q"][k] > 1e-12]
    S1 = [eq["pool1"][k] for k in sup1]
    S2 = [eq["pool2"][k] for k in sup2]
    p = np.asarray(eq["p"])[sup1] / np.sum(np.asarray(eq["p"])[sup1])
    q = np.asarray(eq["q"])[sup2] / np.sum(np.asarray(eq["q"])[sup2])
    grid = merge_times(*[s.times for s in S1 + S2])
    U1 = [resample(s.times, s.u, grid) for s in S1]
    U2 = [resample(s.times, s.u, grid) for s in S2]
    # exact expected payoffs of the mixture, by re-simulating every support pair
    E = np.zeros(2)
    worst = 0.0
    for a, pa in zip(U1, p, strict=True):
        for b, qb, s2 in zip(U2, q, S2, strict=True):
            traj = simulate(game, OpenLoopSchedule(times=grid, u1=a, u2=b), x1_0, x2_0)
            E += pa * qb * np.asarray(traj.payoffs)
            worst = max(worst, float(np.max(np.abs(traj.x2[-1] - s2.final))))
    diff = float(np.max(np.abs(E - eq["values"])))
    diagnostics = {**diagnostics, "resimulation_error": diff}
    i1, i2 = int(np.argmax(p)), int(np.argmax(q))
    sched = OpenLoopSchedule(times=grid, u1=U1[i1], u2=U2[i2])
    fields = _trajectory_fields(game, x1_0, x2_0, sched, opts["output_points"])
    sw = [switching_times(grid, U1[i1]), switching_times(grid, U2[i2])]
    common = dict(equilibrium="mixed", payoffs=E, nash_gap=float(np.max(eq["gains"])),
                  schedule=sched, switching_times=sw, strategies1=U1, strategies2=U2,
                  probabilities1=p, probabilities2=q, **fields)
    if not diff <= RESIMULATION_ATOL:
        return _failure(Status.NUMERICAL_ERROR, f"re-simulation differs by {diff:.2e}", t0,
                        diagnostics, **{**common, "equilibrium": "none"})
    msg = f"{STATUS_MESSAGES[Status.CERTIFIED_MIXED]}: {eq['detail']}"
    return OpenLoopResult(success=True, status=Status.CERTIFIED_MIXED, message=msg,
                          diagnostics=diagnostics, wall_time=time.perf_counter() - t0, **common)


def _candidate(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray,
               spec: str | OpenLoopSchedule, guess: str, method: str, opts: dict[str, Any]
               ) -> dict[str, Any]:
    """One PMP candidate from one initial guess, with its diagnostics record."""
    s1, s2 = initial_guess(game, x1_0, x2_0, spec)
    if method == "shooting":
        if opts["pmp_max_iter"] > 0:
            sh = shoot(game, x1_0, x2_0, s1, s2, max_iter=opts["pmp_max_iter"])
            s1, s2 = sh.s1, sh.s2
            rec = {"guess": guess, "pmp_converged": sh.converged,
                   "pmp_iterations": sh.iterations, "pmp_residual": sh.residual}
        else:
            rec = {"guess": guess, "pmp_converged": False, "pmp_iterations": 0,
                   "pmp_residual": float("nan")}
    elif method == "casadi":
        from ._multishoot import multiple_shooting_candidate
        ms = multiple_shooting_candidate(game, x1_0, x2_0, s1, s2,
                                         **(opts["casadi_options"] or {}))
        rec = {"guess": guess, "casadi_converged": ms.converged,
               "casadi_iterations": ms.iterations, "casadi_residual": ms.residual,
               "casadi_status": ms.status, "casadi_message": ms.message}
        s1, s2 = ms.s1, ms.s2
        rec.update(pmp_converged=False, pmp_iterations=0, pmp_residual=ms.residual)
        if opts["pmp_max_iter"] > 0:
            # the smoothed solution made an exact PMP point of the hard law
            sh = shoot(game, x1_0, x2_0, s1, s2, max_iter=opts["pmp_max_iter"])
            s1, s2 = sh.s1, sh.s2
            rec.update(pmp_converged=sh.converged, pmp_iterations=sh.iterations,
                       pmp_residual=sh.residual)
    else:
        from ._collocation import bvp_candidate
        bv = bvp_candidate(game, x1_0, x2_0, s1, s2, **(opts["bvp_options"] or {}))
        s1, s2 = bv.s1, bv.s2
        rec = {"guess": guess, "pmp_converged": bv.converged,
               "pmp_iterations": bv.iterations, "pmp_residual": bv.residual,
               "bvp_status": bv.status, "bvp_message": bv.message}
    rec["pmp_payoffs"] = np.asarray(game.payoffs(s1.final, s2.final), float).tolist()
    return {"s1": s1, "s2": s2, **rec}


def _candidates(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray, method: str,
                opts: dict[str, Any], diagnostics: dict[str, Any]) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    records = []
    for k, spec in enumerate(opts["guesses"]):
        # a schedule guess is e.g. a PINN's closed-loop controls
        guess = spec if isinstance(spec, str) else f"schedule {k}"
        cand = _candidate(game, x1_0, x2_0, spec, guess, method, opts)
        rec = {k: v for k, v in cand.items() if k not in ("s1", "s2")}
        records.append(rec)
        if any(_same((c["s1"].final, c["s2"].final), (cand["s1"].final, cand["s2"].final))
               for c in out):
            rec["duplicate"] = True
            continue
        out.append(cand)
    diagnostics["candidates"] = records
    diagnostics["pmp_converged"] = any(r["pmp_converged"] for r in records)
    return out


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
                    method: str = "shooting", **options: Any) -> OpenLoopResult:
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
    max_oracle : int, default 25
        Double-oracle iterations.
    pmp_max_iter : int, default 40
        Shooting iterations (0: skip the PMP stage and iterate best responses
        from the raw guess).
    output_points : int, default 101
        Uniform points merged into the returned trajectory's grid.
    br_options : dict, optional
        Passed to :func:`swarmocp.best_response`.
    bvp_options : dict, optional
        Passed to :func:`swarmocp.bvp.bvp_candidate` (method ``"solve_bvp"``).
    casadi_options : dict, optional
        Passed to :func:`swarmocp.multishoot.multiple_shooting_candidate`
        (method ``"casadi"``: ``n_intervals``, ``substeps``, ``solver``, ``sharpness``, ...).

    Returns
    -------
    OpenLoopResult
        ``success`` iff certified; the diagnostics hold the candidates (PMP
        convergence, residuals), best-response rounds, the selection and timings.
    """
    t0 = time.perf_counter()
    if not isinstance(game, SwarmGame):
        raise TypeError(f"`game` must be a SwarmGame; got {type(game).__name__}")
    x1 = game.validate_state(x1_0, "x1_0")
    x2 = game.validate_state(x2_0, "x2_0")
    if x1.ndim != 1 or x2.ndim != 1:
        raise ValueError(f"`x1_0` and `x2_0` must be single densities of shape "
                         f"({game.n_vertices},); got {x1.shape} and {x2.shape}")
    opts = _check_options(game, method, options)
    tol = float(opts["tol"])
    br_opts = dict(opts["br_options"] or {})
    diagnostics: dict[str, Any] = {"method": method, "tol": tol,
                                   "selection_rule": "pure before mixed, then largest J1 + J2, "
                                   "ties to the earliest guess"}
    try:
        cands = _candidates(game, x1, x2, method, opts, diagnostics)
        diagnostics["time_candidates_s"] = time.perf_counter() - t0
        if not opts["certify"]:
            return _uncertified(game, x1, x2, cands[0], opts, t0, diagnostics, br_opts)
        return _certify(game, x1, x2, cands, opts, t0, diagnostics, br_opts, method)
    except Exception as exc:  # solver failure is data, never an exception
        return _failure(Status.NUMERICAL_ERROR, f"{type(exc).__name__}: {exc}", t0, diagnostics)


def _uncertified(game: SwarmGame, x1: np.ndarray, x2: np.ndarray, cand: dict[str, Any],
                 opts: dict[str, Any], t0: float, diagnostics: dict[str, Any],
                 br_opts: dict[str, Any]) -> OpenLoopResult:
    sched = _pair_schedule(cand["s1"], cand["s2"])
    ng = nash_gap(game, x1, x2, sched, **br_opts)
    eq = {"s1": cand["s1"], "s2": cand["s2"], "gains": ng.gains,
          "detail": f"candidate from guess {cand['guess']!r} (no best-response iteration), "
                    f"Nash gap {ng.gap:.2e}"}
    diagnostics["selected"] = cand["guess"]
    status = Status.CERTIFIED_PURE if ng.gap <= opts["tol"] else Status.NOT_CERTIFIED
    return _pure_result(game, x1, x2, eq, opts, t0, diagnostics, status)


def _certify(game: SwarmGame, x1: np.ndarray, x2: np.ndarray, cands: list[dict[str, Any]],
             opts: dict[str, Any], t0: float, diagnostics: dict[str, Any],
             br_opts: dict[str, Any], method: str = "shooting") -> OpenLoopResult:
    tol = float(opts["tol"])
    found: list[dict[str, Any]] = []
    failures: list[dict[str, Any]] = []
    rounds: list[dict[str, Any]] = []

    def pure_found() -> bool:
        return any(e["kind"] == "pure" for e in found)

    def iterate(cand: dict[str, Any], restart: bool = False) -> None:
        known = [(e["s1"].final, e["s2"].final) for e in found if e["kind"] == "pure"]
        if any(_same(k, (cand["s1"].final, cand["s2"].final)) for k in known):
            return
        rounds_limit = opts["max_rounds"]
        if restart:
            # a restart is tried only if its PMP point survives the cheap best responses
            # (a lower bound of the gap) and is iterated only briefly
            screen = nash_gap(game, x1, x2, _pair_schedule(cand["s1"], cand["s2"]),
                              **{**br_opts, "max_iter": 0, "n_polished": 0})
            cand["screen_gap"] = screen.gap
            if not screen.gap <= tol:
                return
            rounds_limit = min(rounds_limit, RESTART_ROUNDS)
        it = iterate_best_responses(game, x1, x2, cand["s1"], cand["s2"], tol=tol,
                                    max_rounds=rounds_limit, br_options=br_opts,
                                    known=known, known_atol=SAME_EQUILIBRIUM_ATOL)
        rounds.append({"guess": cand["guess"], "status": it.status, "rounds": it.rounds,
                       "gains": it.gains.tolist(), "message": it.message,
                       "best_responses": it.n_best_responses})
        if it.status == "certified":
            if not any(_same(k, (it.s1.final, it.s2.final)) for k in known):
                found.append({"kind": "pure", "s1": it.s1, "s2": it.s2, "gains": it.gains,
                              "guess": cand["guess"],
                              "detail": f"{it.message}, from guess {cand['guess']!r}"})
        elif it.status != "known" and not restart:  # restarts: diagnostics only
            failures.append({"status": it.status, "message": it.message, "s1": it.s1,
                             "s2": it.s2, "gains": it.gains, "guess": cand["guess"],
                             "pool1": it.pool1, "pool2": it.pool2, "rounds": rounds[-1]})

    for cand in cands:
        iterate(cand)
    # no pure equilibrium from the guesses: seeded random restarts, first pure one wins
    n_restarts = 0
    if not pure_found() and opts["restarts"] > 0:
        restart_opts = {**opts, "pmp_max_iter": min(opts["pmp_max_iter"], RESTART_PMP_ITER)}
        for k, spec in enumerate(restart_guesses(game, opts["restarts"], opts["seed"])):
            cand = _candidate(game, x1, x2, spec, f"restart {k}", method, restart_opts)
            n_restarts += 1
            iterate(cand, restart=True)
            diagnostics["candidates"].append(
                {key: v for key, v in cand.items() if key not in ("s1", "s2")})
            if pure_found():
                break
    diagnostics["restarts_used"] = n_restarts
    restart_note = (f"; {n_restarts} random restart(s) found no pure equilibrium"
                    if n_restarts and not pure_found() else "")
    # still none: a mixed equilibrium by the double oracle over the first cycle's pools
    cyc = [f for f in failures if f["status"] in ("cycle", "limit")]
    if not pure_found() and cyc:
        f = cyc[0]
        if opts["double_oracle"]:
            do = double_oracle(game, x1, x2, f["pool1"], f["pool2"], tol=tol,
                               max_iter=opts["max_oracle"], br_options=br_opts)
            f["rounds"]["double_oracle"] = {"certified": do.certified, "message": do.message,
                                            "iterations": do.iterations}
            detail = f"{f['message']}{restart_note}; then {do.message}"
            if do.certified:
                pure = int(np.sum(do.p > 1e-12)) == 1 and int(np.sum(do.q > 1e-12)) == 1
                if pure:
                    i, j = int(np.argmax(do.p)), int(np.argmax(do.q))
                    found.append({"kind": "pure", "s1": do.pool1[i], "s2": do.pool2[j],
                                  "gains": do.gains, "guess": f["guess"], "detail": detail})
                else:
                    found.append({"kind": "mixed", "p": do.p, "q": do.q, "pool1": do.pool1,
                                  "pool2": do.pool2, "values": do.values, "gains": do.gains,
                                  "guess": f["guess"], "detail": detail})
            else:
                f["message"] = f"{f['message']}{restart_note}; {do.message}"
        else:
            f["message"] = f"{f['message']}{restart_note}; double oracle disabled"
        if f is not failures[0]:
            failures.remove(f)
            failures.insert(0, f)
    diagnostics["best_response_iteration"] = rounds
    diagnostics["time_total_s"] = time.perf_counter() - t0
    if not found:
        f = failures[0]
        status = {"cycle": Status.BEST_RESPONSE_CYCLE, "limit": Status.ITERATION_LIMIT
                  }.get(f["status"], Status.NUMERICAL_ERROR)
        eq = {"s1": f["s1"], "s2": f["s2"], "gains": f["gains"],
              "detail": f"{f['message']} (from guess {f['guess']!r})"}
        return _pure_result(game, x1, x2, eq, opts, t0, diagnostics, status)
    order = sorted(range(len(found)), key=lambda k: (
        found[k]["kind"] != "pure",
        -round(float(np.sum(_eq_values(game, found[k]))), 10), k))
    diagnostics["n_equilibria"] = len(found)
    diagnostics["equilibria_payoffs"] = [list(map(float, _eq_values(game, e))) for e in found]
    results = []
    for k in order:
        e = found[k]
        diag = {**diagnostics, "selected": e["guess"]}
        if e["kind"] == "pure":
            results.append(_pure_result(game, x1, x2, e, opts, t0, diag, Status.CERTIFIED_PURE))
        else:
            results.append(_mixed_result(game, x1, x2, e, opts, t0, diag))
    best, others = results[0], results[1:]
    object.__setattr__(best, "alternatives", [r for r in others if r.success])
    object.__setattr__(best, "wall_time", time.perf_counter() - t0)
    return best


def _eq_values(game: SwarmGame, e: dict[str, Any]) -> np.ndarray:
    if e["kind"] == "pure":
        return np.asarray(game.payoffs(e["s1"].final, e["s2"].final), float)
    return np.asarray(e["values"], float)

