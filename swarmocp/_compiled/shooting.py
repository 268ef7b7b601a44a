"""The exact PMP shooting iteration on the players' terminal states (compiled).

``swarmocp.groundtruth._shooting.shoot`` documents the method: the Gauss-Seidel map
``G(y) = (X_1(grad_1 g(y)), X_2(grad_2 g(X_1, y_2)))`` (``X_i(c)``: the final state of
player ``i``'s extremal control for the terminal costate ``c``) iterated with Anderson
acceleration on the targets ``y``, and after a stall the plain, damped iteration. This
kernel runs that loop; the caller rebuilds the last iterate's strategies from the
costates it returns.
"""

from __future__ import annotations

import numpy as np

from ._jit import kernel
from .payoff import mixture
from .sweep import extremal_control_tabled, final_state

__all__ = ["shoot"]

_EPS = float(np.finfo(np.float64).eps)


@kernel
def _own_gradient(x, y, alpha):
    """``grad_x S_a(x - y)``, the terminal costate of the player at ``x`` against ``y``."""
    M = x.shape[0]
    return mixture(x.reshape((1, M)), y.reshape((1, M)), np.ones(1), alpha)[1][0]


@kernel
def shoot(src, tgt, lo, hi, T, n_steps, max_switches, x1_0, x2_0, y1, y2, alpha, max_iter,
          atol, anderson, fkeys, fQ, fmeta):
    """Iterate from the targets ``(y1, y2)``; returns ``(c1, c2, converged, iterations,
    residual)``: the last iterate's terminal costates (its strategies are their extremal
    controls), whether the residual ``max_i |X_i - y_i|`` fell to ``atol``, the
    iterations and the last residual."""
    M = y1.shape[0]
    y1 = y1.copy()
    y2 = y2.copy()
    best = np.inf
    stall = 0
    beta = 1.0
    res = np.inf
    accelerate = anderson > 0
    Hy = np.empty((anderson + 1, 2 * M))
    Hg = np.empty((anderson + 1, 2 * M))
    n_hist = 0
    c1 = np.zeros(M)
    c2 = np.zeros(M)
    for it in range(1, max_iter + 1):
        c1 = _own_gradient(y1, y2, alpha)
        t, u = extremal_control_tabled(src, tgt, lo, hi, c1, T, n_steps,
                                       max_switches, fkeys, fQ, fmeta)
        f1 = final_state(src, tgt, t, u, x1_0)
        y1_new = f1.copy() if accelerate else y1 + beta * (f1 - y1)
        c2 = _own_gradient(y2, y1_new, alpha)
        t, u = extremal_control_tabled(src, tgt, lo, hi, c2, T, n_steps,
                                       max_switches, fkeys, fQ, fmeta)
        f2 = final_state(src, tgt, t, u, x2_0)
        r1 = 0.0
        r2 = 0.0
        for m in range(M):
            r1 = max(r1, abs(f1[m] - y1[m]))
            r2 = max(r2, abs(f2[m] - y2[m]))
        res = max(r1, r2)
        if res <= atol:
            return c1, c2, True, it, res
        if res < 0.5 * best:
            best = res
            stall = 0
        else:
            stall += 1
            if stall >= 3:  # oscillating: plain iteration, damp the terminal-state update
                if accelerate:
                    accelerate = False
                    n_hist = 0
                else:
                    beta = max(beta * 0.5, 0.05)
                stall = 0
                best = res
        if accelerate:
            if n_hist == anderson + 1:  # keep the last anderson + 1 pairs
                for q in range(anderson):
                    Hy[q] = Hy[q + 1]
                    Hg[q] = Hg[q + 1]
                n_hist -= 1
            Hy[n_hist, :M] = y1
            Hy[n_hist, M:] = y2
            Hg[n_hist, :M] = f1
            Hg[n_hist, M:] = f2
            n_hist += 1
            g = Hg[n_hist - 1].copy()
            if n_hist >= 2:
                F = Hg[:n_hist] - Hy[:n_hist]
                dF = np.ascontiguousarray((F[1:] - F[:-1]).T)  # (2M, n_hist - 1)
                dG = np.ascontiguousarray((Hg[1:n_hist] - Hg[:n_hist - 1]).T)
                rcond = _EPS * max(2 * M, n_hist - 1)  # numpy's rcond=None
                gamma = np.linalg.lstsq(dF, F[n_hist - 1].copy(), rcond)[0]
                g = g - dG @ gamma
            y1 = g[:M].copy()
            y2 = g[M:].copy()
        else:
            y1 = y1_new
            y2 = y2 + beta * (f2 - y2)
    return c1, c2, False, max_iter, res
