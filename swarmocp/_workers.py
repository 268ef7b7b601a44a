"""Worker processes of the project's process pools: how many, and one BLAS thread each."""

from __future__ import annotations

import os
from typing import Any

__all__ = ["available_cores", "limit_threads"]

_LIMITS: list[Any] = []


def limit_threads() -> None:
    """Pool initializer: one BLAS/OpenMP thread in this worker.

    The workers' matrices are tiny, and idle BLAS threads spinning beside the other
    workers cost about 10 % of the throughput on a 2-core machine.
    """
    from threadpoolctl import threadpool_limits

    _LIMITS.append(threadpool_limits(limits=1))  # kept: the limit lasts as long as it lives


def available_cores() -> int:
    """CPU cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)
