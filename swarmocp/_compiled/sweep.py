"""The exact bang-bang costate sweep and exact final states (compiled; docs/model.md,
"Bang-bang law").

A generator ``A(u) = sum_e u_e B_e`` has ``E + M`` nonzeros: edge ``e = (s, t)``
moves ``u_e x_s`` from ``s`` to ``t``, so ``(A x)_t += u_e x_s``, ``(A x)_s -= u_e x_s``
and ``(A^T lam)_s += u_e (lam_t - lam_s)``. Every flow here is applied to a
vector by its Taylor series on that sparse generator, on steps short enough
(``h |A(u)|_1 <= 1/4``) that the series to order 12 is exact to rounding
(truncation below ``(1/4)^13 / 13! < 3e-18`` relative): no matrix is formed,
except that on small graphs (:data:`DENSE_MAX_M`) the sweep steps with each arc's
dense step flow, which costs less there.

Within a step the series *is* the costate: ``lam(s) = sum_k s^k V_k`` with
``V_k = (A^T)^k lam / k!``, so the switching functions ``lam_t - lam_s`` are
polynomials in ``s`` whose roots are the exact switching times (Illinois
regula falsi to ``1e-15 T``).
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import kernel
from .flows import ORDER, apply_fwd, evaluate, expm, series_back

__all__ = ["TABLE_SLOTS", "extremal_arcs", "extremal_control", "extremal_control_tabled",
           "final_state", "flow_table"]

#: Up to this many vertices the sweep forms each arc's step flow ``expm(delta A^T)``
#: (one dense ``M x M`` exponential per arc, then ``M^2`` per step); above, every step
#: applies the series on the sparse generator (``12 (2 M + E)`` per step, no matrix).
#: The crossover was measured on rings, both variants in one process (benchmarks/RESULTS.md,
#: 2026-12-21, second session).
DENSE_MAX_M = 12


@kernel
def _edge_poly(V, src, tgt, e, s):
    """``lam_t(e)(s) - lam_s(e)(s)`` from the series rows ``V`` (Horner)."""
    t0, s0 = tgt[e], src[e]
    acc = V[ORDER, t0] - V[ORDER, s0]
    for k in range(ORDER - 1, -1, -1):
        acc = acc * s + (V[k, t0] - V[k, s0])
    return acc


@kernel
def _bracketed_root(V, src, tgt, e, a, b, fa, fb, xtol):
    """Root of edge ``e``'s switching polynomial with a sign change on ``[a, b]``
    (Illinois regula falsi)."""
    side = 0
    for _ in range(200):
        if b - a <= xtol:
            break
        m = (a * fb - b * fa) / (fb - fa)
        if not (a < m < b):
            m = 0.5 * (a + b)
        fm = _edge_poly(V, src, tgt, e, m)
        if fm == 0.0:
            return m
        if (fm > 0) == (fb > 0):
            b, fb = m, fm
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = m, fm
            if side == 1:
                fb *= 0.5
            side = 1
    if abs(fa) > 0 and abs(fb) > 0:
        return 0.5 * (a + b)
    return a if fa == 0 else b


@kernel
def _step_flow_T(src, tgt, rate, delta, M):
    """``expm(delta A(rate)^T)``, dense."""
    AT = np.zeros((M, M))
    for e in range(src.shape[0]):
        AT[src[e], tgt[e]] += delta * rate[e]
        AT[src[e], src[e]] -= delta * rate[e]
    return expm(AT)


#: Slots of a table of step flows (:func:`flow_table`), at most half of them filled.
TABLE_SLOTS = 4096


def flow_table(M, delta, slots=TABLE_SLOTS):
    """An empty table of the dense step flows ``expm(delta A(u)^T)`` of the sweep's
    patterns, for ``M`` vertices: ``(keys (slots,) int64, flows (slots, M, M), meta (2,))``
    with ``meta = (delta, filled)``. A sweep given it (:func:`extremal_control_tabled`)
    computes a pattern's flow once and reads it back afterwards: the same numbers, as the
    flow depends on the pattern (and ``delta``) alone. Plain numpy (not compiled)."""
    return (np.full(slots, -1, dtype=np.int64), np.zeros((slots, M, M)),
            np.array([float(delta), 0.0]))


@kernel
def _table_step_flow(src, tgt, rate, pat, delta, M, fkeys, fQ, fmeta):
    """:func:`_step_flow_T` of the pattern ``pat`` (rates ``rate``), through the table
    ``(fkeys, fQ, fmeta)`` (open addressing on the pattern's bits) where it applies: a
    table of this ``delta`` and ``M``, at most 62 edges; a full table only reads."""
    H = fkeys.shape[0]
    E = src.shape[0]
    if H == 0 or E > 62 or fQ.shape[1] != M or fmeta[0] != delta:
        return _step_flow_T(src, tgt, rate, delta, M)
    key = 0
    for e in range(E):
        if pat[e]:
            key |= 1 << e
    slot = key % H
    for _ in range(H):
        k = fkeys[slot]
        if k == key:
            return fQ[slot]
        if k == -1:
            Q = _step_flow_T(src, tgt, rate, delta, M)
            if fmeta[1] < 0.5 * H:
                fQ[slot] = Q
                fkeys[slot] = key
                fmeta[1] += 1.0
            return Q
        slot = (slot + 1) % H
    return _step_flow_T(src, tgt, rate, delta, M)


@kernel
def _matvec(Q, v, out):
    M = v.shape[0]
    for i in range(M):
        acc = 0.0
        for j in range(M):
            acc += Q[i, j] * v[j]
        out[i] = acc


@kernel
def _new_pattern(lam, src, tgt, pat, active, tie, out):
    """``out_e`` = the law's pattern at ``lam`` (ties keep ``pat``); whether it differs."""
    changed = False
    for e in range(src.shape[0]):
        d = lam[tgt[e]] - lam[src[e]]
        p = pat[e] if abs(d) <= tie else d > tie
        p = p and active[e]
        out[e] = p
        if p != pat[e]:
            changed = True
    return changed


@kernel
def extremal_arcs(src, tgt, lo, hi, active, c, pat0, T, n_steps, tie, scale, max_switches,
                  fkeys, fQ, fmeta):
    """The bang-bang control maximizing ``c . x(T)``, backward from ``T``.

    Integrates ``dlam/dt = -A(u(lam))^T lam``, ``lam(T) = c``, with the hard law
    (``u_e = hi_e`` where ``lam_t > lam_s + tie``; ties keep the current arc) from the
    pattern ``pat0`` at ``T``. Sign changes are detected on steps of ``T / n_steps``
    measured from the current arc's start (the last, partial step only where nothing
    switched before it); each switching time is the smallest root among the flipped
    edges' switching polynomials. After ``max_switches`` switches the current pattern is
    kept to ``t = 0``.

    Returns
    -------
    times : ndarray (K + 1,)
        Arc boundaries from ``T`` down to ``0`` (as met: decreasing).
    pats : ndarray (K, E) of bool
        Each arc's pattern (``True``: ``hi``), in the same order.
    """
    M = c.shape[0]
    E = src.shape[0]
    delta = T / n_steps
    cap = max_switches + 2
    times = np.empty(cap + 1)
    pats = np.empty((cap, E), dtype=np.bool_)
    V = np.empty((ORDER + 1, M))
    lam = c.copy()
    lam_c = np.empty(M)
    lam_b = np.empty(M)
    lam_a = np.empty(M)
    newpat = np.empty(E, dtype=np.bool_)
    pat = pat0.copy()
    rate = np.empty(E)
    for e in range(E):
        rate[e] = hi[e] if pat[e] else lo[e]
    dense = M <= DENSE_MAX_M
    Q = np.empty((M, M))
    t = T
    times[0] = T
    n_arcs = 0
    n_sw = 0
    xtol = 1e-15 * T
    while t > 1e-15 * T:
        n_rem = math.ceil(t / delta - 1e-9)
        m = n_rem - 1
        found = False
        for i in range(M):
            lam_c[i] = lam[i]
        if dense and m > 0:
            Q = _table_step_flow(src, tgt, rate, pat, delta, M, fkeys, fQ, fmeta)
        j = 0
        while j < m:
            if dense:
                _matvec(Q, lam_c, lam_b)
            else:
                series_back(src, tgt, rate, lam_c, V)
                evaluate(V, delta, lam_b)
            if n_sw < max_switches and _new_pattern(lam_b, src, tgt, pat, active, tie,
                                                    newpat):
                found = True
                if dense:  # the step's series, for the root polynomials
                    series_back(src, tgt, rate, lam_c, V)
                break
            for i in range(M):
                lam_c[i] = lam_b[i]
            j += 1
        if not found:
            r = t - m * delta
            series_back(src, tgt, rate, lam_c, V)
            evaluate(V, r, lam_b)
            if n_sw >= max_switches or not _new_pattern(lam_b, src, tgt, pat, active, tie,
                                                        newpat):
                for i in range(M):
                    lam[i] = lam_b[i]
                t = 0.0
                break
            j = m
        for i in range(M):
            lam_a[i] = lam_c[i]
        t_a = t - j * delta
        step = min(delta, t_a)
        best = step
        for e in range(E):
            if newpat[e] == pat[e]:
                continue
            fa = lam_a[tgt[e]] - lam_a[src[e]]
            fb = _edge_poly(V, src, tgt, e, step)
            if fa == 0.0:
                root = 0.0
            elif (fa > 0) == (fb > 0):
                continue
            else:
                root = _bracketed_root(V, src, tgt, e, 0.0, step, fa, fb, xtol)
            if root < best:
                best = root
        if best < step:
            evaluate(V, best, lam)
        else:
            for i in range(M):
                lam[i] = lam_b[i]
        t = t_a - best
        pats[n_arcs] = pat
        n_arcs += 1
        times[n_arcs] = t
        thr = max(tie, 1e-12 * scale)
        for e in range(E):
            if newpat[e] == pat[e]:
                continue
            d = lam[tgt[e]] - lam[src[e]]
            da = lam_a[tgt[e]] - lam_a[src[e]]
            if abs(d) <= thr or np.sign(d) != np.sign(da):
                pat[e] = newpat[e]
                rate[e] = hi[e] if pat[e] else lo[e]
        n_sw += 1
    pats[n_arcs] = pat
    n_arcs += 1
    times[n_arcs] = 0.0
    return times[:n_arcs + 1].copy(), pats[:n_arcs].copy()


@kernel
def final_state(src, tgt, times, u, x0):
    """``x(T)`` under the piecewise-constant control ``u`` (K, E) on ``times`` (K + 1,),
    each arc on ``ceil(4 h |A(u_k)|_1)`` equal substeps of the order-12 series."""
    M = x0.shape[0]
    K = u.shape[0]
    V = np.empty((ORDER + 1, M))
    x = x0.copy()
    for k in range(K):
        apply_fwd(src, tgt, u[k], times[k + 1] - times[k], x, V)
    return x


@kernel
def extremal_control(src, tgt, lo, hi, c, T, n_steps, max_switches):
    """:func:`extremal_control_tabled` without a table of step flows."""
    return extremal_control_tabled(src, tgt, lo, hi, c, T, n_steps, max_switches,
                                   np.empty(0, np.int64), np.empty((0, 1, 1)), np.zeros(2))


@kernel
def extremal_control_tabled(src, tgt, lo, hi, c, T, n_steps, max_switches, fkeys, fQ, fmeta):
    """The bang-bang control maximizing ``c . x(T)`` as ``(times (K+1,), u (K, E))``.

    The pattern at ``T`` is the law's, with ties (``|lam_t - lam_s| <= 1e-13 scale``,
    ``scale = max_e |c_t - c_s|``) decided by the backward derivative (a probe of the
    flow over ``1e-7``); then :func:`extremal_arcs`, zero-length arcs (below
    ``1e-14 T``) dropped, neighbouring arcs with equal controls merged. The step flows
    go through the table ``(fkeys, fQ, fmeta)`` (:func:`flow_table`; empty: none).
    """
    M = c.shape[0]
    E = src.shape[0]
    active = np.empty(E, dtype=np.bool_)
    scale = 0.0
    for e in range(E):
        active[e] = hi[e] > lo[e]
        d = abs(c[tgt[e]] - c[src[e]])
        if d > scale:
            scale = d
    scale = max(scale, 1e-300)
    tie = 1e-13 * scale
    pat = np.empty(E, dtype=np.bool_)
    any_tie = False
    for e in range(E):
        d = c[tgt[e]] - c[src[e]]
        pat[e] = (d > tie) and active[e]
        if abs(d) <= tie and active[e]:
            any_tie = True
    if any_tie:  # ties at T: the backward derivative decides
        AT = np.zeros((M, M))
        for e in range(E):
            d = c[tgt[e]] - c[src[e]]
            r = hi[e] if (active[e] and d >= -tie) else lo[e]
            AT[src[e], tgt[e]] += 1e-7 * r
            AT[src[e], src[e]] -= 1e-7 * r
        probe = expm(AT) @ c
        for e in range(E):
            d = c[tgt[e]] - c[src[e]]
            if abs(d) <= tie:
                pat[e] = ((probe[tgt[e]] - probe[src[e]]) - d) > 0 and active[e]
    arcs_t, arcs_pat = extremal_arcs(src, tgt, lo, hi, active, c, pat, T, n_steps, tie,
                                     scale, max_switches, fkeys, fQ, fmeta)
    K = arcs_pat.shape[0]
    # forward order, zero-length arcs dropped, equal neighbours merged
    times = np.empty(K + 1)
    u = np.empty((K, E))
    n = 0
    for k in range(K - 1, -1, -1):
        t0, t1 = arcs_t[k + 1], arcs_t[k]
        if not t1 - t0 > 1e-14 * T:
            continue
        same = n > 0
        if same:
            for e in range(E):
                v = hi[e] if arcs_pat[k, e] else lo[e]
                if abs(v - u[n - 1, e]) > 1e-14:
                    same = False
                    break
        if same:
            continue
        times[n] = t0
        for e in range(E):
            u[n, e] = hi[e] if arcs_pat[k, e] else lo[e]
        n += 1
    times[0] = 0.0
    times[n] = T
    return times[:n + 1].copy(), u[:n].copy()
