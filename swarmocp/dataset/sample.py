"""One ground-truth sample: solve, then resample the equilibrium onto the common time grid.

This is what a worker process runs. Its inputs and outputs are plain data
(the game as TOML text, arrays, a dict of options), so it pickles for local
process pools and for Dask alike, and its output depends only on its inputs:
the same seed gives the same dataset whatever the number of workers.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..game import SwarmGame
from ..policy import OpenLoopSchedule
from ..simulate import costates, simulate

__all__ = ["RESIM_TOL", "solve_chunk", "solve_sample"]

#: A certified pure sample must re-simulate to its payoffs within this tolerance.
RESIM_TOL = 1e-8


def _grid_trajectory(game: SwarmGame, sched: OpenLoopSchedule, x1: np.ndarray, x2: np.ndarray,
                     grid: np.ndarray) -> dict[str, np.ndarray]:
    """States and costates of a schedule on ``grid`` (exact), controls at the grid times."""
    knots = np.union1d(sched.times, grid)
    knots = knots[(knots >= 0) & (knots <= game.horizon)]
    mids = 0.5 * (knots[:-1] + knots[1:])
    idx = np.array([sched.interval(t) for t in mids])
    fine = OpenLoopSchedule(times=knots, u1=sched.u1[idx], u2=sched.u2[idx])
    tr = simulate(game, fine, x1, x2)
    lam1, lam2 = costates(game, tr)
    pos = np.searchsorted(knots, grid)
    ctrl = np.array([sched.interval(t) for t in grid])
    return {
        "x1": tr.x1[pos], "x2": tr.x2[pos], "lam1": lam1[pos], "lam2": lam2[pos],
        "u1": sched.u1[ctrl], "u2": sched.u2[ctrl], "payoffs_resim": tr.payoffs,
    }


def _empty_record(game: SwarmGame, n_grid: int) -> dict[str, Any]:
    M, E = game.n_vertices, game.n_edges
    nan = np.nan
    return {
        "x1": np.full((n_grid, M), nan), "x2": np.full((n_grid, M), nan),
        "lam1": np.full((n_grid, M), nan), "lam2": np.full((n_grid, M), nan),
        "u1": np.full((n_grid, E), nan), "u2": np.full((n_grid, E), nan),
        "schedule_times": np.zeros(0), "schedule_u1": np.zeros((0, E)),
        "schedule_u2": np.zeros((0, E)),
        "alt_payoffs": np.zeros((0, 2)), "alt_nash_gap": np.zeros(0),
        "alt_schedule_len": np.zeros(0, np.int64), "alt_schedule_times": np.zeros(0),
        "alt_schedule_u1": np.zeros((0, E)), "alt_schedule_u2": np.zeros((0, E)),
        **{f"alt_{k}": np.zeros((0, n_grid, w)) for k, w in
           (("x1", M), ("x2", M), ("lam1", M), ("lam2", M), ("u1", E), ("u2", E))},
    }


def solve_sample(game: SwarmGame, index: int, x1: np.ndarray, x2: np.ndarray,
                 options: dict[str, Any], grid: np.ndarray) -> dict[str, Any]:
    """Solve one initial state; never raises (a crash becomes a NUMERICAL_ERROR record)."""
    from ..groundtruth import STATUS_MESSAGES, Status, solve_open_loop

    rec = _empty_record(game, grid.size)
    rec.update(index=index, payoffs=np.full(2, np.nan), nash_gap=np.nan, equilibrium="none",
               nash_gap_bound=np.nan, certificate="none")
    t0 = time.perf_counter()
    try:
        res = solve_open_loop(game, x1, x2, **options)
    except Exception as exc:  # a solver bug must not kill the whole dataset
        rec.update(status=int(Status.NUMERICAL_ERROR), success=False, certified=False,
                   message=f"{STATUS_MESSAGES[Status.NUMERICAL_ERROR]}: "
                           f"{type(exc).__name__}: {exc}",
                   solve_time_s=time.perf_counter() - t0)
        return rec
    rec.update(status=int(res.status), message=str(res.message), success=bool(res.success),
               certified=bool(res.certified), equilibrium=str(res.equilibrium),
               payoffs=np.asarray(res.payoffs, float), nash_gap=float(res.nash_gap),
               nash_gap_bound=float(getattr(res, "nash_gap_bound", float("nan"))),
               certificate=str(getattr(res, "certificate", "searched")),
               solve_time_s=time.perf_counter() - t0)
    if res.schedule is not None:
        rec.update(_grid_trajectory(game, res.schedule, x1, x2, grid))
        rec["schedule_times"] = np.asarray(res.schedule.times, float)
        rec["schedule_u1"] = np.asarray(res.schedule.u1, float)
        rec["schedule_u2"] = np.asarray(res.schedule.u2, float)
        resim = rec.pop("payoffs_resim")
        mismatch = float(np.max(np.abs(resim - rec["payoffs"])))
        if rec["certified"] and rec["equilibrium"] == "pure" and not mismatch <= RESIM_TOL:
            # Never store an uncertified sample as certified.
            rec.update(status=int(Status.NOT_CERTIFIED), success=False, certified=False,
                       certificate="none",
                       message=f"{STATUS_MESSAGES[Status.NOT_CERTIFIED]}: re-simulating the "
                               f"returned schedule changes the payoffs by {mismatch:.3g}")
    if rec["certified"] and rec["equilibrium"] == "pure":
        rec.update(_alternative_records(game, res, x1, x2, grid))
    return rec


def _alternative_records(game: SwarmGame, res: Any, x1: np.ndarray, x2: np.ndarray,
                         grid: np.ndarray) -> dict[str, np.ndarray]:
    """The other certified *pure* equilibria the solver found (not selected), stacked.

    Each is kept only if its schedule re-simulates to its payoffs within
    :data:`RESIM_TOL`, like the selected one. Keys ``alt_*`` with a leading
    axis of length A (possibly 0); the schedules are concatenated with their
    lengths in ``alt_schedule_len`` (K+1 boundaries, K control rows each).
    """
    M, E, G1 = game.n_vertices, game.n_edges, grid.size
    rows: list[dict[str, Any]] = []
    for alt in getattr(res, "alternatives", []) or []:
        if not (alt.certified and alt.equilibrium == "pure" and alt.schedule is not None):
            continue
        tr = _grid_trajectory(game, alt.schedule, x1, x2, grid)
        payoffs = np.asarray(alt.payoffs, float)
        if not float(np.max(np.abs(tr.pop("payoffs_resim") - payoffs))) <= RESIM_TOL:
            continue
        rows.append({**tr, "payoffs": payoffs, "nash_gap": float(alt.nash_gap),
                     "times": np.asarray(alt.schedule.times, float),
                     "su1": np.asarray(alt.schedule.u1, float),
                     "su2": np.asarray(alt.schedule.u2, float)})
    out: dict[str, np.ndarray] = {
        "alt_payoffs": np.array([r["payoffs"] for r in rows]).reshape(-1, 2),
        "alt_nash_gap": np.array([r["nash_gap"] for r in rows], float),
        "alt_schedule_len": np.array([r["times"].size for r in rows], np.int64),
        "alt_schedule_times": (np.concatenate([r["times"] for r in rows]) if rows
                               else np.zeros(0)),
        "alt_schedule_u1": (np.concatenate([r["su1"] for r in rows]) if rows
                            else np.zeros((0, E))),
        "alt_schedule_u2": (np.concatenate([r["su2"] for r in rows]) if rows
                            else np.zeros((0, E))),
    }
    for k, width in (("x1", M), ("x2", M), ("lam1", M), ("lam2", M), ("u1", E), ("u2", E)):
        out[f"alt_{k}"] = np.array([r[k] for r in rows], float).reshape(-1, G1, width)
    return out


def solve_chunk(game_toml: str, indices: list[int], x1: np.ndarray, x2: np.ndarray,
                options: dict[str, Any], grid: np.ndarray) -> list[dict[str, Any]]:
    """Solve a chunk of samples (the unit of work sent to a worker)."""
    game = SwarmGame.from_toml_string(game_toml, source="<dataset game>")
    return [solve_sample(game, i, a, b, options, grid)
            for i, a, b in zip(indices, x1, x2, strict=True)]
