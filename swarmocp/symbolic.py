"""CasADi symbolic layer: the game's named ``casadi.Function`` objects, built once per game.

The expressions come from :class:`swarmocp.algebra.GameAlgebra` over CasADi SX
(no formula of its own here), following casadi's
``vdp_indirect_multiple_shooting.py`` layout: Hamiltonian -> costate
equations -> control law. Functions take and return column vectors.

==========================  ================================================  =====================
name                        inputs                                            outputs
==========================  ================================================  =====================
``dynamics``                ``x[M], u[E]``                                    ``xdot[M]``
``hamiltonian``             ``x[M], lam[M], u[E]``                            ``H``
``switching``               ``x[M], lam[M]``                                  ``sigma[E]``
``bang_bang``               ``x[M], lam[M]``                                  ``u[E]``
``smoothed_control``        ``x[M], lam[M], k``                               ``u[E]``
``costate_rhs``             ``lam[M], u[E]``                                  ``lamdot[M]``
``payoffs``                 ``x1[M], x2[M]``                                  ``g1, g2``
``payoff_gradients``        ``x1[M], x2[M]``                                  ``dg1_dx1, dg2_dx2``
``joint_rhs``               ``y[4M], u1[E], u2[E]``                           ``ydot[4M]``
``pmp_rhs``                 ``y[4M], k``                                      ``ydot[4M]``
``pmp_rhs_jac``             ``y[4M], k``                                      ``J[4M, 4M]``
``terminal_costates``       ``x1[M], x2[M]``                                  ``lam1[M], lam2[M]``
==========================  ================================================  =====================

Both players share the graph, so ``dynamics``, ``hamiltonian``,
``switching``, the control laws and ``costate_rhs`` serve player 1 with
``(x1, lam1, u1)`` and player 2 with ``(x2, lam2, u2)``. ``y`` stacks
``(x1, x2, lam1, lam2)``. ``pmp_rhs`` is the PMP boundary-value problem's
right-hand side with the smoothed law of sharpness ``k``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from .algebra import GameAlgebra
from .game import SwarmGame

__all__ = ["CasadiOps", "SymbolicModel", "symbolic"]


class CasadiOps:
    """CasADi SX backend for :class:`GameAlgebra` (row vectors ``(1, n)``)."""

    def const(self, a: np.ndarray) -> ca.DM:
        return ca.DM(np.asarray(a, dtype=float))

    def exp(self, a: Any) -> Any:
        return ca.exp(a)

    def tanh(self, a: Any) -> Any:
        return ca.tanh(a)

    def sum(self, a: Any) -> Any:
        return ca.sum2(a)

    def max(self, a: Any) -> Any:
        return ca.mmax(a)

    def positive_select(self, cond: Any, if_pos: Any, otherwise: Any) -> Any:
        return ca.if_else(cond > 0, if_pos, otherwise)


@dataclass(frozen=True)
class SymbolicModel:
    """The named CasADi functions of one game (see the module docstring)."""

    game: SwarmGame
    functions: dict[str, ca.Function]

    def __getitem__(self, name: str) -> ca.Function:
        return self.functions[name]

    def __getattr__(self, name: str) -> ca.Function:
        try:
            return self.__dict__["functions"][name]
        except KeyError:
            raise AttributeError(name) from None

    @property
    def names(self) -> list[str]:
        return list(self.functions)


def _row(v: Any) -> Any:
    return v.T


def build_functions(game: SwarmGame, prefix: str = "") -> dict[str, ca.Function]:
    """Build the functions (uncached). ``prefix`` is prepended to every function name."""
    M, E = game.n_vertices, game.n_edges
    alg = GameAlgebra(game, CasadiOps())
    x = ca.SX.sym("x", M)
    x1 = ca.SX.sym("x1", M)
    x2 = ca.SX.sym("x2", M)
    lam = ca.SX.sym("lam", M)
    u = ca.SX.sym("u", E)
    u1 = ca.SX.sym("u1", E)
    u2 = ca.SX.sym("u2", E)
    k = ca.SX.sym("k")
    y = ca.SX.sym("y", 4 * M)

    def F(name: str, ins: list, in_names: list[str], outs: list, out_names: list[str]):
        return ca.Function(prefix + name, ins, outs, in_names, out_names)

    fx = _row(alg.dynamics(_row(x), _row(u)))
    sig = _row(alg.switching(_row(x), _row(lam)))
    g1, g2 = alg.payoffs(_row(x1), _row(x2))
    fns = {
        "dynamics": F("dynamics", [x, u], ["x", "u"], [fx], ["xdot"]),
        "hamiltonian": F("hamiltonian", [x, lam, u], ["x", "lam", "u"],
                         [alg.hamiltonian(_row(x), _row(lam), _row(u))], ["H"]),
        "switching": F("switching", [x, lam], ["x", "lam"], [sig], ["sigma"]),
        "bang_bang": F("bang_bang", [x, lam], ["x", "lam"], [_row(alg.bang_bang(_row(sig)))],
                       ["u"]),
        "smoothed_control": F("smoothed_control", [x, lam, k], ["x", "lam", "k"],
                              [_row(alg.smoothed(_row(sig), k))], ["u"]),
        "costate_rhs": F("costate_rhs", [lam, u], ["lam", "u"],
                         [_row(alg.costate_rhs(_row(lam), _row(u)))], ["lamdot"]),
        "payoffs": F("payoffs", [x1, x2], ["x1", "x2"], [g1, g2], ["g1", "g2"]),
        "payoff_gradients": F("payoff_gradients", [x1, x2], ["x1", "x2"],
                              [ca.gradient(g1, x1), ca.gradient(g2, x2)],
                              ["dg1_dx1", "dg2_dx2"]),
    }
    l1, l2 = alg.own_payoff_gradients(_row(x1), _row(x2))
    fns["terminal_costates"] = F("terminal_costates", [x1, x2], ["x1", "x2"],
                                 [_row(l1), _row(l2)], ["lam1", "lam2"])

    def joint(yv: Any, ua: Any, ub: Any) -> Any:
        xa, xb, la, lb = (yv[i * M:(i + 1) * M] for i in range(4))
        return ca.vertcat(
            _row(alg.dynamics(_row(xa), _row(ua))), _row(alg.dynamics(_row(xb), _row(ub))),
            _row(alg.costate_rhs(_row(la), _row(ua))), _row(alg.costate_rhs(_row(lb), _row(ub))))

    fns["joint_rhs"] = F("joint_rhs", [y, u1, u2], ["y", "u1", "u2"], [joint(y, u1, u2)],
                         ["ydot"])
    xa, xb, la, lb = (y[i * M:(i + 1) * M] for i in range(4))
    ua = _row(alg.smoothed(alg.switching(_row(xa), _row(la)), k))
    ub = _row(alg.smoothed(alg.switching(_row(xb), _row(lb)), k))
    rhs = joint(y, ua, ub)
    fns["pmp_rhs"] = F("pmp_rhs", [y, k], ["y", "k"], [rhs], ["ydot"])
    fns["pmp_rhs_jac"] = F("pmp_rhs_jac", [y, k], ["y", "k"], [ca.jacobian(rhs, y)], ["J"])
    return fns


@lru_cache(maxsize=64)
def symbolic(game: SwarmGame) -> SymbolicModel:
    """The game's CasADi functions, built once per (hashable, immutable) game and cached."""
    if not isinstance(game, SwarmGame):
        raise TypeError(f"`game` must be a SwarmGame; got {type(game).__name__}")
    return SymbolicModel(game, build_functions(game))


def readable_equations(game: SwarmGame) -> dict[str, list[str]]:
    """Human-readable model equations, printed by CasADi from the same expressions.

    Symbols are 1-based: ``x1_3`` is swarm 1's density in region 3, ``u2_1``
    swarm 2's rate on edge 1 (see the edge table), ``lam1_2`` a costate.
    """
    M, E = game.n_vertices, game.n_edges
    alg = GameAlgebra(game, CasadiOps())
    out: dict[str, list[str]] = {"state": [], "hamiltonian": [], "costate": [], "switching": [],
                                 "payoff": []}
    xs = {}
    for i in (1, 2):
        x = ca.vertcat(*[ca.SX.sym(f"x{i}_{v + 1}") for v in range(M)])
        lam = ca.vertcat(*[ca.SX.sym(f"lam{i}_{v + 1}") for v in range(M)])
        u = ca.vertcat(*[ca.SX.sym(f"u{i}_{e + 1}") for e in range(E)])
        xs[i] = x
        f = _row(alg.dynamics(_row(x), _row(u)))
        for v in range(M):
            out["state"].append(f"d x{i}_{v + 1}/dt = {ca.simplify(f[v])}")
        H = alg.hamiltonian(_row(x), _row(lam), _row(u))
        out["hamiltonian"].append(f"H{i} = {ca.simplify(H)}")
        lr = _row(alg.costate_rhs(_row(lam), _row(u)))
        for v in range(M):
            out["costate"].append(f"d lam{i}_{v + 1}/dt = {ca.simplify(lr[v])}")
        sg = _row(alg.switching(_row(x), _row(lam)))
        for e in range(E):
            out["switching"].append(
                f"sigma{i}_{e + 1} = {ca.simplify(sg[e])}   "
                f"(u{i}_{e + 1} = {game.graph.u_max[e]:g} if sigma > 0, "
                f"{game.graph.u_min[e]:g} if sigma < 0)")
    w = [f"(x1_{v + 1} - x2_{v + 1})" for v in range(M)]
    out["payoff"] = [
        f"g1 = S_alpha(x1 - x2) = sum_j w_j exp(alpha w_j) / sum_j exp(alpha w_j), "
        f"w = [{', '.join(w)}], alpha = {game.alpha:g}",
        "g2 = S_alpha(x2 - x1)",
        "lam_i(T) = grad_{x_i} g_i: dS/dw_j = softmax_j(alpha w) [1 + alpha (w_j - S_alpha(w))]",
    ]
    return out
