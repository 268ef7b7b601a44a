"""The exact bang-bang costate sweep and exact final states (docs/model.md, "Bang-bang law").

The key structural fact used by the best response and the shooting solver:
with the bang-bang law ``u_e = u_max`` if ``lam_t > lam_s`` else ``u_min``
(the sign of ``sigma_e = x_s (lam_t - lam_s)`` does not depend on ``x_s >
0``), the costate equation no longer involves the state. Given a terminal
costate ``c``, :func:`extremal_control` integrates it backward *exactly*,
locating every switching time by root finding on the exact flow. The result
is the control that maximizes the linear terminal payoff ``c . x(T)`` over all
admissible controls, from every initial density at once (it is the dynamic
programming solution of the controlled Markov chain whose generator is
``A(u)``). This is the "linear maximization oracle" over a player's
reachable set.
"""

from __future__ import annotations

import threading

import numpy as np

from .._compiled import sweep as _kernels
from ..game import SwarmGame

__all__ = ["clear_memo", "extremal_control", "final_state", "flow_table"]

_STEPS: dict[tuple, int] = {}


def _n_steps(game: SwarmGame, n_steps: int) -> int:
    """Steps short enough for the root polynomials: ``delta |A(u)|_1 <= 1/4`` (cached)."""
    key = (game, n_steps)
    out = _STEPS.get(key)
    if out is None:
        g = game.graph
        rate = float(np.max(np.abs(g.generator(g.u_max_array)).sum(axis=0)))
        out = max(n_steps, int(np.ceil(game.horizon * rate / 0.25)))
        _STEPS[key] = out
    return out


def _max_switches(game: SwarmGame) -> int:
    """The sweep's default budget of switches: ``20 E + 50``."""
    return 20 * game.n_edges + 50


#: Memo of exact results (:func:`final_state`, :func:`extremal_control`) keyed by the
#: game and the bytes of the inputs. Both functions are deterministic, so a hit returns
#: exactly what a recomputation would (results do not depend on the cache's state).
_MEMO: dict[tuple, tuple[np.ndarray, ...]] = {}
_MEMO_MAX = 20000


def clear_memo() -> None:
    """Forget the memoized exact results (e.g. between timed runs of a benchmark).

    Results never depend on the memo; only the time of a repeated computation does.
    """
    _MEMO.clear()


def _memo_put(key: tuple, value: tuple[np.ndarray, ...]) -> None:
    if len(_MEMO) >= _MEMO_MAX:
        _MEMO.clear()
    for v in value:
        v.setflags(write=False)
    _MEMO[key] = value


def final_state(game: SwarmGame, times: np.ndarray, u: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """``x(T)`` under a piecewise-constant control, exactly (a fresh array; memoized).

    Every arc is integrated by the compiled order-12 series of its sparse generator on
    substeps with ``h |A(u)|_1 <= 1/4`` (:func:`swarmocp._compiled.sweep.final_state`),
    exact to rounding for any control, bang-bang or not.
    """
    times = np.ascontiguousarray(times, dtype=float)
    u = np.ascontiguousarray(u, dtype=float)
    x0 = np.ascontiguousarray(x0, dtype=float)
    key = ("final", game, u.shape, times.tobytes(), u.tobytes(), x0.tobytes())
    hit = _MEMO.get(key)
    if hit is None:
        hit = (np.asarray(_final_state(game, times, u, x0), dtype=float),)
        _memo_put(key, hit)
    return hit[0].copy()


def _final_state(game: SwarmGame, times: np.ndarray, u: np.ndarray, x0: np.ndarray
                 ) -> np.ndarray:
    g = game.graph
    return _kernels.final_state(g.sources, g.targets, times, u, x0)


def extremal_control(game: SwarmGame, c: np.ndarray, *, n_steps: int = 128,
                     max_switches: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The bang-bang control maximizing ``c . x(T)`` (memoized; see :func:`_extremal_control`).

    Returns fresh arrays ``(times (K+1,), u (K, E))``.
    """
    c = np.ascontiguousarray(c, dtype=float)
    key = ("extremal", game, c.tobytes(), n_steps, max_switches)
    hit = _MEMO.get(key)
    if hit is None:
        hit = _extremal_control(game, c, n_steps=n_steps, max_switches=max_switches)
        _memo_put(key, hit)
    return hit[0].copy(), hit[1].copy()


def _extremal_control(game: SwarmGame, c: np.ndarray, *, n_steps: int = 128,
                      max_switches: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The bang-bang control maximizing ``c . x(T)``, with exact switching times.

    Integrates ``dlam/dt = -A(u(lam))^T lam``, ``lam(T) = c``, backward with
    the hard law ``u_e = u_max_e`` if ``lam_t(e) > lam_s(e)`` else ``u_min_e``
    (ties: the backward derivative decides, then the current arc is kept).
    Sign changes of ``lam_t - lam_s`` are detected on steps of ``T / n_steps``
    (compiled: :func:`swarmocp._compiled.sweep.extremal_control`); each
    switching time is then located by regula falsi on the exact flow (to
    ~1e-15 T). Two switches of one edge within a single step would be missed;
    the control returned is admissible regardless, and callers evaluate it
    exactly.

    Parameters
    ----------
    game : SwarmGame
    c : ndarray, shape (M,)
        Terminal costate (payoff gradient).

    Returns
    -------
    times : ndarray, shape (K+1,)
    u : ndarray, shape (K, E)
        Piecewise-constant bang-bang control, one row per arc.
    """
    g = game.graph
    n_steps = _n_steps(game, n_steps)
    max_switches = _max_switches(game) if max_switches is None else max_switches
    return _kernels.extremal_control_tabled(
        g.sources, g.targets, g.u_min_array, g.u_max_array,
        np.ascontiguousarray(c, dtype=float), float(game.horizon), int(n_steps),
        int(max_switches), *flow_table(game, n_steps))


_TABLES: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def flow_table(game: SwarmGame, n_steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The table of dense step flows of ``game``'s sweeps on ``n_steps`` detection steps
    (:func:`swarmocp._compiled.sweep.flow_table`), one per game, step count and thread (the
    kernels fill it; results never depend on it: a flow read back is the flow computed)."""
    key = (game, int(n_steps), threading.get_ident())
    table = _TABLES.get(key)
    if table is None:
        if len(_TABLES) >= 16:  # at most 16 x 4096 flows of 12 x 12 (75 MB)
            _TABLES.clear()
        M = game.n_vertices
        dense = M <= _kernels.DENSE_MAX_M and game.n_edges <= 62
        table = _kernels.flow_table(M, game.horizon / n_steps,
                                    _kernels.TABLE_SLOTS if dense else 0)
        _TABLES[key] = table
    return table
