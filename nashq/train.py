"""Training loop of the Nash double-DQN (paper, Algorithm 1): seeded, resumable, logged.

Per episode: reset ``n_envs`` environments to states from
:func:`swarmocp.sample_states`; per step: epsilon-greedy Nash actions, store
the transitions, ``updates_per_step`` gradient steps on minibatches from the
replay buffer, soft target updates. All randomness after network
initialization comes from one numpy generator whose state is checkpointed, so
a run interrupted and resumed gives the same networks as an uninterrupted one.

Files under ``out`` (all optional): ``checkpoint.pt`` (tensors only, loaded
with ``weights_only=True``), ``log.csv`` (one row per episode), and the
final model (:func:`nashq.policy.save_model`).
"""

from __future__ import annotations

import csv
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from swarmocp import SwarmGame
from swarmocp._torch import atomic_save, safe_load, use_threads

from .agent import NashDQNAgent
from .config import NashQConfig, epsilon_at
from .env import SwarmEnv
from .policy import NashQPolicy, save_model
from .replay import ReplayBuffer

__all__ = ["LOG_COLUMNS", "TrainResult", "train"]

LOG_COLUMNS = ("episode", "env_steps", "updates", "epsilon", "loss1", "loss2", "return1",
               "return2", "stage_fallback", "wall_s")
CHECKPOINT = "checkpoint.pt"


@dataclass(kw_only=True, eq=False)
class TrainResult:
    """What :func:`train` returns.

    Attributes
    ----------
    agent : NashDQNAgent
    game : SwarmGame
    config : NashQConfig
    episodes : int
        Episodes completed (per environment copy).
    env_steps, updates : int
        Vectorized environment steps and gradient steps so far.
    wall_time : float
        Seconds spent training in this call.
    history : list of dict
        One row per episode (:data:`LOG_COLUMNS`).
    interrupted : bool
        Stopped by ``max_episodes``/``max_seconds`` or Ctrl-C before the budget.
    """

    agent: NashDQNAgent
    game: SwarmGame
    config: NashQConfig
    episodes: int
    env_steps: int
    updates: int
    wall_time: float
    history: list[dict[str, float]] = field(default_factory=list)
    interrupted: bool = False

    def policy(self, **kwargs: Any) -> Any:
        """The trained networks as a :class:`nashq.policy.NashQPolicy`."""
        return NashQPolicy.from_agent(self.agent, self.game, **kwargs)


def _save_checkpoint(path: Path, agent: NashDQNAgent, buffer: ReplayBuffer,
                     rng: np.random.Generator, counters: dict[str, int]) -> None:
    buf = {k: (torch.from_numpy(v) if isinstance(v, np.ndarray) else v)
           for k, v in buffer.state_dict().items()}
    state = {"agent": agent.state_dict(), "buffer": buf,
             "rng": json.dumps(rng.bit_generator.state), "counters": dict(counters),
             "config": agent.config.to_json()}
    atomic_save(state, path)


def _load_checkpoint(path: Path, agent: NashDQNAgent, buffer: ReplayBuffer,
                     rng: np.random.Generator) -> dict[str, int]:
    state = safe_load(path, map_location=agent.device)
    saved = NashQConfig.from_dict(json.loads(state["config"]))
    free = {"episodes": agent.config.episodes, "threads": agent.config.threads}
    if saved.replace(**free) != agent.config.replace(**free):
        raise ValueError(f"checkpoint {str(path)!r} was written with a different config; "
                         f"resume with the same config (only `episodes` and `threads` may "
                         f"change)")
    agent.load_state_dict(state["agent"])
    buffer.load_state_dict({k: (v.numpy() if isinstance(v, torch.Tensor) else v)
                            for k, v in state["buffer"].items()})
    rng.bit_generator.state = json.loads(state["rng"])
    return {k: int(v) for k, v in state["counters"].items()}


def train(game: SwarmGame, config: NashQConfig | None = None, *, out: str | Path | None = None,
          resume: bool = False, progress: bool | None = None, max_episodes: int | None = None,
          max_seconds: float | None = None) -> TrainResult:
    """Train both Q-networks on ``game``.

    Parameters
    ----------
    game : SwarmGame
    config : NashQConfig, optional
        Defaults to ``NashQConfig()``.
    out : path, optional
        Directory for the checkpoint, the CSV log and the final model.
    resume : bool
        Continue from ``out/checkpoint.pt`` if it exists (same config).
    progress : bool, optional
        tqdm bar on stderr; default: only when stderr is a terminal.
    max_episodes, max_seconds : optional
        Stop early after this many episodes in this call / this wall time
        (a checkpoint is written; ``resume=True`` continues).

    Runs with ``config.threads`` torch threads (the previous count is restored
    on return). Checkpoints and the model are written atomically.
    """
    cfg = config or NashQConfig()
    if not isinstance(cfg, NashQConfig):
        raise TypeError(f"`config` must be a NashQConfig; got {type(cfg).__name__}")
    with use_threads(cfg.threads):
        return _train(game, cfg, out=out, resume=resume, progress=progress,
                      max_episodes=max_episodes, max_seconds=max_seconds)


def _train(game: SwarmGame, cfg: NashQConfig, *, out: str | Path | None, resume: bool,
           progress: bool | None, max_episodes: int | None,
           max_seconds: float | None) -> TrainResult:
    """:func:`train` after the config check, at the chosen thread count."""
    env = SwarmEnv(game, dt=cfg.dt, n_envs=cfg.n_envs, sampler=cfg.sampler)
    agent = NashDQNAgent(env.obs_dim, env.n_actions, cfg)
    buffer = ReplayBuffer(cfg.buffer_size, env.obs_dim)
    rng = np.random.default_rng(cfg.seed)
    counters = {"episode": 0, "env_steps": 0, "updates": 0}
    outdir = Path(out) if out is not None else None
    if outdir is not None:
        outdir.mkdir(parents=True, exist_ok=True)
        if resume and (outdir / CHECKPOINT).exists():
            counters = _load_checkpoint(outdir / CHECKPOINT, agent, buffer, rng)
    total_steps = cfg.episodes * env.n_steps
    if progress is None:
        progress = sys.stderr.isatty()
    from tqdm.auto import tqdm

    bar = tqdm(total=cfg.episodes, initial=counters["episode"], disable=not progress,
               desc=f"nashq {game.name}", unit="ep", file=sys.stderr)
    log_file = None
    writer = None
    if outdir is not None:
        log_path = outdir / "log.csv"
        fresh = not (resume and log_path.exists() and counters["episode"] > 0)
        log_file = open(log_path, "w" if fresh else "a", newline="")
        writer = csv.DictWriter(log_file, fieldnames=LOG_COLUMNS)
        if fresh:
            writer.writeheader()
    history: list[dict[str, float]] = []
    start = time.perf_counter()
    done_this_call = 0
    interrupted = False
    try:
        while counters["episode"] < cfg.episodes:
            if max_episodes is not None and done_this_call >= max_episodes:
                interrupted = True
                break
            if max_seconds is not None and time.perf_counter() - start >= max_seconds:
                interrupted = True
                break
            obs = env.reset(rng=rng)
            losses: list[tuple[float, float]] = []
            fallback = 0
            done = False
            while not done:
                eps = epsilon_at(counters["env_steps"], total_steps, cfg)
                a1, a2, sol = agent.act(obs, eps, rng)
                fallback += int(np.sum(sol.status >= 3))
                next_obs, rewards, done = env.step(a1, a2)
                buffer.add(obs, a1, a2, rewards, next_obs, done)
                obs = next_obs
                counters["env_steps"] += 1
                if len(buffer) >= max(cfg.learning_starts, cfg.batch_size):
                    for _ in range(cfg.updates_per_step):
                        losses.append(agent.update(buffer.sample(rng, cfg.batch_size)))
                        agent.soft_update()
                        counters["updates"] += 1
            counters["episode"] += 1
            done_this_call += 1
            lm = np.mean(losses, axis=0) if losses else (np.nan, np.nan)
            row = {"episode": counters["episode"], "env_steps": counters["env_steps"],
                   "updates": counters["updates"], "epsilon": eps, "loss1": float(lm[0]),
                   "loss2": float(lm[1]), "return1": float(rewards[:, 0].mean()),
                   "return2": float(rewards[:, 1].mean()), "stage_fallback": fallback,
                   "wall_s": time.perf_counter() - start}
            history.append(row)
            if writer is not None and log_file is not None:
                writer.writerow(row)
                log_file.flush()
            bar.update(1)
            bar.set_postfix(eps=f"{eps:.2f}", ret=f"{row['return1']:.3f}")
            if (outdir is not None and cfg.checkpoint_every
                    and counters["episode"] % cfg.checkpoint_every == 0):
                _save_checkpoint(outdir / CHECKPOINT, agent, buffer, rng, counters)
    except KeyboardInterrupt:
        # Keep what was learned; the episode cut short is not counted, so a resumed run
        # continues training but is not bitwise equal to an uninterrupted one (a stop by
        # max_episodes / max_seconds, at an episode boundary, is).
        if outdir is not None:
            _save_checkpoint(outdir / CHECKPOINT, agent, buffer, rng, counters)
        raise
    finally:
        bar.close()
        if log_file is not None:
            log_file.close()
    if outdir is not None:
        _save_checkpoint(outdir / CHECKPOINT, agent, buffer, rng, counters)
        save_model(outdir, agent, game)
    return TrainResult(agent=agent, game=game, config=cfg, episodes=counters["episode"],
                       env_steps=counters["env_steps"], updates=counters["updates"],
                       wall_time=time.perf_counter() - start, history=history,
                       interrupted=interrupted)
