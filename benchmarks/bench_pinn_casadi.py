"""The PINN as CasADi functions: agreement with torch and the cost of the law (SX vs MX).

For each case (``--cases``) a freshly initialised ``--width`` x ``--depth``
value network (float64, weights perturbed from the seed so that biases are
nonzero) is rebuilt with :mod:`pinn.casadi_model`, and

- on ``--n`` Dirichlet(1) points with ``t`` uniform in ``[0, T]`` the largest
  ``|V_casadi - V_torch|`` and the largest gradient difference (``dV/dx1``,
  ``dV/dx2``, ``dV/dt``) are measured, for ``share_players`` False (terminal
  exact) and True (terminal soft);
- for ``kind`` MX and SX: the time to build the smoothed law, CPU time per
  evaluation (one call, and per point inside a ``map`` of 100), the time to
  build the Jacobian of ``(u1, u2)`` with respect to ``(x1, x2)`` (what an NLP
  solver asks for) and its CPU time per evaluation.

CPU times are ``time.process_time`` (less sensitive than wall time to a loaded
host, not immune). No training: the cost of the expression does not depend on
the weights' values.

    python benchmarks/bench_pinn_casadi.py --out /tmp/pinn_casadi.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _meta import run_metadata

import swarmocp as so
from pinn import (
    PINNConfig,
    PINNModel,
    ValueNetwork,
    casadi_policy,
    casadi_value_and_grad,
)


def make_model(case: str, width: int, depth: int, share: bool, terminal: str,
               seed: int) -> PINNModel:
    torch.manual_seed(seed)
    game = so.get_case(case)
    net = ValueNetwork(game, width=width, depth=depth, terminal=terminal, share_players=share)
    with torch.no_grad():
        for p in net.parameters():
            p.add_(0.1 * torch.randn_like(p))
    cfg = PINNConfig(width=width, depth=depth, terminal=terminal, share_players=share,
                     dtype="float64")
    return PINNModel(net.double(), game, cfg)


def cpu_per_call(f, n: int) -> float:
    f()
    t0 = time.process_time()
    for _ in range(n):
        f()
    return (time.process_time() - t0) / n


def agreement(model: PINNModel, n: int, seed: int) -> dict[str, float]:
    game = model.game
    M = game.n_vertices
    rng = np.random.default_rng(seed)
    t = rng.uniform(0.0, game.horizon, n)
    x1, x2 = rng.dirichlet(np.ones(M), n), rng.dirichlet(np.ones(M), n)
    ref = model.value_and_grad(t, x1, x2)
    V, d1, d2, dt = casadi_value_and_grad(model).map(n)(t[None], x1.T, x2.T)
    d1 = np.asarray(d1).reshape(2, n, M).transpose(1, 0, 2)
    d2 = np.asarray(d2).reshape(2, n, M).transpose(1, 0, 2)
    grad = max(np.abs(d1 - ref["grad_x1"]).max(), np.abs(d2 - ref["grad_x2"]).max(),
               np.abs(np.asarray(dt).T - ref["dV_dt"]).max())
    return {"max_abs_value_diff": float(np.abs(np.asarray(V).T - ref["value"]).max()),
            "max_abs_grad_diff": float(grad)}


def timings(model: PINNModel, kind: str, seed: int, n_calls: int) -> dict[str, float]:
    M = model.game.n_vertices
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    law = casadi_policy(model, smooth=True, kind=kind)
    build = time.perf_counter() - t0
    args = [0.3, rng.dirichlet(np.ones(M)), rng.dirichlet(np.ones(M)), 20.0]
    P = 100
    xa, xb = rng.dirichlet(np.ones(M), P).T, rng.dirichlet(np.ones(M), P).T
    margs = [np.full((1, P), 0.3), xa, xb, np.full((1, P), 20.0)]
    law_map = law.map(P)
    X = getattr(ca, kind)
    ts, a, b, k = X.sym("t"), X.sym("x1", M), X.sym("x2", M), X.sym("k")
    t0 = time.perf_counter()
    u1, u2 = law(ts, a, b, k)
    jac = ca.Function("law_jacobian", [ts, a, b, k],
                      [ca.jacobian(ca.vertcat(u1, u2), ca.vertcat(a, b))])
    jac_build = time.perf_counter() - t0
    jac_map = jac.map(P)
    return {"build_law_s": build,
            "law_cpu_us": 1e6 * cpu_per_call(lambda: law(*args), n_calls),
            "law_cpu_us_mapped": 1e6 * cpu_per_call(lambda: law_map(*margs), 10) / P,
            "build_jacobian_s": jac_build,
            "jacobian_cpu_us": 1e6 * cpu_per_call(lambda: jac(*args), max(n_calls // 2, 1)),
            "jacobian_cpu_us_mapped": 1e6 * cpu_per_call(lambda: jac_map(*margs), 3) / P}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", default="four-region,ten-region")
    p.add_argument("--width", type=int, default=128)
    p.add_argument("--depth", type=int, default=4)
    p.add_argument("--n", type=int, default=1000, help="points for the agreement check")
    p.add_argument("--calls", type=int, default=200, help="calls per timing")
    p.add_argument("--kinds", default="MX,SX")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="result JSON")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    rows = []
    for case in args.cases.split(","):
        row: dict = {"case": case, "agreement": {}, "timing": {}}
        for share, terminal in ((False, "exact"), (True, "soft")):
            m = make_model(case, args.width, args.depth, share, terminal, args.seed)
            row["agreement"][f"share_players={share},terminal={terminal}"] = agreement(
                m, args.n, args.seed)
        m = make_model(case, args.width, args.depth, False, "exact", args.seed)
        for kind in args.kinds.split(","):
            row["timing"][kind] = timings(m, kind, args.seed, args.calls)
        print(json.dumps(row), flush=True)
        rows.append(row)
    result = {"rows": rows, "meta": run_metadata(seed=args.seed, config=vars(args))}
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
