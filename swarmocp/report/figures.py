"""Report figures (matplotlib, headless). Regions are numbered from 1 in every plot."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt
import numpy as np

__all__ = ["density_figure", "final_distribution_figure", "open_loop_feedback_figure",
           "temperature_figure", "value_error_figure"]

SWARM_COLORS = ("tab:red", "tab:blue")


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _grid(n: int) -> tuple[int, int]:
    cols = min(n, 2)
    return int(np.ceil(n / cols)), cols


def value_error_figure(errors: dict[str, np.ndarray], case: str, path: Path) -> Path:
    """Fig. 2: histograms of ``|V_NN(z0, 0) - V_i|`` per player; ``errors[m]`` is ``(n, 2)``."""
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), squeeze=False)
    for j in range(2):
        ax = axes[0, j]
        for name, err in errors.items():
            ax.hist(err[:, j], bins=30, alpha=0.6, label=name)
        ax.set_xlabel(f"|V_NN(z0, 0) - V{j + 1}| (payoff units)")
        ax.set_ylabel("number of initial states")
        ax.set_title(f"{case}: value error of player {j + 1}")
        ax.legend()
    return _save(fig, path)


def density_figure(times: np.ndarray, x1: np.ndarray, x2: np.ndarray, case: str, method: str,
                   path: Path) -> Path:
    """Figs. 4-5: densities per region over time; ``x1, x2`` are ``(S, K+1, M)``."""
    S, _, M = x1.shape
    rows, cols = _grid(S)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.3 * rows), squeeze=False)
    cmap = plt.get_cmap("tab10" if M <= 10 else "tab20")
    for s in range(S):
        ax = axes[s // cols, s % cols]
        for v in range(M):
            ax.plot(times, x1[s, :, v], color=cmap(v % cmap.N), lw=1.6)
            ax.plot(times, x2[s, :, v], color=cmap(v % cmap.N), lw=1.6, ls="--")
        ax.set_xlabel("time t (s)")
        ax.set_ylabel("density (fraction of swarm)")
        ax.set_title(f"{case}, {method}: initial state {s + 1}")
        ax.set_ylim(-0.02, 1.02)
    for s in range(S, rows * cols):
        axes[s // cols, s % cols].axis("off")
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color="k", lw=1.6, label="swarm 1 (solid)"),
               Line2D([], [], color="k", lw=1.6, ls="--", label="swarm 2 (dashed)")]
    handles += [Line2D([], [], color=cmap(v % cmap.N), lw=3, label=f"region {v + 1}")
                for v in range(M)]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 7), fontsize=8)
    fig.tight_layout(rect=(0, 0.05 * np.ceil(len(handles) / 7) + 0.01, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _bars(ax: plt.Axes, a: np.ndarray, b: np.ndarray, title: str) -> None:
    M = a.size
    idx = np.arange(M)
    w = 0.38
    ax.bar(idx - w / 2, a, w, color=SWARM_COLORS[0], label="swarm 1")
    ax.bar(idx + w / 2, b, w, color=SWARM_COLORS[1], label="swarm 2")
    top = max(float(a.max()), float(b.max()), 1e-9)
    for v in range(M):  # mark each swarm's dominant regions
        if a[v] > b[v] + 1e-9:
            ax.text(v - w / 2, a[v] + 0.03 * top, "▲", ha="center", color=SWARM_COLORS[0],
                    fontsize=8)
        elif b[v] > a[v] + 1e-9:
            ax.text(v + w / 2, b[v] + 0.03 * top, "▲", ha="center", color=SWARM_COLORS[1],
                    fontsize=8)
    ax.set_xticks(idx, [str(v + 1) for v in idx])
    ax.set_xlabel("region")
    ax.set_ylabel("final density (fraction of swarm)")
    ax.set_ylim(0, 1.15 * top + 0.02)
    ax.set_title(title, fontsize=9)


def final_distribution_figure(x1T: np.ndarray, x2T: np.ndarray, case: str, method: str,
                              path: Path) -> Path:
    """Figs. 6 and 8: final distributions as grouped bars; ▲ marks a swarm's dominant regions."""
    S = x1T.shape[0]
    rows, cols = _grid(S)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.1 * rows), squeeze=False)
    for s in range(S):
        _bars(axes[s // cols, s % cols], x1T[s], x2T[s],
              f"{case}, {method}: final state, initial state {s + 1}")
    for s in range(S, rows * cols):
        axes[s // cols, s % cols].axis("off")
    axes[0, 0].legend(fontsize=8)
    return _save(fig, path)


def temperature_figure(finals: dict[str, tuple[np.ndarray, np.ndarray]], case: str,
                       path: Path) -> Path:
    """Fig. 7: final distributions of the same initial states under several labelled settings.

    ``finals[label] = (x1T, x2T)``, each ``(S, M)``; one row per label.
    """
    labels = list(finals)
    S = next(iter(finals.values()))[0].shape[0]
    fig, axes = plt.subplots(len(labels), S, figsize=(3.6 * S, 3.0 * len(labels)),
                             squeeze=False)
    for r, lab in enumerate(labels):
        a, b = finals[lab]
        for s in range(S):
            _bars(axes[r, s], a[s], b[s], f"{case}, {lab}: state {s + 1}")
    axes[0, 0].legend(fontsize=8)
    return _save(fig, path)


def open_loop_feedback_figure(ol: np.ndarray, fb: np.ndarray, case: str, method: str,
                              path: Path) -> Path:
    """Payoffs of the certified open-loop equilibrium vs the feedback outcome, per player."""
    fig, axes = plt.subplots(1, 2, figsize=(8.5, 3.8), squeeze=False)
    for j in range(2):
        ax = axes[0, j]
        ax.scatter(ol[:, j], fb[:, j], s=10, alpha=0.7, label="initial state")
        lo = float(min(ol[:, j].min(), fb[:, j].min()))
        hi = float(max(ol[:, j].max(), fb[:, j].max()))
        ax.plot([lo, hi], [lo, hi], "k--", lw=1, label="equal payoffs")
        ax.set_xlabel(f"open-loop Nash payoff J{j + 1} (certified)")
        ax.set_ylabel(f"{method} feedback payoff V̂{j + 1}")
        ax.set_title(f"{case}: player {j + 1}, open loop vs feedback")
        ax.legend(fontsize=8)
    return _save(fig, path)
