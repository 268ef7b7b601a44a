"""The expected Boltzmann payoff against a mixture, and its gradient (compiled).

``phi(x) = sum_j w_j S_a(x - y_j)`` with ``S_a(v) = sum_k v_k p_k``, ``p = softmax(a v)``,
and ``grad phi(x) = sum_j w_j p_j (1 + a (x - y_j - S_a(x - y_j)))`` (docs/model.md,
"Payoffs"; the formulas are :class:`swarmocp.algebra.GameAlgebra`'s ``boltzmann_and_grad``,
which tests/test_compiled_payoff.py checks this kernel against). The ground truth
evaluates ``phi`` tens of thousands of times per solve on a few points at a time, where
numpy's cost is its per-call overhead.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import kernel

__all__ = ["mixture"]


@kernel
def mixture(X, Y, w, alpha):
    """``(phi(x_n), grad phi(x_n))`` for each row of ``X`` (N, M): values (N,), gradients
    (N, M); ``Y`` (J, M) the opponent's final states, ``w`` (J,) their probabilities,
    ``alpha`` the temperature."""
    N, M = X.shape
    J = Y.shape[0]
    v = np.zeros(N)
    G = np.zeros((N, M))
    d = np.empty(M)
    p = np.empty(M)
    for n in range(N):
        for j in range(J):
            top = -math.inf
            for m in range(M):
                d[m] = X[n, m] - Y[j, m]
                top = max(top, d[m])
            z = 0.0
            for m in range(M):
                p[m] = math.exp(alpha * (d[m] - top))
                z += p[m]
            s = 0.0
            for m in range(M):
                p[m] /= z
                s += d[m] * p[m]
            v[n] += w[j] * s
            for m in range(M):
                G[n, m] += w[j] * (p[m] * (1.0 + alpha * (d[m] - s)))
    return v, G
