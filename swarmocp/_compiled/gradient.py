"""Exact payoff gradients of piecewise-constant controls on a fixed grid (compiled).

For controls ``u_k`` on intervals ``[t_k, t_{k+1}]`` (length ``h_k``) the final state is
``x(T) = P_{K-1} ... P_0 x0`` with ``P_k = expm(h_k A(u_k))``, and the derivative of a
terminal payoff with gradient ``lam_T`` with respect to ``u_{k,e}`` is
``int_k sigma_e dt``, ``sigma_e = x_s(t) (lam_t(e)(t) - lam_s(e)(t))``, integrated by
three-node Gauss-Legendre quadrature (docs/model.md, "Dynamics"). The states and
costates at the nodes are vector actions of the sparse generator
(:func:`~swarmocp._compiled.flows.apply_fwd`, exact to rounding), chained through the
nodes of each interval; no matrix is formed. The payoff itself is the caller's (it is
evaluated between :func:`grid_forward` and :func:`grid_gradient`).
"""

from __future__ import annotations

import numpy as np

from ._jit import kernel
from .flows import ORDER, apply_back, apply_fwd

__all__ = ["grid_forward", "grid_gradient"]


@kernel
def grid_forward(src, tgt, h, u, x0, nodes):
    """The states on the grid ``xs`` (K + 1, M) and at the interval nodes ``xi`` (3, K, M)
    (``x(t_k + nodes_j h_k)``, nodes increasing in ``(0, 1)``)."""
    K = u.shape[0]
    M = x0.shape[0]
    V = np.empty((ORDER + 1, M))
    xs = np.empty((K + 1, M))
    xi = np.empty((3, K, M))
    x = x0.copy()
    xs[0] = x
    for k in range(K):
        prev = 0.0
        for j in range(3):
            apply_fwd(src, tgt, u[k], (nodes[j] - prev) * h[k], x, V)
            xi[j, k] = x
            prev = nodes[j]
        apply_fwd(src, tgt, u[k], (1.0 - prev) * h[k], x, V)
        xs[k + 1] = x
    return xs, xi


@kernel
def grid_gradient(src, tgt, h, u, xi, lam_T, nodes, weights):
    """The gradient (K, E) of the payoff with terminal gradient ``lam_T`` (see the module),
    from the node states ``xi`` of :func:`grid_forward`."""
    K, E = u.shape
    M = lam_T.shape[0]
    V = np.empty((ORDER + 1, M))
    lam = lam_T.copy()
    grad = np.zeros((K, E))
    for k in range(K - 1, -1, -1):
        nxt = 1.0
        for j in range(2, -1, -1):
            apply_back(src, tgt, u[k], (nxt - nodes[j]) * h[k], lam, V)
            for e in range(E):
                s = src[e]
                grad[k, e] += weights[j] * xi[j, k, s] * (lam[tgt[e]] - lam[s])
            nxt = nodes[j]
        apply_back(src, tgt, u[k], nxt * h[k], lam, V)
        for e in range(E):
            grad[k, e] *= h[k]
    return grad
