"""The game's formulas, written once for every array backend (docs/model.md, "Dynamics").

Everything that defines the game — dynamics, switching functions,
Hamiltonians, costate equations, bang-bang and smoothed control laws,
Boltzmann payoffs and their gradients — is written here, once, in terms of
the graph's edge data (source-selection matrix ``S`` and incidence matrix
``D``) and a handful of backend primitives (:class:`Ops`). The CasADi layer
(:mod:`swarmocp.symbolic`), numpy batch evaluation, the torch HJI residual
(:mod:`pinn`) and the DQN environment (:mod:`nashq`) all instantiate
:class:`GameAlgebra` with their own :class:`Ops`; no case has its own copy.

Arrays use the row convention: a density is ``x[..., M]``, a control
``u[..., E]``, a costate ``lam[..., M]``. In matrix form

.. math::

    \\dot x = D (u \\odot S x), \\qquad
    \\sigma = (S x) \\odot (D^\\top \\lambda), \\qquad
    \\dot\\lambda = -S^\\top (u \\odot D^\\top \\lambda),

which is the paper's ``dx/dt = sum_e u_e B_e x`` with ``B_e = D[:, e] S[e, :]``.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

__all__ = ["GameAlgebra", "NumpyOps", "Ops"]


class Ops(Protocol):
    """The primitives a backend supplies. Reductions run over the last axis and keep it."""

    def const(self, a: np.ndarray) -> Any: ...
    def exp(self, a: Any) -> Any: ...
    def tanh(self, a: Any) -> Any: ...
    def sum(self, a: Any) -> Any: ...
    def max(self, a: Any) -> Any: ...
    def positive_select(self, cond: Any, if_pos: Any, otherwise: Any) -> Any: ...


class NumpyOps:
    """numpy backend for :class:`GameAlgebra` (batched over leading axes)."""

    def const(self, a: np.ndarray) -> np.ndarray:
        return np.asarray(a, dtype=float)

    def row(self, a: np.ndarray) -> np.ndarray:
        return np.asarray(a, dtype=float)  # (E,) broadcasts over any batch, keeps (E,) inputs

    def exp(self, a: np.ndarray) -> np.ndarray:
        return np.exp(a)

    def tanh(self, a: np.ndarray) -> np.ndarray:
        return np.tanh(a)

    def sum(self, a: np.ndarray) -> np.ndarray:
        return np.sum(a, axis=-1, keepdims=True)

    def max(self, a: np.ndarray) -> np.ndarray:
        return np.max(a, axis=-1, keepdims=True)

    def positive_select(self, cond: np.ndarray, if_pos: Any, otherwise: Any) -> np.ndarray:
        return np.where(cond > 0, if_pos, otherwise)


class GameAlgebra:
    """The game's formulas over one backend.

    Parameters
    ----------
    game : SwarmGame
        The game whose edge data and temperature are used.
    ops : Ops
        Backend primitives (:class:`NumpyOps`, the CasADi ops of
        :mod:`swarmocp.symbolic`, the torch ops of :mod:`pinn`).
    """

    def __init__(self, game: Any, ops: Ops) -> None:
        g = game.graph
        self.ops = ops
        self.alpha = float(game.alpha)
        self.S_T = ops.const(g.source_matrix.T)  # (M, E): x @ S_T = S x
        self.S = ops.const(g.source_matrix)  # (E, M)
        self.D = ops.const(g.incidence)  # (M, E): lam @ D = D^T lam
        self.D_T = ops.const(g.incidence.T)  # (E, M)
        # Per-edge bounds as a row: ``(1, E)`` by default (CasADi row vectors, torch
        # batches); a backend may define ``row`` to keep unbatched shapes (numpy: ``(E,)``).
        row = getattr(ops, "row", lambda a: ops.const(a[None, :]))
        self.u_min = row(g.u_min_array)
        self.u_max = row(g.u_max_array)
        self.u_span = row(g.u_max_array - g.u_min_array)

    # ---------------------------------------------------------------- dynamics
    def edge_flux(self, x: Any, u: Any) -> Any:
        """Mass per unit time moved along each edge, ``u_e x_{s(e)}``, shape ``(..., E)``."""
        return (x @ self.S_T) * u

    def dynamics(self, x: Any, u: Any) -> Any:
        """``f(x, u) = sum_e u_e B_e x``, shape ``(..., M)``."""
        return self.edge_flux(x, u) @ self.D_T

    def switching(self, x: Any, lam: Any) -> Any:
        """Switching functions ``sigma_e = x_{s(e)} (lam_{t(e)} - lam_{s(e)})``, ``(..., E)``."""
        return (x @ self.S_T) * (lam @ self.D)

    def hamiltonian(self, x: Any, lam: Any, u: Any) -> Any:
        """``H = lam . f(x, u) = sum_e u_e sigma_e``, shape ``(..., 1)``."""
        return self.ops.sum(u * self.switching(x, lam))

    def costate_rhs(self, lam: Any, u: Any) -> Any:
        """``dlam/dt = -dH/dx = -sum_e u_e B_e^T lam``, shape ``(..., M)``."""
        return -((lam @ self.D) * u) @ self.S

    # ---------------------------------------------------------------- control laws
    def bang_bang(self, sigma: Any) -> Any:
        """Maximizer of ``H``: ``u_max`` where ``sigma > 0``, else ``u_min``."""
        return self.ops.positive_select(sigma, self.u_max + 0 * sigma, self.u_min + 0 * sigma)

    def smoothed(self, sigma: Any, sharpness: Any) -> Any:
        """Smoothed bang-bang law ``u_min + (u_max - u_min) (1 + tanh(k sigma)) / 2``."""
        return self.u_min + self.u_span * 0.5 * (1.0 + self.ops.tanh(sharpness * sigma))

    def smoothed_dsigma(self, sigma: Any, sharpness: Any) -> Any:
        """Derivative of :meth:`smoothed` with respect to ``sigma``."""
        th = self.ops.tanh(sharpness * sigma)
        return self.u_span * 0.5 * sharpness * (1.0 - th * th)

    # ---------------------------------------------------------------- payoffs
    def boltzmann(self, w: Any) -> Any:
        """Boltzmann operator ``S_a(w) = sum_j w_j e^{a w_j} / sum_j e^{a w_j}``, ``(..., 1)``."""
        p = self.softmax(w)
        return self.ops.sum(w * p)

    def softmax(self, w: Any) -> Any:
        z = self.ops.exp(self.alpha * (w - self.ops.max(w)))
        return z / self.ops.sum(z)

    def boltzmann_grad(self, w: Any) -> Any:
        """``dS_a/dw_j = softmax_j(a w) [1 + a (w_j - S_a(w))]`` (the paper's Eq. for grad S)."""
        return self.boltzmann_and_grad(w)[1]

    def boltzmann_and_grad(self, w: Any) -> tuple[Any, Any]:
        """``(S_a(w), grad S_a(w))`` from one softmax (shapes ``(..., 1)`` and ``(..., M)``)."""
        p = self.softmax(w)
        s = self.ops.sum(w * p)
        return s, p * (1.0 + self.alpha * (w - s))

    def payoffs(self, x1: Any, x2: Any) -> tuple[Any, Any]:
        """Terminal payoffs ``g_1 = S_a(x1 - x2)``, ``g_2 = S_a(x2 - x1)``, each ``(..., 1)``."""
        return self.boltzmann(x1 - x2), self.boltzmann(x2 - x1)

    def own_payoff_gradients(self, x1: Any, x2: Any) -> tuple[Any, Any]:
        """``(grad_{x1} g_1, grad_{x2} g_2)``: each player's terminal costate ``lam_i(T)``."""
        return self.boltzmann_grad(x1 - x2), self.boltzmann_grad(x2 - x1)

    def payoff_gradients(self, x1: Any, x2: Any) -> tuple[Any, Any, Any, Any]:
        """``(dg1/dx1, dg1/dx2, dg2/dx1, dg2/dx2)``, each ``(..., M)``."""
        a = self.boltzmann_grad(x1 - x2)
        b = self.boltzmann_grad(x2 - x1)
        return a, -a, -b, b
