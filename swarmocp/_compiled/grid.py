"""Batched step-grid sweeps of many terminal costates (compiled).

The grid stage of the best-response search (``groundtruth._costate.StepGrid``)
sweeps each terminal costate ``c`` backward over ``n`` uniform steps of length
``delta``: on each step the control is the bang-bang pattern of the costate at
the step's end (``u_e = u_max_e`` where ``lam[t_e] > lam[s_e]`` and the edge is
active, ``u_min_e`` elsewhere), and ``lam`` moves on by the transpose of the step's
flow, ``lam_k = expm(delta A(u_k))^T lam_{k+1}``. The forward pass then takes an
initial density through the same patterns, ``x_{k+1} = expm(delta A(u_k)) x_k``.

Only vectors are needed, so no flow matrix is formed: each exponential is applied
by **uniformization** on the sparse generator (``E`` edges, ``M`` vertices). With
``q`` the largest total out-rate at ``u_max`` and, for a pattern ``u``, ``P(u) = I +
A(u) / q`` (non-negative, each column summing to one),

    expm(s A(u) / q) v = sum_i c_i(s) P^i v = v + sum_{i>=1} c_i(s) (P^i v - v),
    c_i(s) = e^{-s} s^i / i!,

the second form because the ``c_i`` sum to one: the coefficient of ``v`` is exactly
1 (no drift of the mass from the rounded coefficients' sum) and ``P^i v - v`` is
accumulated as fluxes along the edges (each flux added at its target and taken from
its source, so mass moves and is not created). As ``|P|_1 = |P^T|_inf = 1``, cutting
the series after ``K`` terms errs by at most ``2 e^{-s} sum_{i>K} s^i / i!`` times
``|v|_1`` (forward) or ``|v|_inf`` (backward); ``K`` is the least order with ``2 e^{-s}
s^{K+1} / (K+1)! / (1 - s/(K+2)) <= TAIL`` (1e-17 relative: 12 terms at ``s = 1/4``,
what ``_grid_steps`` gives a step, the truncation of ``flows.expm``; 18 at ``s = 1``).
So every application is the pattern's exact flow up to rounding: each final state is
that of an admissible bang-bang control, its payoff an exact lower bound.

Runs of steps with the same pattern are one flow: the forward pass applies
``expm(L delta A)`` to a run of ``L`` equal steps at once (``q L delta <=``
:data:`MAX_RUN`, longer runs in pieces), and the backward pass, which must look at
``lam`` on every grid point to find the next pattern, computes the terms ``P^{T i} v -
v`` of a run once and takes ``lam`` at its ``j``-th grid point as their combination with
the coefficients of ``s = j q delta`` (``<=`` :data:`MAX_RUN_BACK`), until the pattern
changes. Where one step has ``q delta`` above the cap, it is split into ``m`` equal
substeps instead. :func:`grid_flows` applies the forward series to the rows of a flow
matrix (the direction bank's ``Phi``, reused for every initial density): no dense
exponential anywhere.

Edges are plain arrays: ``src``, ``dst`` (int64, 0-based), ``lo``, ``hi``
(float64, the control bounds; an edge is active where ``hi > lo``), with the
generator convention of ``Graph.generator``: edge ``e`` moves mass from
``src[e]`` to ``dst[e]`` at rate ``u_e``. Patterns are bool arrays ``(n, N, E)``
in forward time order: ``pats[k, i]`` is row ``i``'s pattern on ``[k delta, (k+1) delta]``.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import kernel
from .payoff import mixture

__all__ = ["MAX_RUN", "MAX_RUN_BACK", "TAIL", "grid_final_states", "grid_flows",
           "grid_forward", "grid_stage", "grid_sweep", "order", "series_table", "uniform_rate"]

#: Bound of a truncated series' tail (relative to the vector's norm, per application).
TAIL = 1e-17

#: Largest ``q s`` of one forward application (a run of equal steps, or a substep).
MAX_RUN = 1.0

#: Largest ``q s`` of one backward run (or substep).
MAX_RUN_BACK = 0.5


@kernel
def uniform_rate(src, hi, n_vertices):
    """``q``: the largest total out-rate of a vertex at ``u = hi`` (1 where every rate is 0)."""
    out = np.zeros(n_vertices)
    for e in range(src.shape[0]):
        out[src[e]] += hi[e]
    q = 0.0
    for i in range(n_vertices):
        if out[i] > q:
            q = out[i]
    if q == 0.0:
        q = 1.0
    return q


@kernel
def order(s):
    """The least ``K`` with ``2 e^{-s} s^{K+1} / (K+1)! / (1 - s/(K+2)) <= TAIL``."""
    K = 0
    term = math.exp(-s)  # e^{-s} s^K / K!
    while K < 500:
        nxt = term * s / (K + 1)
        den = 1.0 - s / (K + 2)
        if den > 0.0 and 2.0 * nxt <= TAIL * den:
            break
        K += 1
        term = nxt
    return K


@kernel
def series_table(q, delta, n, r_max):
    """The series of runs of ``L = 1 .. cap`` steps: ``(m, cap, Ks, coef)``.

    ``r = q delta``; where ``r > r_max`` a step is ``m`` substeps of ``r / m`` each and
    ``cap = 1``, else ``m = 1`` and ``cap`` the longest run with ``cap r <= r_max``.
    ``Ks[L]`` is the order of a run of ``L`` (sub)steps and ``coef[L, i - 1] = c_i(L r)``.
    """
    r = q * delta
    m = 1
    cap = n
    if r > r_max:
        m = math.ceil(r / r_max)
        r = r / m
        cap = 1
    elif r * n > r_max:
        cap = max(1, int(r_max / r))
    Ks = np.zeros(cap + 1, dtype=np.int64)
    k_max = 1
    for L in range(1, cap + 1):
        Ks[L] = order(L * r)
        if Ks[L] > k_max:
            k_max = Ks[L]
    coef = np.zeros((cap + 1, k_max))
    for L in range(1, cap + 1):
        s = L * r
        c = math.exp(-s)
        for i in range(1, Ks[L] + 1):
            c = c * s / i
            coef[L, i - 1] = c
    return m, cap, Ks, coef


@kernel
def _rates(pat, lo, hi, q, a):
    """The pattern's scaled rates ``a[e] = u_e / q`` (``P = I + A(u) / q``)."""
    for e in range(a.shape[0]):
        a[e] = (hi[e] if pat[e] else lo[e]) / q


@kernel
def _pattern(lam, active, src, dst, pats, k, row):
    """``pats[k, row]``: ``u_max`` where ``lam`` increases along an active edge."""
    for e in range(src.shape[0]):
        pats[k, row, e] = active[e] and lam[dst[e]] > lam[src[e]]


@kernel
def _same(pats, k1, k2, row):
    """Whether steps ``k1`` and ``k2`` of row ``row`` have the same pattern."""
    for e in range(pats.shape[2]):
        if pats[k1, row, e] != pats[k2, row, e]:
            return False
    return True


@kernel
def _forward_series(x, a, src, dst, coef, K, v, w, g, corr):
    """``x <- v + sum_{i=1}^K coef[i-1] (P^i v - v)``, ``v = x`` (``v``, ``w``, ``g``,
    ``corr`` scratch)."""
    M = x.shape[0]
    for i in range(M):
        v[i] = x[i]
        w[i] = x[i]
        corr[i] = 0.0
    for j in range(K):
        # w <- P w = w + A w / q: each edge's flux moved from its source to its target
        for i in range(M):
            g[i] = 0.0
        for e in range(src.shape[0]):
            if a[e] != 0.0:
                f = a[e] * w[src[e]]
                g[dst[e]] += f
                g[src[e]] -= f
        cj = coef[j]
        for i in range(M):
            w[i] += g[i]
            corr[i] += cj * (w[i] - v[i])
    for i in range(M):
        x[i] = v[i] + corr[i]


@kernel
def _backward_series(lam, a, src, dst, coef, K, v, w, g, corr):
    """``lam <- v + sum_{i=1}^K coef[i-1] (P^{T i} v - v)``, ``v = lam``."""
    M = lam.shape[0]
    for i in range(M):
        v[i] = lam[i]
        w[i] = lam[i]
        corr[i] = 0.0
    for j in range(K):
        # w <- P^T w: (P^T w)_s = w_s + sum_{e from s} a_e (w_dst(e) - w_s)
        for i in range(M):
            g[i] = 0.0
        for e in range(src.shape[0]):
            if a[e] != 0.0:
                g[src[e]] += a[e] * (w[dst[e]] - w[src[e]])
        cj = coef[j]
        for i in range(M):
            w[i] += g[i]
            corr[i] += cj * (w[i] - v[i])
    for i in range(M):
        lam[i] = v[i] + corr[i]


@kernel
def _sweep_row(c, src, dst, lo, hi, active, q, m, cap, Ks, coef, pats, row, lam, a, S, T):
    """Row ``row``'s backward sweep from ``lam(T) = c``: patterns into ``pats[:, row]``.

    ``S`` (4, M) and ``T`` (Ks.max(), M) are scratch: ``T[i-1]`` holds a run's
    ``P^{T i} v - v``.
    """
    M = lam.shape[0]
    v, w, g, acc_v = S[0], S[1], S[2], S[3]
    for i in range(M):
        lam[i] = c[i]
    k = pats.shape[0] - 1
    _pattern(lam, active, src, dst, pats, k, row)
    while k >= 0:
        _rates(pats[k, row], lo, hi, q, a)
        if cap == 1:  # one step at a time (in m substeps)
            for _ in range(m):
                _backward_series(lam, a, src, dst, coef[1], Ks[1], S[0], S[1], S[2], S[3])
            k -= 1
            if k >= 0:
                _pattern(lam, active, src, dst, pats, k, row)
            continue
        # a run of pattern pats[k, row] from v = lam(t_{k+1}): lam at its j-th grid point
        # back is v + sum_i c_i(j r) (P^{T i} v - v), the terms computed once
        for i in range(M):
            v[i] = lam[i]
            w[i] = lam[i]
        n_terms = 0
        j = 0
        while True:
            j += 1
            K = Ks[j]
            while n_terms < K:
                for i in range(M):
                    g[i] = 0.0
                for e in range(src.shape[0]):
                    if a[e] != 0.0:
                        g[src[e]] += a[e] * (w[dst[e]] - w[src[e]])
                for i in range(M):
                    w[i] += g[i]
                    T[n_terms, i] = w[i] - v[i]
                n_terms += 1
            cj = coef[j]
            # lam = v + sum_t cj[t] T[t], each entry summed in the order of t (the loop
            # over entries innermost, so that it runs on contiguous rows)
            for i in range(M):
                acc_v[i] = 0.0
            for t in range(K):
                c_t = cj[t]
                row_t = T[t]
                for i in range(M):
                    acc_v[i] += c_t * row_t[i]
            for i in range(M):
                lam[i] = v[i] + acc_v[i]
            k -= 1
            if k < 0:
                break
            _pattern(lam, active, src, dst, pats, k, row)
            if j >= cap or not _same(pats, k, k + 1, row):
                break


@kernel
def _forward_row(x0, src, dst, lo, hi, q, m, cap, Ks, coef, pats, row, x, a, S):
    """Row ``row``'s final state from ``x0`` under ``pats[:, row]`` (into ``x``), each run
    of equal patterns (at most ``cap`` steps) one application."""
    n = pats.shape[0]
    for i in range(x.shape[0]):
        x[i] = x0[i]
    k = 0
    while k < n:
        L = 1
        while L < cap and k + L < n and _same(pats, k, k + L, row):
            L += 1
        _rates(pats[k, row], lo, hi, q, a)
        for _ in range(m):
            _forward_series(x, a, src, dst, coef[L], Ks[L], S[0], S[1], S[2], S[3])
        k += L


@kernel
def grid_sweep(src, dst, lo, hi, delta, n, C):
    """Patterns ``(n, N, E)`` (bool, forward in time) of the backward sweeps of the rows of
    ``C`` (N, M) over ``n`` steps of length ``delta``."""
    N, M = C.shape
    E = src.shape[0]
    q = uniform_rate(src, hi, M)
    m, cap, Ks, coef = series_table(q, delta, n, MAX_RUN_BACK)
    active = np.empty(E, dtype=np.bool_)
    for e in range(E):
        active[e] = hi[e] > lo[e]
    pats = np.zeros((n, N, E), dtype=np.bool_)
    lam = np.empty(M)
    a = np.empty(E)
    S = np.empty((4, M))
    T = np.empty((coef.shape[1], M))
    for r in range(N):
        _sweep_row(C[r], src, dst, lo, hi, active, q, m, cap, Ks, coef, pats, r, lam, a, S, T)
    return pats


@kernel
def grid_forward(src, dst, lo, hi, delta, pats, x0):
    """Final states ``(N, M)`` from ``x0`` (M,) under the patterns ``pats`` (n, N, E)."""
    n, N, E = pats.shape
    M = x0.shape[0]
    q = uniform_rate(src, hi, M)
    m, cap, Ks, coef = series_table(q, delta, n, MAX_RUN)
    X = np.empty((N, M))
    x = np.empty(M)
    a = np.empty(E)
    S = np.empty((4, M))
    for r in range(N):
        _forward_row(x0, src, dst, lo, hi, q, m, cap, Ks, coef, pats, r, x, a, S)
        for i in range(M):
            X[r, i] = x[i]
    return X


@kernel
def _row_workspace(src, lo, hi, delta, n, M):
    """What :func:`_row_final_state` needs for sweeps of ``n`` steps of ``delta``: the
    uniform rate, both series tables, the active edges and scratch arrays."""
    E = src.shape[0]
    q = uniform_rate(src, hi, M)
    mb, cap_b, Ks_b, coef_b = series_table(q, delta, n, MAX_RUN_BACK)
    mf, cap_f, Ks_f, coef_f = series_table(q, delta, n, MAX_RUN)
    active = np.empty(E, dtype=np.bool_)
    for e in range(E):
        active[e] = hi[e] > lo[e]
    return (q, mb, cap_b, Ks_b, coef_b, mf, cap_f, Ks_f, coef_f, active,
            np.zeros((n, 1, E), dtype=np.bool_), np.empty(M), np.empty(E), np.empty((4, M)),
            np.empty((coef_b.shape[1], M)))


@kernel
def _row_final_state(c, x0, src, dst, lo, hi, ws, out):
    """One row's final state from ``x0`` (into ``out``): the backward sweep of ``c``, then
    the forward pass through its patterns (workspace ``ws``: :func:`_row_workspace`)."""
    q, mb, cap_b, Ks_b, coef_b, mf, cap_f, Ks_f, coef_f, active, pats, v, a, S, T = ws
    _sweep_row(c, src, dst, lo, hi, active, q, mb, cap_b, Ks_b, coef_b, pats, 0, v, a, S, T)
    _forward_row(x0, src, dst, lo, hi, q, mf, cap_f, Ks_f, coef_f, pats, 0, v, a, S)
    for i in range(out.shape[0]):
        out[i] = v[i]


@kernel
def grid_final_states(src, dst, lo, hi, delta, n, C, x0):
    """The rows' final states ``(N, M)`` from ``x0``: :func:`grid_sweep` then
    :func:`grid_forward`, one row at a time (the same numbers, without the patterns)."""
    N, M = C.shape
    ws = _row_workspace(src, lo, hi, delta, n, M)
    X = np.empty((N, M))
    for r in range(N):
        _row_final_state(C[r], x0, src, dst, lo, hi, ws, X[r])
    return X


@kernel
def grid_flows(src, dst, lo, hi, delta, pats, n_vertices):
    """The rows' flows ``Phi`` (N, M, M) under the patterns ``pats`` (n, N, E): ``Phi[i] @ x0``
    is row ``i``'s final state from ``x0`` (the series of :func:`_forward_row` applied to
    the matrix, each column a forward pass from a vertex)."""
    n, N, E = pats.shape
    M = n_vertices
    q = uniform_rate(src, hi, M)
    m, cap, Ks, coef = series_table(q, delta, n, MAX_RUN)
    F = np.empty((N, M, M))
    X = np.empty((M, M))
    V = np.empty((M, M))
    W = np.empty((M, M))
    G = np.empty((M, M))
    R = np.empty((M, M))
    a = np.empty(E)
    for r in range(N):
        for i in range(M):
            for col in range(M):
                X[i, col] = 0.0
            X[i, i] = 1.0
        k = 0
        while k < n:
            L = 1
            while L < cap and k + L < n and _same(pats, k, k + L, r):
                L += 1
            _rates(pats[k, r], lo, hi, q, a)
            cL = coef[L]
            for _ in range(m):
                for i in range(M):
                    for col in range(M):
                        V[i, col] = X[i, col]
                        W[i, col] = X[i, col]
                        R[i, col] = 0.0
                for j in range(Ks[L]):
                    for i in range(M):
                        for col in range(M):
                            G[i, col] = 0.0
                    for e in range(E):
                        ae = a[e]
                        if ae != 0.0:
                            s = src[e]
                            t = dst[e]
                            for col in range(M):
                                f = ae * W[s, col]
                                G[t, col] += f
                                G[s, col] -= f
                    cj = cL[j]
                    for i in range(M):
                        for col in range(M):
                            W[i, col] += G[i, col]
                            R[i, col] += cj * (W[i, col] - V[i, col])
                for i in range(M):
                    for col in range(M):
                        X[i, col] = V[i, col] + R[i, col]
            k += L
        for i in range(M):
            for col in range(M):
                F[r, i, col] = X[i, col]
    return F


@kernel
def _bits_equal(X, a, b):
    """Whether rows ``a`` and ``b`` of ``X`` are equal bit for bit (as their bytes)."""
    ra = X[a].view(np.int64)
    rb = X[b].view(np.int64)
    for i in range(ra.shape[0]):
        if ra[i] != rb[i]:
            return False
    return True


@kernel
def grid_stage(src, dst, lo, hi, delta, n, C, x0, Y, w, alpha, n_it):
    """The grid stage of the best-response search: every row of ``C`` (N, M) iterated by
    ``c <- grad phi(X(c))`` (``X``: :func:`grid_final_states`, ``phi``:
    :func:`.payoff.mixture`) for at most ``n_it`` iterations.

    A row leaves the batch when its final state moves by at most ``1e-13`` (max norm), or
    when it equals, bit for bit, the state of an earlier moving row of the same iteration
    (its *leader*): from there its path is the leader's, whose later values and states it
    takes. Returns each row's best value (the first of the largest; NaN counts as
    ``-inf``) and its state: ``(values (N,), states (N, M))``, bit for bit those of the
    loop that sweeps every live row at every iteration (tests/test_compiled_grid.py).
    """
    N, M = C.shape
    n_it = max(n_it, 1)
    ws = _row_workspace(src, lo, hi, delta, n, M)
    values = np.full((N, n_it), -np.inf)
    states = np.zeros((N, n_it, M))
    Cw = C.copy()
    Z = np.full((N, M), np.nan)
    live = np.arange(N)
    n_live = N
    f_row = np.empty(N, np.int64)
    f_lead = np.empty(N, np.int64)
    f_it = np.empty(N, np.int64)
    n_f = 0
    X = np.empty((N, M))
    lead_of = np.empty(N, np.int64)  # per live position: the position it follows, or -1
    for it in range(n_it):
        for p in range(n_live):
            _row_final_state(Cw[live[p]], x0, src, dst, lo, hi, ws, X[p])
        vals, G = mixture(X[:n_live], Y, w, alpha)
        n_keep = 0
        for p in range(n_live):
            r = live[p]
            values[r, it] = vals[p]
            d = 0.0
            nan = False
            for i in range(M):
                states[r, it, i] = X[p, i]
                diff = abs(X[p, i] - Z[r, i])
                if np.isnan(diff):
                    nan = True
                elif diff > d:
                    d = diff
            moved = nan or not (d <= 1e-13)
            for i in range(M):
                Z[r, i] = X[p, i]
                Cw[r, i] = G[p, i]
            lead_of[p] = -2  # -2: stopped, -1: a leader, else the leader's position
            if moved:
                lead_of[p] = -1
                for p2 in range(p):
                    if lead_of[p2] == -1 and _bits_equal(X, p, p2):
                        lead_of[p] = p2
                        break
            if lead_of[p] >= 0:
                f_row[n_f] = r
                f_lead[n_f] = live[lead_of[p]]
                f_it[n_f] = it
                n_f += 1
            elif lead_of[p] == -1:
                n_keep += 1
        k = 0
        for p in range(n_live):
            if lead_of[p] == -1:
                live[k] = live[p]
                k += 1
        n_live = n_keep
        if n_live == 0:
            break
    for f in range(n_f - 1, -1, -1):  # a leader's own later merges are filled first
        r, ld, it = f_row[f], f_lead[f], f_it[f]
        for j in range(it + 1, n_it):
            values[r, j] = values[ld, j]
            for i in range(M):
                states[r, j, i] = states[ld, j, i]
    best_v = np.empty(N)
    best_x = np.empty((N, M))
    for r in range(N):
        first = 0
        top = -np.inf
        for j in range(n_it):
            x = values[r, j]
            if np.isnan(x):
                x = -np.inf
            if j == 0 or x > top:
                top = x
                first = j
        best_v[r] = top
        for i in range(M):
            best_x[r, i] = states[r, first, i]
    return best_v, best_x
