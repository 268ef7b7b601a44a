"""Nash double-DQN training, resume, saved models (safe loading) and the CLI."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from nashq import (  # noqa: E402
    PRESETS,
    NashQConfig,
    control_vertices,
    epsilon_at,
    load_config,
    load_policy,
    train,
)
from swarmocp import FeedbackPolicy, Policy, get_case, sample_states, simulate  # noqa: E402
from swarmocp.cli import main  # noqa: E402

TINY = NashQConfig(dt=0.5, episodes=4, n_envs=4, batch_size=16, learning_starts=16,
                   buffer_size=200, hidden=(16,), checkpoint_every=1)


def _random_policy(game, seed: int) -> FeedbackPolicy:
    acts = control_vertices(game)
    rng = np.random.default_rng(seed)

    def fn(t, x1, x2):
        shape = np.shape(x1)[:-1]
        return (acts[rng.integers(0, len(acts), shape)], acts[rng.integers(0, len(acts), shape)])

    return FeedbackPolicy(fn, name="uniform-random")


def test_short_training_beats_uniform_random_policy() -> None:
    game = get_case("two-region")
    cfg = PRESETS["quick"].replace(episodes=20, dt=0.5, learning_starts=128, hidden=(32, 32))
    result = train(game, cfg, progress=False)
    policy = result.policy()
    x1, x2 = sample_states(2, 200, seed=11)
    learned = simulate(game, policy, x1, x2, dt=policy.dt).payoffs.mean(0)
    rand = simulate(game, _random_policy(game, 0), x1, x2, dt=policy.dt).payoffs.mean(0)
    assert np.all(learned > rand + 0.3), (learned, rand)


def test_resume_reproduces_an_uninterrupted_run(tmp_path: Path) -> None:
    game = get_case("two-region")
    full = train(game, TINY, progress=False)
    part = train(game, TINY, out=tmp_path, progress=False, max_episodes=2)
    assert part.interrupted and part.episodes == 2
    rest = train(game, TINY, out=tmp_path, resume=True, progress=False)
    assert rest.episodes == 4 and rest.updates == full.updates
    for a, b in zip(full.agent.q, rest.agent.q, strict=True):
        for pa, pb in zip(a.parameters(), b.parameters(), strict=True):
            torch.testing.assert_close(pa, pb, rtol=0, atol=0)
    rows = (tmp_path / "log.csv").read_text().strip().splitlines()
    assert len(rows) == 5 and rows[0].startswith("episode,")
    with pytest.raises(ValueError, match="different config"):
        train(game, TINY.replace(lr=0.5), out=tmp_path, resume=True, progress=False)
    again = train(game, TINY.replace(episodes=5, threads=1), out=tmp_path, resume=True,
                  progress=False)  # episodes and threads may change on resume
    assert again.episodes == 5
    assert not list(tmp_path.glob(".*tmp*"))  # atomic writes leave no temporary files


def test_saved_model_loads_as_batch_aware_policy(tmp_path: Path) -> None:
    game = get_case("four-region")
    result = train(game, TINY, out=tmp_path / "m", progress=False)
    policy = load_policy(tmp_path / "m")
    assert isinstance(policy, Policy)
    x1, x2 = sample_states(4, 7, seed=2)
    u1, u2 = policy.control(0.3, x1, x2)
    assert u1.shape == (7, 4) and u2.shape == (7, 4)
    v1, v2 = result.policy().control(0.3, x1, x2)
    np.testing.assert_allclose(u1, v1)
    np.testing.assert_allclose(u2, v2)
    w1, _ = policy.control(0.3, x1[3], x2[3])
    assert w1.shape == (4,)
    np.testing.assert_allclose(w1, u1[3])
    assert np.all((u1 >= 0) & (u1 <= 1))
    assert policy.game == game and policy.config == TINY


class _Exploit:
    def __reduce__(self):
        import os

        return (os.system, (f"touch {self.marker}",))


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_malicious_pickle_is_refused(tmp_path: Path) -> None:
    game = get_case("two-region")
    model = tmp_path / "m"
    train(game, TINY.replace(episodes=1), out=model, progress=False)
    marker = tmp_path / "pwned"
    evil = _Exploit()
    evil.marker = marker
    with open(model / "weights.pt", "wb") as fh:
        pickle.dump({"q1": evil, "q2": evil}, fh)
    with pytest.raises(ValueError, match=r"refusing to load .*weights\.pt.*not a plain tensor"):
        load_policy(model)
    assert not marker.exists()


def test_epsilon_schedule_is_a_pure_function_of_the_step() -> None:
    cfg = NashQConfig(eps_start=1.0, eps_end=0.1, eps_fraction=0.5)
    assert epsilon_at(0, 1000, cfg) == 1.0
    assert np.isclose(epsilon_at(250, 1000, cfg), 0.55)
    assert np.isclose(epsilon_at(500, 1000, cfg), 0.1)
    assert np.isclose(epsilon_at(900, 1000, cfg), 0.1)


def test_config_presets_toml_and_errors(tmp_path: Path) -> None:
    assert load_config("paper").n_envs == 1
    f = tmp_path / "c.toml"
    f.write_text('preset = "quick"\nepisodes = 3\nhidden = [8, 8]\n')
    cfg = load_config(f)
    assert cfg.episodes == 3 and cfg.hidden == (8, 8) and cfg.tau == PRESETS["quick"].tau
    assert NashQConfig.from_dict(json.loads(cfg.to_json())) == cfg
    f.write_text("batch = 3\n")
    with pytest.raises(ValueError, match="unknown config key"):
        load_config(f)
    with pytest.raises(ValueError, match="`beta` must be in"):
        NashQConfig(beta=1.5)
    with pytest.raises(ValueError, match="`stage_method`"):
        NashQConfig(stage_method="magic")
    with pytest.raises(ValueError, match="preset"):
        load_config("fast")


def test_cli_train_nashq(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "tiny.toml"
    cfg.write_text("episodes = 2\nn_envs = 4\nbatch_size = 8\nlearning_starts = 8\n"
                   "hidden = [8]\ndt = 0.5\n")
    out = tmp_path / "model"
    rc = main(["train-nashq", "--case", "two-region", "--config", str(cfg), "--out", str(out),
               "--json", "--no-progress", "--threads", "1"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["episodes"] == 2 and summary["game"] == "two-region"
    assert summary["config"]["threads"] == 1
    assert (out / "weights.pt").exists() and (out / "game.toml").exists()
    rc = main(["train-nashq", "--case", "two-region", "--config", "nope", "--out", str(out)])
    assert rc == 2
    assert "preset" in capsys.readouterr().err
