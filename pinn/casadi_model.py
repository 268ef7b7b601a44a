"""A trained PINN as CasADi functions: value, gradients and the feedback law.

The value network (:class:`pinn.network.ValueNetwork`) is rebuilt as a CasADi
expression from the module's own parameters (every hidden ``nn.Linear``, the
output layer, the input ``shift``/``scale`` buffers, the terminal mode and the
player sharing), with the weights as float64 constants: evaluation needs no
torch. The expression is a function of the FULL densities ``x1[M]``, ``x2[M]``
and the time ``t``:

.. math::

    V(t, x_1, x_2) = W(T - t, P x_1, P x_2), \\qquad
    P x = (x_1, \\dots, x_{M-1}, 1 - \\textstyle\\sum_{k<M} x_k),

where ``W`` is the network's value in reduced coordinates (:mod:`pinn.coords`)
and, with ``terminal="exact"``, the payoff ``g`` of the game's
``swarmocp.symbolic(game).payoffs`` is evaluated at ``P x``. On the simplex
``P x = x``, so the value is the torch one; off it, ``V`` depends on ``x`` only
through ``x[:M-1]``, so CasADi's derivative ``dV/dx`` is exactly the lifted
costate ``(dV/dr, 0)`` of :func:`pinn.coords.lift_gradient` that
:meth:`PINNModel.value_and_grad` returns. Time enters as ``tau = T - t``
without clipping (``PINNModel`` clips ``tau`` to ``[0, T]``): the functions are
meant for ``t`` in ``[0, T]``.

The control laws are the game's own CasADi functions (``switching``,
``bang_bang``, ``smoothed_control`` of :func:`swarmocp.symbolic`), applied to
each player's own costate ``u_j = law(x_j, grad_{x_j} V_j)``, as
:func:`pinn.residual.nash_controls` does.

Why not a library. ``l4casadi`` wraps the torch module as an external
function that calls a compiled libtorch at every evaluation (a C++ build
against the installed torch; float32 traced graphs); the result is not a pure
CasADi graph, cannot be saved with ``Function.save`` alone and does not give
float64 agreement to 1e-10. ``torch2casadi`` (early development) goes through an
ONNX export (extra ``onnx``/``onnxscript`` dependencies) and CasADi's ONNX
backend, and converts only a module's ``forward``: the exact terminal
condition, the player symmetry and the reduced coordinates would still have to
be added around it. The MLP is a few matrix products and ``tanh``; writing it
from the parameters keeps the expression exact, serializable and
C-generatable like the rest of :mod:`swarmocp.export`.

Why MX. The law contains the network's gradient, and an NLP solver
differentiates the law once more. With SX every scalar product of the dense
``128 x 128`` layers is a graph node (tens of thousands per evaluation, and a
Jacobian that copies the graph per seed direction); MX keeps a layer as one
dense matrix-vector product whose derivative is again one. On the ten-region
network (128 x 4; ``benchmarks/bench_pinn_casadi.py``, benchmarks/RESULTS.md)
MX evaluates the law about as fast as SX, its Jacobian 2.5-4x faster, and
builds that Jacobian in a fraction of a second where SX takes tens of seconds;
``kind="SX"`` is kept for comparison.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from torch import nn

from swarmocp._io import sha256_file
from swarmocp.export import c_prefix, write_function_set
from swarmocp.symbolic import symbolic

from .network import MLP, ValueNetwork

__all__ = ["casadi_policy", "casadi_value", "casadi_value_and_grad", "export_policy"]

KINDS = ("MX", "SX")

#: Version of the ``manifest.json`` that :func:`export_policy` writes (docs/outputs.md).
POLICY_MANIFEST_VERSION = 1


def _network(model: Any) -> ValueNetwork:
    net = getattr(model, "network", model)
    if not isinstance(net, ValueNetwork):
        raise TypeError(f"`model` must be a PINNModel or a ValueNetwork; got "
                        f"{type(model).__name__}")
    mlp = net.mlp
    if type(mlp) is not MLP or not all(type(lin) is nn.Linear for lin in [*mlp.hidden, mlp.out]):
        # The expression below mirrors MLP.forward; a different module needs its own.
        raise TypeError(f"the network's MLP must be a pinn.network.MLP of nn.Linear layers; got "
                        f"{type(mlp).__name__}")
    return net


def _const(t: Any) -> ca.DM:
    return ca.DM(np.asarray(t.detach().cpu().double().numpy(), dtype=float))


def _mlp_expr(mlp: MLP, inp: Any) -> Any:
    """``mlp.forward`` on one column ``inp`` (n_in x 1): output column (n_out x 1)."""
    h = (inp - _const(mlp.shift).reshape((-1, 1))) / _const(mlp.scale).reshape((-1, 1))
    for lin in mlp.hidden:
        h = ca.tanh(ca.mtimes(_const(lin.weight), h) + _const(lin.bias).reshape((-1, 1)))
    return ca.mtimes(_const(mlp.out.weight), h) + _const(mlp.out.bias).reshape((-1, 1))


def _symbols(model: Any, kind: str) -> tuple[ValueNetwork, Any, Any, Any, Any]:
    if kind not in KINDS:
        raise ValueError(f"`kind` must be one of {KINDS}; got {kind!r}")
    net = _network(model)
    sym = getattr(ca, kind)
    M = net.game.n_vertices
    return net, sym.sym("t"), sym.sym("x1", M), sym.sym("x2", M), sym


def _value_expr(net: ValueNetwork, t: Any, x1: Any, x2: Any) -> Any:
    """``(V1, V2)`` (2 x 1) as a function of the full densities (module docstring)."""
    game = net.game
    m = net.m
    T = float(game.horizon)
    tau = T - t
    r1, r2 = x1[:m], x2[:m]
    if net.share_players:  # V2(x1, x2) = N(x2, x1), pinn.network
        raw = ca.vertcat(_mlp_expr(net.mlp, ca.vertcat(r1, r2, tau)),
                         _mlp_expr(net.mlp, ca.vertcat(r2, r1, tau)))
    else:
        raw = _mlp_expr(net.mlp, ca.vertcat(r1, r2, tau))
    if net.terminal == "soft":
        return raw
    p1 = ca.vertcat(r1, 1.0 - ca.sum1(r1))
    p2 = ca.vertcat(r2, 1.0 - ca.sum1(r2))
    g1, g2 = symbolic(game).payoffs(p1, p2)
    return ca.vertcat(g1, g2) + tau / T * raw


def _functions(model: Any, kind: str, prefix: str = "") -> dict[str, ca.Function]:
    """All four functions from one value expression; ``prefix`` is prepended to their names."""
    net, t, x1, x2, sym = _symbols(model, kind)
    fns = symbolic(net.game)
    V = _value_expr(net, t, x1, x2)
    d1, d2 = ca.jacobian(V, x1), ca.jacobian(V, x2)
    # each player's own costate grad_{x_j} V_j by its own reverse sweep: a law (or one
    # player's output of it) then carries one adjoint of the network per player, not the
    # full Jacobians (their other rows are not needed): cheaper to differentiate (an
    # ad-hoc timing of the four-region NLP gradient: 171 -> 120 ms)
    lam1, lam2 = ca.gradient(V[0], x1), ca.gradient(V[1], x2)
    k = sym.sym("k")
    txx = [t, x1, x2]
    names = ["t", "x1", "x2"]
    return {
        "pinn_value": ca.Function(prefix + "pinn_value", txx, [V], names, ["V"]),
        "pinn_value_and_grad": ca.Function(
            prefix + "pinn_value_and_grad", txx, [V, d1, d2, ca.jacobian(V, t)], names,
            ["V", "dV_dx1", "dV_dx2", "dV_dt"]),
        "pinn_policy": ca.Function(
            prefix + "pinn_policy", txx, [fns.bang_bang(x1, lam1), fns.bang_bang(x2, lam2)],
            names, ["u1", "u2"]),
        "pinn_policy_smooth": ca.Function(
            prefix + "pinn_policy_smooth", [*txx, k],
            [fns.smoothed_control(x1, lam1, k), fns.smoothed_control(x2, lam2, k)],
            [*names, "k"], ["u1", "u2"]),
    }


def casadi_value(model: Any, *, kind: str = "MX") -> ca.Function:
    """The network's values as ``pinn_value(t, x1, x2) -> V``.

    Parameters
    ----------
    model : PINNModel or ValueNetwork
    kind : {"MX", "SX"}
        CasADi expression type (module docstring: MX is the faster one).

    Returns
    -------
    casadi.Function
        Inputs ``t`` (1 x 1), ``x1``, ``x2`` (M x 1); output ``V`` (2 x 1).
    """
    net, t, x1, x2, _ = _symbols(model, kind)
    return ca.Function("pinn_value", [t, x1, x2], [_value_expr(net, t, x1, x2)],
                       ["t", "x1", "x2"], ["V"])


def casadi_value_and_grad(model: Any, *, kind: str = "MX") -> ca.Function:
    """Values and derivatives as ``pinn_value_and_grad(t, x1, x2)``.

    Outputs ``V`` (2 x 1), ``dV_dx1``, ``dV_dx2`` (2 x M; row ``i`` is
    ``grad V_{i+1}``, last column 0 as in :meth:`PINNModel.value_and_grad`)
    and ``dV_dt`` (2 x 1).
    """
    return _functions(model, kind)["pinn_value_and_grad"]


def casadi_policy(model: Any, *, smooth: bool, kind: str = "MX") -> ca.Function:
    """Both players' feedback laws from their own value gradients.

    Parameters
    ----------
    model : PINNModel or ValueNetwork
    smooth : bool
        False: ``pinn_policy(t, x1, x2) -> (u1, u2)`` with the game's
        ``bang_bang`` law (equal to :meth:`PINNModel.control`). True:
        ``pinn_policy_smooth(t, x1, x2, k) -> (u1, u2)`` with the game's
        ``smoothed_control`` of sharpness ``k`` (tends to the bang-bang law as
        ``k`` grows, away from switching surfaces).
    kind : {"MX", "SX"}

    Returns
    -------
    casadi.Function
        Controls ``u1``, ``u2`` (E x 1).
    """
    if not isinstance(smooth, bool):
        raise ValueError(f"`smooth` must be True or False; got {smooth!r}")
    return _functions(model, kind)["pinn_policy_smooth" if smooth else "pinn_policy"]


def export_policy(model: Any, out_dir: str | Path, *, model_path: str | Path | None = None,
                  kind: str = "MX") -> dict[str, Any]:
    """Write the model's four CasADi functions to ``out_dir``.

    Files written (docs/outputs.md, ``swarmocp export-policy``):

    - ``pinn_value.casadi``, ``pinn_value_and_grad.casadi``, ``pinn_policy.casadi``,
      ``pinn_policy_smooth.casadi``: ``casadi.Function.load`` gives them back;
    - ``<case>_pinn_policy.c`` and ``.h``: their C code, symbols
      ``<case>_<function>`` (CasADi's calling convention, as :mod:`swarmocp.export`);
    - ``game.toml`` and ``manifest.json`` (inputs and outputs with shapes, the
      model file's SHA-256, the network's settings).

    Existing files of the same names are overwritten (as ``swarmocp export``);
    other files are left alone. Returns the manifest.

    Parameters
    ----------
    model : PINNModel
    out_dir : path
        Created if missing; must not be an existing file.
    model_path : path, optional
        The model file the model was loaded from (hashed into the manifest).
    kind : {"MX", "SX"}
    """
    from swarmocp._version import __version__

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"`out_dir` {str(out)!r} exists and is not a directory")
    net = _network(model)
    game = net.game
    base = c_prefix(game)  # before anything is created
    prefix = base + "_"
    cname = f"{base}_pinn_policy"
    fns = _functions(model, kind)
    prefixed = _functions(model, kind, prefix)
    dtype = str(next(net.parameters()).dtype).removeprefix("torch.")
    manifest: dict[str, Any] = {
        "version": POLICY_MANIFEST_VERSION, "swarmocp_version": __version__, "game": game.name,
        "model": None if model_path is None else str(model_path),
        "model_sha256": None if model_path is None else sha256_file(model_path),
        "network": {"width": net.mlp.out.in_features, "depth": len(net.mlp.hidden),
                    "terminal": net.terminal, "share_players": net.share_players,
                    "dtype": dtype},
        "kind": kind, "c_source": f"{cname}.c", "c_header": f"{cname}.h", "c_prefix": prefix,
        "functions": {}}
    return write_function_set(out, fns, prefixed, cname=cname, prefix=prefix,
                              manifest=manifest, game=game)
