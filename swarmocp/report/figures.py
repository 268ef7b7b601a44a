"""Report figures (matplotlib, headless), drawn to one convention.

Conventions, the same in every figure (Figs. 2, 4-8 and the extra studies):

* **Colour = swarm.** Swarm (player) 1 is red, swarm 2 is blue
  (:data:`SWARM_COLORS`), as in the paper's Fig. 5. Colour never encodes a
  region or a method.
* **Region = panel or x-position.** Densities over time are small multiples:
  one column per region (numbered from 1), one row per initial state. Final
  distributions put the regions on the x-axis.
* **Line style = source.** Solid (or filled bars) is the certified open-loop
  ground truth, or the only thing drawn; dashed (or dashed bar outlines) is a
  method (PINN, Nash-DQN, ...) when it is overlaid on the ground truth
  (:func:`overlay_figure`; the ground truth is then wide and pale, so that a
  method that follows it stays visible on top). In Fig. 2 several methods are told apart by line
  style too (:data:`METHOD_STYLES`).
* **States are named one way.** The states of a figure are numbered 1, 2, ...
  in the order shown, "state k", with the 0-based dataset index in parentheses
  when known: "state 2 (dataset index 6)" (:func:`state_label`,
  :func:`states_caption` for report text).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

__all__ = ["METHOD_STYLES", "SWARM_COLORS", "SWARM_LABELS", "density_figure",
           "exploitability_figure", "final_distribution_figure", "open_loop_feedback_figure",
           "overlay_figure",
           "state_label", "states_caption", "temperature_figure", "value_error_figure"]

#: Colour of swarm 1 and swarm 2 in every figure.
SWARM_COLORS = ("tab:red", "tab:blue")
SWARM_LABELS = ("swarm 1", "swarm 2")
#: Line styles that tell methods apart where no ground truth is drawn (Fig. 2).
METHOD_STYLES = ("-", "--", ":", "-.")
GROUND_TRUTH_LABEL = "certified open-loop Nash"
DPI = 100


def state_label(k: int, index: int | None = None) -> str:
    """``"state k"`` (``k``: 0-based position in the figure, printed 1-based) and dataset index."""
    return f"state {k + 1}" if index is None else f"state {k + 1} (dataset index {int(index)})"


def states_caption(indices: Sequence[int] | None, n: int | None = None) -> str:
    """One sentence naming a figure's states: ``"States 1-4 are dataset indices 0, 6, 13, 19."``"""
    if indices is None:
        return "" if not n else f"States 1-{n} in the order drawn."
    idx = [int(i) for i in indices]
    if not idx:
        return ""
    if len(idx) == 1:
        return f"State 1 is dataset index {idx[0]}."
    return f"States 1-{len(idx)} are dataset indices {', '.join(map(str, idx))}."


def _ids(state_ids: Sequence[int] | None, n: int) -> list[int | None]:
    if state_ids is None:
        return [None] * n
    ids = [int(i) for i in state_ids]
    if len(ids) != n:
        raise ValueError(f"state_ids has {len(ids)} entries for {n} states")
    return ids


def _save(fig: plt.Figure, path: Path, rect: tuple[float, float, float, float] | None = None
          ) -> Path:
    if rect is None:
        fig.tight_layout()
    else:
        fig.tight_layout(rect=rect)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return Path(path)


def _grid(n: int, max_cols: int = 2) -> tuple[int, int]:
    cols = max(1, min(n, max_cols))
    return int(np.ceil(n / cols)), cols


def value_error_figure(errors: dict[str, np.ndarray], case: str, path: Path) -> Path:
    """Fig. 2: histograms of ``|V_NN(z0, 0) - V_i|`` per player; ``errors[m]`` is ``(n, 2)``.

    One panel per player in that swarm's colour; methods differ by line style.
    """
    fig, axes = plt.subplots(1, 2, figsize=(8.5, 3.2), squeeze=False)
    for j in range(2):
        ax = axes[0, j]
        allv = np.concatenate([np.ravel(e[:, j]) for e in errors.values()]) if errors else []
        allv = np.asarray(allv, float)
        allv = allv[np.isfinite(allv)]
        bins = np.linspace(0.0, float(allv.max()) if allv.size and allv.max() > 0 else 1.0, 31)
        for m, (name, err) in enumerate(errors.items()):
            v = np.asarray(err[:, j], float)
            ax.hist(v[np.isfinite(v)], bins=bins, histtype="step", lw=1.6,
                    color=SWARM_COLORS[j], ls=METHOD_STYLES[m % len(METHOD_STYLES)], label=name)
        ax.set_xlabel(f"|V_NN(z0, 0) - V{j + 1}| (payoff units)")
        ax.set_ylabel("number of initial states")
        ax.set_title(f"{case}: value error, {SWARM_LABELS[j]}", fontsize=10)
        if errors:
            ax.legend(fontsize=8)
    return _save(fig, path)


def exploitability_figure(gains: dict[str, np.ndarray], case: str, path: Path) -> Path:
    """Histograms of each method's exploitability per player; ``gains[m]`` is ``(n, 2)``.

    Player ``i``'s exploitability from a state is its best payoff against the opponent's
    feedback law (the opponent reacting) minus its closed-loop payoff (>= 0). One panel
    per player in that swarm's colour; methods differ by line style (as in Fig. 2); NaN
    (not computed) is left out, and each legend entry states how many states it counts.
    """
    fig, axes = plt.subplots(1, 2, figsize=(8.5, 3.2), squeeze=False)
    for j in range(2):
        ax = axes[0, j]
        vals = [np.asarray(g[:, j], float) for g in gains.values()]
        allv = np.concatenate(vals) if vals else np.zeros(0)
        allv = allv[np.isfinite(allv)]
        top = float(allv.max()) if allv.size and allv.max() > 0 else 1.0
        bins = np.linspace(0.0, top, 31)
        for m, (name, v) in enumerate(zip(gains, vals, strict=True)):
            v = v[np.isfinite(v)]
            ax.hist(v, bins=bins, histtype="step", lw=1.6, color=SWARM_COLORS[j],
                    ls=METHOD_STYLES[m % len(METHOD_STYLES)], label=f"{name} (n={v.size})")
        ax.set_xlabel(f"exploitability of {SWARM_LABELS[j]}: best response - V̂{j + 1} "
                      "(payoff units)", fontsize=8)
        ax.set_ylabel("number of initial states")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_title(f"{case}: exploitability, {SWARM_LABELS[j]}", fontsize=10)
        if gains:
            ax.legend(fontsize=8)
    return _save(fig, path)


def _density_axes(S: int, M: int) -> tuple[plt.Figure, np.ndarray]:
    w = max(1.45, min(2.6, 13.0 / M))
    fig, axes = plt.subplots(S, M, figsize=(0.9 + w * M, 0.7 + 1.55 * S), squeeze=False,
                             sharex=True, sharey=True)
    return fig, axes


def _per_state(times, x1, x2) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """Times and densities as per-state lists: a shared 1-D time grid with ``(S, K+1, M)``
    arrays, or sequences of per-state ``(K_s+1,)`` times and ``(K_s+1, M)`` densities."""
    x1 = [np.asarray(a, float) for a in x1]
    x2 = [np.asarray(b, float) for b in x2]
    if len(x1) != len(x2):
        raise ValueError(f"{len(x1)} swarm-1 and {len(x2)} swarm-2 trajectories")
    t = np.asarray(times, float) if not isinstance(times, (list, tuple)) else None
    ts = [t] * len(x1) if t is not None and t.ndim == 1 else [np.asarray(q, float)
                                                               for q in times]
    for k, (q, a, b) in enumerate(zip(ts, x1, x2, strict=True)):
        if a.ndim != 2 or a.shape != b.shape or a.shape[0] != q.size:
            raise ValueError(f"state {k + 1}: times {q.shape}, x1 {a.shape}, x2 {b.shape}")
    return ts, x1, x2


def _draw_densities(axes: np.ndarray, times, x1, x2, ls: str, lw: float,
                    alpha: float = 1.0) -> None:
    ts, x1, x2 = _per_state(times, x1, x2)
    for s, (t, a, b) in enumerate(zip(ts, x1, x2, strict=True)):
        for v in range(a.shape[1]):
            ax = axes[s, v]
            ax.plot(t, a[:, v], color=SWARM_COLORS[0], ls=ls, lw=lw, alpha=alpha)
            ax.plot(t, b[:, v], color=SWARM_COLORS[1], ls=ls, lw=lw, alpha=alpha)


def _finish_densities(fig: plt.Figure, axes: np.ndarray, ids: list[int | None], title: str,
                      handles: list, path: Path) -> Path:
    S, M = axes.shape
    ymax = max((float(np.nanmax(ln.get_ydata())) for ax in axes.flat for ln in ax.get_lines()
                if np.isfinite(ln.get_ydata()).any()), default=1.0)
    top = min(1.0, np.ceil(ymax * 10.5) / 10) if ymax > 0 else 1.0  # shared scale, headroom
    for s in range(S):
        for v in range(M):
            ax = axes[s, v]
            ax.set_ylim(-0.03 * top, 1.03 * top)
            ax.grid(alpha=0.25)
            ax.tick_params(labelsize=7)
            if s == 0:
                ax.set_title(f"region {v + 1}", fontsize=9)
            if s == S - 1:
                ax.set_xlabel("time t", fontsize=8)
        lab = state_label(s, ids[s]).replace(" (", "\n(")
        axes[s, 0].set_ylabel(f"{lab}\ndensity", fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8,
               frameon=False)
    bottom = min(0.25, 0.45 / (0.7 + 1.55 * S))
    return _save(fig, path, rect=(0, bottom, 1, 1))


def density_figure(times: np.ndarray, x1: np.ndarray, x2: np.ndarray, case: str, method: str,
                   path: Path, *, state_ids: Sequence[int] | None = None) -> Path:
    """Figs. 4-5: densities over time; ``x1, x2`` are ``(S, K+1, M)`` on the 1-D ``times``
    (or per-state lists of times and ``(K_s+1, M)`` densities, e.g. solver results).

    One row per state, one column per region; red = swarm 1, blue = swarm 2.
    ``state_ids``: the states' dataset indices, shown as "state k (dataset index i)".
    """
    _, a, _ = _per_state(times, x1, x2)
    S, M = len(a), a[0].shape[1]
    fig, axes = _density_axes(S, M)
    _draw_densities(axes, times, x1, x2, "-", 1.6)
    handles = [Line2D([], [], color=SWARM_COLORS[i], lw=1.8, label=SWARM_LABELS[i])
               for i in range(2)]
    return _finish_densities(fig, axes, _ids(state_ids, S),
                             f"{case}, {method}: density of each swarm in each region", handles,
                             path)


def overlay_figure(gt_times: np.ndarray, gt_x1: np.ndarray, gt_x2: np.ndarray,
                   times: np.ndarray, x1: np.ndarray, x2: np.ndarray, case: str, method: str,
                   path: Path, *, state_ids: Sequence[int] | None = None,
                   ground_truth_label: str = GROUND_TRUTH_LABEL) -> Path:
    """A method's closed-loop densities over the ground-truth equilibrium, same axes.

    Solid (wide, pale) = ground truth (``gt_*``, ``(S, K+1, M)`` on ``gt_times``), dashed = the
    method (``(S, L+1, M)`` on ``times``); colour = swarm; one panel per state and region.
    Either set may also be per-state lists (times of each state, ``(K_s+1, M)`` densities).
    """
    _, g, _ = _per_state(gt_times, gt_x1, gt_x2)
    _, a, _ = _per_state(times, x1, x2)
    S, M = len(a), a[0].shape[1]
    if len(g) != S or g[0].shape[1] != M:
        raise ValueError(f"ground truth has {len(g)} states of {g[0].shape[1]} regions, the "
                         f"method {S} of {M}")
    fig, axes = _density_axes(S, M)
    # Ground truth wide and pale, so that a method on top of it stays visible.
    _draw_densities(axes, gt_times, gt_x1, gt_x2, "-", 3.2, alpha=0.45)
    _draw_densities(axes, times, x1, x2, "--", 1.4)
    handles = [Line2D([], [], color=SWARM_COLORS[i], lw=1.8, label=SWARM_LABELS[i])
               for i in range(2)]
    handles += [Line2D([], [], color="0.3", lw=3.2, alpha=0.45,
                       label=f"{ground_truth_label} (solid)"),
                Line2D([], [], color="0.3", lw=1.4, ls="--", label=f"{method} (dashed)")]
    return _finish_densities(fig, axes, _ids(state_ids, S),
                             f"{case}: {method} closed loop vs {ground_truth_label}", handles,
                             path)


def _bars(ax: plt.Axes, a: np.ndarray, b: np.ndarray, title: str,
          ref: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    """Grouped final-density bars; with ``ref``: reference filled, ``a, b`` dashed outlines."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    M = a.size
    idx = np.arange(M)
    w = 0.38
    if ref is None:
        ax.bar(idx - w / 2, a, w, color=SWARM_COLORS[0], label=SWARM_LABELS[0])
        ax.bar(idx + w / 2, b, w, color=SWARM_COLORS[1], label=SWARM_LABELS[1])
        show = (a, b)
    else:
        ra, rb = np.asarray(ref[0], float), np.asarray(ref[1], float)
        ax.bar(idx - w / 2, ra, w, color=SWARM_COLORS[0], alpha=0.55, label=SWARM_LABELS[0])
        ax.bar(idx + w / 2, rb, w, color=SWARM_COLORS[1], alpha=0.55, label=SWARM_LABELS[1])
        for x, v, c in ((idx - w / 2, a, SWARM_COLORS[0]), (idx + w / 2, b, SWARM_COLORS[1])):
            ax.bar(x, v, w, fill=False, edgecolor=c, ls="--", lw=1.4)
        show = (np.maximum(a, ra), np.maximum(b, rb))
    vals = np.concatenate([show[0], show[1]])
    top = float(np.nanmax(vals)) if np.isfinite(vals).any() else 1.0
    top = max(top, 1e-9)
    for v in range(M):  # mark each swarm's dominant regions (of the bars drawn first)
        p, q = (a, b) if ref is None else (np.asarray(ref[0]), np.asarray(ref[1]))
        if p[v] > q[v] + 1e-9:
            ax.text(v - w / 2, show[0][v] + 0.03 * top, "▲", ha="center",
                    color=SWARM_COLORS[0], fontsize=7)
        elif q[v] > p[v] + 1e-9:
            ax.text(v + w / 2, show[1][v] + 0.03 * top, "▲", ha="center",
                    color=SWARM_COLORS[1], fontsize=7)
    if not np.isfinite(vals).any():
        ax.text(0.5, 0.5, "no certified solution", ha="center", va="center",
                transform=ax.transAxes, fontsize=8, color="0.4")
    ax.set_xticks(idx, [str(v + 1) for v in idx], fontsize=7 if M > 6 else 8)
    ax.set_xlabel("region", fontsize=8)
    ax.set_ylabel("final density", fontsize=8)
    ax.set_ylim(0, 1.15 * top + 0.02)
    ax.set_title(title, fontsize=8.5)


def final_distribution_figure(x1T: np.ndarray, x2T: np.ndarray, case: str, method: str,
                              path: Path, *, state_ids: Sequence[int] | None = None,
                              reference: tuple[np.ndarray, np.ndarray] | None = None,
                              ground_truth_label: str = GROUND_TRUTH_LABEL) -> Path:
    """Figs. 6 and 8: final distributions ``(S, M)`` as grouped bars; ▲ marks dominant regions.

    With ``reference = (x1T_gt, x2T_gt)`` the ground truth is drawn as filled bars and
    the method as dashed outlines on the same axes.
    """
    S = np.asarray(x1T).shape[0]
    ids = _ids(state_ids, S)
    rows, cols = _grid(S)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 2.7 * rows + 0.5), squeeze=False)
    for s in range(S):
        ref = None if reference is None else (reference[0][s], reference[1][s])
        _bars(axes[s // cols, s % cols], x1T[s], x2T[s], state_label(s, ids[s]), ref)
    for s in range(S, rows * cols):
        axes[s // cols, s % cols].axis("off")
    handles = [Patch(color=SWARM_COLORS[i], label=SWARM_LABELS[i]) for i in range(2)]
    if reference is None:
        title = f"{case}, {method}: final distributions"
    else:
        title = f"{case}: final distributions, {method} vs {ground_truth_label}"
        handles += [Patch(facecolor="0.6", label=f"{ground_truth_label} (filled)"),
                    Patch(fill=False, edgecolor="0.3", ls="--", label=f"{method} (dashed)")]
    fig.suptitle(title, fontsize=10)
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8,
               frameon=False)
    return _save(fig, path, rect=(0, 0.35 / (2.7 * rows + 0.5) + 0.02, 1, 1))


def temperature_figure(finals: dict[str, tuple[np.ndarray, np.ndarray]], case: str,
                       path: Path, *, state_ids: Sequence[int] | None = None) -> Path:
    """Fig. 7: final distributions of the same initial states under several labelled settings.

    ``finals[label] = (x1T, x2T)``, each ``(S, M)``; one row per label, one column per state.
    """
    labels = list(finals)
    S = np.asarray(next(iter(finals.values()))[0]).shape[0]
    ids = _ids(state_ids, S)
    fig, axes = plt.subplots(len(labels), S, figsize=(3.3 * S, 2.5 * len(labels) + 0.5),
                             squeeze=False)
    for r, lab in enumerate(labels):
        a, b = finals[lab]
        for s in range(S):
            _bars(axes[r, s], a[s], b[s], f"{lab}\n{state_label(s, ids[s])}")
    handles = [Patch(color=SWARM_COLORS[i], label=SWARM_LABELS[i]) for i in range(2)]
    fig.suptitle(f"{case}: final distributions of the same states by setting", fontsize=10)
    fig.legend(handles=handles, loc="lower center", ncol=2, fontsize=8, frameon=False)
    return _save(fig, path, rect=(0, 0.3 / (2.5 * len(labels) + 0.5) + 0.02, 1, 1))


def open_loop_feedback_figure(ol: np.ndarray, fb: np.ndarray, case: str, method: str,
                              path: Path) -> Path:
    """Payoffs of the certified open-loop equilibrium vs the feedback outcome, per player."""
    ol, fb = np.asarray(ol, float), np.asarray(fb, float)
    fig, axes = plt.subplots(1, 2, figsize=(8.0, 3.6), squeeze=False)
    for j in range(2):
        ax = axes[0, j]
        ax.scatter(ol[:, j], fb[:, j], s=12, alpha=0.75, color=SWARM_COLORS[j],
                   label="one initial state")
        both = np.concatenate([ol[:, j], fb[:, j]])
        both = both[np.isfinite(both)]
        lo, hi = (float(both.min()), float(both.max())) if both.size else (0.0, 1.0)
        ax.plot([lo, hi], [lo, hi], "k-", lw=0.8, label="equal payoffs")
        ax.set_xlabel(f"open-loop Nash payoff J{j + 1} (certified)")
        ax.set_ylabel(f"{method} feedback payoff V̂{j + 1}")
        ax.set_title(f"{case}: {SWARM_LABELS[j]}, open loop vs feedback", fontsize=10)
        ax.legend(fontsize=8)
    return _save(fig, path)
