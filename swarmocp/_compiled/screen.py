"""Screening of many candidate points: the first distinct rows in a given order (compiled)."""

from __future__ import annotations

import numpy as np

from ._jit import kernel

__all__ = ["distinct_rows"]


@kernel
def distinct_rows(X, order, n_max, atol):
    """Indices of the first ``n_max`` rows of ``X`` taken in ``order`` whose max-norm
    distance to every row already taken exceeds ``atol`` (greedy, as a loop would)."""
    M = X.shape[1]
    picked = np.empty(min(n_max, order.shape[0]), dtype=np.int64)
    n = 0
    for k in order:
        if n >= n_max:
            break
        fresh = True
        for j in range(n):
            p = picked[j]
            close = True
            for m in range(M):
                if abs(X[k, m] - X[p, m]) > atol:
                    close = False
                    break
            if close:
                fresh = False
                break
        if fresh:
            picked[n] = k
            n += 1
    return picked[:n].copy()
