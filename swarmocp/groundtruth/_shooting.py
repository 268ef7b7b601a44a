"""Indirect shooting for the open-loop Nash PMP with the exact (hard) bang-bang law.

The PMP boundary-value problem (docs/model.md, "Open-loop Nash (PMP)") couples
the players only through
the terminal costates ``lam_i(T) = grad_{x_i} g_i(x_1(T), x_2(T))``, and with
the hard bang-bang law the costate equation does not involve the state (see
:mod:`swarmocp.sweep`). Shooting on the unknown *terminal states*
``(y_1, y_2)`` therefore needs no smoothing and no sharpness continuation:

1. ``c_i = grad_{x_i} g_i(y_1, y_2)``;
2. integrate ``lam_i`` backward from ``c_i`` exactly
   (:func:`~swarmocp.sweep.extremal_control`: switching times by root finding
   on the matrix-exponential flow), giving the bang-bang control ``u_i``;
3. propagate ``x_i`` forward exactly; the residual is ``x_i(T) - y_i``.

The residual map is piecewise smooth (it jumps where the switching structure
changes), so it is solved by a Gauss-Seidel fixed-point iteration (player 2
uses player 1's updated final state) with Anderson acceleration (the plain
iteration converges only linearly, ~0.5 per step on ten-region), falling back
to the plain, damped iteration after a stall. At a zero
residual the pair satisfies every PMP condition with the hard law, and
re-simulating its piecewise-constant controls reproduces it exactly.

The spurious singular extremal of the smoothed problems (``x_1(T) =
x_2(T)``, where all switching functions vanish) is not a fixed point here
unless ``x_1(0) = x_2(0)``: with zero switching functions the hard law holds
the controls at ``u_min``.
"""

from __future__ import annotations

import numpy as np

from .._compiled import shooting as _kernel
from ..game import SwarmGame
from ..policy import OpenLoopSchedule
from ._candidate import Candidate, CandidateStatus
from ._costate import _plain
from ._strategy import Strategy
from ._sweep import _max_switches, _n_steps, extremal_control, flow_table

__all__ = ["GUESSES", "initial_guess", "shoot"]

GUESSES = ("gradient", "hold", "reverse")


def _grads(game: SwarmGame, y1: np.ndarray, y2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a, b = game.algebra.own_payoff_gradients(y1, y2)
    return np.asarray(a, float), np.asarray(b, float)


def initial_guess(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray,
                  kind: str | OpenLoopSchedule) -> tuple[Strategy, Strategy]:
    """A starting strategy pair.

    ``"gradient"``: each player's extremal for its payoff gradient at the
    initial densities (each separates from the other as if the other stayed);
    ``"hold"``: both hold ``u_min``; ``"reverse"``: extremals for the negated
    gradients (a crossing start, which finds the other equilibria of
    two-region). An :class:`~swarmocp.OpenLoopSchedule` starts from its
    controls (clipped into the control box).
    """
    T = game.horizon
    if isinstance(kind, OpenLoopSchedule):
        t = np.asarray(kind.times, dtype=float)
        if kind.u1.shape[1] != game.n_edges:
            raise ValueError(f"guess schedule must have {game.n_edges} controls per interval; "
                             f"got {kind.u1.shape[1]}")
        if abs(t[0]) > 1e-9 or abs(t[-1] - T) > 1e-9 * max(1.0, T):
            raise ValueError(f"guess schedule must span [0, T] = [0, {T}]; got "
                             f"[{t[0]}, {t[-1]}]")
        t = t.copy()
        t[0], t[-1] = 0.0, T
        lo, hi = game.graph.u_min_array, game.graph.u_max_array
        return (Strategy.of(game, x1_0, t, np.clip(kind.u1, lo, hi), "schedule"),
                Strategy.of(game, x2_0, t, np.clip(kind.u2, lo, hi), "schedule"))
    if kind == "hold":
        u = game.graph.u_min_array[None, :]
        t = np.array([0.0, T])
        return (Strategy.of(game, x1_0, t, u, "hold"), Strategy.of(game, x2_0, t, u, "hold"))
    c1, c2 = _grads(game, x1_0, x2_0)
    if kind == "reverse":
        c1, c2 = -c1, -c2
    elif kind != "gradient":
        raise ValueError(f"unknown initial guess {kind!r}; expected one of {GUESSES}")
    return (Strategy.of(game, x1_0, *extremal_control(game, c1), kind),
            Strategy.of(game, x2_0, *extremal_control(game, c2), kind))


def shoot(game: SwarmGame, x1_0: np.ndarray, x2_0: np.ndarray, s1: Strategy, s2: Strategy, *,
          max_iter: int = 40, atol: float = 1e-12, anderson: int = 4) -> Candidate:
    """Solve the PMP residual ``x_i(T) - y_i = 0`` from the pair ``(s1, s2)``.

    The Gauss-Seidel map ``G(y) = (x_1(T), x_2(T))`` (player 2 answers player
    1's new final state) is iterated with Anderson acceleration of depth
    ``anderson`` (0: plain iteration); after a stall the acceleration is
    switched off and the plain iteration is damped. Only the *targets* ``y``
    are extrapolated: every iterate's strategies are exact bang-bang extremals.

    Returns
    -------
    Candidate
        The last iterate (bang-bang strategies with exact switching times);
        ``status`` CONVERGED iff the residual fell below ``atol``, else NOT_CONVERGED.
    """
    g = game.graph
    c1, c2, converged, it, res = _kernel.shoot(
        g.sources, g.targets, g.u_min_array, g.u_max_array, float(game.horizon),
        _n_steps(game, 128), _max_switches(game), _plain(x1_0), _plain(x2_0),
        _plain(s1.final), _plain(s2.final), float(game.alpha), int(max_iter), float(atol),
        int(anderson), *flow_table(game, _n_steps(game, 128)))
    if it == 0:  # no iteration: the pair as given
        return Candidate(s1=s1, s2=s2, converged=False, iterations=0, residual=float(res),
                         status=CandidateStatus.NOT_CONVERGED, method="shooting",
                         message=f"PMP residual {res:.1e} after 0 iterations")
    # the last iterate's strategies: the extremal controls of its costates (the kernel's)
    n1 = Strategy.of(game, x1_0, *extremal_control(game, c1), "pmp")
    n2 = Strategy.of(game, x2_0, *extremal_control(game, c2), "pmp")
    if converged:
        return Candidate(s1=n1, s2=n2, converged=True, iterations=it, residual=res,
                         status=CandidateStatus.CONVERGED, method="shooting",
                         message=f"PMP residual {res:.1e} after {it} iteration(s)")
    # the last LMO pair is admissible; its residual is the distance to its own targets
    return Candidate(s1=n1, s2=n2, converged=False, iterations=max_iter, residual=res,
                     status=CandidateStatus.NOT_CONVERGED, method="shooting",
                     message=f"PMP residual {res:.1e} after {max_iter} iterations")
