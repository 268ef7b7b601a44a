"""PINN model files and the policy interface: round trip, safe loading, mass, CLI."""

from __future__ import annotations

import json
import os
import pickle

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import swarmocp as so  # noqa: E402
from pinn import PINNConfig, PINNModel, ValueNetwork, load_model  # noqa: E402
from swarmocp.cli import main  # noqa: E402


def _model(game: so.SwarmGame, **kw) -> PINNModel:
    torch.manual_seed(0)
    cfg = PINNConfig(width=16, depth=2, device="cpu", **kw)
    net = ValueNetwork(game, width=16, depth=2, terminal=cfg.terminal,
                       share_players=cfg.share_players)
    return PINNModel(net, game, cfg)


@pytest.mark.parametrize("share", [True, False])
def test_save_load_round_trip_is_exact(tmp_path, four_region: so.SwarmGame, share: bool) -> None:
    model = _model(four_region.replace(alpha=0.5), share_players=share)
    path = model.save(tmp_path / "m.pt")
    back = load_model(path)
    assert back.game == model.game and back.config == model.config
    x1, x2 = so.sample_states(4, 50, seed=1)
    t = np.linspace(0, 2.5, 50)
    np.testing.assert_array_equal(back.value(t, x1, x2), model.value(t, x1, x2))
    for a, b in zip(back.control(0.3, x1, x2), model.control(0.3, x1, x2), strict=True):
        np.testing.assert_array_equal(a, b)
    ga, gb = back.value_and_grad(t, x1, x2), model.value_and_grad(t, x1, x2)
    for k in ga:
        np.testing.assert_array_equal(ga[k], gb[k])


class _Evil:
    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_malicious_pickle_is_refused(tmp_path) -> None:
    marker = tmp_path / "pwned"
    evil = _Evil()
    _Evil.marker = str(marker)
    path = tmp_path / "evil.pt"
    with path.open("wb") as f:
        pickle.dump({"format": "swarmocp-pinn/1", "state_dict": evil}, f)
    with pytest.raises(ValueError, match="refusing to load"):
        load_model(path)
    torch_path = tmp_path / "evil_torch.pt"
    torch.save({"format": "swarmocp-pinn/1", "payload": evil}, torch_path)
    with pytest.raises(ValueError, match="refusing to load"):
        load_model(torch_path)
    assert not marker.exists()


def test_foreign_and_missing_files_are_rejected(tmp_path) -> None:
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(ValueError, match="not a swarmocp PINN model"):
        load_model(other)
    with pytest.raises(ValueError, match="does not exist"):
        load_model(tmp_path / "nope.pt")


def test_control_is_bang_bang_batched_and_conserves_mass(four_region: so.SwarmGame) -> None:
    model = _model(four_region)
    assert isinstance(model, so.Policy)
    x1, x2 = so.sample_states(4, 64, seed=2)
    u1, u2 = model.control(1.0, x1, x2)
    assert u1.shape == u2.shape == (64, 4)
    lo, hi = four_region.graph.u_min_array, four_region.graph.u_max_array
    assert np.all((u1 == lo) | (u1 == hi)) and np.all((u2 == lo) | (u2 == hi))
    np.testing.assert_allclose(four_region.dynamics(x1, u1).sum(-1), 0.0, atol=1e-15)
    one = model.control(1.0, x1[0], x2[0])
    np.testing.assert_array_equal(one[0], u1[0])
    traj = so.simulate(four_region, model, x1[:8], x2[:8], dt=0.05)
    np.testing.assert_allclose(traj.x1.sum(-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(traj.x2.sum(-1), 1.0, atol=1e-12)
    assert np.all(traj.x1 >= 0) and np.all(traj.x2 >= 0)


def test_policy_rejects_bad_shapes(two_region: so.SwarmGame) -> None:
    model = _model(two_region)
    with pytest.raises(ValueError, match="same shape"):
        model.control(0.0, np.ones(3) / 3, np.ones(3) / 3)


def test_cli_train_pinn(tmp_path, capsys) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("steps = 20\nwidth = 8\ndepth = 1\nbatch_size = 32\nlog_every = 5\n")
    out = tmp_path / "m.pt"
    log = tmp_path / "log.csv"
    rc = main(["train-pinn", "--case", "two-region", "--config", str(cfg), "--out", str(out),
               "--device", "cpu", "--threads", "1", "--log", str(log), "--no-progress",
               "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["steps"] == 20 and summary["device"] == "cpu"
    assert summary["config"]["threads"] == 1
    model = load_model(out)
    assert model.config.width == 8 and model.game.name == "two-region"
    assert len(log.read_text().splitlines()) == 1 + 4
    rc = main(["train-pinn", "--case", "two-region", "--config", "nonsense", "--out", str(out)])
    assert rc == 2
    assert "must be a preset" in capsys.readouterr().err
