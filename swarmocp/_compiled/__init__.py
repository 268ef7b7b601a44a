"""Compiled array kernels of the exact piecewise-constant flows (docs/model.md, "Dynamics").

The ground truth's inner loops (matrix exponentials of small generators, the
exact bang-bang costate sweep, the proof's arc check, the batched step-grid
sweeps) are a few thousand floating-point operations each, called tens of
thousands of times per solve: in numpy their cost is interpreter and small-array
overhead. Here they are compiled once per machine with numba
(:func:`._jit.kernel`: ``cache=True`` writes the machine code next to this package,
so a new process loads it instead of compiling again).

Every kernel takes and returns plain numpy arrays and scalars: nothing here
imports the rest of the project (the model layer builds the arrays: generators,
incidence, bounds), so each formula keeps one implementation.

Modules, one concept each:

- :mod:`.flows`: matrix exponentials and forward/backward products;
- :mod:`.sweep`: the exact bang-bang costate sweep and exact final states;
- :mod:`.bound`: the proof's HJB sign check along an extremal control's arcs;
- :mod:`.support`: a cut's verified support value (sweep, costates, check) in one call;
- :mod:`.payoff`: the expected Boltzmann payoff against a mixture and its gradient;
- :mod:`.response`: the best response's loops (polishing, fixed-point paths, grid objective);
- :mod:`.shooting`: the exact PMP shooting iteration;
- :mod:`.gradient`: exact payoff gradients of controls on a fixed grid;
- :mod:`.grid`: batched step-grid sweeps of many terminal costates;
- :mod:`.screen`: the first distinct rows of many candidate points.
"""

from __future__ import annotations
