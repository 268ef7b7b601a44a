"""The one compilation setting of every kernel (numba, cached on disk)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba

__all__ = ["kernel"]

F = TypeVar("F", bound=Callable[..., Any])


def kernel(fn: F) -> F:
    """Compile ``fn`` with numba in nopython mode, cached on disk (one compilation per
    machine and signature), without fast-math (IEEE semantics: the kernels' results are
    bounds and must round as written)."""
    return numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")(fn)
