"""The value network ``(x1, x2, tau) -> (V1, V2)`` and its exact input gradients.

Inputs are the reduced simplex coordinates of both swarms and the
time-to-go ``tau = T - t`` (:mod:`pinn.coords`), each affinely scaled to
``[-1, 1]``. The HJI residual needs ``grad V`` for every sample and the
loss then needs its gradient with respect to the weights. Rather than
calling ``torch.autograd.grad(create_graph=True)`` (generic, and on a CPU
dominated by graph bookkeeping for these tiny layers) the MLP computes its
input gradients with an explicit reverse sweep, ``K`` adjoints for ``K``
outputs; the result is an ordinary differentiable expression, so one
``loss.backward()`` trains through it. Tests check it against autograd.

The terminal condition ``V_i(z, tau=0) = g_i(z)`` is either learned
(``terminal="soft"``: ``V = N``, with a boundary loss) or exact by
construction (``terminal="exact"``: ``V = g + (tau / T) N``).
With ``share_players=True`` one scalar network serves both players through
the game's player symmetry ``V_2(x1, x2) = V_1(x2, x1)`` (both swarms share
the graph and ``g_2(x1, x2) = g_1(x2, x1)`` for every :class:`SwarmGame`).
"""

from __future__ import annotations

import itertools
from typing import Any, NamedTuple

import torch
from torch import nn

from .coords import lift_gradient, reduce_gradient, to_reduced
from .ops import torch_algebra

__all__ = ["MLP", "FunctionValue", "ValueEval", "ValueNetwork"]

TERMINAL_MODES = ("exact", "soft")


class MLP(nn.Module):
    """``tanh`` multilayer perceptron with fixed input scaling and explicit input gradients.

    Parameters
    ----------
    n_in, n_out : int
        Input and output sizes.
    width, depth : int
        Hidden layer size and number of hidden layers.
    shift, scale : sequence of float, length ``n_in``
        The network sees ``(inp - shift) / scale``.
    """

    def __init__(self, n_in: int, n_out: int, width: int, depth: int,
                 shift: list[float], scale: list[float]) -> None:
        super().__init__()
        sizes = [n_in] + [width] * depth
        self.hidden = nn.ModuleList(nn.Linear(a, b) for a, b in itertools.pairwise(sizes))
        self.out = nn.Linear(width, n_out)
        for lin in [*self.hidden, self.out]:
            nn.init.xavier_normal_(lin.weight)
            nn.init.zeros_(lin.bias)
        self.register_buffer("shift", torch.tensor(shift, dtype=torch.float32))
        self.register_buffer("scale", torch.tensor(scale, dtype=torch.float32))

    def forward(self, inp: torch.Tensor) -> torch.Tensor:
        h = (inp - self.shift) / self.scale
        for lin in self.hidden:
            h = torch.tanh(lin(h))
        return self.out(h)

    def forward_with_grad(self, inp: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Outputs ``(N, K)`` and input gradients ``(N, K, n_in)`` (differentiable)."""
        h = (inp - self.shift) / self.scale
        acts = []
        for lin in self.hidden:
            h = torch.tanh(lin(h))
            acts.append(h)
        out = self.out(h)
        delta = self.out.weight.unsqueeze(0).expand(inp.shape[0], -1, -1)  # (N, K, H)
        for lin, a in zip(reversed(self.hidden), reversed(acts), strict=True):
            delta = (delta * (1.0 - a * a).unsqueeze(1)) @ lin.weight
        return out, delta / self.scale


class ValueEval(NamedTuple):
    """Both values and their derivatives on a batch of ``N`` points.

    Attributes
    ----------
    value : Tensor (N, 2)
        ``(V1, V2)``.
    lam1, lam2 : Tensor (N, 2, M)
        ``lam1[:, i]`` is ``grad_{x1} V_{i+1}`` and ``lam2[:, i]`` is
        ``grad_{x2} V_{i+1}`` as full costates (last entry 0, see
        :func:`pinn.coords.lift_gradient`).
    dtau : Tensor (N, 2)
        ``dV_i / dtau`` (time-to-go; ``dV/dt = -dV/dtau``).
    """

    value: torch.Tensor
    lam1: torch.Tensor
    lam2: torch.Tensor
    dtau: torch.Tensor


class ValueNetwork(nn.Module):
    """Feedback Nash values of both players for one game.

    Parameters
    ----------
    game : SwarmGame
        Supplies ``M``, ``T`` and (for ``terminal="exact"``) the payoffs.
    width, depth : int
        MLP size (the paper: 64 x 3; 128 x 5 for ten regions).
    terminal : {"exact", "soft"}
        How ``V(z, T) = g(z)`` holds (module docstring).
    share_players : bool
        One scalar network for both players via the player symmetry.
    """

    def __init__(self, game: Any, *, width: int = 64, depth: int = 3, terminal: str = "exact",
                 share_players: bool = False) -> None:
        super().__init__()
        if terminal not in TERMINAL_MODES:
            raise ValueError(f"`terminal` must be one of {TERMINAL_MODES}; got {terminal!r}")
        for key, v in (("width", width), ("depth", depth)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"`{key}` must be a positive integer; got {v!r}")
        self.game = game
        self.terminal = terminal
        self.share_players = bool(share_players)
        m = game.n_vertices - 1
        self.m = m
        T = float(game.horizon)
        n_in = 2 * m + 1
        shift = [0.5] * (2 * m) + [T / 2]
        scale = [0.5] * (2 * m) + [T / 2]
        self.mlp = MLP(n_in, 1 if share_players else 2, width, depth, shift, scale)

    def _inputs(self, x1: torch.Tensor, x2: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
        return torch.cat([to_reduced(x1), to_reduced(x2), tau], dim=-1)

    def _raw(self, x1: torch.Tensor, x2: torch.Tensor, tau: torch.Tensor,
             with_grad: bool) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Network part ``N`` (N, 2) and its gradient wrt ``(r1, r2, tau)`` (N, 2, 2m+1)."""
        m = self.m
        if not self.share_players:
            inp = self._inputs(x1, x2, tau)
            if not with_grad:
                return self.mlp(inp), None
            return self.mlp.forward_with_grad(inp)
        n = x1.shape[0]
        inp = torch.cat([self._inputs(x1, x2, tau), self._inputs(x2, x1, tau)], dim=0)
        if not with_grad:
            out = self.mlp(inp)
            return torch.cat([out[:n], out[n:]], dim=-1), None
        out, g = self.mlp.forward_with_grad(inp)
        ga, gb = g[:n, 0], g[n:, 0]
        # V2(x1, x2) = N(x2, x1): swap the two state blocks of its gradient.
        gb = torch.cat([gb[:, m:2 * m], gb[:, :m], gb[:, 2 * m:]], dim=-1)
        return torch.cat([out[:n], out[n:]], dim=-1), torch.stack([ga, gb], dim=1)

    def forward(self, x1: torch.Tensor, x2: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
        """``(V1, V2)``, shape ``(N, 2)``, for densities ``(N, M)`` and ``tau`` ``(N, 1)``."""
        raw, _ = self._raw(x1, x2, tau, with_grad=False)
        if self.terminal == "soft":
            return raw
        alg = torch_algebra(self.game, x1.device, x1.dtype)
        g1, g2 = alg.payoffs(x1, x2)
        return torch.cat([g1, g2], dim=-1) + tau / self.game.horizon * raw

    def evaluate(self, x1: torch.Tensor, x2: torch.Tensor, tau: torch.Tensor) -> ValueEval:
        """Values, costates and time derivatives on a batch (see :class:`ValueEval`)."""
        m = self.m
        raw, g = self._raw(x1, x2, tau, with_grad=True)
        d1, d2, dt = g[..., :m], g[..., m:2 * m], g[..., 2 * m]
        if self.terminal == "soft":
            value = raw
        else:
            alg = torch_algebra(self.game, x1.device, x1.dtype)
            T = self.game.horizon
            s = (tau / T).unsqueeze(-1)  # (N, 1, 1)
            g1, g2 = alg.payoffs(x1, x2)
            a11, a12, a21, a22 = alg.payoff_gradients(x1, x2)
            G1 = torch.stack([reduce_gradient(a11), reduce_gradient(a21)], dim=1)
            G2 = torch.stack([reduce_gradient(a12), reduce_gradient(a22)], dim=1)
            value = torch.cat([g1, g2], dim=-1) + tau / T * raw
            d1 = G1 + s * d1
            d2 = G2 + s * d2
            dt = raw / T + tau / T * dt
        return ValueEval(value=value, lam1=lift_gradient(d1), lam2=lift_gradient(d2), dtau=dt)


class FunctionValue:
    """Any differentiable ``fn(x1, x2, tau) -> (N, 2)`` as a value model, via autograd.

    Gradients are taken in reduced coordinates through :func:`pinn.coords.to_full`,
    exactly as the network's are, so the HJI residual treats both alike. Used for
    closed-form values (tests) and as the autograd reference for
    :meth:`ValueNetwork.evaluate`.
    """

    def __init__(self, fn: Any) -> None:
        self.fn = fn

    def __call__(self, x1: torch.Tensor, x2: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
        return self.fn(x1, x2, tau)

    def evaluate(self, x1: torch.Tensor, x2: torch.Tensor, tau: torch.Tensor) -> ValueEval:
        from .coords import to_full

        r1 = to_reduced(x1).detach().requires_grad_(True)
        r2 = to_reduced(x2).detach().requires_grad_(True)
        t = tau.detach().requires_grad_(True)
        v = self.fn(to_full(r1), to_full(r2), t)
        rows = []
        for i in range(2):
            g = torch.autograd.grad(v[:, i].sum(), (r1, r2, t), create_graph=True)
            rows.append(g)
        lam1 = torch.stack([lift_gradient(rows[i][0]) for i in range(2)], dim=1)
        lam2 = torch.stack([lift_gradient(rows[i][1]) for i in range(2)], dim=1)
        dtau = torch.cat([rows[i][2] for i in range(2)], dim=-1)
        return ValueEval(value=v, lam1=lam1, lam2=lam2, dtau=dtau)
