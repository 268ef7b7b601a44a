"""Validate methods against certified ground truth: metrics, figures, and the report files.

Every method is played from the dataset's certified initial states with the
same simulator (:func:`swarmocp.evaluate.evaluate_policy`), compared with the
certified open-loop equilibria, and judged by the same best response. All
numbers go to ``metrics.json`` first; ``report.md`` and ``report.html`` are
rendered from that dictionary alone (:mod:`swarmocp.report.render`).
"""

from __future__ import annotations

import csv
import io
import json
import math
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_write_text
from ..dataset import GroundTruthDataset, load_dataset
from ..evaluate import evaluate_policy
from ..game import SwarmGame
from ..policy import CombinedPolicy, OpenLoopSchedule, Policy, ScheduleBank
from ..simulate import simulate
from . import figures
from .render import render_report

__all__ = ["METRICS_VERSION", "PAPER_REFERENCE", "PER_STATE_COLUMNS", "validate"]

#: Version of ``metrics.json`` and ``per_state.csv`` (docs/outputs.md).
METRICS_VERSION = 1

#: The paper's Table I and related numbers (docs/model.md, "Reference numbers"),
#: labelled as the paper's.
PAPER_REFERENCE: dict[str, dict[str, Any]] = {
    "two-region": {"mean_payoffs": [0.697, 0.697], "PINN": [-0.011, -0.012],
                   "Nash-DQN": [-0.162, -0.281], "bvp_converged": "150/150"},
    "four-region": {"mean_payoffs": [0.150, 0.147], "PINN": [0.0001, -0.002],
                    "Nash-DQN": None, "bvp_converged": "139/150",
                    "note": "the paper's four-region row most likely used alpha = 0.5"},
    "ten-region": {"mean_payoffs": None, "PINN": None, "Nash-DQN": None,
                   "bvp_converged": "intractable"},
}


def _nan_list(a: np.ndarray) -> list[float | None]:
    return [None if not math.isfinite(float(v)) else float(v) for v in np.ravel(a)]


def _f(v: Any) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _strict(o: Any) -> Any:
    """JSON-safe copy: NaN and infinities as null (metrics.json is strict JSON)."""
    if isinstance(o, float | np.floating):
        return float(o) if math.isfinite(float(o)) else None
    if isinstance(o, dict):
        return {k: _strict(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_strict(v) for v in o]
    if isinstance(o, np.integer | np.bool_):
        return o.item()
    if isinstance(o, np.ndarray):
        return _strict(o.tolist())
    return o


def _figure_states(ds: GroundTruthDataset, idx: np.ndarray, k: int) -> np.ndarray:
    """``k`` certified states spread over the dataset (deterministic)."""
    if idx.size <= k:
        return idx
    return idx[np.round(np.linspace(0, idx.size - 1, k)).astype(int)]


def _feedback_gap_lower_bound(game: SwarmGame, policy: Policy, x1: np.ndarray, x2: np.ndarray,
                              payoffs: np.ndarray,
                              candidates: list[list[OpenLoopSchedule | None]],
                              dt: float) -> np.ndarray:
    """Each player's best gain found by deviating (open loop) against the feedback opponent.

    ``candidates[s]`` lists schedules whose player-``i`` slot is a deviation for
    state ``s``; the opponent keeps reacting with ``policy``. All states are rolled
    out together, one batch per candidate slot and player. Returns ``(S, 2)``
    gains, a lower bound on the feedback Nash gap (only these deviations are tried).
    """
    best = np.array(payoffs, dtype=float, copy=True)
    for j in range(max((len(c) for c in candidates), default=0)):
        bank = ScheduleBank([c[j] if j < len(c) else None for c in candidates],
                            game.graph.u_min_array)
        for i in (0, 1):
            pol = CombinedPolicy(bank, policy) if i == 0 else CombinedPolicy(policy, bank)
            v = simulate(game, pol, x1, x2, dt=dt).payoffs[:, i]
            best[:, i] = np.maximum(best[:, i], v)
    return best - payoffs


def _lower_bound_deviations(game: SwarmGame, x1: np.ndarray, x2: np.ndarray,
                            y1: np.ndarray, y2: np.ndarray,
                            schedules: list[OpenLoopSchedule | None]
                            ) -> list[list[OpenLoopSchedule]]:
    """The deviations of :func:`_feedback_gap_lower_bound`, per state.

    The certified schedule (where there is one) and both players' open-loop best
    responses to the opponent's realized closed-loop final density (``y1``, ``y2``:
    ``(S, M)``); each schedule holds the same controls in both slots, so either
    player tries each.
    """
    from ..groundtruth import best_response

    cands: list[list[OpenLoopSchedule]] = []
    for s, sch in enumerate(schedules):
        c = [sch] if sch is not None else []
        r1 = best_response(game, 1, x1[s], y2[s])
        r2 = best_response(game, 2, x2[s], y1[s])
        c.append(OpenLoopSchedule(times=r1.times, u1=r1.controls, u2=r1.controls))
        c.append(OpenLoopSchedule(times=r2.times, u1=r2.controls, u2=r2.controls))
        cands.append(c)
    return cands


def _check_count(name: str, value: Any) -> None:
    """A non-negative integer (``bool`` refused: ``True`` is not a count)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise ValueError(f"`{name}` must be a non-negative integer; got {value!r}")


def states_used(ds: GroundTruthDataset, n_states: int | None = None) -> int:
    """How many certified states ``validate`` plays from (the first ``n_states`` of them)."""
    n = int(np.count_nonzero(ds.done & ds.certified))
    return n if n_states is None else min(n, int(n_states))


def _exploitability(game: SwarmGame, policy: Policy, x1: np.ndarray, x2: np.ndarray,
                    extra: list[list[OpenLoopSchedule]], dt: float,
                    progress: bool | None, workers: int = 1) -> tuple[Any, float]:
    """:func:`swarmocp.exploit.exploitability` at the report's simulator step, and its seconds."""
    from ..exploit import FeedbackBestResponseOptions, exploitability

    t0 = time.perf_counter()
    ex = exploitability(game, policy, x1, x2, options=FeedbackBestResponseOptions(dt=dt),
                        extra_schedules=extra, progress=progress, workers=workers)
    return ex, time.perf_counter() - t0


def _exploitability_metrics(ex: Any | None, seconds: float) -> dict[str, Any]:
    """The ``exploitability_*`` keys of one method in ``metrics.json`` (null when not run)."""
    if ex is None:
        return {"exploitability_n": 0, "exploitability_mean": [None, None],
                "exploitability_median": [None, None], "exploitability_max": [None, None],
                "exploitability_failed": 0, "exploitability_solver": [],
                "exploitability_s": 0.0}
    summ = ex.summary()
    stats = {k: [_f(summ[f"player{i}"][k]) if summ[f"player{i}"]["n"] else None
                 for i in (1, 2)] for k in ("mean", "median", "max")}
    done = np.isfinite(np.asarray(ex.gain, float))
    return {"exploitability_n": int(np.asarray(ex.gain).shape[0]),
            "exploitability_mean": stats["mean"], "exploitability_median": stats["median"],
            "exploitability_max": stats["max"],
            "exploitability_failed": int(np.count_nonzero(done & ~np.asarray(ex.success,
                                                                             bool))),
            "exploitability_solver": sorted({str(v) for v in np.asarray(ex.method)[done]}),
            "exploitability_s": float(seconds)}


def validate(dataset: str | Path | GroundTruthDataset, methods: dict[str, Policy],
             out_dir: str | Path, *, dt: float = 0.005, n_states: int | None = None,
             n_gap: int | None = None, n_figure_states: int = 4, n_guided: int = 20,
             guided_method: str | None = None,
             temperature_methods: dict[str, tuple[SwarmGame, Policy]] | None = None,
             temperature_alpha: float | None = 20.0, open_loop_replay: bool = False,
             n_exploitability: int = 0, budgets: dict[str, Any] | None = None,
             progress: bool | None = None, workers: int = 1) -> dict[str, Any]:
    """Compare ``methods`` with the dataset's certified ground truth and write the report.

    Parameters
    ----------
    dataset : path or GroundTruthDataset
    methods : dict
        Name -> policy (``control(t, x1, x2)``). A policy with a ``value(t, x1, x2)``
        method (the PINN) also enters Fig. 2.
    out_dir : path
        Receives ``report.html``, ``report.md``, ``metrics.json``, ``per_state.csv``
        and the PNG figures.
    dt : float
        Step of the closed-loop simulator (``zoh``: control held over each step).
    n_states : int, optional
        Use only the first ``n_states`` certified states (default all).
    n_gap : int, optional
        Compute Nash gaps (and the open-loop vs feedback study) on the first
        ``n_gap`` of them (default all; gaps cost a best response each).
    n_guided : int
        Closed-loop trajectories of ``guided_method`` given to the BVP solver as guesses.
    guided_method : str, optional
        Which method's trajectories guide the BVP study (default: the first with a value).
    temperature_methods : dict, optional
        Label -> (game at another temperature, policy) for the temperature study
        (e.g. a PINN trained at alpha = 20); the certified open-loop equilibria at
        ``alpha`` = the dataset's and ``temperature_alpha`` are shown (``None``: only
        the dataset's temperature and the given methods).
    open_loop_replay : bool
        Add the method "open-loop replay": the certified schedules played through the
        same feedback simulator (shows the simulator's discretization error).
    n_exploitability : int
        Exploitability of each feedback method (:func:`swarmocp.exploit.exploitability`:
        each player's best payoff against the opponent's feedback law, the opponent
        reacting, minus its closed-loop payoff) on the first ``n_exploitability``
        certified states used (default 0: not computed; it costs a best-response search
        per state and player). Each state's certified open-loop schedule, and on the
        Nash-gap states the open-loop best responses of the feedback-gap lower bound,
        are tried as deviations too, so it is never below that lower bound.
    budgets : dict, optional
        Training budgets to state in the report (``swarmocp reproduce`` passes them).
    progress : bool, optional
        Progress bars (default: when stderr is a terminal).
    workers : int, default 1
        Worker processes of the exploitability searches (``exploitability(workers=)``);
        the numbers do not depend on it.

    Raises
    ------
    ValueError
        Before any work, for a dataset without certified states, no method, an ``out_dir``
        that is a file, ``n_exploitability`` not an integer in ``[0, states used]``, or
        ``workers`` not a positive integer.
    """

    _check_count("n_exploitability", n_exploitability)
    if isinstance(workers, bool) or not isinstance(workers, int | np.integer) or workers < 1:
        raise ValueError(f"`workers` must be an integer >= 1; got {workers!r}")
    ds = dataset if isinstance(dataset, GroundTruthDataset) else load_dataset(dataset)
    label = (ds.path or "<memory>") if isinstance(dataset, GroundTruthDataset) else str(dataset)
    if not np.any(ds.done & ds.certified):
        raise ValueError(f"the dataset {label} has no certified samples to validate against")
    n_used = states_used(ds, n_states)
    if n_exploitability > n_used:
        raise ValueError(f"`n_exploitability` must be at most the number of certified states "
                         f"used ({n_used}); got {n_exploitability}")
    if not methods and not open_loop_replay:
        raise ValueError("no method to validate: pass at least one (--pinn, --nashq, or "
                         "--open-loop / open_loop_replay=True)")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} exists and is not a directory")
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        return _validate(ds, label, methods, out, dt=dt, n_states=n_states, n_gap=n_gap,
                         n_figure_states=n_figure_states, n_guided=n_guided,
                         guided_method=guided_method, temperature_methods=temperature_methods,
                         temperature_alpha=temperature_alpha, open_loop_replay=open_loop_replay,
                         n_exploitability=int(n_exploitability), budgets=budgets,
                         progress=progress, workers=workers)
    except BaseException:
        if created and not any(out.iterdir()):
            shutil.rmtree(out, ignore_errors=True)
        raise


#: Columns of ``per_state.csv`` for a game of ``M`` regions (``{v}`` runs over 1..M).
#: ``exploitability_1``, ``exploitability_2`` (player 1's and 2's gain) and
#: ``exploitability_s`` (seconds, both players) are empty where not computed.
PER_STATE_COLUMNS = ("method", "state", "x1_{v}", "x2_{v}", "V1_hat", "V2_hat", "V1_true",
                     "V2_true", "nash_gap", "certificate", "exploitability_1",
                     "exploitability_2", "exploitability_s")


def _header(M: int) -> list[str]:
    return [c.format(v=v + 1) for c in PER_STATE_COLUMNS
            for v in (range(M) if "{v}" in c else [0])]


def _num(v: Any) -> str:
    """A CSV number (10 significant digits); empty for a value not computed (None, NaN)."""
    return "" if v is None or not math.isfinite(float(v)) else f"{float(v):.10g}"


def _validate(ds: GroundTruthDataset, label: str, methods: dict[str, Policy], out: Path, *,
              dt, n_states, n_gap, n_figure_states, n_guided, guided_method,
              temperature_methods, temperature_alpha, open_loop_replay, n_exploitability,
              budgets, progress, workers) -> dict[str, Any]:
    from .._version import __version__
    from ..groundtruth import solve_open_loop

    t_start = time.perf_counter()
    game = ds.game
    cert = np.flatnonzero(ds.done & ds.certified)
    if n_states is not None:
        cert = cert[:n_states]
    gap_idx = cert if n_gap is None else cert[:n_gap]
    expl_idx = cert[:n_exploitability]
    methods = dict(methods)
    if open_loop_replay:
        methods["open-loop replay"] = ScheduleBank([ds.schedule(int(i)) for i in cert],
                                                   game.graph.u_min_array)
    X1, X2, Vt = ds.x1_0[cert], ds.x2_0[cert], ds.payoffs[cert]
    M = game.n_vertices
    fails: dict[str, int] = {}
    from ..groundtruth import Status

    for s in ds.status[ds.done & ~ds.certified]:
        name = Status(int(s)).name.lower()
        fails[name] = fails.get(name, 0) + 1
    certificates: dict[str, int] = {}
    for c in ds.certificate[cert]:
        certificates[str(c)] = certificates.get(str(c), 0) + 1
    n_done = int(ds.done.sum())
    metrics: dict[str, Any] = {
        "version": METRICS_VERSION,
        "swarmocp_version": __version__,
        "case": game.name,
        "game": {"alpha": game.alpha, "horizon": game.horizon, "n_vertices": M,
                 "n_edges": game.n_edges, "toml": game.to_toml()},
        "dataset": label,
        "simulator": {"dt": dt, "method": "zoh (control held over each step, exact flow)"},
        "budgets": budgets or {},
        "ground_truth": {
            "n": int(ds.n), "done": n_done, "not_solved": int(ds.n - n_done),
            "complete": bool(n_done == ds.n),
            "certified": int((ds.done & ds.certified).sum()),
            "pure": int((ds.done & ds.certified & (ds.equilibrium == "pure")).sum()),
            "mixed": int((ds.done & ds.certified & (ds.equilibrium == "mixed")).sum()),
            "failures": fails, "mean_payoffs": _nan_list(ds.payoffs[cert].mean(0)),
            "nash_gap_max": _f(np.nanmax(ds.nash_gap[cert])),
            "nash_gap_bound_max": (_f(np.nanmax(ds.nash_gap_bound[cert]))
                                   if np.isfinite(ds.nash_gap_bound[cert]).any() else None),
            "states_used": int(cert.size),
            # how the states used were certified: "proved" (a proved Nash-gap bound),
            # "searched" (best responses found no gain), "unaudited" (files before format 3)
            "certificates": certificates,
            "proved": certificates.get("proved", 0),
            "searched": certificates.get("searched", 0),
        },
        "paper": PAPER_REFERENCE.get(game.name, {}),
        "methods": {},
        "figures": {},
    }
    fig_idx = _figure_states(ds, cert, n_figure_states)
    metrics["figure_states"] = {
        "indices": fig_idx.tolist(), "x1_0": ds.x1_0[fig_idx].tolist(),
        "x2_0": ds.x2_0[fig_idx].tolist()}
    per_state_rows: list[list[Any]] = []
    value_errors: dict[str, np.ndarray] = {}
    evals = {}
    for name, policy in methods.items():
        ev = evaluate_policy(game, policy, X1, X2, dt=dt, nash_gaps=True,
                             gap_indices=np.arange(gap_idx.size), progress=progress)
        evals[name] = ev
        gaps = ev.nash_gap
        diff = ev.payoffs - Vt
        m: dict[str, Any] = {
            "n": int(cert.size), "payoff_gap": _nan_list(diff.mean(0)),
            "payoff_gap_abs_mean": _nan_list(np.abs(diff).mean(0)),
            "mean_payoffs": _nan_list(ev.payoffs.mean(0)),
            "nash_gap_mean": _f(np.nanmean(gaps)), "nash_gap_max": _f(np.nanmax(gaps)),
            "nash_gap_n": int(gap_idx.size), "rollout_s": ev.rollout_s, "nash_gap_s": ev.gap_s,
        }
        if hasattr(policy, "value"):
            vnn = np.asarray(policy.value(0.0, X1, X2), float)
            value_errors[name] = np.abs(vnn - Vt)
            m["value_error_mean"] = _nan_list(value_errors[name].mean(0))
            m["value_error_vs_closed_loop_mean"] = _nan_list(np.abs(vnn - ev.payoffs).mean(0))
        metrics["methods"][name] = m
        for k, i in enumerate(cert):
            per_state_rows.append([name, int(i), *[f"{float(v):.10g}" for v in (
                *ds.x1_0[i], *ds.x2_0[i], ev.payoffs[k, 0], ev.payoffs[k, 1], Vt[k, 0],
                Vt[k, 1], gaps[k])], str(ds.certificate[i])])
        # Figs. 4-5 and 6/8 for this method.
        sel = np.searchsorted(cert, fig_idx)
        tr = ev.trajectory
        key = name.lower().replace(" ", "-")
        figures.density_figure(tr.times, tr.x1[sel], tr.x2[sel], game.name, name,
                               out / f"fig4-5_densities_{key}.png", state_ids=fig_idx)
        figures.overlay_figure(ds.t, ds.x1[fig_idx], ds.x2[fig_idx], tr.times, tr.x1[sel],
                               tr.x2[sel], game.name, name, out / f"fig4-5_overlay_{key}.png",
                               state_ids=fig_idx)
        figures.final_distribution_figure(tr.x1[sel, -1], tr.x2[sel, -1], game.name, name,
                                          out / f"fig6-8_final_{key}.png", state_ids=fig_idx,
                                          reference=(ds.x1[fig_idx, -1], ds.x2[fig_idx, -1]))
        metrics["figures"][f"densities/{name}"] = f"fig4-5_densities_{key}.png"
        metrics["figures"][f"overlay/{name}"] = f"fig4-5_overlay_{key}.png"
        metrics["figures"][f"final/{name}"] = f"fig6-8_final_{key}.png"
    # Ground truth's own figures (the certified open-loop equilibria on the stored grid).
    figures.density_figure(ds.t, ds.x1[fig_idx], ds.x2[fig_idx], game.name,
                           "certified open-loop Nash", out / "fig4-5_densities_ground-truth.png",
                           state_ids=fig_idx)
    figures.final_distribution_figure(ds.x1[fig_idx, -1], ds.x2[fig_idx, -1], game.name,
                                      "certified open-loop Nash",
                                      out / "fig6-8_final_ground-truth.png", state_ids=fig_idx)
    metrics["figures"]["densities/ground truth"] = "fig4-5_densities_ground-truth.png"
    metrics["figures"]["final/ground truth"] = "fig6-8_final_ground-truth.png"
    if value_errors:
        figures.value_error_figure(value_errors, game.name, out / "fig2_value_error.png")
        metrics["figures"]["fig2"] = "fig2_value_error.png"

    # Open loop vs feedback, with a feedback Nash-gap lower bound, and the exploitability.
    olfb: dict[str, Any] = {}
    gains: dict[str, np.ndarray] = {}  # method -> (S, 2) exploitability on expl_idx
    expl_s: dict[str, np.ndarray] = {}
    for name, policy in methods.items():
        if isinstance(policy, ScheduleBank):
            # an open-loop replay has no feedback to compare, nor a feedback law to exploit
            metrics["methods"][name].update(_exploitability_metrics(None, 0.0))
            if n_exploitability:
                metrics["methods"][name]["exploitability_skipped"] = (
                    "an open-loop replay is not a feedback policy (its open-loop Nash gap "
                    "is nash_gap)")
            continue
        ev = evals[name]
        k = gap_idx.size
        cands = _lower_bound_deviations(game, ds.x1_0[gap_idx], ds.x2_0[gap_idx],
                                        ev.trajectory.x1[:k, -1], ev.trajectory.x2[:k, -1],
                                        [ds.schedule(int(i)) for i in gap_idx])
        lb = _feedback_gap_lower_bound(game, policy, ds.x1_0[gap_idx], ds.x2_0[gap_idx],
                                       ev.payoffs[:k], cands, dt)
        ex, ex_s = None, 0.0
        if expl_idx.size:
            # The lower bound's deviations where it has them (so exploitability >= it),
            # else the certified open-loop schedule alone.
            extra = [list(cands[s]) if s < len(cands) else
                     [sch for sch in [ds.schedule(int(i))] if sch is not None]
                     for s, i in enumerate(expl_idx)]
            ex, ex_s = _exploitability(game, policy, ds.x1_0[expl_idx], ds.x2_0[expl_idx],
                                       extra, dt, progress, workers)
            gains[name] = np.asarray(ex.gain, float)
            expl_s[name] = np.nansum(np.asarray(ex.seconds, float), axis=1)
        metrics["methods"][name].update(_exploitability_metrics(ex, ex_s))
        ol = Vt[:k]
        fbp = ev.payoffs[:k]
        l1 = np.abs(ev.trajectory.x1[:k, -1] - ds.x1[gap_idx, -1]).sum(-1) + np.abs(
            ev.trajectory.x2[:k, -1] - ds.x2[gap_idx, -1]).sum(-1)
        olfb[name] = {
            "n": int(k), "mean_payoffs_open_loop": _nan_list(ol.mean(0)),
            "mean_payoffs_feedback": _nan_list(fbp.mean(0)),
            "mean_final_l1_distance": _f(l1.mean()),
            "feedback_gap_lower_bound_mean": _f(lb.max(1).mean()),
            "feedback_gap_lower_bound_max": _f(lb.max()),
            "label": "lower bound from replayed open-loop deviations: the best of a few "
                     "tried schedules (the certified open-loop strategy and open-loop best "
                     "responses) while the opponent keeps its feedback policy; the "
                     "exploitability searches all deviations and includes these",
        }
        key = name.lower().replace(" ", "-")
        figures.open_loop_feedback_figure(ol, fbp, game.name, name,
                                          out / f"open_loop_vs_feedback_{key}.png")
        metrics["figures"][f"olfb/{name}"] = f"open_loop_vs_feedback_{key}.png"
    metrics["open_loop_vs_feedback"] = olfb
    metrics["exploitability"] = {"n": int(expl_idx.size), "states": expl_idx.tolist(),
                                 "dt": dt}
    if gains:
        figures.exploitability_figure(gains, game.name, out / "fig_exploitability.png")
        metrics["figures"]["exploitability"] = "fig_exploitability.png"

    # Policy-guided BVP study: closed-loop trajectories as initial guesses.
    gm = guided_method or next((n for n, p in methods.items() if hasattr(p, "value")),
                               next(iter(methods), None))
    guided: dict[str, Any] = {"method": gm}
    if gm is None:
        guided["skipped"] = "no method given"
    else:
        ev = evals[gm]
        k = min(n_guided, cert.size)
        same = other = failed = 0
        tol = 1e-3
        for s in range(k):
            tr = ev.trajectory[s]
            res = solve_open_loop(game, X1[s], X2[s], guesses=[tr.schedule()])
            if not res.success:
                failed += 1
            elif np.abs(np.asarray(res.payoffs) - ev.payoffs[s]).max() <= tol and np.abs(
                    res.x1[-1] - tr.x1[-1]).sum() + np.abs(res.x2[-1] - tr.x2[-1]).sum() <= 0.05:
                same += 1
            else:
                other += 1
        guided.update(n=int(k), same_equilibrium=same, other_equilibrium=other, failed=failed,
                      tolerance={"payoff": tol, "final_state_l1": 0.05},
                      paper="97 of 100 converged to the PINN's equilibrium")
    metrics["guided_bvp"] = guided

    # Temperature study (Fig. 7): the same initial states at two temperatures.
    finals: dict[str, tuple[np.ndarray, np.ndarray]] = {
        f"open-loop Nash, alpha={game.alpha:g}": (ds.x1[fig_idx, -1], ds.x2[fig_idx, -1])}
    a_list, b_list, ok = [], [], []
    for i in fig_idx if temperature_alpha is not None else []:
        hot = game.replace(alpha=temperature_alpha)
        r = solve_open_loop(hot, ds.x1_0[i], ds.x2_0[i])
        ok.append(bool(r.success))
        if r.x1 is not None:
            a_list.append(r.x1[-1])
            b_list.append(r.x2[-1])
        else:
            a_list.append(np.full(M, np.nan))
            b_list.append(np.full(M, np.nan))
    if temperature_alpha is not None:
        finals[f"open-loop Nash, alpha={temperature_alpha:g}"] = (np.array(a_list),
                                                                 np.array(b_list))
    temp: dict[str, Any] = {"alphas": [game.alpha] + ([temperature_alpha] if temperature_alpha
                                                      is not None else []),
                            "states": fig_idx.tolist(), "open_loop_certified_hot": ok}
    for label, (g2, pol) in (temperature_methods or {}).items():
        tr = simulate(g2, pol, ds.x1_0[fig_idx], ds.x2_0[fig_idx], dt=dt)
        finals[label] = (tr.x1[:, -1], tr.x2[:, -1])
    for name, ev in evals.items():
        sel = np.searchsorted(cert, fig_idx)
        finals[f"{name}, alpha={game.alpha:g}"] = (ev.trajectory.x1[sel, -1],
                                                    ev.trajectory.x2[sel, -1])
    temp["rows"] = {lab: {"x1T": a.tolist(), "x2T": b.tolist()} for lab, (a, b) in finals.items()}
    figures.temperature_figure(finals, game.name, out / "fig7_temperature.png",
                               state_ids=fig_idx)
    metrics["figures"]["fig7"] = "fig7_temperature.png"
    metrics["temperature"] = temp

    metrics["wall_s"] = time.perf_counter() - t_start
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(_header(M))
    pos = {int(i): s for s, i in enumerate(expl_idx)}
    for row in per_state_rows:
        s = pos.get(row[1])
        g = gains.get(row[0])
        if g is None or s is None:
            w.writerow([*row, "", "", ""])
        else:
            w.writerow([*row, _num(g[s, 0]), _num(g[s, 1]), _num(expl_s[row[0]][s])])
    atomic_write_text(out / "per_state.csv", buf.getvalue())
    atomic_write_text(out / "metrics.json", json.dumps(_strict(metrics), indent=2) + "\n")
    render_report(metrics, out)
    if progress:
        print(f"report written to {out / 'report.html'}", file=sys.stderr)
    return metrics
