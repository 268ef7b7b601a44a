"""Options of :func:`swarmocp.solve_open_loop` and of its candidate methods (frozen, validated).

:class:`SolveOptions` holds the pipeline's settings; the sub-records are the
settings of the best-response search (:class:`BestResponseOptions`), of CasADi
multiple shooting (:class:`CasadiOptions`, method ``"casadi"``) and of scipy
collocation (:class:`CollocationOptions`, method ``"solve_bvp"``). Each record
checks its fields at construction and raises ``ValueError`` naming the field.
:meth:`SolveOptions.coerce` turns the keyword form of ``solve_open_loop``
(``tol=...``, ``br_options={...}``, ``casadi_options={...}``, ``bvp_options={...}``,
as the CLI and the dataset generator pass them) into a record.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from ..game import SwarmGame
from ..policy import OpenLoopSchedule
from ._bestresponse import BestResponseOptions
from ._checks import check_bool, check_int, check_positive, coerce_record, record_fields
from ._collocation import DEFAULT_SHARPNESS, CollocationOptions
from ._multishoot import CasadiOptions
from ._shooting import GUESSES

__all__ = ["DEFAULT_RESTARTS", "DEFAULT_SHARPNESS", "BestResponseOptions", "CasadiOptions",
           "CollocationOptions", "SolveOptions"]

#: Default ``restarts`` of method ``"shooting"`` (``"casadi"``, ``"solve_bvp"``: 0, each
#: restart would be a continuation of smoothed solves).
DEFAULT_RESTARTS = 40

#: The keyword names of the sub-records in ``solve_open_loop(**fields)`` (and in the option
#: dicts the CLI and the dataset files store).
#: ``prove=None`` proves certificates of games with at most this many vertices.
PROVE_AUTO_MAX_VERTICES = 4

_ALIASES = {"br_options": "best_response", "casadi_options": "casadi",
            "bvp_options": "collocation"}


@dataclass(frozen=True, kw_only=True)
class SolveOptions:
    """Settings of :func:`swarmocp.solve_open_loop` (validated at construction).

    Attributes
    ----------
    tol : float, default 1e-5
        Nash-gap tolerance of the certificate.
    guesses : tuple of {"gradient", "hold", "reverse"} or OpenLoopSchedule
        Initial guesses, in order of preference (default ``("gradient", "reverse")``; a
        single string is one guess). A schedule starts from its controls, clipped into
        the box.
    certify : bool, default True
        False: no best-response iteration; the first candidate's Nash gap decides.
    max_rounds : int, default 30
        Best-response rounds per candidate (>= 1).
    restarts : int or None, default None
        Seeded random restarts when no guess gives a pure equilibrium; None:
        :data:`DEFAULT_RESTARTS` for method ``"shooting"``, 0 for the smoothed methods
        (:meth:`restarts_for`).
    seed : int, default 0
        Seed of the restarts.
    double_oracle : bool, default True
        Search for a mixed equilibrium when no pure one was certified.
    max_oracle : int, default 50
        Double-oracle iterations (>= 1). A state stops earlier where its mixture is
        certified; 25 left one ten-region state at ``alpha = 20`` uncertified (its
        gains 1.5e-5 after 25 iterations; certified after 27, benchmarks/RESULTS.md,
        2026-12-21, third session).
    pmp_max_iter : int, default 40
        Shooting iterations (0: no PMP stage).
    output_points : int, default 101
        Uniform points merged into the returned trajectory's grid (>= 2).
    best_response : BestResponseOptions
        Best-response search settings (keyword ``br_options`` of ``solve_open_loop``).
    casadi : CasadiOptions
        Method ``"casadi"`` settings (keyword ``casadi_options``).
    collocation : CollocationOptions
        Method ``"solve_bvp"`` settings (keyword ``bvp_options``).
    prove : bool or None, default None
        Try to *prove* the certificate (an upper bound on the Nash gap by outer
        polytopes of the reachable sets, :mod:`._bound`, valid where the payoff is
        convex: ``alpha <= 1``; above it only a vertex range test can prove it, which
        holds for short horizons). None: when ``alpha <= 1`` and
        ``M <= PROVE_AUTO_MAX_VERTICES`` (the bound's cost grows quickly with the
        dimension, docs/certificates.md).
    prove_max_seconds : float, default 20.0
        Time budget of the bound per player, in CPU seconds of the process (a stopped
        or starved process keeps its budget).

    The sub-records also accept a dict of their fields (converted at construction).
    """

    tol: float = 1e-5
    guesses: tuple[str | OpenLoopSchedule, ...] = ("gradient", "reverse")
    certify: bool = True
    max_rounds: int = 30
    restarts: int | None = None
    seed: int = 0
    double_oracle: bool = True
    max_oracle: int = 50
    pmp_max_iter: int = 40
    output_points: int = 101
    best_response: BestResponseOptions = field(default_factory=BestResponseOptions)
    casadi: CasadiOptions = field(default_factory=CasadiOptions)
    collocation: CollocationOptions = field(default_factory=CollocationOptions)
    prove: bool | None = None
    prove_max_seconds: float = 20.0

    def __post_init__(self) -> None:
        check_positive("tol", self.tol)
        if self.prove is not None:
            check_bool("prove", self.prove)
        check_positive("prove_max_seconds", self.prove_max_seconds)
        raw = self.guesses
        guesses = (raw,) if isinstance(raw, str | OpenLoopSchedule) else raw
        try:
            guesses = tuple(guesses)
        except TypeError:
            guesses = ()
        if not guesses or any(not isinstance(g, OpenLoopSchedule) and g not in GUESSES
                              for g in guesses):
            raise ValueError(f"`guesses` must be a non-empty sequence of {GUESSES} or "
                             f"OpenLoopSchedule objects; got {raw!r}")
        object.__setattr__(self, "guesses", guesses)
        check_bool("certify", self.certify)
        check_bool("double_oracle", self.double_oracle)
        for key, low in (("max_rounds", 1), ("max_oracle", 1), ("pmp_max_iter", 0),
                         ("output_points", 2), ("seed", 0)):
            check_int(key, getattr(self, key), low)
        if self.restarts is not None:
            check_int("restarts", self.restarts, 0)
        object.__setattr__(self, "best_response",
                           coerce_record(BestResponseOptions, self.best_response, "br_options"))
        object.__setattr__(self, "casadi", CasadiOptions.coerce(self.casadi))
        object.__setattr__(self, "collocation", CollocationOptions.coerce(self.collocation))

    def prove_for(self, game: SwarmGame) -> bool:
        """Whether a solve of ``game`` tries to prove its certificate (``prove`` resolved)."""
        if self.prove is not None:
            return bool(self.prove)
        return game.n_vertices <= PROVE_AUTO_MAX_VERTICES and game.alpha <= 1.0

    def restarts_for(self, method: str) -> int:
        """``restarts``, or its default for ``method`` when None."""
        if self.restarts is not None:
            return int(self.restarts)
        return DEFAULT_RESTARTS if method == "shooting" else 0

    def check_guesses(self, game: SwarmGame) -> None:
        """Raise ``ValueError`` unless every schedule guess fits ``game`` (edges, span)."""
        T = game.horizon
        for g in self.guesses:
            if not isinstance(g, OpenLoopSchedule):
                continue
            if g.u1.shape[1] != game.n_edges:
                raise ValueError(f"a guess schedule must have {game.n_edges} controls per "
                                 f"interval (one per edge); got {g.u1.shape[1]}")
            if abs(g.times[0]) > 1e-9 or abs(g.times[-1] - T) > 1e-9 * max(1.0, T):
                raise ValueError(f"a guess schedule must span [0, T] = [0, {T}]; got "
                                 f"[{g.times[0]}, {g.times[-1]}]")

    def replace(self, **changes: Any) -> SolveOptions:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def keys(cls) -> list[str]:
        """The accepted keyword names: the fields and the sub-records' keyword aliases."""
        return sorted(set(record_fields(cls)) | set(_ALIASES))

    @classmethod
    def coerce(cls, options: SolveOptions | dict[str, Any] | None = None,
               **fields: Any) -> SolveOptions:
        """Options from a record, a dict of keywords, or None, with ``fields`` on top.

        Keywords are the field names or the aliases ``br_options``, ``casadi_options``
        and ``bvp_options`` of the sub-records. Unknown keys raise ``ValueError``.
        """
        if options is not None and not isinstance(options, cls | dict):
            raise TypeError(f"`options` must be SolveOptions, a dict or None; got "
                            f"{type(options).__name__}")
        base = options if isinstance(options, cls) else cls()
        given = {**(options if isinstance(options, dict) else {}), **fields}
        if not given:
            return base
        unknown = set(given) - set(cls.keys())
        if unknown:
            raise ValueError(f"unknown option(s) {sorted(unknown)}; expected some of "
                             f"{cls.keys()}")
        changes: dict[str, Any] = {}
        for key, value in given.items():
            if key in _ALIASES:
                name = _ALIASES[key]
                sub = {"best_response": BestResponseOptions, "casadi": CasadiOptions,
                       "collocation": CollocationOptions}[name]
                changes[name] = coerce_record(sub, value, key)
            else:
                changes[key] = value
        return dataclasses.replace(base, **changes)
