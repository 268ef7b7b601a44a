"""Reduced simplex coordinates and their chain rule (done once, here).

A density ``x`` on the simplex has ``M - 1`` free coordinates. The network
sees ``r = x[:M-1]`` and recovers ``x[M-1] = 1 - sum(r)``. For a function
``V(r) = W(x(r))``,

.. math:: \\partial V / \\partial r_k = \\partial W / \\partial x_k - \\partial W / \\partial x_M,

and conversely a reduced gradient lifts to the full costate
``lam = (dV/dr_1, ..., dV/dr_{M-1}, 0)``. The lift is one representative of
the costate class: the game only sees differences ``lam_t - lam_s``
(``B_e^T 1 = 0``), which the two representations share exactly.
"""

from __future__ import annotations

import torch

__all__ = ["lift_gradient", "reduce_gradient", "to_full", "to_reduced"]


def to_reduced(x: torch.Tensor) -> torch.Tensor:
    """Densities ``(..., M)`` to reduced coordinates ``(..., M-1)``."""
    return x[..., :-1]


def to_full(r: torch.Tensor) -> torch.Tensor:
    """Reduced coordinates ``(..., M-1)`` to densities ``(..., M)`` (last entry ``1 - sum r``)."""
    return torch.cat([r, 1.0 - r.sum(dim=-1, keepdim=True)], dim=-1)


def reduce_gradient(grad_x: torch.Tensor) -> torch.Tensor:
    """Full-coordinate gradient ``(..., M)`` to the reduced one ``(..., M-1)``."""
    return grad_x[..., :-1] - grad_x[..., -1:]


def lift_gradient(grad_r: torch.Tensor) -> torch.Tensor:
    """Reduced gradient ``(..., M-1)`` to a full costate ``(..., M)`` with last entry 0."""
    return torch.cat([grad_r, torch.zeros_like(grad_r[..., :1])], dim=-1)
