"""Best-of-seeds selection on validation states (pinn.train_best_of, train-pinn --seeds)."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import swarmocp as so  # noqa: E402
from pinn import PINNConfig, train_best_of  # noqa: E402
from pinn.select import validation_score, validation_states  # noqa: E402
from swarmocp.cli import main  # noqa: E402
from swarmocp.dataset import generate_dataset, load_dataset  # noqa: E402

TINY = dict(width=8, depth=1, batch_size=32, steps=40, device="cpu", log_every=10,
            checkpoint_every=20)


@pytest.fixture(scope="module")
def validation(tmp_path_factory):
    out = tmp_path_factory.mktemp("val") / "two.h5"
    generate_dataset(so.get_case("two-region"), out, n=12, seed=4, workers=1, progress=False)
    return out


def test_the_seed_with_the_best_validation_closed_loop_is_kept(validation, tmp_path) -> None:
    game = so.get_case("two-region")
    sel = train_best_of(game, PINNConfig(**TINY), [0, 1, 2], validation=validation,
                        checkpoint=tmp_path / "sel", progress=False)
    assert [s.seed for s in sel.scores] == [0, 1, 2]
    x1, x2, V = validation_states(validation, game)
    for s in sel.scores:  # each score is the closed loop of that seed's saved model
        from pinn import load_model

        mean, se = validation_score(load_model(tmp_path / f"sel.seed{s.seed}.pt"), game, x1, x2,
                                    V)
        np.testing.assert_allclose(mean, s.mean_gap, atol=1e-12)
        assert s.score == pytest.approx(float(np.max(np.abs(mean))))
        assert np.all(se > 0) and s.train_time_s > 0
    assert sel.seed == min(sel.scores, key=lambda s: s.score).seed
    assert sel.result is not None and sel.result.config.seed == sel.seed
    # resuming a finished selection loads every seed's model and chooses the same
    again = train_best_of(game, PINNConfig(**TINY), [0, 1, 2], validation=validation,
                          checkpoint=tmp_path / "sel", resume=True, progress=False)
    assert again.seed == sel.seed and again.result is None
    assert [s.score for s in again.scores] == [s.score for s in sel.scores]


def test_bad_selection_inputs_are_refused(validation, tmp_path) -> None:
    game = so.get_case("two-region")
    cfg = PINNConfig(**TINY)
    for seeds in ([], [1, 1], [-1], [0.5]):
        with pytest.raises(ValueError, match="seeds"):
            train_best_of(game, cfg, seeds, validation=validation, progress=False)
    with pytest.raises(ValueError, match="not the training game"):
        train_best_of(so.get_case("four-region"), cfg, [0], validation=validation,
                      progress=False)
    with pytest.raises(ValueError, match="validation states"):
        validation_states(load_dataset(validation), game, 0)


def test_cli_seeds_and_validation(validation, tmp_path, capsys) -> None:
    cfg = tmp_path / "tiny.toml"
    cfg.write_text("steps = 30\nwidth = 8\ndepth = 1\nbatch_size = 32\ndevice = 'cpu'\n")
    out = tmp_path / "m.pt"
    base = ["train-pinn", "--case", "two-region", "--config", str(cfg), "--out", str(out),
            "--no-progress"]
    assert main([*base, "--seeds", "3,4", "--validation", str(validation), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["seed"] in (3, 4) and [x["seed"] for x in s["selection"]["scores"]] == [3, 4]
    assert out.exists()
    assert main([*base, "--seeds", "3,4"]) == 2  # no validation set
    assert "needs --validation" in capsys.readouterr().err
    assert main([*base, "--seeds", "3,4", "--seed", "1", "--validation", str(validation)]) == 2
    assert main([*base, "--seeds", "a,b", "--validation", str(validation)]) == 2
    assert main([*base, "--validation", str(validation)]) == 2  # without --seeds


def test_an_interrupt_stops_parallel_seed_trainings_instead_of_waiting(validation, tmp_path):
    """An interrupt of `train_best_of(..., workers=2)` (SIGTERM lands in the main process only)
    terminates the training workers: it re-raises within seconds, not when the trainings end."""
    import signal
    import time

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    game = so.get_case("two-region")
    cfg = PINNConfig(**{**TINY, "steps": 60_000, "log_every": 1000, "checkpoint_every": 1000})
    old = signal.signal(signal.SIGALRM, interrupt)
    t0 = time.time()
    signal.setitimer(signal.ITIMER_REAL, 12.0)  # the spawned workers are training by then
    try:
        with pytest.raises(KeyboardInterrupt):
            train_best_of(game, cfg, [0, 1], validation=validation, checkpoint=tmp_path / "s",
                          workers=2, progress=False)
        waited = time.time() - t0
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert waited < 12.0 + 8.0, f"waited {waited:.0f} s for the trainings to end"
    assert not (tmp_path / "s.seed0.pt").exists()  # no finished model is claimed
