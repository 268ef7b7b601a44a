"""Matrix exponentials of small generators and their products (compiled).

``expm`` is scaling and squaring of the Taylor series: the matrix is scaled to
1-norm at most 1/4 and the series summed to order 12 by Horner's rule, so the
truncation error is below 1e-17 relative (the same algorithm, term for term, as
the numpy reference in the tests). The generators of this game are small and
dense per pattern (``M <= 50``), where this is faster than a Padé approximant
with a linear solve and as accurate.

``expm_apply`` is the vector action ``expm(s A) v`` by the same series on
scaled steps, without forming the matrix: what a sweep needs where a flow is
used once.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import kernel

__all__ = ["ORDER", "TAYLOR_ORDER", "apply_back", "apply_fwd", "chain_backward", "chain_forward",
           "evaluate", "expm", "expm_apply",
           "expm_batch", "flow_apply", "norm1", "scaling", "series_back", "series_fwd",
           "step_norm"]

#: Order of the Taylor series on the scaled matrix.
TAYLOR_ORDER = 12

#: Order of the series of a sparse step (``h |A|_1 <= 1/4``).
ORDER = 12

#: ``1 / k`` for the series' terms (a product instead of a division in the inner loops:
#: divisions dominated the sweeps' time; the result differs from ``/ k`` by at most an ulp).
_INV = np.array([0.0] + [1.0 / k for k in range(1, max(ORDER, TAYLOR_ORDER) + 1)])


@kernel
def norm1(A):
    """The 1-norm (largest column sum of absolute values) of a square matrix."""
    M = A.shape[0]
    best = 0.0
    for j in range(M):
        s = 0.0
        for i in range(M):
            s += abs(A[i, j])
        if s > best:
            best = s
    return best


@kernel
def scaling(nrm):
    """Squarings ``s`` such that ``nrm / 2^s <= 1/4``."""
    if nrm > 0.25:
        return math.ceil(math.log2(nrm / 0.25))
    return 0


#: From this size on, the exponentials' matrix products go to BLAS (``@``); below, plain
#: loops (a BLAS call costs more than a 4 x 4 product).
BLAS_MIN_M = 9


@kernel
def _expm_scaled(X, s, out):
    """``out = expm(X 2^s)`` for an already scaled ``X`` (order-12 Horner, ``s`` squarings)."""
    M = X.shape[0]
    R = np.empty((M, M))
    for i in range(M):
        for j in range(M):
            R[i, j] = X[i, j] / TAYLOR_ORDER
        R[i, i] += 1.0
    if M >= BLAS_MIN_M:
        for k in range(TAYLOR_ORDER - 1, 0, -1):
            R = (X @ R) / k
            for i in range(M):
                R[i, i] += 1.0
        for _ in range(s):
            R = R @ R
        out[:, :] = R
        return
    T = np.empty((M, M))
    for k in range(TAYLOR_ORDER - 1, 0, -1):
        # R <- I + X R / k
        for i in range(M):
            for j in range(M):
                acc = 0.0
                for m in range(M):
                    acc += X[i, m] * R[m, j]
                T[i, j] = acc * _INV[k]
            T[i, i] += 1.0
        R, T = T, R
    for _ in range(s):
        for i in range(M):
            for j in range(M):
                acc = 0.0
                for m in range(M):
                    acc += R[i, m] * R[m, j]
                T[i, j] = acc
        R, T = T, R
    out[:, :] = R


@kernel
def expm(A):
    """``expm(A)`` of one square matrix."""
    s = scaling(norm1(A))
    X = A / (2.0 ** s)
    out = np.empty_like(A)
    _expm_scaled(X, s, out)
    return out


@kernel
def expm_batch(A):
    """``expm`` of each matrix of a batch ``(N, M, M)``, all scaled by the batch's largest
    1-norm (as the numpy reference does, so a batch's members agree with each other)."""
    N = A.shape[0]
    nrm = 0.0
    for n in range(N):
        v = norm1(A[n])
        if v > nrm:
            nrm = v
    s = scaling(nrm)
    out = np.empty_like(A)
    c = 2.0 ** s
    for n in range(N):
        _expm_scaled(A[n] / c, s, out[n])
    return out


@kernel
def expm_apply(A, v, t):
    """``expm(t A) v`` without forming the matrix: order-12 Taylor on ``2^s`` steps with
    ``t |A|_1 / 2^s <= 1/4`` (the same truncation as :func:`expm`)."""
    s = scaling(t * norm1(A))
    n = 1 << s
    h = t / n
    M = A.shape[0]
    x = v.copy()
    term = np.empty(M)
    nxt = np.empty(M)
    for _ in range(n):
        for i in range(M):
            term[i] = x[i]
        for k in range(1, TAYLOR_ORDER + 1):
            for i in range(M):
                acc = 0.0
                for m in range(M):
                    acc += A[i, m] * term[m]
                nxt[i] = acc * (h * _INV[k])
            for i in range(M):
                term[i] = nxt[i]
                x[i] += nxt[i]
    return x


@kernel
def flow_apply(A, v, t):
    """``expm(t A) v`` by the cheaper of :func:`expm_apply` (``2^s`` Taylor steps on
    the vector, ``12 2^s M^2`` products) and :func:`expm` (``s`` squarings of the
    matrix, about ``(12 + s) M^3``), ``s`` the squarings that scale ``t |A|_1`` to 1/4:
    the same series, so both are exact up to rounding; long flows cost ``log(t)``, not
    ``t``."""
    M = A.shape[0]
    s = scaling(t * norm1(A))
    if TAYLOR_ORDER * (1 << min(s, 60)) <= (TAYLOR_ORDER + s) * M:
        return expm_apply(A, v, t)
    P = expm(t * A)
    out = np.empty(M)
    for i in range(M):
        acc = 0.0
        for j in range(M):
            acc += P[i, j] * v[j]
        out[i] = acc
    return out


# --------------------------------------------------------------------------- sparse generators
# ``A(rate)`` of a graph with edges ``e = (src_e, tgt_e)``: ``(A x)_t += rate_e x_s``,
# ``(A x)_s -= rate_e x_s``; ``(A^T lam)_s += rate_e (lam_t - lam_s)``. E + M nonzeros.

@kernel
def series_back(src, tgt, rate, v, V):
    """``V[k] = (A^T)^k v / k!`` for ``k = 0..ORDER`` (``A = A(rate)``, sparse)."""
    M = v.shape[0]
    for i in range(M):
        V[0, i] = v[i]
    for k in range(1, ORDER + 1):
        for i in range(M):
            V[k, i] = 0.0
        inv = _INV[k]
        for e in range(src.shape[0]):
            s = src[e]
            V[k, s] += (rate[e] * inv) * (V[k - 1, tgt[e]] - V[k - 1, s])


@kernel
def series_fwd(src, tgt, rate, v, V):
    """``V[k] = A^k v / k!`` for ``k = 0..ORDER`` (``A = A(rate)``, sparse)."""
    M = v.shape[0]
    for i in range(M):
        V[0, i] = v[i]
    for k in range(1, ORDER + 1):
        for i in range(M):
            V[k, i] = 0.0
        inv = _INV[k]
        for e in range(src.shape[0]):
            flow = (rate[e] * inv) * V[k - 1, src[e]]
            V[k, tgt[e]] += flow
            V[k, src[e]] -= flow


@kernel
def evaluate(V, s, out):
    """``out = sum_k s^k V[k]`` (Horner)."""
    M = V.shape[1]
    for i in range(M):
        acc = V[ORDER, i]
        for k in range(ORDER - 1, -1, -1):
            acc = acc * s + V[k, i]
        out[i] = acc


@kernel
def step_norm(src, rate, M):
    """``|A(rate)|_1``: twice the largest total out-rate of a vertex (rates ``>= 0``)."""
    out = np.zeros(M)
    for e in range(src.shape[0]):
        out[src[e]] += abs(rate[e])
    best = 0.0
    for i in range(M):
        if out[i] > best:
            best = out[i]
    return 2.0 * best



@kernel
def apply_fwd(src, tgt, rate, s, x, V):
    """``x <- expm(s A(rate)) x`` in place, on ``ceil(4 s |A|_1)`` substeps of the series
    (``V``: workspace ``(ORDER + 1, M)``)."""
    if not s > 0.0:
        return
    n_sub = max(1, math.ceil(s * step_norm(src, rate, x.shape[0]) / 0.25))
    hs = s / n_sub
    for _ in range(n_sub):
        series_fwd(src, tgt, rate, x, V)
        evaluate(V, hs, x)


@kernel
def apply_back(src, tgt, rate, s, lam, V):
    """``lam <- expm(s A(rate))^T lam`` in place (substeps as :func:`apply_fwd`)."""
    if not s > 0.0:
        return
    n_sub = max(1, math.ceil(s * step_norm(src, rate, lam.shape[0]) / 0.25))
    hs = s / n_sub
    for _ in range(n_sub):
        series_back(src, tgt, rate, lam, V)
        evaluate(V, hs, lam)


@kernel
def chain_forward(P, X0, clip):
    """States along a chain of flows, ``X[n, k+1] = P[k] X[n, k]`` from ``X[n, 0] = X0[n]``.

    ``P`` (K, M, M), ``X0`` (N, M); returns (N, K + 1, M). With ``clip``, negative
    entries (rounding below zero) are set to zero after every step (NaN passes).
    """
    K = P.shape[0]
    M = P.shape[1]
    N = X0.shape[0]
    X = np.empty((N, K + 1, M))
    for n in range(N):
        for m in range(M):
            X[n, 0, m] = X0[n, m]
        for k in range(K):
            for m in range(M):
                acc = 0.0
                for j in range(M):
                    acc += P[k, m, j] * X[n, k, j]
                if clip and acc < 0.0:
                    acc = 0.0
                X[n, k + 1, m] = acc
    return X


@kernel
def chain_backward(P, lam_T):
    """Costates along chains of flows, ``L[b, k] = P[b, k] L[b, k+1]`` from
    ``L[b, K] = lam_T[b]``: ``P`` (B, K, M, M), ``lam_T`` (B, M); returns (B, K + 1, M)."""
    B = P.shape[0]
    K = P.shape[1]
    M = P.shape[2]
    L = np.empty((B, K + 1, M))
    for b in range(B):
        for m in range(M):
            L[b, K, m] = lam_T[b, m]
        for k in range(K - 1, -1, -1):
            for m in range(M):
                acc = 0.0
                for j in range(M):
                    acc += P[b, k, m, j] * L[b, k + 1, j]
                L[b, k, m] = acc
    return L
