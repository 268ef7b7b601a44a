"""Render ``report.md`` and a self-contained ``report.html`` from ``metrics.json`` alone.

Nothing here computes: every number shown is read from the metrics dictionary,
so the report and ``metrics.json`` cannot disagree. The paper's numbers are
shown only in rows labelled as the paper's.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

from .._io import atomic_write_text

__all__ = ["render_report"]


def _fmt(v: Any, nd: int = 4) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.{nd}f}" if abs(v) >= 1e-3 or v == 0 else f"{v:.2e}"
    if isinstance(v, list | tuple):
        return " / ".join(_fmt(x, nd) for x in v)
    return str(v)


def _exploit_cell(r: dict[str, Any], j: int) -> str:
    """``mean / median / max (n=N)`` of player ``j``'s exploitability; ``not computed``."""
    n = r.get("exploitability_n", 0)
    if not n:
        return "not computed"
    vals = [r[f"exploitability_{k}"][j] for k in ("mean", "median", "max")]
    return " / ".join(_fmt(v) for v in vals) + f" (n={n})"


def _exploit_text(m: dict[str, Any]) -> str:
    """What the exploitability columns mean, and on how many states they were computed."""
    e = m.get("exploitability") or {}
    head = ("Exploitability of player i: its best payoff when it deviates alone from the "
            "method's feedback policy while the opponent keeps reacting with that policy, "
            "minus its closed-loop payoff V̂i; zero for a feedback Nash equilibrium, and never "
            "below the lower bound (its deviations are among those tried).")
    if not e.get("n"):
        return head + (" Not computed in this run (`swarmocp validate --exploitability N` "
                       "computes it on the first N certified states).")
    solvers = sorted({s for r in m["methods"].values()
                      for s in r.get("exploitability_solver", [])})
    secs = sum(r.get("exploitability_s", 0.0) for r in m["methods"].values())
    failed = sum(r.get("exploitability_failed", 0) for r in m["methods"].values())
    tail = (f" {failed} best-response searches did not converge; their gains are still "
            "attained by a deviation, so they under-estimate." if failed else "")
    return head + (f" Computed on the first {e['n']} certified states (solver: "
                   f"{', '.join(solvers) or 'n/a'}; {_fmt(secs, 1)} s).{tail}")


def _blocks(m: dict[str, Any]) -> list[tuple[str, Any]]:
    """The report as a list of (kind, content): heading, text, table, image."""
    case = m["case"]
    g = m["game"]
    gt = m["ground_truth"]
    B: list[tuple[str, Any]] = [
        ("h1", f"swarmocp validation report: {case}"),
        ("text", f"Game: {g['n_vertices']} regions, {g['n_edges']} edges, horizon T = "
                 f"{_fmt(g['horizon'], 3)}, temperature alpha = {_fmt(g['alpha'], 3)}. "
                 f"Every method is played from the same certified initial states with one "
                 f"simulator: {m['simulator']['method']}, step dt = {m['simulator']['dt']}. "
                 f"Ground truth: certified open-loop Nash equilibria (dataset {m['dataset']})."),
    ]
    if m.get("budgets"):
        B.append(("text", "Budgets used in this run: " + "; ".join(
            f"{k}: {_fmt(v)}" for k, v in m["budgets"].items())))
    B.append(("h2", "Table I: payoffs against certified ground truth"))
    fails = ", ".join(f"{k}: {v}" for k, v in gt["failures"].items()) or "none"
    not_solved = gt.get("not_solved", 0)
    if not_solved:
        B.append(("text", f"Warning: the dataset is incomplete: {not_solved} of {gt['n']} "
                          "samples were never solved (an interrupted run; rerun the same "
                          "`swarmocp dataset` command to finish it). They are not failures "
                          "and are not counted below."))
    certs = gt.get("certificates") or {}
    cert_text = (" (certificates: " + ", ".join(f"{k} {v}" for k, v in sorted(certs.items()))
                 + ")") if certs else ""
    B.append(("text", f"Ground truth: {gt['n']} states, {gt.get('done', gt['n'])} solved, "
                      f"{gt['certified']} certified "
                      f"({gt['pure']} pure, {gt['mixed']} mixed), failures: {fails}; "
                      f"{gt['states_used']} certified states used below{cert_text}; largest "
                      f"certified Nash gap {_fmt(gt['nash_gap_max'])}."))
    olfb = m.get("open_loop_vs_feedback", {})
    rows = [["ground truth (open-loop Nash)", _fmt(gt["mean_payoffs"][0]),
             _fmt(gt["mean_payoffs"][1]), "", "", "0 (certified)", "", "", "", "",
             str(gt["states_used"])]]
    for name, r in m["methods"].items():
        lb = olfb.get(name)
        rows.append([name, _fmt(r["mean_payoffs"][0]), _fmt(r["mean_payoffs"][1]),
                     _fmt(r["payoff_gap"][0]), _fmt(r["payoff_gap"][1]),
                     f"{_fmt(r['nash_gap_mean'])} / {_fmt(r['nash_gap_max'])} "
                     f"(n={r['nash_gap_n']})",
                     "" if lb is None else
                     f"{_fmt(lb['feedback_gap_lower_bound_mean'])} / "
                     f"{_fmt(lb['feedback_gap_lower_bound_max'])} (n={lb['n']})",
                     _exploit_cell(r, 0), _exploit_cell(r, 1),
                     _fmt(r.get("value_error_mean")), str(r["n"])])
    paper = m.get("paper") or {}
    if paper.get("mean_payoffs"):
        for meth in ("PINN", "Nash-DQN"):
            if paper.get(meth):
                rows.append([f"paper: {meth}", _fmt(paper["mean_payoffs"][0], 3),
                             _fmt(paper["mean_payoffs"][1], 3), _fmt(paper[meth][0], 4),
                             _fmt(paper[meth][1], 4), "not measured", "not measured",
                             "not measured", "not measured", "", "paper"])
    B.append(("table", (["method", "mean V1", "mean V2", "mean V̂1 − V1", "mean V̂2 − V2",
                         "open-loop Nash gap of the realized controls, mean / max",
                         "feedback Nash gap, lower bound from replayed open-loop deviations, "
                         "mean / max", "exploitability P1, mean / median / max",
                         "exploitability P2, mean / median / max",
                         "mean abs(V_NN(z0,0) − V) (P1 / P2)", "states"],
                        rows)))
    if paper.get("note"):
        B.append(("text", f"Paper note: {paper['note']}; the paper's BVP converged on "
                          f"{paper.get('bvp_converged')} states."))
    B.append(("text", "Open-loop Nash gap: max over players of (best response − payoff) of the "
                      "realized controls judged as open-loop strategies (the opponent's "
                      "realized controls are held fixed). Feedback Nash gap, lower bound: the "
                      "best gain among a few replayed open-loop deviations (the certified "
                      "open-loop strategy, open-loop best responses) while the opponent keeps "
                      "its feedback policy."))
    B.append(("text", _exploit_text(m)))
    figs = m.get("figures", {})
    if "exploitability" in figs:
        B.append(("h2", "Exploitability of the feedback policies"))
        B.append(("image", (figs["exploitability"], f"{case}: exploitability per player "
                                                     "(best response to the opponent's "
                                                     "feedback law − closed-loop payoff)")))
    if "fig2" in figs:
        B.append(("h2", "Fig. 2: value error at the initial time"))
        B.append(("image", (figs["fig2"], f"{case}: |V_NN(z0,0) − V_i| per player")))
    B.append(("h2", "Figs. 4-5: densities over time"))
    st = m.get("figure_states", {})
    idx = st.get("indices") or []
    B.append(("text", f"States 1-{len(idx)} (the same in every figure) are dataset indices "
                      f"{', '.join(map(str, idx))}."))
    for key, fn in figs.items():
        if key.startswith("densities/"):
            B.append(("image", (fn, f"{case}: densities, {key.split('/', 1)[1]}")))
    for key, fn in figs.items():
        if key.startswith("overlay/"):
            B.append(("image", (fn, f"{case}: {key.split('/', 1)[1]} (dashed) over the "
                                    "certified open-loop Nash (solid)")))
    B.append(("h2", "Figs. 6 and 8: final distributions"))
    B.append(("text", "▲ marks the regions where a swarm holds more mass than the other."))
    for key, fn in figs.items():
        if key.startswith("final/"):
            B.append(("image", (fn, f"{case}: final distributions, {key.split('/', 1)[1]}")))
    gb = m.get("guided_bvp", {})
    B.append(("h2", "Policy-guided BVP study"))
    if "skipped" in gb:
        B.append(("text", f"Not run: {gb['skipped']}."))
    else:
        B.append(("table", (["guide", "trajectories", "converged to the guide's equilibrium",
                             "converged to another", "not certified", "paper"],
                            [[gb["method"], str(gb["n"]), str(gb["same_equilibrium"]),
                              str(gb["other_equilibrium"]), str(gb["failed"]), gb["paper"]]])))
        B.append(("text", f"Same equilibrium: payoffs within {gb['tolerance']['payoff']} and "
                          f"final states within L1 {gb['tolerance']['final_state_l1']}."))
    tp = m.get("temperature", {})
    B.append(("h2", "Temperature study (Fig. 7)"))
    if len(tp.get("alphas", [])) > 1:
        B.append(("text", f"Final distributions of the same initial states at alpha = "
                          f"{_fmt(tp.get('alphas'), 3)}; the open-loop solves at the second "
                          f"temperature were certified: {tp.get('open_loop_certified_hot')}."))
    else:
        B.append(("text", "Only this game's temperature was run for this case (the temperature "
                          "study of the paper is on four-region); the figure shows the final "
                          "distributions of the ground truth and the methods."))
    if "fig7" in figs:
        B.append(("image", (figs["fig7"], f"{case}: final distributions by temperature")))
    B.append(("h2", "Open-loop vs feedback"))
    rows = []
    for name, r in m.get("open_loop_vs_feedback", {}).items():
        rows.append([name, str(r["n"]), _fmt(r["mean_payoffs_open_loop"]),
                     _fmt(r["mean_payoffs_feedback"]), _fmt(r["mean_final_l1_distance"]),
                     f"{_fmt(r['feedback_gap_lower_bound_mean'])} / "
                     f"{_fmt(r['feedback_gap_lower_bound_max'])}"])
    B.append(("table", (["method", "states", "open-loop mean J1 / J2",
                         "feedback mean V̂1 / V̂2", "mean L1 distance of final states",
                         "feedback Nash gap, lower bound from replayed open-loop deviations "
                         "(mean / max)"], rows)))
    if m.get("open_loop_vs_feedback"):
        B.append(("text", "Feedback Nash gap " + next(iter(
            m["open_loop_vs_feedback"].values()))["label"] + "."))
    for key, fn in figs.items():
        if key.startswith("olfb/"):
            B.append(("image", (fn, f"{case}: open loop vs feedback, {key.split('/', 1)[1]}")))
    B.append(("text", f"Report computed in {_fmt(m.get('wall_s'), 1)} s."))
    return B


def _md(blocks: list[tuple[str, Any]]) -> str:
    out = []
    for kind, c in blocks:
        if kind == "h1":
            out.append(f"# {c}\n")
        elif kind == "h2":
            out.append(f"## {c}\n")
        elif kind == "text":
            out.append(f"{c}\n")
        elif kind == "table":
            head, rows = c
            out.append("| " + " | ".join(head) + " |")
            out.append("|" + "---|" * len(head))
            out.extend("| " + " | ".join(r) + " |" for r in rows)
            out.append("")
        elif kind == "image":
            fn, alt = c
            out.append(f"![{alt}]({fn})\n")
    return "\n".join(out) + "\n"


def _html(blocks: list[tuple[str, Any]], out_dir: Path) -> str:
    e = html.escape
    body = []
    for kind, c in blocks:
        if kind in ("h1", "h2"):
            body.append(f"<{kind}>{e(c)}</{kind}>")
        elif kind == "text":
            body.append(f"<p>{e(c)}</p>")
        elif kind == "table":
            head, rows = c
            body.append("<table><thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in head)
                        + "</tr></thead><tbody>"
                        + "".join("<tr>" + "".join(f"<td>{e(x)}</td>" for x in r) + "</tr>"
                                  for r in rows) + "</tbody></table>")
        elif kind == "image":
            fn, alt = c
            data = base64.b64encode((out_dir / fn).read_bytes()).decode()
            body.append(f'<figure><img src="data:image/png;base64,{data}" alt="{e(alt)}">'
                        f"<figcaption>{e(alt)} ({e(fn)})</figcaption></figure>")
    title = e(blocks[0][1])
    style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}"
             "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #999;"
             "padding:4px 8px;text-align:right}th{background:#eee}td:first-child{text-align:left}"
             "img{max-width:100%}figcaption{font-size:90%;color:#444}")
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{title}"
            f"</title><style>{style}</style></head><body>\n" + "\n".join(body)
            + "\n</body></html>\n")


def render_report(metrics: dict[str, Any], out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``report.md`` (images beside it) and ``report.html`` (images embedded)."""
    out = Path(out_dir)
    blocks = _blocks(metrics)
    md = out / "report.md"
    atomic_write_text(md, _md(blocks))
    page = out / "report.html"
    atomic_write_text(page, _html(blocks, out))
    return md, page
