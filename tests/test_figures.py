"""Report figures follow one convention: colour = swarm, solid = ground truth, dashed = method."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.colors as mcolors
import matplotlib.pyplot as plt
import numpy as np
import pytest

from swarmocp.report import figures as F


def _traj(S: int, K: int, M: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    a = rng.dirichlet(np.ones(M), size=(S, K + 1))
    b = rng.dirichlet(np.ones(M), size=(S, K + 1))
    return np.linspace(0.0, 2.5, K + 1), a, b


@pytest.fixture
def captured(monkeypatch):
    """Keep the figures that the functions close, to inspect their artists."""
    figs = []
    close = plt.close
    monkeypatch.setattr(F.plt, "close", lambda fig: figs.append(fig))
    yield figs
    for f in figs:
        close(f)


def _line_colors(fig) -> set[str]:
    return {mcolors.to_hex(ln.get_color()) for ax in fig.axes for ln in ax.get_lines()}


SWARM_HEX = {mcolors.to_hex(c) for c in F.SWARM_COLORS}


def test_state_names_are_one_based_with_the_dataset_index():
    assert F.state_label(0) == "state 1"
    assert F.state_label(1, 6) == "state 2 (dataset index 6)"
    assert F.states_caption([0, 6, 13, 19]) == "States 1-4 are dataset indices 0, 6, 13, 19."
    assert F.states_caption([5]) == "State 1 is dataset index 5."


def test_density_figure_colour_is_swarm_and_panels_are_regions(tmp_path, captured):
    t, a, b = _traj(3, 20, 4)
    p = F.density_figure(t, a, b, "four-region", "PINN", tmp_path / "d.png", state_ids=[0, 4, 9])
    assert p.exists() and p.stat().st_size > 1000
    fig = captured[-1]
    panels = [ax for ax in fig.axes if ax.get_lines()]
    assert len(panels) == 3 * 4
    assert _line_colors(fig) == SWARM_HEX
    titles = {ax.get_title() for ax in panels}
    assert {f"region {v}" for v in range(1, 5)} <= titles
    ylabels = " ".join(ax.get_ylabel() for ax in panels)
    assert "state 2" in ylabels and "dataset index 4" in ylabels


def test_overlay_draws_ground_truth_solid_and_method_dashed_on_the_same_axes(tmp_path, captured):
    t, a, b = _traj(2, 30, 4)
    tm, am, bm = _traj(2, 50, 4, seed=1)
    # The ground truth may come per state on its own time grid (solver results).
    gt_t = [t, t[::2]]
    gt_a, gt_b = [a[0], a[1, ::2]], [b[0], b[1, ::2]]
    F.overlay_figure(gt_t, gt_a, gt_b, tm, am, bm, "four-region", "PINN", tmp_path / "o.png")
    assert (tmp_path / "o.png").exists()
    fig = captured[-1]
    for ax in (ax for ax in fig.axes if ax.get_lines()):
        styles = sorted(ln.get_linestyle() for ln in ax.get_lines())
        assert styles == ["-", "-", "--", "--"]
    assert _line_colors(fig) == SWARM_HEX
    with pytest.raises(ValueError, match="regions"):
        F.overlay_figure(t, a, b, tm, am[..., :3], bm[..., :3], "x", "PINN", tmp_path / "bad.png")


def test_bar_figures_and_the_rest_render(tmp_path, captured):
    _, a, b = _traj(4, 1, 10)
    F.final_distribution_figure(a[:, -1], b[:, -1], "ten-region", "PINN", tmp_path / "f.png",
                                state_ids=[0, 6, 13, 19], reference=(a[:, 0], b[:, 0]))
    fig = captured[-1]
    titles = [ax.get_title() for ax in fig.axes if ax.patches]
    assert titles[1] == "state 2 (dataset index 6)"
    colours = {mcolors.to_hex(p.get_facecolor()[:3]) for ax in fig.axes for p in ax.patches
               if p.get_fill()}
    assert colours <= SWARM_HEX
    nan = np.full((2, 10), np.nan)
    F.temperature_figure({"alpha=1": (a[:2, -1], b[:2, -1]), "alpha=20": (nan, nan)},
                         "ten-region", tmp_path / "t.png", state_ids=[3, 8])
    rng = np.random.default_rng(0)
    F.value_error_figure({"PINN": rng.random((20, 2)), "Nash-DQN": rng.random((20, 2))},
                         "four-region", tmp_path / "v.png")
    F.open_loop_feedback_figure(rng.random((9, 2)), rng.random((9, 2)), "four-region", "PINN",
                                tmp_path / "ol.png")
    for name in ("f", "t", "v", "ol"):
        assert (tmp_path / f"{name}.png").stat().st_size > 1000
    with pytest.raises(ValueError, match="state_ids"):
        F.final_distribution_figure(a[:, -1], b[:, -1], "x", "y", tmp_path / "g.png",
                                    state_ids=[1])
