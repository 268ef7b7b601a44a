"""The best response's inner loops, each one compiled call (docs/model.md, "Nash gap and
certificates").

Player ``i``'s best response maximizes ``phi(x(T))`` (:func:`.payoff.mixture`) over its
reachable set. Four loops of the search run thousands of times per solve:

- :func:`polish`: replace a control by the exact bang-bang extremal of its own payoff
  gradient while that improves the payoff;
- :func:`screen_starts`: the starts of a best response (the given controls, the
  extremals of their payoff gradients and of the initial state's, tabulated and random
  extremals, the global search's finds), their exact payoffs, and the polishing of the
  given ones and of the best others;
- :func:`fixed_point_paths`: the map ``c <- grad phi(X(c))`` from several terminal
  costates, with Anderson acceleration on the point where the gradient is taken;
- :func:`grid_objective`: ``phi`` and its exact gradient for controls on a fixed grid
  (the local optimizer's objective).

Each chains kernels of :mod:`.sweep`, :mod:`.gradient` and :mod:`.payoff`; the rules are
those of ``swarmocp.groundtruth._bestresponse`` and ``._costate``, which call them.
"""

from __future__ import annotations

import numpy as np

from ._jit import kernel
from .gradient import grid_forward, grid_gradient
from .payoff import mixture
from .sweep import extremal_control_tabled, final_state

__all__ = ["fixed_point_paths", "grid_objective", "polish", "screen_starts"]

_EPS = float(np.finfo(np.float64).eps)


@kernel
def _phi(x, Y, w, alpha):
    v, G = mixture(x.reshape((1, x.shape[0])), Y, w, alpha)
    return v[0], G[0]


@kernel
def polish(src, tgt, lo, hi, T, n_steps, max_switches, x0, Y, w, alpha, times, u, val, xT,
           n_polish, fkeys, fQ, fmeta):
    """Up to ``n_polish`` rounds: the extremal control of ``grad phi(x(T))`` replaces
    ``(times, u)`` when its payoff exceeds ``val`` by more than ``1e-15``; the first round
    that does not improve ends the loop. Returns ``(val, times, u, x(T))``."""
    for _ in range(n_polish):
        c = _phi(xT, Y, w, alpha)[1]
        t2, u2 = extremal_control_tabled(src, tgt, lo, hi, c, T, n_steps,
                                         max_switches, fkeys, fQ, fmeta)
        x2 = final_state(src, tgt, t2, u2, x0)
        v2 = _phi(x2, Y, w, alpha)[0]
        if v2 > val + 1e-15:
            times, u, val, xT = t2, u2, v2, x2
        else:
            break
    return val, times, u, xT


@kernel
def _put(PT, PU, PK, i, t, u):
    K = u.shape[0]
    PK[i] = K
    for k in range(K + 1):
        PT[i, k] = t[k]
    for k in range(K):
        PU[i, k] = u[k]


@kernel
def _unpad(PT, PU, PK, out_t, out_u):
    """Append the padded controls ``(PT, PU, PK)`` (as :func:`_put` writes them) to the
    lists ``out_t``, ``out_u`` as plain ``(times, u)`` arrays."""
    for j in range(PK.shape[0]):
        out_t.append(PT[j, :PK[j] + 1].copy())
        out_u.append(PU[j, :PK[j]].copy())


@kernel
def _memo_extremal(src, tgt, lo, hi, c, T, n_steps, max_switches, memo_c, memo_t, memo_u,
                   fkeys, fQ, fmeta):
    """:func:`.sweep.extremal_control` of ``c``, or the control a sweep of the same costate
    (bit for bit) gave before: ``memo_c[:len(memo_t)]`` with ``memo_t``, ``memo_u``."""
    M = c.shape[0]
    cb = c.view(np.int64)
    for q in range(len(memo_t)):
        mb = memo_c[q].view(np.int64)
        same = True
        for m in range(M):
            if mb[m] != cb[m]:
                same = False
                break
        if same:
            return memo_t[q], memo_u[q]
    t, u = extremal_control_tabled(src, tgt, lo, hi, c, T, n_steps,
                                   max_switches, fkeys, fQ, fmeta)
    q = len(memo_t)
    if q < memo_c.shape[0]:
        memo_c[q] = c
        memo_t.append(t)
        memo_u.append(u)
    return t, u


@kernel
def screen_starts(src, tgt, lo, hi, T, n_steps, max_switches, x0, Y, w, alpha, GT, GU, GK,
                  VT, VU, VK, R, FT, FU, FK, n_polished, n_polish, fkeys, fQ, fmeta):
    """The starts of a best response, their exact payoffs, the chosen ones polished.

    Controls come padded: ``XT`` (n, Kmax + 1) times, ``XU`` (n, Kmax, E) rates, ``XK``
    (n,) arcs of each. The starts, in this order: the given controls ``G*`` (clipped to
    ``[lo, hi]``); the extremal controls of ``grad phi`` at each given control's final
    state and at ``x0``; the tabulated controls ``V*``; the extremals of the rows of ``R``;
    the controls ``F*``. Each is valued exactly (:func:`.sweep.final_state`,
    :func:`.payoff.mixture`); the given ones and the ``n_polished`` best others (by value,
    earlier first on ties; ``n_polished < 0``: all) are polished (:func:`polish`, up to
    ``n_polish`` rounds; none when ``n_polish <= 0``).

    Returns ``(values, polished values, final states, PT, PU, PK)``: per start its payoff
    before polishing (N,), after (N,; the same where not polished), its final state
    (N, M) and its control (padded as above), after polishing.
    """
    M = x0.shape[0]
    E = src.shape[0]
    nG = GK.shape[0]
    cand_t = []
    cand_u = []
    grads = []
    for g in range(nG):
        K = GK[g]
        t = GT[g, :K + 1].copy()
        u = np.empty((K, E))
        for k in range(K):
            for e in range(E):
                u[k, e] = min(max(GU[g, k, e], lo[e]), hi[e])
        cand_t.append(t)
        cand_u.append(u)
        grads.append(_phi(final_state(src, tgt, t, u, x0), Y, w, alpha)[1])
    grads.append(_phi(x0.copy(), Y, w, alpha)[1])
    # the extremal controls met (one sweep per distinct costate, bit for bit: a given
    # start's first polishing round sweeps the costate of its gradient start again)
    n_starts = nG + len(grads) + VK.shape[0] + R.shape[0] + FK.shape[0]
    memo_c = np.empty((len(grads) + R.shape[0] + max(n_polish, 0) * n_starts, M))
    memo_t = [np.empty(0)]
    memo_u = [np.empty((0, E))]
    memo_t.clear()
    memo_u.clear()
    for c in grads:
        t, u = _memo_extremal(src, tgt, lo, hi, c, T, n_steps, max_switches, memo_c, memo_t,
                              memo_u, fkeys, fQ, fmeta)
        cand_t.append(t)
        cand_u.append(u)
    _unpad(VT, VU, VK, cand_t, cand_u)
    for j in range(R.shape[0]):
        t, u = _memo_extremal(src, tgt, lo, hi, R[j].copy(), T, n_steps, max_switches,
                              memo_c, memo_t, memo_u, fkeys, fQ, fmeta)
        cand_t.append(t)
        cand_u.append(u)
    _unpad(FT, FU, FK, cand_t, cand_u)
    N = len(cand_t)
    vals = np.empty(N)
    X = np.empty((N, M))
    for i in range(N):
        xT = final_state(src, tgt, cand_t[i], cand_u[i], x0)
        vals[i] = _phi(xT, Y, w, alpha)[0]
        X[i] = xT
    # the given starts and the n_polished best others (numpy's stable argsort of -vals:
    # larger first, earlier first on ties, NaN last)
    chosen = np.zeros(N, np.bool_)
    for g in range(nG):
        chosen[g] = True
    n_more = N - nG if n_polished < 0 else min(n_polished, N - nG)
    for _ in range(n_more):
        pick = -1
        for i in range(nG, N):
            if chosen[i]:
                continue
            if pick < 0 or (not np.isnan(vals[i])
                            and (np.isnan(vals[pick]) or vals[i] > vals[pick])):
                pick = i
        chosen[pick] = True
    pv = vals.copy()
    out_t = []
    out_u = []
    for i in range(N):
        t, u = cand_t[i], cand_u[i]
        if chosen[i] and n_polish > 0:  # as polish(), its sweeps through the memo
            val = vals[i]
            xT = X[i].copy()
            for _ in range(n_polish):
                c = _phi(xT, Y, w, alpha)[1]
                t2, u2 = _memo_extremal(src, tgt, lo, hi, c, T, n_steps, max_switches,
                                        memo_c, memo_t, memo_u, fkeys, fQ, fmeta)
                x2 = final_state(src, tgt, t2, u2, x0)
                v2 = _phi(x2, Y, w, alpha)[0]
                if v2 > val + 1e-15:
                    t, u, val, xT = t2, u2, v2, x2
                else:
                    break
            pv[i] = val
            X[i] = xT
        out_t.append(t)
        out_u.append(u)
    Kmax = 0
    for i in range(N):
        Kmax = max(Kmax, out_u[i].shape[0])
    PT = np.zeros((N, Kmax + 1))
    PU = np.zeros((N, Kmax, E))
    PK = np.empty(N, np.int64)
    for i in range(N):
        _put(PT, PU, PK, i, out_t[i], out_u[i])
    return vals, pv, X, PT, PU, PK


@kernel
def fixed_point_paths(src, tgt, lo, hi, T, n_steps, max_switches, x0, Y, w, alpha, C0,
                      n_iter, anderson, same_atol, fkeys, fQ, fmeta):
    """The fixed-point map from each row of ``C0`` (S, M); per path, its best exact point.

    Each path iterates ``z <- X(grad phi(z))`` (``X(c)``: the final state of ``c``'s
    extremal control) for at most ``n_iter`` sweeps, stopping at a fixed point (``X``
    within ``1e-13`` of ``z``) or on a point within ``same_atol`` of one an earlier sweep
    (of any path) reached. With ``anderson > 0`` the point ``z`` is extrapolated from the
    last ``anderson + 1`` pairs (least squares, numpy's default cutoff); a sweep whose value
    is below the path's best restarts from the best point. Returns ``(values (S,),
    costates (S, M), states (S, M), PT, PU, PK)``: each path's best value, the costate
    whose extremal control reached it, that control's final state, and the control itself
    (padded: times (S, Kmax + 1), rates (S, Kmax, E), arcs (S,)).
    """
    S, M = C0.shape
    n_it = max(n_iter, 1)
    seen = np.empty((S * n_it, M))
    n_seen = 0
    best_v = np.full(S, -np.inf)
    best_c = np.zeros((S, M))
    best_x = np.zeros((S, M))
    best_t = [np.zeros(2) for _ in range(S)]
    best_u = [np.zeros((1, src.shape[0])) for _ in range(S)]
    Hz = np.empty((anderson + 1, M))
    Hg = np.empty((anderson + 1, M))
    for s in range(S):
        c = C0[s].copy()
        z = np.empty(M)
        have_z = False
        n_hist = 0
        started = False
        for _ in range(n_it):
            t, u = extremal_control_tabled(src, tgt, lo, hi, c, T, n_steps,
                                           max_switches, fkeys, fQ, fmeta)
            xT = final_state(src, tgt, t, u, x0)
            v, gr = _phi(xT, Y, w, alpha)
            improved = (not started) or v > best_v[s]
            if improved:
                started = True
                best_v[s] = v
                best_c[s] = c
                best_x[s] = xT
                best_t[s] = t
                best_u[s] = u
            if have_z:
                d = 0.0
                for m in range(M):
                    d = max(d, abs(xT[m] - z[m]))
                if d <= 1e-13:
                    break  # a fixed point
            if n_seen > 0:
                closest = np.inf
                for q in range(n_seen):
                    d = 0.0
                    for m in range(M):
                        d = max(d, abs(seen[q, m] - xT[m]))
                    closest = min(closest, d)
                if closest <= same_atol:
                    break  # on a path already followed
            seen[n_seen] = xT
            n_seen += 1
            z_is_x = True
            if anderson <= 0 or not have_z:
                z = xT.copy()
            elif not improved:  # the extrapolation overshot: plain step from the best point
                n_hist = 0
                z = best_x[s].copy()
                z_is_x = False
            else:
                if n_hist == anderson + 1:  # keep the last anderson + 1 pairs
                    for q in range(anderson):
                        Hz[q] = Hz[q + 1]
                        Hg[q] = Hg[q + 1]
                    n_hist -= 1
                Hz[n_hist] = z
                Hg[n_hist] = xT
                n_hist += 1
                z = xT.copy()
                if n_hist >= 2:
                    F = Hg[:n_hist] - Hz[:n_hist]
                    dF = np.ascontiguousarray((F[1:] - F[:-1]).T)  # (M, n_hist - 1)
                    dG = np.ascontiguousarray((Hg[1:n_hist] - Hg[:n_hist - 1]).T)
                    rcond = _EPS * max(M, n_hist - 1)  # numpy's rcond=None
                    gamma = np.linalg.lstsq(dF, F[n_hist - 1].copy(), rcond)[0]
                    z = xT - dG @ gamma
                    z_is_x = False
            have_z = True
            c = gr.copy() if z_is_x else _phi(z, Y, w, alpha)[1]
    Kmax = 0
    for s in range(S):
        Kmax = max(Kmax, best_u[s].shape[0])
    PT = np.zeros((S, Kmax + 1))
    PU = np.zeros((S, Kmax, src.shape[0]))
    PK = np.empty(S, np.int64)
    for s in range(S):
        _put(PT, PU, PK, s, best_t[s], best_u[s])
    return best_v, best_c, best_x, PT, PU, PK


@kernel
def grid_objective(src, tgt, h, u, x0, Y, w, alpha, nodes, weights):
    """``(phi(x(T)), d phi / d u)`` for the controls ``u`` (K, E) on intervals ``h`` (K,):
    :func:`.gradient.grid_forward`, the payoff, :func:`.gradient.grid_gradient`."""
    xs, xi = grid_forward(src, tgt, h, u, x0, nodes)
    val, lam_T = _phi(xs[xs.shape[0] - 1].copy(), Y, w, alpha)
    return val, grid_gradient(src, tgt, h, u, xi, lam_T, nodes, weights)
