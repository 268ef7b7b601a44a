"""Training: curriculum, fresh samples, Adam, adaptive resampling, L-BFGS polish.

The loss at step ``k`` is

.. math::

    w_r \\, \\overline{|r_{HJI}|^2} + w_g \\, \\overline{|V(z, 0) - g(z)|^2}
    + w_v \\, \\overline{|V - V^{data}|^2}
    + w_\\lambda \\, \\overline{|\\nabla V - \\lambda^{data}|^2}
    + w_\\sigma \\, \\overline{|\\sigma(\\nabla V) - \\sigma(\\lambda^{data})|^2}

on ``batch_size`` fresh collocation points (uniform on each simplex, time-to-go
uniform on ``[0, tau_max(k)]``), the boundary term only for ``terminal="soft"``
and the data terms only with a :class:`Supervision` set (with
``data_equilibria = "nearest"`` each data point's three terms are those of the
best-fitted of its sample's certified equilibria). Every schedule — the
curriculum, the step size — is a pure function of the step number, so a run
resumed from a checkpoint continues exactly as it would have.
"""

from __future__ import annotations

import csv
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from swarmocp._torch import atomic_save, resolve_device, resolve_dtype, safe_load, use_threads

from .config import PINNConfig
from .coords import reduce_gradient
from .data import Supervision
from .network import ValueNetwork
from .ops import torch_algebra
from .policy import PINNModel
from .residual import hji_residual, nash_controls

__all__ = ["TrainResult", "horizon_schedule", "lr_schedule", "resolve_device",
           "sample_points", "train"]

LOG_COLUMNS = ("step", "phase", "lr", "tau_max", "loss", "residual_1", "residual_2",
               "terminal", "data_value", "data_costate", "data_switching", "data_nonselected",
               "elapsed_s")


def horizon_schedule(step: int, config: PINNConfig, horizon: float) -> float:
    """Largest sampled time-to-go at ``step``: 0 while pretraining, then linear up to ``T``."""
    k = step - config.pretrain_steps
    if k < 0:
        return 0.0
    if config.curriculum_steps == 0:
        return float(horizon)
    return float(horizon) * min(1.0, (k + 1) / config.curriculum_steps)


def lr_schedule(step: int, config: PINNConfig) -> float:
    """Exponential decay from ``lr`` (step 0) to ``lr_final`` (last step)."""
    frac = step / max(1, config.total_steps - 1)
    return config.lr * (config.lr_final / config.lr) ** min(1.0, frac)


def sample_points(game: Any, n: int, tau_max: float, generator: torch.Generator, *,
                  terminal_fraction: float = 0.0, boundary_fraction: float = 0.0,
                  boundary_sharpness: float = 3.0, device: torch.device | str = "cpu",
                  dtype: torch.dtype = torch.float32
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``n`` joint states on the simplices and time-to-go uniform on ``[0, tau_max]``.

    States are uniform on each simplex (Dirichlet(1): normalized exponentials
    ``E_j``), except a share ``boundary_fraction`` drawn from normalized
    ``E_j ** boundary_sharpness``, which crowds points towards the faces and
    vertices. Equilibrium play drives the swarms there (mass gathers in few
    regions), and in more than two regions uniform samples leave those corners
    nearly empty. Returns ``x1, x2`` ``(n, M)`` and ``tau`` ``(n, 1)``; the first
    ``round(terminal_fraction n)`` points have ``tau = 0``.
    """
    m = game.n_vertices
    e = -torch.log(torch.rand((2, n, m), generator=generator, device=device,
                              dtype=dtype).clamp_min(1e-12))
    nb = round(boundary_fraction * n)
    if nb:
        e[:, n - nb:] = e[:, n - nb:] ** boundary_sharpness
    x = e / e.sum(-1, keepdim=True)
    tau = torch.rand((n, 1), generator=generator, device=device, dtype=dtype) * tau_max
    n0 = round(terminal_fraction * n)
    if n0:
        tau[:n0] = 0.0
    return x[0], x[1], tau


@dataclass
class TrainResult:
    """The trained network and what the run did."""

    network: ValueNetwork
    config: PINNConfig
    game: Any
    steps: int
    wall_time_s: float
    history: list[dict[str, Any]] = field(default_factory=list)
    lbfgs_loss: float | None = None
    device: str = "cpu"

    def model(self) -> PINNModel:
        """The trained network as a swarmocp policy."""
        return PINNModel(self.network, self.game, self.config)


def _masked_mse(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    mask = torch.isfinite(b)
    if not bool(mask.any()):
        return a.new_zeros(())
    return ((a - torch.nan_to_num(b)) ** 2)[mask].mean()


def _loss_terms(net: ValueNetwork, game: Any, cfg: PINNConfig, x1: torch.Tensor,
                x2: torch.Tensor, tau: torch.Tensor, data: Supervision | None,
                data_idx: torch.Tensor | None) -> dict[str, torch.Tensor]:
    res = hji_residual(net, game, x1, x2, tau)
    r2 = (res.residual ** 2).mean(0)
    terms = {"residual_1": r2[0], "residual_2": r2[1]}
    loss = cfg.residual_weight * r2.sum()
    zero = r2.new_zeros(())
    terms["terminal"] = zero
    if cfg.terminal == "soft" and cfg.terminal_weight > 0:
        alg = torch_algebra(game, x1.device, x1.dtype)
        g = torch.cat(alg.payoffs(x1, x2), dim=-1)
        at0 = (tau[:, 0] == 0)
        if bool(at0.any()):
            v0 = res.eval.value[at0]
        else:  # ensure the boundary is always seen
            v0 = net(x1, x2, torch.zeros_like(tau))
            at0 = torch.ones_like(at0)
        terms["terminal"] = ((v0 - g[at0]) ** 2).mean()
        loss = loss + cfg.terminal_weight * terms["terminal"]
    terms["data_value"] = zero
    terms["data_costate"] = zero
    terms["data_switching"] = zero
    terms["data_nonselected"] = zero
    if (data is not None and data_idx is not None and cfg.data_equilibria == "nearest"
            and data.n_alternatives > 0):
        d = data.take(data_idx)
        parts = _nearest_data_loss(net, game, cfg, d)
        terms.update({k: v for k, v in parts.items() if k != "loss"})
        terms["loss"] = loss + parts["loss"]
        return terms
    if data is not None and data_idx is not None:
        d = data.take(data_idx)
        ev = net.evaluate(d.x1, d.x2, d.tau)
        terms["data_value"] = _masked_mse(ev.value, d.value)
        own = torch.stack([reduce_gradient(ev.lam1[:, 0]), reduce_gradient(ev.lam2[:, 1])], 1)
        target = torch.stack([reduce_gradient(d.lam1), reduce_gradient(d.lam2)], 1)
        terms["data_costate"] = _masked_mse(own, target)
        loss = loss + cfg.value_weight * terms["data_value"] + (
            cfg.costate_weight * terms["data_costate"])
        if cfg.switching_weight > 0:
            # what the bang-bang law reads off the gradient: sigma_e = x_s (lam_t - lam_s)
            alg = torch_algebra(game, d.x1.device, d.x1.dtype)
            s_nn = torch.cat([alg.switching(d.x1, ev.lam1[:, 0]),
                              alg.switching(d.x2, ev.lam2[:, 1])], -1)
            s_ol = torch.cat([alg.switching(d.x1, d.lam1), alg.switching(d.x2, d.lam2)], -1)
            terms["data_switching"] = _masked_mse(s_nn, s_ol)
            loss = loss + cfg.switching_weight * terms["data_switching"]
    terms["loss"] = loss
    return terms


def _row_mse(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Per-row mean squared error over the finite entries of ``b`` (rows with none: 0)."""
    a, b = a.reshape(a.shape[0], -1), b.reshape(b.shape[0], -1)
    mask = torch.isfinite(b)
    sq = torch.where(mask, (a - torch.nan_to_num(b)) ** 2, torch.zeros_like(a))
    return sq.sum(1) / mask.sum(1).clamp(min=1)


def _point_data_loss(net: ValueNetwork, game: Any, cfg: PINNConfig, x1: torch.Tensor,
                     x2: torch.Tensor, tau: torch.Tensor, value: torch.Tensor,
                     lam1: torch.Tensor, lam2: torch.Tensor) -> dict[str, torch.Tensor]:
    """The weighted data loss of every point separately (value, costate, switching)."""
    ev = net.evaluate(x1, x2, tau)
    own = torch.stack([reduce_gradient(ev.lam1[:, 0]), reduce_gradient(ev.lam2[:, 1])], 1)
    target = torch.stack([reduce_gradient(lam1), reduce_gradient(lam2)], 1)
    out = {"data_value": _row_mse(ev.value, value), "data_costate": _row_mse(own, target)}
    total = cfg.value_weight * out["data_value"] + cfg.costate_weight * out["data_costate"]
    out["data_switching"] = torch.zeros_like(total)
    if cfg.switching_weight > 0:
        alg = torch_algebra(game, x1.device, x1.dtype)
        s_nn = torch.cat([alg.switching(x1, ev.lam1[:, 0]), alg.switching(x2, ev.lam2[:, 1])], -1)
        s_ol = torch.cat([alg.switching(x1, lam1), alg.switching(x2, lam2)], -1)
        out["data_switching"] = _row_mse(s_nn, s_ol)
        total = total + cfg.switching_weight * out["data_switching"]
    out["loss"] = total
    return out


def _nearest_data_loss(net: ValueNetwork, game: Any, cfg: PINNConfig,
                       d: Supervision) -> dict[str, torch.Tensor]:
    """Multiple-hypothesis data loss: per point, the best-fitted of the sample's equilibria.

    Each point's loss is the smallest, over the selected equilibrium and the
    stored alternatives of the same sample at the same time, of the weighted
    value + costate + switching error, both players together (one equilibrium
    for both: choosing per player would license exactly the miscoordination
    this is meant to avoid). The choice carries no gradient (a hard min).
    """
    best = _point_data_loss(net, game, cfg, d.x1, d.x2, d.tau, d.value, d.lam1, d.lam2)
    chosen = torch.zeros_like(best["loss"])
    for k in range(d.n_alternatives):
        rows = torch.isfinite(d.alt_x1[:, k]).all(-1)
        if not bool(rows.any()):
            continue
        alt = _point_data_loss(net, game, cfg, d.alt_x1[rows, k], d.alt_x2[rows, k], d.tau[rows],
                               d.alt_value[rows, k], d.alt_lam1[rows, k], d.alt_lam2[rows, k])
        better = alt["loss"] < best["loss"][rows]
        idx = rows.nonzero().squeeze(1)[better]
        for key in best:
            best[key] = best[key].index_put((idx,), alt[key][better])
        chosen = chosen.index_put((idx,), torch.ones_like(idx, dtype=chosen.dtype))
    out = {k: v.mean() for k, v in best.items()}
    out["data_nonselected"] = chosen.mean()
    return out


def _hard_points(net: ValueNetwork, game: Any, cfg: PINNConfig, tau_max: float,
                 gen: torch.Generator, device: torch.device, dtype: torch.dtype
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The ``resample_keep`` points of a fresh pool with the largest ``|residual|``."""
    x1, x2, tau = sample_points(game, cfg.resample_pool, tau_max, gen,
                                boundary_fraction=cfg.boundary_fraction,
                                boundary_sharpness=cfg.boundary_sharpness, device=device,
                                dtype=dtype)
    with torch.no_grad():  # input gradients are explicit, no autograd needed
        r = hji_residual(net, game, x1, x2, tau).residual.abs().sum(-1)
    idx = torch.topk(r, cfg.resample_keep).indices
    return x1[idx], x2[idx], tau[idx]


def _rollout_points(net: ValueNetwork, game: Any, cfg: PINNConfig, tau_max: float,
                    gen: torch.Generator, device: torch.device, dtype: torch.dtype
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Points visited when the current policy plays from fresh states at ``tau = tau_max``.

    Forward Euler (``h = tau_max / rollout_steps``) is enough here: the points
    only say where equilibrium play goes; they are not a payoff estimate.
    """
    alg = torch_algebra(game, device, dtype)
    x1, x2, _ = sample_points(game, cfg.rollout_states, 0.0, gen,
                              boundary_fraction=cfg.boundary_fraction,
                              boundary_sharpness=cfg.boundary_sharpness, device=device,
                              dtype=dtype)
    h = tau_max / cfg.rollout_steps
    pts: list[tuple[torch.Tensor, ...]] = []
    with torch.no_grad():
        for k in range(cfg.rollout_steps):
            tau = torch.full_like(x1[:, :1], tau_max - k * h)
            pts.append((x1, x2, tau))
            u1, u2 = nash_controls(game, net.evaluate(x1, x2, tau), x1, x2)
            x1 = (x1 + h * alg.dynamics(x1, u1)).clamp_min(0.0)
            x2 = (x2 + h * alg.dynamics(x2, u2)).clamp_min(0.0)
            x1 = x1 / x1.sum(-1, keepdim=True)
            x2 = x2 / x2.sum(-1, keepdim=True)
    return tuple(torch.cat(c) for c in zip(*pts, strict=True))


@dataclass(eq=False)
class _Run:
    """The mutable state of one training: what a checkpoint holds, and where it goes."""

    game: Any
    cfg: PINNConfig
    net: ValueNetwork
    opt: torch.optim.Optimizer
    gen: torch.Generator
    dev: torch.device
    dtype: torch.dtype
    data: Supervision | None
    ckpt: Path | None
    start: int = 0
    elapsed: float = 0.0
    step: int = 0
    hard: tuple[torch.Tensor, ...] | None = None
    pool: tuple[torch.Tensor, ...] | None = None
    history: list[dict[str, Any]] = field(default_factory=list)

    def snapshot(self, step: int, wall: float) -> dict[str, Any]:
        return {"model": self.net.state_dict(), "optimizer": self.opt.state_dict(),
                "step": step, "rng": self.gen.get_state(), "elapsed_s": wall,
                "config_json": self.cfg.to_json(), "game_toml": self.game.to_toml(),
                "hard": list(self.hard) if self.hard is not None else None,
                "pool": list(self.pool) if self.pool is not None else None}

    def save(self, step: int, wall: float) -> None:
        """Write the checkpoint (atomically), if there is one."""
        if self.ckpt is not None:
            atomic_save(self.snapshot(step, wall), self.ckpt)


def _same_training(config_json: Any, cfg: PINNConfig) -> bool:
    """Whether a checkpoint's config JSON is ``cfg`` up to the run-only ``threads``."""
    if not isinstance(config_json, str):
        return False
    try:
        saved = json.loads(config_json)
    except json.JSONDecodeError:
        return False
    if not isinstance(saved, dict):
        return False
    saved.pop("threads", None)
    return json.dumps(saved, sort_keys=True) == cfg.training_json()


def _setup(game: Any, cfg: PINNConfig, data: Supervision | None,
           checkpoint: str | Path | None, resume: bool,
           device: str | torch.device | None) -> _Run:
    """Seed, build the network and optimizer, move the data, and resume from the checkpoint."""
    dev = resolve_device(device if device is not None else cfg.device)
    dtype = resolve_dtype(cfg.dtype)
    torch.manual_seed(cfg.seed)
    gen = torch.Generator(device=dev).manual_seed(cfg.seed)
    net = ValueNetwork(game, width=cfg.width, depth=cfg.depth, terminal=cfg.terminal,
                       share_players=cfg.share_players).to(device=dev, dtype=dtype)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    if data is not None:
        data = data.to(dev, dtype)
        if len(data) == 0:
            data = None
    ckpt = Path(checkpoint) if checkpoint is not None else None
    run = _Run(game=game, cfg=cfg, net=net, opt=opt, gen=gen, dev=dev, dtype=dtype, data=data,
               ckpt=ckpt)
    if resume:
        if ckpt is None or not ckpt.exists():
            raise ValueError(f"`resume` needs an existing checkpoint; got {checkpoint!r}")
        state = safe_load(ckpt, map_location=dev)
        if (not isinstance(state, dict) or not _same_training(state.get("config_json"), cfg)
                or state.get("game_toml") != game.to_toml()):
            raise ValueError(f"checkpoint {str(ckpt)!r} belongs to another game or config")
        net.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        gen.set_state(state["rng"].cpu())
        run.start, run.elapsed = int(state["step"]), float(state["elapsed_s"])
        if state.get("hard") is not None:
            run.hard = tuple(state["hard"])
        if state.get("pool") is not None:
            run.pool = tuple(state["pool"])
    run.step = run.start
    return run


def _batch(run: _Run, step: int, tau_max: float, pre: bool
           ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """Step ``step``'s collocation points (fresh, hard and on-policy) and data indices."""
    game, cfg, gen, dev, dtype = run.game, run.cfg, run.gen, run.dev, run.dtype
    if (cfg.resample_every and not pre and tau_max > 0
            and (step - cfg.pretrain_steps) % cfg.resample_every == 0):
        run.hard = _hard_points(run.net, game, cfg, tau_max, gen, dev, dtype)
    if (cfg.rollout_every and not pre and tau_max > 0
            and (step - cfg.pretrain_steps) % cfg.rollout_every == 0):
        run.pool = _rollout_points(run.net, game, cfg, tau_max, gen, dev, dtype)
    extra = []
    if run.hard is not None and not pre and cfg.resample_every:
        extra.append((run.hard, round(cfg.resample_fraction * cfg.batch_size)))
    if run.pool is not None and not pre and cfg.rollout_every:
        extra.append((run.pool, round(cfg.rollout_fraction * cfg.batch_size)))
    x1, x2, tau = sample_points(game, cfg.batch_size - sum(k for _, k in extra), tau_max, gen,
                                terminal_fraction=cfg.terminal_fraction,
                                boundary_fraction=cfg.boundary_fraction,
                                boundary_sharpness=cfg.boundary_sharpness, device=dev,
                                dtype=dtype)
    for src, k in extra:
        pick = torch.randint(0, src[0].shape[0], (k,), generator=gen, device=dev)
        x1 = torch.cat([x1, src[0][pick]])
        x2 = torch.cat([x2, src[1][pick]])
        tau = torch.cat([tau, src[2][pick]])
    idx = None
    if run.data is not None:
        idx = torch.randint(0, len(run.data), (min(cfg.data_batch, len(run.data)),),
                            generator=gen, device=dev)
    return x1, x2, tau, idx


class _Log:
    """The optional CSV log: rows of :data:`LOG_COLUMNS`, flushed as they come.

    A log is an append-only record that must survive a crash up to its last
    row, so it is written in place rather than through :mod:`swarmocp._io`.
    """

    def __init__(self, path: str | Path | None, resume: bool) -> None:
        self.file = None
        self.writer: csv.DictWriter | None = None
        if path is not None:
            path = Path(path)
            new = not (resume and path.exists())
            self.file = path.open("w" if new else "a", newline="", encoding="utf-8")
            self.writer = csv.DictWriter(self.file, fieldnames=LOG_COLUMNS)
            if new:
                self.writer.writeheader()

    def write(self, row: dict[str, Any], *, flush: bool = True) -> None:
        if self.writer is not None and self.file is not None:
            self.writer.writerow(row)
            if flush:
                self.file.flush()

    def close(self) -> None:
        if self.file is not None:
            self.file.close()
            self.file = None


def _adam_loop(run: _Run, stop: int, log: _Log, progress: bool, t0: float) -> None:
    """Adam steps ``run.start`` .. ``stop - 1`` with logging and periodic checkpoints.

    On Ctrl-C the checkpoint is written at the step reached and the interrupt
    propagates.
    """
    from tqdm.auto import tqdm

    cfg, opt = run.cfg, run.opt
    T = run.game.horizon
    bar = tqdm(total=cfg.total_steps, initial=run.start, disable=not progress, desc="pinn",
               file=sys.stderr, dynamic_ncols=True)
    try:
        for step in range(run.start, stop):
            run.step = step
            tau_max = horizon_schedule(step, cfg, T)
            lr = lr_schedule(step, cfg)
            for group in opt.param_groups:
                group["lr"] = lr
            pre = step < cfg.pretrain_steps
            x1, x2, tau, idx = _batch(run, step, tau_max, pre)
            terms = _loss_terms(run.net, run.game, cfg, x1, x2, tau, run.data, idx)
            opt.zero_grad(set_to_none=True)
            terms["loss"].backward()
            opt.step()
            done = step + 1
            if done % cfg.log_every == 0 or done == cfg.total_steps:
                row = {"step": done, "phase": "pretrain" if pre else "adam", "lr": lr,
                       "tau_max": tau_max, "elapsed_s": time.perf_counter() - t0,
                       **{k: float(v.detach()) for k, v in terms.items()}}
                run.history.append(row)
                log.write(row)
                bar.set_postfix(loss=f"{row['loss']:.2e}", tau=f"{tau_max:.2f}")
            bar.update(1)
            if run.ckpt is not None and done % cfg.checkpoint_every == 0:
                run.save(done, time.perf_counter() - t0)
        run.step = stop
    except KeyboardInterrupt:
        run.save(run.step, time.perf_counter() - t0)
        raise
    finally:
        bar.close()


def train(game: Any, config: PINNConfig, *, data: Supervision | None = None,
          checkpoint: str | Path | None = None, resume: bool = False,
          log_csv: str | Path | None = None, progress: bool | None = None,
          device: str | torch.device | None = None,
          stop_at_step: int | None = None) -> TrainResult:
    """Train a :class:`~pinn.network.ValueNetwork` for ``game``.

    Composes :func:`_setup` (seeding, network, optimizer, resume), the Adam
    loop (:func:`_adam_loop`) and the optional L-BFGS polish
    (:func:`_polish`), with ``config.threads`` torch threads (the previous
    count is restored on return).

    Parameters
    ----------
    game : SwarmGame
    config : PINNConfig
    data : Supervision, optional
        Enables the supervised/hybrid loss terms.
    checkpoint : path, optional
        Written (atomically) every ``config.checkpoint_every`` steps, at the end
        and on interruption (Ctrl-C); with ``resume=True`` training continues
        from it.
    log_csv : path, optional
        Every ``config.log_every`` steps one row of :data:`LOG_COLUMNS`.
    progress : bool, optional
        tqdm bar on stderr; default: only when stderr is a terminal.
    device : str, optional
        Overrides ``config.device``.
    stop_at_step : int, optional
        Stop after this many steps as if interrupted (checkpoint written, no
        L-BFGS); a later ``resume=True`` run continues to the end.
    """
    cfg = config
    with use_threads(cfg.threads):
        run = _setup(game, cfg, data, checkpoint, resume, device)
        log = _Log(log_csv, resume)
        try:
            if progress is None:
                progress = sys.stderr.isatty()
            t0 = time.perf_counter() - run.elapsed
            stop = cfg.total_steps if stop_at_step is None else min(cfg.total_steps,
                                                                    int(stop_at_step))
            _adam_loop(run, stop, log, progress, t0)
            lbfgs_loss = None
            if stop == cfg.total_steps and cfg.lbfgs_steps > 0:
                lbfgs_loss = _polish(run, log, t0)
            wall = time.perf_counter() - t0
            run.save(stop, wall)
        finally:
            log.close()
    return TrainResult(network=run.net, config=cfg, game=game, steps=stop, wall_time_s=wall,
                       history=run.history, lbfgs_loss=lbfgs_loss, device=str(run.dev))


def _polish(run: _Run, log: _Log, t0: float) -> float:
    """The L-BFGS polish after the last Adam step, logged as one ``"lbfgs"`` row."""
    cfg = run.cfg
    loss = _lbfgs_polish(run.net, run.game, cfg, run.gen, run.dev, run.dtype, run.data)
    row = {"step": cfg.total_steps, "phase": "lbfgs", "lr": 1.0, "tau_max": run.game.horizon,
           "elapsed_s": time.perf_counter() - t0, "loss": loss}
    run.history.append(row)
    log.write(row, flush=False)
    return loss


def _lbfgs_polish(net: ValueNetwork, game: Any, cfg: PINNConfig, gen: torch.Generator,
                  dev: torch.device, dtype: torch.dtype, data: Supervision | None) -> float:
    """L-BFGS with strong-Wolfe line search on one fixed full-horizon batch."""
    x1, x2, tau = sample_points(game, cfg.lbfgs_batch, game.horizon, gen,
                                terminal_fraction=cfg.terminal_fraction,
                                boundary_fraction=cfg.boundary_fraction,
                                boundary_sharpness=cfg.boundary_sharpness, device=dev,
                                dtype=dtype)
    idx = None
    if data is not None:
        idx = torch.randint(0, len(data), (min(cfg.lbfgs_batch, len(data)),), generator=gen,
                            device=dev)
    opt = torch.optim.LBFGS(net.parameters(), lr=1.0, max_iter=cfg.lbfgs_steps,
                            history_size=50, line_search_fn="strong_wolfe",
                            tolerance_grad=1e-12, tolerance_change=1e-14)
    state = {"loss": math.nan}

    def closure() -> torch.Tensor:
        opt.zero_grad(set_to_none=True)
        loss = _loss_terms(net, game, cfg, x1, x2, tau, data, idx)["loss"]
        loss.backward()
        state["loss"] = float(loss.detach())
        return loss

    opt.step(closure)
    return state["loss"]
