"""``swarmocp reproduce``: the paper's case studies end to end, with what it could not measure.

For each case: a certified ground-truth dataset, a PINN, the Nash-DQN (two- and
four-region), and a validation report; plus the alpha = 20 variant (temperature
study) and four-region at alpha = 0.5 (the temperature the paper's four-region
row most likely used). An index page links the reports and sets each number
beside the paper's. Every artifact is reused by a rerun when its inputs are
unchanged (datasets resume; models and reports are skipped when their
``*.inputs.json`` matches).

Three budgets: ``quick`` (the default; reduced sizes and the quick PINN preset,
about 8 minutes on a quiet 2-core CPU before the exploitability studies were
added; each report states its sizes), ``recipe`` (every reported PINN trained by
the default recipe, :func:`pinn.train_recipe`, whose cached certified pool per
game holds its training, validation and held-out states, the report reading the
first states of the held-out block; the index shows the held-out accuracy and a
per-stage time table; hours on 2 cores, not timed end to end yet) and ``paper``
(the paper's sizes: 1000 / 150 / 150 states, the paper's training schedules,
labelled as such).
"""

from __future__ import annotations

import dataclasses
import html
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ._io import atomic_write_text
from ._workers import available_cores
from .cases import get_case
from .dataset import generate_dataset, load_dataset
from .game import SwarmGame

__all__ = ["BUDGETS", "CaseBudget", "reproduce"]


@dataclass(frozen=True, kw_only=True)
class CaseBudget:
    """What one case study of ``reproduce`` runs, and with which budget."""

    key: str  # directory name
    case: str
    alpha: float = 1.0
    n_states: int = 100
    pinn_preset: str = "quick"
    pinn_overrides: dict[str, Any] = field(default_factory=dict)
    pinn_supervised: bool = False
    # "default": the PINN recipe (pinn.default_recipe: its own cached certified pool, whose
    # held-out block also serves the report; hybrid loss; best of two seeds); None: the preset
    pinn_recipe: str | None = None
    recipe_overrides: dict[str, Any] = field(default_factory=dict)
    nashq: bool = False
    nashq_preset: str = "quick"
    nashq_overrides: dict[str, Any] = field(default_factory=dict)
    n_gap: int | None = None
    n_guided: int = 10
    n_figure_states: int = 4  # states drawn in the density and final-distribution figures
    n_exploitability: int = 0  # exploitability on the first N certified states (issue 19)
    temperature_from: str | None = None  # key of a hot variant whose PINN joins Fig. 7
    temperature_alpha: float | None = 20.0  # hot open-loop solves in Fig. 7 (None: skip)
    report: bool = True
    dt: float = 0.005  # the report's simulator step (validate's default)

    def describe(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _quick() -> list[CaseBudget]:
    # Reduced budgets with the quick preset (the presets' full runs are in docs/pinn.md and
    # docs/nashq.md): measured at about 8 minutes on a quiet 2-core CPU before exploitability
    # was added; the exploitability studies (a few states per case) add to that.
    return [
        CaseBudget(key="two-region", case="two-region", n_states=1000,
                   pinn_overrides={"steps": 30_000}, nashq=True, n_gap=100, n_guided=20,
                   n_exploitability=5),
        CaseBudget(key="four-region-alpha20", case="four-region", alpha=20.0, n_states=20,
                   pinn_overrides={"steps": 6000}, report=False),
        CaseBudget(key="four-region", case="four-region", n_states=150,
                   pinn_overrides={"steps": 20_000}, nashq=True,
                   nashq_overrides={"episodes": 200}, n_gap=50, n_guided=20,
                   n_exploitability=3, temperature_from="four-region-alpha20"),
        CaseBudget(key="four-region-alpha0.5", case="four-region", alpha=0.5, n_states=150,
                   pinn_overrides={"steps": 10_000}, n_gap=20, n_guided=0),
        CaseBudget(key="ten-region", case="ten-region", n_states=150, temperature_alpha=None,
                   pinn_overrides={"steps": 3000}, n_gap=20, n_guided=10,
                   n_exploitability=2),
    ]


def _recipe() -> list[CaseBudget]:
    # The reported PINNs by the default recipe (docs/pinn.md, "The default recipe"). Not
    # timed end to end on a quiet host yet: its ground-truth pools (up to 9500 states per
    # game) and two-seed trainings make it hours on 2 cores, so it is not the default.
    return [
        CaseBudget(key="two-region", case="two-region", n_states=1000, pinn_recipe="default",
                   nashq=True, n_gap=100, n_guided=20, n_exploitability=10),
        CaseBudget(key="four-region-alpha20", case="four-region", alpha=20.0, n_states=20,
                   pinn_overrides={"steps": 6000}, report=False),
        CaseBudget(key="four-region", case="four-region", n_states=150, pinn_recipe="default",
                   nashq=True,
                   nashq_overrides={"episodes": 200}, n_gap=50, n_guided=20,
                   n_exploitability=5, temperature_from="four-region-alpha20"),
        CaseBudget(key="four-region-alpha0.5", case="four-region", alpha=0.5, n_states=150,
                   pinn_recipe="default", n_gap=20, n_guided=0),
        CaseBudget(key="ten-region", case="ten-region", n_states=150, temperature_alpha=None,
                   pinn_recipe="default", n_gap=20, n_guided=10,
                   n_exploitability=3),
    ]


def _paper() -> list[CaseBudget]:
    return [
        CaseBudget(key="two-region", case="two-region", n_states=1000, pinn_preset="paper",
                   nashq=True, nashq_preset="paper", n_gap=None, n_guided=100),
        CaseBudget(key="four-region-alpha20", case="four-region", alpha=20.0, n_states=150,
                   pinn_preset="paper", report=False),
        CaseBudget(key="four-region", case="four-region", n_states=150, pinn_preset="paper",
                   nashq=True, nashq_preset="paper", n_guided=100,
                   temperature_from="four-region-alpha20"),
        CaseBudget(key="four-region-alpha0.5", case="four-region", alpha=0.5, n_states=150,
                   pinn_preset="paper", n_guided=20),
        CaseBudget(key="ten-region", case="ten-region", n_states=150, pinn_preset="paper",
                   temperature_alpha=None,
                   n_guided=20),
    ]


def _smoke() -> list[CaseBudget]:
    """Tiny budgets for the test suite: exercises every step; the numbers mean nothing.

    The reports simulate with a 4x coarser step (0.02; the exploitability search's
    step, 0.025 by default, may not be finer): their feedback rollouts, one policy
    call per step, were most of the smoke run's time (250 of 811 s of the suite).
    They draw one state per figure: the density figures (one panel per state and
    region, laid out by matplotlib's ``tight_layout``) were then about 40 % of it.
    """
    tiny = {"steps": 30, "lbfgs_steps": 0}
    q = {"episodes": 2}

    def rec(n: int, steps: int = 30) -> dict[str, Any]:  # the recipe on an (n + 2)-state pool
        # one seed: no choice, no worker processes (tests/test_recipe.py runs the choice)
        return {"recipe_overrides": {"n_train": 2, "n_validation": 0, "n_test": n,
                                     "seeds": (0,),
                                     "config": {"steps": steps, "lbfgs_steps": 0}},
                "pinn_recipe": "default", "n_states": n}

    cases = [
        CaseBudget(key="two-region", case="two-region", **rec(4),
                   nashq=True, nashq_overrides=q, n_gap=2, n_guided=1, n_exploitability=1),
        CaseBudget(key="four-region-alpha20", case="four-region", alpha=20.0, n_states=2,
                   pinn_overrides=tiny, report=False),
        CaseBudget(key="four-region", case="four-region", **rec(3),
                   nashq=True, nashq_overrides=q, n_gap=1, n_guided=1,
                   temperature_from="four-region-alpha20"),
        CaseBudget(key="four-region-alpha0.5", case="four-region", alpha=0.5, **rec(2),
                   n_gap=1, n_guided=0),
        CaseBudget(key="ten-region", case="ten-region", temperature_alpha=None,
                   **rec(2, steps=10), n_gap=1, n_guided=0),
    ]
    return [dataclasses.replace(c, dt=0.02, n_figure_states=1) for c in cases]


BUDGETS = {"quick": _quick, "recipe": _recipe, "paper": _paper, "smoke": _smoke}


def _log(msg: str) -> None:
    print(f"[reproduce {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def _inputs_match(path: Path, inputs: dict[str, Any]) -> bool:
    side = path.with_name(path.name + ".inputs.json")
    try:
        return path.exists() and json.loads(side.read_text()) == json.loads(
            json.dumps(inputs, default=str))
    except (OSError, ValueError):
        return False


def _write_inputs(path: Path, inputs: dict[str, Any]) -> None:
    atomic_write_text(path.with_name(path.name + ".inputs.json"),
                      json.dumps(inputs, indent=2, default=str) + "\n")


def _fresh_checkpoint(ckpt: Path, inputs: dict[str, Any]) -> bool:
    """Whether ``ckpt`` may be resumed: it was started with the same inputs (else removed)."""
    pending = ckpt.with_name(ckpt.name + ".pending.json")
    same = pending.exists() and json.loads(pending.read_text()) == json.loads(
        json.dumps(inputs, default=str))
    if not same:
        if ckpt.is_dir():
            import shutil

            shutil.rmtree(ckpt)
        elif ckpt.exists():
            ckpt.unlink()
        atomic_write_text(pending, json.dumps(inputs, indent=2, default=str) + "\n")
    return same and ckpt.exists()


def _pinn(game: SwarmGame, b: CaseBudget, d: Path, data: Path | None, progress: bool) -> Any:
    from pinn import load_model, preset, supervision_from_dataset, train

    cfg = preset(b.pinn_preset, game).replace(**b.pinn_overrides)
    path = d / "pinn.pt"
    inputs = {"game": game.to_toml(), "config": cfg.to_dict(), "supervised": b.pinn_supervised}
    if _inputs_match(path, inputs):
        _log(f"{b.key}: reusing {path}")
        return load_model(path), {"reused": True}
    _log(f"{b.key}: training the PINN ({b.pinn_preset} preset, {cfg.total_steps} steps)")
    sup = supervision_from_dataset(data, game) if (b.pinn_supervised and data) else None
    ckpt = d / "pinn.ckpt"
    res = train(game, cfg, data=sup, checkpoint=ckpt, resume=_fresh_checkpoint(ckpt, inputs),
                log_csv=d / "pinn_log.csv", progress=progress)
    model = res.model()
    model.save(path)
    _write_inputs(path, inputs)
    return model, {"reused": False, "steps": res.steps, "wall_s": res.wall_time_s}


def _pinn_recipe(game: SwarmGame, b: CaseBudget, d: Path, cache: Path, workers: int | None,
                 progress: bool) -> Any:
    """The PINN by the default recipe; returns (model, info, pool path, held-out states)."""
    from pinn import default_recipe, load_model, train_recipe

    recipe = default_recipe(game)
    if b.recipe_overrides:
        recipe = recipe.replace(**b.recipe_overrides)
    path, side = d / "pinn.pt", d / "pinn_recipe.json"
    inputs = {"game": game.to_toml(), "recipe": recipe.to_dict()}
    if _inputs_match(path, inputs) and side.exists():
        _log(f"{b.key}: reusing {path}")
        info = {**json.loads(side.read_text()), "reused": True}
        return load_model(path), info, Path(info["pool"]["path"])
    _log(f"{b.key}: training the PINN ({recipe.describe()})")
    res = train_recipe(game, recipe, cache_dir=cache, workers=workers,
                       checkpoint=d / "pinn.ckpt", resume=_fresh_checkpoint(d / "pinn.ckpt",
                                                                            inputs),
                       progress=progress, log=lambda m: _log(f"{b.key}: {m}"))
    _log(f"{b.key}: PINN {res.accuracy_line()}")
    res.model.save(path)
    info = {"reused": False, **res.to_dict(), "recipe_name": recipe.name}
    atomic_write_text(side, json.dumps(info, indent=2, default=str) + "\n")
    _write_inputs(path, inputs)
    return res.model, info, Path(res.pool["path"])


def _nashq(game: SwarmGame, b: CaseBudget, d: Path, progress: bool) -> Any:
    import nashq

    cfg = nashq.load_config(b.nashq_preset).replace(**b.nashq_overrides)
    path = d / "nashq"
    inputs = {"game": game.to_toml(), "config": cfg.to_dict()}
    if _inputs_match(path, inputs):
        _log(f"{b.key}: reusing {path}")
        return nashq.load_policy(path), {"reused": True}
    _log(f"{b.key}: training the Nash-DQN ({b.nashq_preset} preset, {cfg.episodes} episodes)")
    res = nashq.train(game, cfg, out=path, resume=_fresh_checkpoint(path, inputs),
                      progress=progress)
    _write_inputs(path, inputs)
    return nashq.load_policy(path), {"reused": False, "episodes": res.episodes,
                                     "wall_s": res.wall_time}


def reproduce(out_dir: str | Path, *, mode: str = "quick", workers: int | None = None,
              progress: bool | None = None, only: list[str] | None = None,
              cache_dir: str | Path | None = None) -> dict[str, Any]:
    """Run the whole study into ``out_dir``; write ``index.html``, ``index.md``, ``index.json``.

    Parameters
    ----------
    mode : {"quick", "recipe", "paper", "smoke"}
        ``smoke``: tiny budgets that exercise every step (for tests).
    workers : int, optional
        Dataset worker processes (default: all cores).
    only : list of str, optional
        Run only these case keys (and the variants they need).
    cache_dir : path, optional
        Ground-truth cache of the PINN recipe (default ``out_dir/cache``): one
        pool per game for the PINN's training, validation and held-out states
        and for the report (its first states are the held-out block).
    """
    if mode not in BUDGETS:
        raise ValueError(f"`mode` must be one of {sorted(BUDGETS)}; got {mode!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    prog = sys.stderr.isatty() if progress is None else progress
    budgets = BUDGETS[mode]()
    if only:
        need = set(only) | {b.temperature_from for b in budgets if b.key in only and
                            b.temperature_from}
        budgets = [b for b in budgets if b.key in need]
    t0 = time.perf_counter()
    models: dict[str, Any] = {}
    index: dict[str, Any] = {"version": 1, "mode": mode, "cases": {}}  # docs/outputs.md
    for b in budgets:
        tc = time.perf_counter()
        d = out / b.key
        d.mkdir(exist_ok=True)
        game = get_case(b.case, alpha=b.alpha)
        stages: dict[str, float] = {}
        n_report = b.n_states
        if b.pinn_recipe is not None:
            ts = time.perf_counter()
            pinn_model, pinn_info, data = _pinn_recipe(
                game, b, d, Path(cache_dir) if cache_dir is not None else out / "cache",
                workers, prog)
            for k, v in pinn_info.get("stages", {}).items():
                stages[f"PINN recipe: {k}"] = v["wall_s"]
            stages["PINN recipe (total)"] = time.perf_counter() - ts
            n_report = min(b.n_states, int(pinn_info["n_heldout"]))  # held-out block only
            gt = {"wall_s": pinn_info.get("stages", {}).get("ground truth", {}).get("wall_s")}
        else:
            data = d / "ground_truth.h5"
            _log(f"{b.key}: ground truth, {b.n_states} states")
            ts = time.perf_counter()
            gt = generate_dataset(game, data, n=b.n_states, seed=0, workers=workers,
                                  progress=prog)
            stages["ground truth"] = time.perf_counter() - ts
            ts = time.perf_counter()
            pinn_model, pinn_info = _pinn(game, b, d, data, prog)
            stages["PINN (preset)"] = time.perf_counter() - ts
        methods = {"PINN": pinn_model}
        info: dict[str, Any] = {"budget": b.describe(), "pinn": pinn_info,
                                "ground_truth_wall_s": gt["wall_s"], "stages": stages}
        if b.nashq:
            ts = time.perf_counter()
            try:
                q_model, q_info = _nashq(game, b, d, prog)
                methods["Nash-DQN"] = q_model
                info["nashq"] = q_info
            except ImportError as exc:  # the baseline is optional
                info["nashq"] = {"skipped": f"nashq unavailable: {exc}"}
            stages["Nash-DQN"] = time.perf_counter() - ts
        models[b.key] = (game, pinn_model)
        if b.report:
            temp = {}
            if b.temperature_from and b.temperature_from in models:
                g2, m2 = models[b.temperature_from]
                temp[f"PINN, alpha={g2.alpha:g}"] = (g2, m2)
            report_dir = d / "report"
            inputs = {"dataset": load_dataset(data).meta.get("game_toml"),
                      "n": n_report, "budget": b.describe(),
                      "models": {k: str((d / f).stat().st_mtime_ns) for k, f in
                                 (("PINN", "pinn.pt"), ("Nash-DQN", "nashq/weights.pt"))
                                 if (d / f).exists()}}
            metrics_path = report_dir / "metrics.json"
            if _inputs_match(metrics_path, inputs):
                _log(f"{b.key}: reusing the report")
                metrics = json.loads(metrics_path.read_text())
            else:
                from .report import validate

                _log(f"{b.key}: validation report")
                ts = time.perf_counter()
                metrics = validate(data, methods, report_dir, dt=b.dt, n_states=n_report,
                                   n_gap=b.n_gap,
                                   n_guided=b.n_guided, n_exploitability=b.n_exploitability,
                                   n_figure_states=b.n_figure_states,
                                   temperature_methods=temp,
                                   temperature_alpha=b.temperature_alpha,
                                   budgets={"mode": mode, **{k: v for k, v in b.describe()
                                                           .items() if k != "key"}},
                                   progress=prog, workers=workers or available_cores())
                _write_inputs(metrics_path, inputs)
                stages["report"] = time.perf_counter() - ts
            info["metrics"] = {k: metrics[k] for k in ("case", "ground_truth", "methods",
                                                       "guided_bvp", "game")}
            info["report"] = f"{b.key}/report/report.html"
            info["n_report"] = n_report
        info["wall_s"] = time.perf_counter() - tc
        index["cases"][b.key] = info
        _log(f"{b.key}: done in {info['wall_s']:.0f} s")
    index["wall_s"] = time.perf_counter() - t0
    atomic_write_text(out / "index.json", json.dumps(index, indent=2, default=str) + "\n")
    _render_index(index, out)
    _log(f"finished in {index['wall_s']:.0f} s: {out / 'index.html'}")
    return index


def _render_index(index: dict[str, Any], out: Path) -> None:
    """Index page: links and a table of our numbers beside the paper's (labelled)."""
    from .report import PAPER_REFERENCE
    from .report.render import _fmt

    head = ["case", "alpha", "quantity", "this run", "paper"]
    rows: list[list[str]] = []
    for key, info in index["cases"].items():
        m = info.get("metrics")
        if not m:
            continue
        case, alpha = m["case"], m["game"]["alpha"]
        ref = PAPER_REFERENCE.get(case, {})
        gt = m["ground_truth"]
        rows.append([key, _fmt(alpha, 2), "mean V1 / V2 (ground truth)",
                     _fmt(gt["mean_payoffs"]), _fmt(ref.get("mean_payoffs"), 3)])
        rows.append([key, _fmt(alpha, 2), "certified / states (paper: BVP converged)",
                     f"{gt['certified']} / {gt['n']}", str(ref.get("bvp_converged", "n/a"))])
        pi = info.get("pinn", {})
        if "heldout_mean_gap" in pi:
            rows.append([key, _fmt(alpha, 2),
                         f"PINN (recipe {pi.get('recipe_name', 'default')}): held-out mean V̂ − V "
                         f"(P1 / P2) on {pi['n_heldout']} certified states",
                         _fmt(pi["heldout_mean_gap"]), _fmt(ref.get("PINN"), 4)])
        label = {"PINN": ("PINN (recipe)" if "heldout_mean_gap" in pi else
                          f"PINN ({info['budget']['pinn_preset']} schedule)")}
        for meth, r in m["methods"].items():
            rows.append([key, _fmt(alpha, 2), f"{label.get(meth, meth)}: mean V̂ − V (P1 / P2)"
                         f" on the report's {info.get('n_report', '')} states",
                         _fmt(r["payoff_gap"]), _fmt(ref.get(meth), 4)])
            if r.get("exploitability_n"):
                rows.append([key, _fmt(alpha, 2),
                             f"{meth}: exploitability mean P1 / P2 (n={r['exploitability_n']})",
                             _fmt(r["exploitability_mean"]), "not measured"])
            rows.append([key, _fmt(alpha, 2), f"{meth}: Nash gap mean / max",
                         f"{_fmt(r['nash_gap_mean'])} / {_fmt(r['nash_gap_max'])}",
                         "not measured"])
        gb = m.get("guided_bvp", {})
        if gb.get("n"):
            rows.append([key, _fmt(alpha, 2), "guided BVP: same equilibrium / trajectories",
                         f"{gb['same_equilibrium']} / {gb['n']}", "97 / 100"])
    md = [f"# swarmocp reproduce ({index['mode']} budgets)", "",
          f"Total wall time {index['wall_s']:.0f} s. The paper column holds the paper's "
          "published numbers (docs/model.md, 'Reference numbers'); the four-region row of "
          "the paper most likely used "
          "alpha = 0.5, so four-region is shown at both temperatures.", "",
          "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    stage_rows = [(key, name, sec) for key, info in index["cases"].items()
                  for name, sec in info.get("stages", {}).items() if sec is not None]
    if stage_rows:
        md += ["", "Where the time went (wall seconds per stage; a reused artifact costs ~0):",
               "", "| case | stage | wall s |", "|---|---|---|"]
        md += [f"| {k} | {n} | {sec:.1f} |" for k, n, sec in stage_rows]
    md += ["", "Reports:", ""]
    for key, info in index["cases"].items():
        if "report" in info:
            md.append(f"- [{key}]({info['report']}) ({info['wall_s']:.0f} s)")
    atomic_write_text(out / "index.md", "\n".join(md) + "\n")
    e = html.escape
    table = ("<table><thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in head) + "</tr></thead>"
             "<tbody>" + "".join("<tr>" + "".join(f"<td>{e(c)}</td>" for c in r) + "</tr>"
                                 for r in rows) + "</tbody></table>")
    links = "".join(f'<li><a href="{e(info["report"])}">{e(key)}</a> '
                    f"({info['wall_s']:.0f} s)</li>"
                    for key, info in index["cases"].items() if "report" in info)
    page = (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>swarmocp "
            f"reproduce</title><style>body{{font-family:sans-serif;max-width:1000px;margin:2em "
            f"auto}}table{{border-collapse:collapse}}td,th{{border:1px solid #999;padding:4px 8px"
            f"}}th{{background:#eee}}</style></head><body><h1>swarmocp reproduce "
            f"({e(index['mode'])} budgets)</h1><p>Total wall time {index['wall_s']:.0f} s. The "
            f"paper column holds the paper's published numbers; four-region is shown at alpha = "
            f"1 and 0.5.</p>{table}<h2>Where the time went</h2><table><thead><tr><th>case"
            f"</th><th>stage</th><th>wall s</th></tr></thead><tbody>"
            + "".join(f"<tr><td>{e(k)}</td><td>{e(n)}</td><td>{sec:.1f}</td></tr>"
                      for k, n, sec in stage_rows)
            + f"</tbody></table><h2>Reports</h2><ul>{links}</ul></body></html>\n")
    atomic_write_text(out / "index.html", page)
