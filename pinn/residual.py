"""The HJI residual of both players, a pure function of (value model, game, points).

With time-to-go ``tau = T - t`` the feedback Nash values satisfy
(docs/model.md, "Feedback Nash (HJI)")

.. math::

    -\\partial_\\tau V_i + H(x_1, \\nabla_{x_1} V_i, u_1^*) + H(x_2, \\nabla_{x_2} V_i, u_2^*) = 0,
    \\qquad u_j^* = \\text{bang\\_bang}(\\sigma(x_j, \\nabla_{x_j} V_j)),

where ``H(x, lam, u) = sum_e u_e sigma_e(x, lam)``. Every formula comes from
the game's :class:`~swarmocp.algebra.GameAlgebra` over torch; nothing here is
specific to a case. For the player's own term the bang-bang control makes
``H`` equal to ``sum_e max(u_min sigma_e, u_max sigma_e)``, continuous in
``lam``; the controls are detached (they are piecewise constant, so this is
the exact derivative wherever it exists).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import torch

from .network import ValueEval
from .ops import torch_algebra

__all__ = ["HJIResidual", "hji_residual", "nash_controls"]


class HJIResidual(NamedTuple):
    """Residual ``(N, 2)``, the evaluation it came from, and both players' controls ``(N, E)``."""

    residual: torch.Tensor
    eval: ValueEval
    u1: torch.Tensor
    u2: torch.Tensor


def nash_controls(game: Any, ev: ValueEval, x1: torch.Tensor,
                  x2: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Each player's bang-bang control from its own value gradient, ``(N, E)`` each."""
    alg = torch_algebra(game, x1.device, x1.dtype)
    u1 = alg.bang_bang(alg.switching(x1, ev.lam1[:, 0].detach()))
    u2 = alg.bang_bang(alg.switching(x2, ev.lam2[:, 1].detach()))
    return u1, u2


def hji_residual(model: Any, game: Any, x1: torch.Tensor, x2: torch.Tensor,
                 tau: torch.Tensor) -> HJIResidual:
    """HJI residual of both players at ``N`` points.

    Parameters
    ----------
    model
        Anything with ``evaluate(x1, x2, tau) -> ValueEval``
        (:class:`~pinn.network.ValueNetwork`, :class:`~pinn.network.FunctionValue`).
    game : SwarmGame
    x1, x2 : Tensor (N, M)
        Densities.
    tau : Tensor (N, 1)
        Time-to-go.
    """
    alg = torch_algebra(game, x1.device, x1.dtype)
    ev = model.evaluate(x1, x2, tau)
    u1, u2 = nash_controls(game, ev, x1, x2)
    cols = []
    for i in range(2):
        h = alg.hamiltonian(x1, ev.lam1[:, i], u1) + alg.hamiltonian(x2, ev.lam2[:, i], u2)
        cols.append(-ev.dtau[:, i:i + 1] + h)
    return HJIResidual(residual=torch.cat(cols, dim=-1), eval=ev, u1=u1, u2=u2)
