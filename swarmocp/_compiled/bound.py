"""The proof's HJB sign check along an extremal control's arcs (compiled).

docs/certificates.md, §3 "Soundness of the support values": along the arcs of a
bang-bang control the exact costate ``lam(t)`` proves
``c . x(T) <= lam(0) . x0 + sum_e span_e int max(0, -f_e) dt`` for every admissible
control, with ``f_e = s_e (lam_t(e) - lam_s(e))`` (``s_e = +1`` where the arc's rate is
at ``u_max``, ``-1`` at ``u_min``). :func:`costates` computes ``lam`` at the arcs' ends
and :func:`arc_violation` a rigorous bound of the integral (the *margin*): order-12
Taylor models of ``f_e`` with a remainder term on intervals, bisected breadth-first.

Plain arrays in, a float out; the model layer (``swarmocp.groundtruth._bound``) builds
the generators, signs and rates. Arc ``k`` runs over ``[t_k, t_{k+1}]``, ``h_k`` long,
with transposed generator ``AT[k] = A(u_k)^T``; ``tau`` is the time *before* the arc's
end, so ``lam(tau) = expm(tau AT[k]) lam_end[k]``.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import kernel
from .flows import flow_apply

__all__ = ["LEAF", "MAX_DEPTH", "MAX_INTERVALS", "ORDER", "arc_violation", "costates",
           "taylor_tables"]

#: Order of the Taylor models of ``f_e`` on an interval.
ORDER = 12
#: Per-interval target of the violation integral (the bisection's leaf tolerance).
LEAF = 1e-15
#: Bisection levels before the Lipschitz fallback.
MAX_DEPTH = 48
#: Live intervals of one level above which the level's bounds are accepted as they are.
MAX_INTERVALS = 20000
_FACTORIAL = float(math.factorial(ORDER + 1))


@kernel
def costates(AT, h, c):
    """Exact costates of a piecewise-constant control, backward from ``lam(T) = c``.

    Parameters: ``AT`` (K, M, M) transposed generators, ``h`` (K,) arc lengths, ``c``
    (M,) terminal costate. Returns ``(lam_end, lam0)``: ``lam_end[k] = lam(t_{k+1})``
    (K, M) and ``lam0 = lam(0)`` (M,), with ``lam(t_k) = expm(h_k AT[k]) lam(t_{k+1})``
    (:func:`flow_apply`).
    """
    K = h.shape[0]
    M = c.shape[0]
    lam_end = np.empty((K, M))
    lam = c.copy()
    for k in range(K - 1, -1, -1):
        lam_end[k] = lam
        lam = flow_apply(AT[k], lam, h[k])
    return lam_end, lam


@kernel
def taylor_tables(AT, D):
    """``G[k, j] = A_k^j D / j!`` (K, ORDER + 1, M, E), ``A_k = AT[k]^T``, ``D`` (M, E).

    ``lam . G[k, j][:, e]`` is the ``j``-th Taylor coefficient (in ``tau``) of
    ``lam_t(e) - lam_s(e)`` along arc ``k`` at a point where the costate is ``lam``.
    """
    K = AT.shape[0]
    M = D.shape[0]
    E = D.shape[1]
    G = np.empty((K, ORDER + 1, M, E))
    for k in range(K):
        G[k, 0] = D
        for j in range(1, ORDER + 1):
            for m in range(M):
                for e in range(E):
                    acc = 0.0
                    for n in range(M):
                        acc += AT[k, n, m] * G[k, j - 1, n, e]
                    G[k, j, m, e] = acc / j
    return G


@kernel
def arc_violation(AT, sign, rates, lam_end, D, span, h, crange):
    """Rigorous bound of ``sum_k sum_e span_e int_arc_k max(0, -f_e) dt`` (the margin).

    Each arc starts with ``ceil(8 r h)`` intervals (``2 r delta <= 1/4``). On an interval
    ``[tau_a, tau_a + delta]`` the costate ``lam_a = expm(tau_a AT) lam_end`` is exact up
    to rounding (:func:`flow_apply`; a left half reuses its parent's, the same point) and
    ``f_e >= f_e(tau_a) + sum_j min(0, f_j delta^j) - (2 r delta)^13 crange / 13! - eps``
    with ``eps = 1e-14 crange`` (and likewise from above), ``f_j`` the order-12 Taylor
    coefficients (:func:`taylor_tables`). Per edge, an interval is settled when no
    violation is possible (lower bound ``>= 0``) or one is certain (upper bound ``< 0``:
    ``delta span_e max(0, -low)`` is added). An interval whose open edges' bounds sum to
    at most ``max(LEAF, 4 delta eps sum(span))`` adds that sum; the others are halved,
    level by level (breadth-first). A level with more than ``MAX_INTERVALS`` open
    intervals adds their bounds as they are; after ``MAX_DEPTH`` levels the open intervals
    add the Lipschitz bound ``delta span_e max(0, -(f_e(tau_a) - 2 r crange delta -
    eps))``. This is the bisection of docs/certificates.md §3 with the former numpy
    implementation's rules and constants (kept as the reference in
    tests/test_compiled_bound.py), up to the rounding order of the operations.

    Parameters
    ----------
    AT : (K, M, M)
        Transposed generators of the arcs.
    sign : (K, E)
        ``s_e`` per arc: ``+1`` where the rate is at ``u_max``, ``-1`` at ``u_min``.
    rates : (K,)
        Largest total out-rate of a vertex on each arc (``|f^(j)| <= (2 r)^j crange``).
    lam_end : (K, M)
        Exact costate at each arc's end (:func:`costates`).
    D : (M, E)
        Incidence matrix (``+1`` at the target, ``-1`` at the source).
    span : (E,)
        ``u_max - u_min`` per edge (0 for a fixed rate: never checked).
    h : (K,)
        Arc lengths.
    crange : float
        ``max(c) - min(c)`` (``lam(t)`` is a convex combination of ``c``'s entries).

    Returns
    -------
    float
        The bound (0 when no edge has a span).
    """
    K = h.shape[0]
    M = D.shape[0]
    E = D.shape[1]
    span_sum = 0.0
    open_edges = False
    for e in range(E):
        span_sum += span[e]
        if span[e] > 0:
            open_edges = True
    if not open_edges:
        return 0.0
    eps = 1e-14 * max(crange, 1e-300)  # rounding of the computed f
    G = taylor_tables(AT, D)

    # level 0: 2 r delta <= 1/4 on every arc
    n0 = np.empty(K, np.int64)
    n = 0
    for k in range(K):
        n0[k] = max(1, math.ceil(8.0 * rates[k] * h[k]))  # an int in numba
        n += n0[k]
    arc = np.empty(n, np.int64)
    ta = np.empty(n)
    wd = np.empty(n)
    i = 0
    for k in range(K):
        w = h[k] / n0[k]
        for q in range(n0[k]):
            arc[i] = k
            wd[i] = w
            ta[i] = w * q
            i += 1
    live = np.empty((n, E), np.bool_)
    for i in range(n):
        for e in range(E):
            live[i, e] = span[e] > 0
    lam = np.empty((n, M))
    have = np.zeros(n, np.bool_)  # lam[i] computed

    coef = np.empty(ORDER + 1)
    wpow = np.empty(ORDER + 1)
    last_w = -1.0  # wpow and rem are those of (last_w, last_k): intervals of one level of
    last_k = -1  # an arc share their width, so the powers are computed once per run
    rem = 0.0
    total = 0.0
    for _depth in range(MAX_DEPTH):
        contrib = np.zeros(n)
        keep = np.zeros(n, np.bool_)
        n_keep = 0
        settled = 0.0
        leaves = 0.0
        for i in range(n):
            k = arc[i]
            if not have[i]:
                lam[i] = flow_apply(AT[k], lam_end[k], ta[i])
                have[i] = True
            w = wd[i]
            if w != last_w or k != last_k:
                for j in range(ORDER + 1):
                    wpow[j] = math.pow(w, float(j))
                rem = math.pow(2.0 * rates[k] * w, float(ORDER + 1)) * crange / _FACTORIAL
                last_w = w
                last_k = k
            c = 0.0
            still = False
            for e in range(E):
                if not live[i, e]:
                    continue
                for j in range(ORDER + 1):
                    acc = 0.0
                    for m in range(M):
                        acc += lam[i, m] * G[k, j, m, e]
                    coef[j] = acc * (sign[k, e] * wpow[j])
                neg = 0.0
                pos = 0.0
                for j in range(1, ORDER + 1):
                    neg += min(coef[j], 0.0)
                    pos += max(coef[j], 0.0)
                low = coef[0] + neg
                high = coef[0] + pos
                low -= rem + eps
                high += rem + eps
                part = w * max(0.0, -low) * span[e]
                if high < 0:  # a violation is certain: its bound, as it is
                    settled += part
                    live[i, e] = False
                elif low < 0:
                    c += part
                    still = True
                else:  # no violation possible
                    live[i, e] = False
            contrib[i] = c
            if still:
                if c <= max(LEAF, 4.0 * w * eps * span_sum):
                    leaves += c
                else:
                    keep[i] = True
                    n_keep += 1
        total += settled
        total += leaves
        if n_keep == 0:
            return total
        if n_keep > MAX_INTERVALS:
            rest = 0.0
            for i in range(n):
                if keep[i]:
                    rest += contrib[i]
            return total + rest
        # halve the open intervals: left halves first, then right halves
        arc2 = np.empty(2 * n_keep, np.int64)
        ta2 = np.empty(2 * n_keep)
        wd2 = np.empty(2 * n_keep)
        live2 = np.empty((2 * n_keep, E), np.bool_)
        lam2 = np.empty((2 * n_keep, M))
        have2 = np.zeros(2 * n_keep, np.bool_)
        p = 0
        for i in range(n):
            if not keep[i]:
                continue
            half = 0.5 * wd[i]
            for r in (p, p + n_keep):
                arc2[r] = arc[i]
                wd2[r] = half
                live2[r] = live[i]
            ta2[p] = ta[i]
            ta2[p + n_keep] = ta[i] + half
            lam2[p] = lam[i]  # same start: the parent's costate
            have2[p] = True
            p += 1
        arc, ta, wd, live, lam, have = arc2, ta2, wd2, live2, lam2, have2
        n = 2 * n_keep
    # depth exhausted: the last level's bounds (each interval at most its parent's bound)
    rest = 0.0
    for i in range(n):
        k = arc[i]
        if not have[i]:
            lam[i] = flow_apply(AT[k], lam_end[k], ta[i])
        lip = 2.0 * rates[k] * crange * wd[i]
        for e in range(E):
            if not live[i, e]:
                continue
            acc = 0.0
            for m in range(M):
                acc += lam[i, m] * D[m, e]
            f = sign[k, e] * acc
            rest += wd[i] * max(0.0, -(f - lip - eps)) * span[e]
    return total + rest
