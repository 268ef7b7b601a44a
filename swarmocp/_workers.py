"""Worker processes of the project's process pools: how many, and one BLAS thread each."""

from __future__ import annotations

import os
from typing import Any

__all__ = ["available_cores", "limit_threads", "stop_pool"]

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


def stop_pool(pool: Any) -> None:
    """Stop a ``ProcessPoolExecutor`` now (on an interrupt): cancel what is queued and
    terminate its worker processes, whose running tasks are lost.

    ``shutdown(wait=False)`` alone leaves the running workers, and with them the
    forkserver, alive after this process exits (measured: 85 minutes, until killed).
    ``terminate_workers`` exists from Python 3.14; before, the executor's process table.
    """
    terminate = getattr(pool, "terminate_workers", None)
    if terminate is not None:
        terminate()
        return
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(timeout=5)
