"""PINN training: schedules, loss decrease, resume, logging, supervision, config."""

from __future__ import annotations

import csv

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import swarmocp as so  # noqa: E402
from pinn import (  # noqa: E402
    PINNConfig,
    ValueNetwork,
    horizon_schedule,
    load_config,
    lr_schedule,
    preset,
    sample_points,
    train,
)
from pinn.data import Supervision, supervision_from_dataset, supervision_from_points  # noqa: E402
from pinn.train import LOG_COLUMNS, resolve_device  # noqa: E402

TINY = dict(width=16, depth=2, batch_size=64, device="cpu", log_every=10)


def test_schedules_are_pure_functions_of_the_step() -> None:
    cfg = PINNConfig(pretrain_steps=10, curriculum_steps=20, steps=40, lr=1e-2, lr_final=1e-4)
    assert horizon_schedule(0, cfg, 2.5) == 0.0
    assert horizon_schedule(9, cfg, 2.5) == 0.0
    assert horizon_schedule(10, cfg, 2.5) == pytest.approx(2.5 / 20)
    assert horizon_schedule(29, cfg, 2.5) == pytest.approx(2.5)
    assert horizon_schedule(49, cfg, 2.5) == pytest.approx(2.5)
    assert lr_schedule(0, cfg) == pytest.approx(1e-2)
    assert lr_schedule(cfg.total_steps - 1, cfg) == pytest.approx(1e-4)
    assert lr_schedule(25, cfg) == lr_schedule(25, cfg)


def test_sample_points_lie_on_the_simplex(four_region: so.SwarmGame) -> None:
    g = torch.Generator().manual_seed(0)
    x1, x2, tau = sample_points(four_region, 500, 1.5, g, terminal_fraction=0.2,
                                dtype=torch.float64)
    for x in (x1, x2):
        assert torch.all(x >= 0)
        np.testing.assert_allclose(x.sum(-1).numpy(), 1.0, atol=1e-12)
    assert torch.all(tau[:100] == 0) and tau.max() <= 1.5 and tau[100:].min() > 0
    y1, _, _ = sample_points(four_region, 4000, 1.0, g, boundary_fraction=0.5,
                             boundary_sharpness=4.0, dtype=torch.float64)
    np.testing.assert_allclose(y1.sum(-1).numpy(), 1.0, atol=1e-12)
    # the boundary half crowds the vertices: a larger largest share than uniform samples
    assert y1[2000:].max(-1).values.mean() > y1[:2000].max(-1).values.mean() + 0.1


def test_rollout_pool_follows_the_policy(two_region: so.SwarmGame) -> None:
    from pinn.train import _rollout_points

    cfg = PINNConfig(rollout_states=8, rollout_steps=10, **TINY)
    net = ValueNetwork(two_region, width=8, depth=1).double()
    x1, x2, tau = _rollout_points(net, two_region, cfg, 2.0, torch.Generator().manual_seed(0),
                                  torch.device("cpu"), torch.float64)
    assert x1.shape == (80, 2) and tau.shape == (80, 1)
    np.testing.assert_allclose(tau[:8].numpy(), 2.0)
    np.testing.assert_allclose(tau[-8:].numpy(), 0.2, atol=1e-12)
    np.testing.assert_allclose(x1.sum(-1).numpy(), 1.0, atol=1e-12)
    assert torch.all(x1 >= 0) and torch.all(x2 >= 0)


def test_short_training_lowers_the_loss(two_region: so.SwarmGame, tmp_path) -> None:
    cfg = PINNConfig(steps=300, **TINY)
    log = tmp_path / "log.csv"
    res = train(two_region, cfg, log_csv=log, progress=False)
    first = np.mean([h["loss"] for h in res.history[:3]])
    last = np.mean([h["loss"] for h in res.history[-3:]])
    assert last < 0.5 * first
    rows = list(csv.DictReader(log.open()))
    assert tuple(rows[0]) == LOG_COLUMNS
    assert len(rows) == 30 and rows[-1]["step"] == "300"


def test_soft_terminal_pretraining_fits_the_boundary(two_region: so.SwarmGame) -> None:
    cfg = PINNConfig(terminal="soft", pretrain_steps=200, steps=20, curriculum_steps=20,
                     terminal_fraction=0.25, lr=1e-2, lr_final=1e-3, **TINY)
    res = train(two_region, cfg, progress=False)
    pre = [h for h in res.history if h["phase"] == "pretrain"]
    assert all(h["tau_max"] == 0.0 for h in pre)
    assert pre[-1]["terminal"] < 0.1 * pre[0]["terminal"]


def test_resume_continues_exactly(two_region: so.SwarmGame, tmp_path) -> None:
    cfg = PINNConfig(steps=60, checkpoint_every=30, resample_every=20, resample_pool=256,
                     resample_keep=32, rollout_every=25, rollout_states=16, rollout_steps=5,
                     boundary_fraction=0.5, **TINY)
    full = train(two_region, cfg, progress=False)
    ckpt = tmp_path / "run.ckpt"
    train(two_region, cfg, checkpoint=ckpt, progress=False, stop_at_step=30)
    resumed = train(two_region, cfg, checkpoint=ckpt, resume=True, progress=False)
    for a, b in zip(full.network.state_dict().values(), resumed.network.state_dict().values(),
                    strict=True):
        assert torch.equal(a, b)
    with pytest.raises(ValueError, match="another game or config"):
        train(two_region, cfg.replace(seed=1), checkpoint=ckpt, resume=True, progress=False)


def test_resume_accepts_another_thread_count_and_pre_threads_checkpoints(
        two_region: so.SwarmGame, tmp_path) -> None:
    import json

    from swarmocp._torch import atomic_save, safe_load

    cfg = PINNConfig(steps=20, checkpoint_every=10, **TINY)
    ckpt = tmp_path / "run.ckpt"
    train(two_region, cfg, checkpoint=ckpt, progress=False, stop_at_step=10)
    state = safe_load(ckpt)
    old = json.loads(state["config_json"])
    del old["threads"]  # as written before `threads` existed
    state["config_json"] = json.dumps(old, sort_keys=True)
    atomic_save(state, ckpt)
    res = train(two_region, cfg.replace(threads=1), checkpoint=ckpt, resume=True,
                progress=False)
    assert res.steps == 20 and [h["step"] for h in res.history] == [20]
    assert not list(tmp_path.glob(".*tmp*"))  # atomic writes leave no temporary files


def test_lbfgs_polish_lowers_the_loss(two_region: so.SwarmGame) -> None:
    cfg = PINNConfig(steps=100, lbfgs_steps=40, lbfgs_batch=256, **TINY)
    res = train(two_region, cfg, progress=False)
    assert res.history[-1]["phase"] == "lbfgs"
    assert res.lbfgs_loss < res.history[-2]["loss"]


def test_supervised_loss_fits_closed_form_data(two_region: so.SwarmGame) -> None:
    sup = supervision_from_points(closed_form_points(two_region, 400, seed=0))
    assert isinstance(sup, Supervision) and len(sup) == 400
    cfg = PINNConfig(steps=200, residual_weight=0.0, value_weight=1.0, costate_weight=1.0,
                     **TINY)
    res = train(two_region, cfg, data=sup, progress=False)
    assert res.history[-1]["data_value"] < 0.2 * res.history[0]["data_value"]
    assert res.history[-1]["data_costate"] < res.history[0]["data_costate"]
    assert res.history[-1]["data_switching"] == 0.0  # off by default
    res = train(two_region, cfg.replace(costate_weight=0.0, switching_weight=10.0), data=sup,
                progress=False)
    first, last = res.history[0]["data_switching"], res.history[-1]["data_switching"]
    assert 0 < last < 0.5 * first


def test_supervision_concatenates_datasets_of_one_game(tmp_path, two_region) -> None:
    from swarmocp.dataset import generate_dataset

    a, b, other = tmp_path / "a.h5", tmp_path / "b.h5", tmp_path / "four.h5"
    generate_dataset(two_region, a, n=3, seed=0, workers=1, progress=False)
    generate_dataset(two_region, b, n=2, seed=1, workers=1, progress=False)
    sa, sb = supervision_from_dataset(a, two_region), supervision_from_dataset(str(b))
    both = supervision_from_dataset([a, str(b)], two_region)
    assert len(both) == len(sa) + len(sb) > len(sa) > 0
    for col_both, col_a, col_b in zip(both, sa, sb, strict=True):
        assert torch.equal(col_both, torch.cat([col_a, col_b]))
    generate_dataset(so.get_case("four-region"), other, n=1, seed=0, workers=1, progress=False)
    with pytest.raises(ValueError, match=r"four\.h5.*does not match"):
        supervision_from_dataset([a, other], two_region)
    with pytest.raises(ValueError, match=r"four\.h5.*differs from the first"):
        supervision_from_dataset([a, other])
    with pytest.raises(ValueError, match="no dataset"):
        supervision_from_dataset([])
    # the CLI takes --data more than once
    from swarmocp.cli import main

    cfg = tmp_path / "c.toml"
    cfg.write_text("steps = 5\nwidth = 8\ndepth = 1\nbatch_size = 16\ndata_batch = 4\n")
    assert main(["train-pinn", "--case", "two-region", "--config", str(cfg), "--data", str(a),
                 "--data", str(b), "--out", str(tmp_path / "m.pt"), "--device", "cpu",
                 "--no-progress"]) == 0
    assert main(["train-pinn", "--case", "two-region", "--config", str(cfg), "--data", str(a),
                 "--data", str(other), "--out", str(tmp_path / "m2.pt"), "--no-progress"]) == 2
    assert not (tmp_path / "m2.pt").exists()


def closed_form_points(game: so.SwarmGame, n: int, seed: int) -> dict[str, np.ndarray]:
    """Two-region closed-form values and own costates (reduced gradient, last entry 0)."""
    x1, x2 = so.sample_states(2, n, seed=seed)
    tau = np.random.default_rng(seed).uniform(0, game.horizon, n)
    d = x1[:, 0] - x2[:, 0]
    ds = 1 - np.exp(-tau) * (1 - np.abs(d))
    v = ds * np.tanh(game.alpha * ds)
    dv = np.tanh(game.alpha * ds) + game.alpha * ds / np.cosh(game.alpha * ds) ** 2
    g = dv * np.exp(-tau) * np.sign(d)
    z = np.zeros(n)
    return {"x1": x1, "x2": x2, "tau": tau, "V1": v, "V2": v,
            "lam1": np.stack([g, z], -1), "lam2": np.stack([-g, z], -1)}


def test_config_presets_and_toml(tmp_path, four_region: so.SwarmGame) -> None:
    paper = preset("paper", four_region)
    assert (paper.width, paper.depth, paper.lr, paper.lr_final) == (64, 3, 2e-5, 1e-6)
    assert preset("paper", so.get_case("ten-region")).width == 128
    f = tmp_path / "c.toml"
    f.write_text('preset = "paper"\nsteps = 7\nwidth = 8\n')
    cfg = load_config(f)
    assert (cfg.steps, cfg.width, cfg.terminal) == (7, 8, "soft")
    assert PINNConfig.from_dict(json_roundtrip(cfg)) == cfg
    f.write_text("stepz = 7\n")
    with pytest.raises(ValueError, match="unknown PINN config key"):
        load_config(f)
    with pytest.raises(ValueError, match="must be a preset"):
        load_config("fast")
    with pytest.raises(ValueError, match="unknown PINN preset"):
        preset("fast")
    with pytest.raises(ValueError, match="batch_size"):
        PINNConfig(batch_size=0)
    with pytest.raises(ValueError, match="terminal_fraction"):
        PINNConfig(terminal_fraction=1.5)


def json_roundtrip(cfg: PINNConfig) -> dict:
    import json

    return json.loads(cfg.to_json())


def test_device_resolution() -> None:
    assert resolve_device("cpu").type == "cpu"
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="CUDA is not available"):
            resolve_device("cuda")
    with pytest.raises(ValueError, match="device"):
        resolve_device("tpu:9")


@pytest.mark.slow
def test_quick_preset_reaches_the_two_region_target(two_region: so.SwarmGame) -> None:
    """The acceptance target on 300 states: |mean(V̂_i - V_i)| <= 0.005 (paper: 0.011)."""
    from conftest import two_region_value

    res = train(two_region, preset("quick", two_region).replace(device="cpu"), progress=False)
    x1, x2 = so.sample_states(2, 300, seed=11)
    traj = so.simulate(two_region, res.model(), x1, x2, dt=0.01)
    gap = traj.payoffs - two_region_value(x1[:, 0], x2[:, 0])[:, None]
    assert np.all(np.abs(gap.mean(0)) <= 0.005)
    assert np.all(gap <= 1e-9)  # the team optimum cannot be beaten


@pytest.fixture(scope="module")
def four_region_alternatives(tmp_path_factory):
    from swarmocp.dataset import generate_dataset, load_dataset

    out = tmp_path_factory.mktemp("alt") / "four.h5"
    generate_dataset(so.get_case("four-region"), out, n=12, seed=3, workers=1, grid_intervals=20,
                     progress=False)
    return load_dataset(out)


def test_supervision_carries_the_non_selected_equilibria(four_region_alternatives) -> None:
    ds = four_region_alternatives
    sup = supervision_from_dataset(ds)
    assert sup.n_alternatives >= 1 and sup.alt_x1.shape == (len(sup), sup.n_alternatives, 4)
    sample = ds.points["sample"]
    owners = set(ds.alternatives["sample"].tolist())
    has = torch.isfinite(sup.alt_x1[:, 0, 0]).numpy()
    np.testing.assert_array_equal(has, np.isin(sample, list(owners)))
    for j, i in enumerate(ds.alternatives["sample"]):
        rows = np.flatnonzero(sample == i)
        k = int(np.sum(ds.alternatives["sample"][:j] == i))
        np.testing.assert_allclose(sup.alt_x1[rows, k].numpy(), ds.alternatives["x1"][j])
        np.testing.assert_allclose(sup.alt_value[rows, k].numpy(),
                                   np.tile(ds.alternatives["payoffs"][j], (rows.size, 1)))
        # same state at t = 0, another equilibrium's targets
        np.testing.assert_allclose(sup.alt_x1[rows[0], k].numpy(), sup.x1[rows[0]].numpy())
    # two datasets: concatenated and padded alike
    both = supervision_from_dataset([ds, ds])
    assert len(both) == 2 * len(sup) and both.n_alternatives == sup.n_alternatives
    sub = sup.take(torch.arange(5))
    assert len(sub) == 5 and sub.alt_lam2.shape[0] == 5


def test_nearest_equilibrium_loss_is_the_pointwise_best_fit(four_region_alternatives) -> None:
    from pinn.train import _loss_terms

    game = four_region_alternatives.game
    sup = supervision_from_dataset(four_region_alternatives).to(torch.device("cpu"),
                                                                torch.float64)
    torch.manual_seed(0)  # the network's initial weights
    net = ValueNetwork(game, width=16, depth=2).double()
    g = torch.Generator().manual_seed(1)
    x1, x2, tau = sample_points(game, 32, 1.0, g, dtype=torch.float64)
    idx = torch.arange(len(sup))
    common = dict(switching_weight=10.0, costate_weight=1.0, device="cpu")
    sel = _loss_terms(net, game, PINNConfig(**common), x1, x2, tau, sup, idx)
    near = _loss_terms(net, game, PINNConfig(data_equilibria="nearest", **common), x1, x2, tau,
                       sup, idx)
    assert 0 < float(near["data_nonselected"]) < 1
    assert float(near["loss"].detach()) < float(sel["loss"].detach())
    # the residual part is untouched; the data part is the mean of per-point minima
    assert float(near["residual_1"].detach()) == float(sel["residual_1"].detach())
    from pinn.train import _point_data_loss

    cfg = PINNConfig(**common)
    own = _point_data_loss(net, game, cfg, sup.x1, sup.x2, sup.tau, sup.value, sup.lam1,
                           sup.lam2)["loss"].detach()
    per_point = own.clone()
    has = torch.isfinite(sup.alt_x1[:, 0]).all(-1)
    for i in has.nonzero()[:, 0]:
        one = _point_data_loss(net, game, cfg, sup.alt_x1[i:i + 1, 0], sup.alt_x2[i:i + 1, 0],
                               sup.tau[i:i + 1], sup.alt_value[i:i + 1, 0],
                               sup.alt_lam1[i:i + 1, 0], sup.alt_lam2[i:i + 1, 0])
        per_point[i] = min(float(own[i]), float(one["loss"].detach()[0]))
    residual_part = float(sel["loss"].detach()) - float(own.mean())
    assert float(near["loss"].detach()) == pytest.approx(residual_part
                                                         + float(per_point.mean()), rel=1e-10)
    assert float(near["data_nonselected"]) == pytest.approx(
        float((per_point < own).double().mean()), abs=1e-12)
    # without alternatives the two modes are the same loss
    plain = sup.replace(alt_x1=None, alt_x2=None, alt_value=None, alt_lam1=None,
                        alt_lam2=None)
    near0 = _loss_terms(net, game, PINNConfig(data_equilibria="nearest", **common), x1, x2, tau,
                        plain, idx)
    assert float(near0["loss"].detach()) == pytest.approx(float(sel["loss"].detach()), rel=1e-12)
    near["loss"].backward()  # differentiable through the chosen hypotheses
    with pytest.raises(ValueError, match="data_equilibria"):
        PINNConfig(data_equilibria="all")


def test_nearest_equilibrium_training_runs_and_logs(four_region_alternatives, tmp_path) -> None:
    game = four_region_alternatives.game
    sup = supervision_from_dataset(four_region_alternatives)
    cfg = PINNConfig(steps=40, data_equilibria="nearest", switching_weight=10.0, **TINY)
    log = tmp_path / "log.csv"
    res = train(game, cfg, data=sup, log_csv=log, progress=False)
    rows = list(csv.DictReader(log.open()))
    share = [float(r["data_nonselected"]) for r in rows]
    assert res.steps == 40 and all(0 <= s <= 1 for s in share) and max(share) > 0
