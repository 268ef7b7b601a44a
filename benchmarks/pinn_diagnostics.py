"""Where a PINN's closed-loop loss comes from, against a certified ground-truth dataset.

Prints, for a saved model and a dataset of certified states (benchmarks/RESULTS.md):
the scale (mean and standard deviation of the certified values ``V``, and the loss
of both players keeping every rate at ``u_min``, a do-nothing reference), mean
``V̂ - V`` with both players on the PINN (two simulator steps), each player on the
PINN against the other's certified open-loop schedule, the share of wrong bang-bang
entries along the certified trajectories, ``V_NN - V`` along them, how concentrated
the loss is (quantiles, the states where a player loses more than 0.02 or 0.05 and
their share of the mean, the mean without the worst ``--worst`` states) and the Nash
gap of the closed-loop outcome on those worst states.

``--by-time`` adds, per grid time along the certified trajectories (of EVAL.h5
or of any dataset, e.g. the training set: at most ``--max-states`` states), the
share of states with a wrong bang-bang entry and the network's errors in the
value and the own costate (reduced coordinates). ``--fd-states I,J,...``
checks, at ``t = 0`` of those samples, whether the open-loop costate is the
gradient of the open-loop value: central differences (``h = 1e-4``) of
certified equilibrium payoffs give ``grad V_OL``, and the controls it implies
are compared with the certified ones and the network's. ``--multiplicity``
solves every state again (:func:`swarmocp.solve_open_loop` returns all the
distinct certified equilibria it finds; a dataset of format version 2 or later
stores them, and is read instead unless ``--resolve``) and splits the loss
between states with one and with several equilibria; on the latter it also
compares the closed-loop outcome with the *nearest* certified equilibrium, not
only the selected one (the dataset's selection rule: largest ``J1 + J2``), and
says how far the selected equilibrium's payoffs are above the others'.
``--first N`` keeps the samples ``[0, N)`` only (a recipe pool's held-out block).

    python benchmarks/pinn_diagnostics.py MODEL.pt EVAL.h5 [--worst 15] [--by-time]
        [--max-states 300] [--fd-states 26,1,19] [--multiplicity [--resolve]] [--first N]
"""

from __future__ import annotations

import argparse

import numpy as np

import swarmocp as so
from swarmocp.dataset import load_dataset
from swarmocp.evaluate import evaluate_policy
from swarmocp.policy import CombinedPolicy, ScheduleBank


def main(argv: list[str] | None = None) -> int:
    from pinn import load_model

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("model")
    p.add_argument("dataset")
    p.add_argument("--worst", type=int, default=15)
    p.add_argument("--by-time", action="store_true",
                   help="errors and wrong controls per grid time (see the module docstring)")
    p.add_argument("--max-states", type=int, default=300,
                   help="states used by --by-time (the first certified ones)")
    p.add_argument("--fd-states", default="",
                   help="comma-separated sample indices for the grad V_OL check at t = 0")
    p.add_argument("--multiplicity", action="store_true",
                   help="split the loss by the number of certified equilibria (the dataset's "
                   "stored alternatives; without them, or with --resolve, every state is "
                   "solved again)")
    p.add_argument("--resolve", action="store_true",
                   help="--multiplicity: solve the states again even where the dataset "
                   "stores its alternative equilibria")
    p.add_argument("--first", type=int, default=None,
                   help="only the samples [0, FIRST) (e.g. a recipe pool's held-out block)")
    p.add_argument("--skip-summary", action="store_true",
                   help="only the --by-time / --fd-states parts")
    args = p.parse_args(argv)
    if args.first is not None and args.first < 1:
        p.error(f"--first must be >= 1; got {args.first}")
    ds = load_dataset(args.dataset)
    game, model = ds.game, load_model(args.model)
    keep = np.array([i for i in np.flatnonzero(ds.done & ds.certified)
                     if ds.schedule(i) is not None
                     and (args.first is None or i < args.first)])
    x1, x2, V = ds.x1_0[keep], ds.x2_0[keep], ds.payoffs[keep]
    bank = ScheduleBank([ds.schedule(i) for i in keep], game.graph.u_min_array)

    def diff(policy, dt=0.01):
        return np.asarray(so.simulate(game, policy, x1, x2, dt=dt).payoffs) - V

    if args.by_time:
        by_time(ds, model, args.max_states)
    if args.fd_states:
        fd_check(ds, model, [int(v) for v in args.fd_states.split(",")])
    if args.multiplicity:
        stored = None
        if not args.resolve and int(ds.meta.get("format_version", 1)) >= 2:
            stored = [np.concatenate([V[k:k + 1], ds.alternatives["payoffs"][
                ds.alternatives_of(int(i))]]) for k, i in enumerate(keep)]
        multiplicity(game, x1, x2, V, diff(model), keep, stored)
    if args.skip_summary:
        return 0
    print(f"{len(keep)} certified pure states")
    lo = game.graph.u_min_array
    stay = so.OpenLoopSchedule(times=np.array([0.0, game.horizon]), u1=lo[None], u2=lo[None])
    print(f"scale: certified V mean {V.mean(0).round(5)}, standard deviation "
          f"{V.std(0).round(5)}; both players on u_min throughout, minus V: "
          f"{diff(stay).mean(0).round(5)}")
    d = diff(model)
    print(f"both on the PINN, dt=0.01: mean(V̂-V) {d.mean(0).round(5)}; dt=0.0025: "
          f"{diff(model, 0.0025).mean(0).round(5)}")
    print(f"certified schedules replayed: {diff(bank).mean(0).round(5)}")
    for name, pol in (("player 1 PINN vs player 2 certified", CombinedPolicy(model, bank)),
                      ("player 2 PINN vs player 1 certified", CombinedPolicy(bank, model))):
        print(f"{name}: {diff(pol).mean(0).round(5)}")
    t = ds.t
    wrong = np.array([[np.mean(model.control(t[k], ds.x1[keep, k], ds.x2[keep, k])[j]
                               != (ds.u1, ds.u2)[j][keep, k]) for j in (0, 1)]
                      for k in range(len(t) - 1)])
    print(f"wrong control entries along the certified trajectories: {wrong.mean(0).round(4)}")
    vnn = np.stack([model.value(t[k], ds.x1[keep, k], ds.x2[keep, k]) for k in
                    range(0, len(t), 10)])
    print(f"V_NN - V along them (player 1, every 10th grid time): "
          f"{(vnn - V[None]).mean(1)[:, 0].round(4)}")
    q = np.percentile(d, [1, 5, 10, 25, 50], axis=0)
    print("quantiles of V̂-V (1, 5, 10, 25, 50 %), player 1: "
          f"{q[:, 0].round(4).tolist()}, player 2: {q[:, 1].round(4).tolist()}")
    for cut in (0.02, 0.05):
        tail = d.min(axis=1) < -cut
        print(f"states where a player loses more than {cut}: {int(tail.sum())} of {len(d)}, "
              f"their share of the mean {(d[tail].sum(0) / len(d)).round(5)}")
    order = np.argsort(d.sum(1))
    worst = order[:args.worst]
    print(f"median(V̂-V) {np.median(d, 0).round(5)}; without the worst {args.worst}: "
          f"{np.delete(d, worst, 0).mean(0).round(5)}")
    ev = evaluate_policy(game, model, x1[worst], x2[worst], dt=0.01, nash_gaps=True)
    for k, i in enumerate(worst):
        print(f"  state {keep[i]}: V̂-V {d[i].round(4)}, Nash gap of the outcome "
              f"{ev.nash_gap[k]:.4f}")
    return 0


def multiplicity(game, x1, x2, V, d, keep, stored=None) -> None:
    """Closed-loop loss ``d = V̂ - V`` on states with one vs several certified equilibria.

    ``stored``: per state, the payoffs of its certified equilibria (selected first), as a
    dataset stores them; None: solve every state again.
    """
    if stored is not None:
        print("equilibria: the dataset's stored alternatives")
        eqs = [np.asarray(e, float) for e in stored]
    else:
        eqs = []
        for a, b in zip(x1, x2, strict=True):
            r = so.solve_open_loop(game, a, b)
            eqs.append(np.asarray(r.diagnostics.get("equilibria_payoffs") or [r.payoffs],
                                  float))
    n_eq = np.array([e.shape[0] for e in eqs])
    multi = n_eq > 1
    n = len(d)
    print(f"states with several certified equilibria: {int(multi.sum())} of {n}")
    for name, m in (("one equilibrium", ~multi), ("several", multi)):
        if m.any():
            print(f"  {name} ({int(m.sum())} states): mean(V̂-V) {d[m].mean(0).round(5)}, "
                  f"share of the overall mean {(d[m].sum(0) / n).round(5)}")
    if multi.any():
        low = np.array([e.min(axis=0) for e in eqs])
        print(f"  selected minus the lowest certified equilibrium's payoff, mean over all "
              f"{n} states: {(V - low).mean(0).round(5)}")
        J = V + d  # closed-loop payoffs
        near = np.array([e[np.argmin(np.max(np.abs(e - J[i]), axis=1))] for i, e in
                         enumerate(eqs)])
        dist = np.max(np.abs(near - J), axis=1)
        other = multi & (np.max(np.abs(near - V), axis=1) > 1e-6)
        print(f"  on those: closed loop within 5e-3 of some certified equilibrium on "
              f"{int((multi & (dist <= 5e-3)).sum())}, nearest is not the selected one on "
              f"{int(other.sum())}; mean V̂ - (nearest equilibrium) "
              f"{(J - near)[multi].mean(0).round(5)}")
        for i in np.flatnonzero(multi)[np.argsort(d[multi].sum(1))][:8]:
            print(f"    state {keep[i]}: V̂-V {d[i].round(4)}, equilibria "
                  f"{np.round(eqs[i], 4).tolist()}")


def by_time(ds, model, max_states: int) -> None:
    keep = np.flatnonzero(ds.done & ds.certified)[:max_states]
    red = lambda lam: lam[:, :-1] - lam[:, -1:]  # noqa: E731 (reduced coordinates)
    print(f"by grid time, {keep.size} certified trajectories: share of states with a wrong "
          f"control entry (player 1 / 2), |lam_NN - lam_OL| and |V_NN - V| (player 1, "
          f"median and 90th percentile)")
    for k in sorted({0, 1, 2, 5, 10, 20, 50, len(ds.t) - 11} & set(range(len(ds.t) - 1))):
        t = ds.t[k]
        x1, x2 = ds.x1[keep, k], ds.x2[keep, k]
        u1, u2 = model.control(t, x1, x2)
        w1 = np.any(u1 != ds.u1[keep, k], axis=1).mean()
        w2 = np.any(u2 != ds.u2[keep, k], axis=1).mean()
        g = model.value_and_grad(t, x1, x2)
        e = np.abs(red(g["grad_x1"][:, 0]) - red(ds.lam1[keep, k]))
        v = np.abs(g["value"][:, 0] - ds.payoffs[keep, 0])
        print(f"  t = {t:5.3f}: wrong {w1:.3f} / {w2:.3f}; lam error {np.median(e):.4f} "
              f"(p90 {np.quantile(e, 0.9):.4f}); V error {np.median(v):.4f} "
              f"(p90 {np.quantile(v, 0.9):.4f})")


def fd_check(ds, model, states: list[int], h: float = 1e-4) -> None:
    game = ds.game
    alg = game.algebra
    M = game.n_vertices
    print(f"t = 0: controls from grad V_OL (central differences, h = {h:g}) vs the certified "
          f"open-loop controls and the PINN's")
    for i in states:
        x1, x2 = ds.x1_0[i], ds.x2_0[i]
        grads = [np.zeros(M), np.zeros(M)]
        ok = True
        for j in range(M - 1):
            d = np.zeros(M)
            d[j], d[-1] = 1.0, -1.0
            for p, (a, b) in enumerate((((x1 + h * d, x2), (x1 - h * d, x2)),
                                        ((x1, x2 + h * d), (x1, x2 - h * d)))):
                ra, rb = so.solve_open_loop(game, *a), so.solve_open_loop(game, *b)
                ok &= bool(ra.certified and rb.certified)
                grads[p][j] = (ra.payoffs[p] - rb.payoffs[p]) / (2 * h)
        lam = (ds.lam1[i, 0], ds.lam2[i, 0])
        xs = (x1, x2)
        u_nn = model.control(0.0, x1[None], x2[None])
        for p in (0, 1):
            s_fd = alg.switching(xs[p][None], grads[p][None])[0]
            s_ol = alg.switching(xs[p][None], (lam[p] - lam[p][-1])[None])[0]
            u_ol = (ds.u1, ds.u2)[p][i, 0]
            print(f"  state {i} player {p + 1}: u_OL {u_ol} u(grad V_OL) "
                  f"{alg.bang_bang(s_fd)} u_PINN {u_nn[p][0]}; max |sigma(grad V_OL) - "
                  f"sigma(lam_OL)| {np.max(np.abs(s_fd - s_ol)):.1e} (|sigma| up to "
                  f"{np.max(np.abs(s_ol)):.3f}){'' if ok else ' [a perturbed solve uncertified]'}")


if __name__ == "__main__":
    raise SystemExit(main())
