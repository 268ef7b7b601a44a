"""A verified support value of one direction, in one compiled call (docs/certificates.md, §3).

The proof's outer polytopes need, per cut direction ``c``, an upper bound of
``h(c) = max_{x in R(x0)} c . x``: the exact extremal control of ``c``
(:func:`.sweep.extremal_control`), its exact costates along the arcs
(:func:`.bound.costates`) and the rigorous bound of the HJB sign violations
(:func:`.bound.arc_violation`), added to ``lam(0) . x0``. Each piece is a kernel of its
own module; this module chains them (and the retry with finer detection steps) so that
a cut costs one call instead of a dozen small-array operations.

Plain arrays in, a tuple out; the model layer (``swarmocp.groundtruth._bound``) supplies
the graph's arrays, the detection steps and the rounding margin.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import kernel
from .bound import arc_violation, costates
from .sweep import extremal_control, final_state

__all__ = ["arc_arrays", "certify_control", "support_cuts", "verified_support"]


@kernel
def arc_arrays(src, tgt, u, M):
    """Transposed generators ``AT[k] = A(u_k)^T`` (K, M, M) and each arc's largest total
    out-rate of a vertex (K,) for the control ``u`` (K, E) on edges ``src -> tgt``."""
    K = u.shape[0]
    E = src.shape[0]
    AT = np.zeros((K, M, M))
    rates = np.zeros(K)
    out = np.empty(M)
    for k in range(K):
        out[:] = 0.0
        for e in range(E):
            r = u[k, e]
            AT[k, src[e], tgt[e]] += r
            AT[k, src[e], src[e]] -= r
            out[src[e]] += r
        best = 0.0
        for m in range(M):
            if out[m] > best:
                best = out[m]
        rates[k] = best
    return AT, rates


@kernel
def certify_control(src, tgt, lo, hi, D, c, x0, times, u, rounding):
    """The support bound certified by the control ``u`` (K, E) on ``times`` (K + 1,).

    Returns ``(upper, value, state, margin, n_arcs)``: ``state = x(T)`` from ``x0``,
    ``value = c . x(T)``, ``margin`` the violation bound, and
    ``upper = max(lam(0) . x0 + margin, value) + rounding (|c|_1 + 1) (1 + K)``, which
    bounds ``c . x(T)`` over every admissible control. A control that is not bang-bang
    (a rate strictly between its bounds) certifies nothing: ``upper = margin = inf``.
    """
    K = u.shape[0]
    E = src.shape[0]
    M = x0.shape[0]
    xT = final_state(src, tgt, times, u, x0)
    value = 0.0
    for m in range(M):
        value += c[m] * xT[m]
    for k in range(K):
        for e in range(E):
            if u[k, e] != lo[e] and u[k, e] != hi[e]:
                return math.inf, value, xT, math.inf, K
    cmax = c[0]
    cmin = c[0]
    cabs = 0.0
    for m in range(M):
        cmax = max(cmax, c[m])
        cmin = min(cmin, c[m])
        cabs += abs(c[m])
    crange = cmax - cmin
    h = np.empty(K)
    for k in range(K):
        h[k] = times[k + 1] - times[k]
    AT, rates = arc_arrays(src, tgt, u, M)
    lam_end, lam = costates(AT, h, c)
    sign = np.empty((K, E))
    for k in range(K):
        for e in range(E):
            sign[k, e] = 1.0 if u[k, e] >= hi[e] else -1.0
    span = np.empty(E)
    for e in range(E):
        span[e] = hi[e] - lo[e] if hi[e] > lo[e] else 0.0
    margin = arc_violation(AT, sign, rates, lam_end, D, span, h, crange)
    lam0x = 0.0
    for m in range(M):
        lam0x += lam[m] * x0[m]
    upper = max(lam0x + margin, value) + rounding * (cabs + 1.0) * (1 + K)
    return upper, value, xT, margin, K


@kernel
def verified_support(src, tgt, lo, hi, D, c, x0, T, n_steps, n_steps_fine, max_switches,
                     rounding):
    """The better of the support bounds of ``c``'s extremal controls detected on
    ``n_steps`` and (unless the first margin is at most ``1e-12 range(c)``) on
    ``n_steps_fine`` steps: ``(upper, value, state, margin, n_arcs)`` as
    :func:`certify_control`."""
    M = c.shape[0]
    cmax = c[0]
    cmin = c[0]
    for m in range(M):
        cmax = max(cmax, c[m])
        cmin = min(cmin, c[m])
    tiny = 1e-12 * max(cmax - cmin, 1e-300)
    times, u = extremal_control(src, tgt, lo, hi, c, T, n_steps, max_switches)
    best = certify_control(src, tgt, lo, hi, D, c, x0, times, u, rounding)
    if best[3] <= tiny:
        return best
    times, u = extremal_control(src, tgt, lo, hi, c, T, n_steps_fine, max_switches)
    out = certify_control(src, tgt, lo, hi, D, c, x0, times, u, rounding)
    if out[0] < best[0]:
        return out
    return best


@kernel
def support_cuts(src, tgt, lo, hi, D, C, x0, T, n_steps, n_steps_fine, max_switches,
                 rounding):
    """:func:`verified_support` of every row of ``C`` (n, M), rows already normalized by
    the caller: ``(upper (n,), value (n,), states (n, M), margin (n,))``."""
    n, M = C.shape
    upper = np.empty(n)
    value = np.empty(n)
    states = np.empty((n, M))
    margin = np.empty(n)
    for i in range(n):
        up, val, xT, mg, _ = verified_support(src, tgt, lo, hi, D, C[i].copy(), x0, T,
                                              n_steps, n_steps_fine, max_switches, rounding)
        upper[i] = up
        value[i] = val
        states[i] = xT
        margin[i] = mg
    return upper, value, states, margin
