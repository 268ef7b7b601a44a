"""Where a PINN's closed-loop loss comes from, against a certified ground-truth dataset.

Prints, for a saved model and a dataset of certified states (docs/pinn.md, "Hybrid runs"):
mean ``V̂ - V`` with both players on the PINN (two simulator steps), each player on
the PINN against the other's certified open-loop schedule, the share of wrong
bang-bang entries along the certified trajectories, ``V_NN - V`` along them, how
concentrated the loss is (mean without the worst ``--worst`` states) and the Nash
gap of the closed-loop outcome on those worst states.

    python benchmarks/pinn_diagnostics.py MODEL.pt EVAL.h5 [--worst 15]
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
    args = p.parse_args(argv)
    ds = load_dataset(args.dataset)
    game, model = ds.game, load_model(args.model)
    keep = np.array([i for i in np.flatnonzero(ds.done & ds.certified)
                     if ds.schedule(i) is not None])
    x1, x2, V = ds.x1_0[keep], ds.x2_0[keep], ds.payoffs[keep]
    bank = ScheduleBank([ds.schedule(i) for i in keep], game.graph.u_min_array)

    def diff(policy, dt=0.01):
        return np.asarray(so.simulate(game, policy, x1, x2, dt=dt).payoffs) - V

    print(f"{len(keep)} certified pure states")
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
    order = np.argsort(d.sum(1))
    worst = order[:args.worst]
    print(f"median(V̂-V) {np.median(d, 0).round(5)}; without the worst {args.worst}: "
          f"{np.delete(d, worst, 0).mean(0).round(5)}")
    ev = evaluate_policy(game, model, x1[worst], x2[worst], dt=0.01, nash_gaps=True)
    for k, i in enumerate(worst):
        print(f"  state {keep[i]}: V̂-V {d[i].round(4)}, Nash gap of the outcome "
              f"{ev.nash_gap[k]:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
