"""Torch backend for :class:`swarmocp.algebra.GameAlgebra`.

The HJI residual never writes a formula of its own: it instantiates the
game's single :class:`~swarmocp.algebra.GameAlgebra` with these primitives, so
dynamics, switching functions, Hamiltonians, the bang-bang law and the
Boltzmann payoffs are the very ones the CasADi and numpy layers use.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
import torch

from swarmocp.algebra import GameAlgebra

__all__ = ["TorchOps", "torch_algebra"]


class TorchOps:
    """Torch primitives; reductions run over the last axis and keep it.

    Parameters
    ----------
    device : torch.device or str
        Where constants are placed (CPU by default).
    dtype : torch.dtype
        Floating type of constants.
    """

    def __init__(self, device: torch.device | str = "cpu",
                 dtype: torch.dtype = torch.float32) -> None:
        self.device = torch.device(device)
        self.dtype = dtype

    def const(self, a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(a, dtype=float), dtype=self.dtype, device=self.device)

    def exp(self, a: torch.Tensor) -> torch.Tensor:
        return torch.exp(a)

    def tanh(self, a: torch.Tensor) -> torch.Tensor:
        return torch.tanh(a)

    def sum(self, a: torch.Tensor) -> torch.Tensor:
        return torch.sum(a, dim=-1, keepdim=True)

    def max(self, a: torch.Tensor) -> torch.Tensor:
        return torch.amax(a, dim=-1, keepdim=True)

    def positive_select(self, cond: torch.Tensor, if_pos: Any, otherwise: Any) -> torch.Tensor:
        return torch.where(cond > 0, if_pos, otherwise)


@lru_cache(maxsize=64)
def _cached(game: Any, device: str, dtype: torch.dtype) -> GameAlgebra:
    return GameAlgebra(game, TorchOps(device, dtype))


def torch_algebra(game: Any, device: torch.device | str = "cpu",
                  dtype: torch.dtype = torch.float32) -> GameAlgebra:
    """The game's :class:`~swarmocp.algebra.GameAlgebra` over torch (cached per device, dtype)."""
    return _cached(game, str(torch.device(device)), dtype)
