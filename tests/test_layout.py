"""Package layout: the import graph has no cycles and respects a declared layering.

The graph is read from the source with :mod:`ast` (nothing is imported): every
``import`` and ``from ... import`` statement of ``swarmocp``, ``pinn`` and
``nashq``, at module level or inside functions, relative imports resolved. An
edge ``a -> b`` means module ``a`` names module ``b``; ``from pkg import name``
points at the submodule ``pkg.name`` when there is one, else at ``pkg`` (its
``__init__``). A package's ``__init__`` is the node ``pkg``. That importing
``pkg.sub`` also runs ``pkg/__init__.py`` is not an edge: it is how Python
works, not a dependency the code chose.

Rules (docs/model.md, "Architecture and layering"):

1. No cycles, ``__init__`` nodes included: a package ``__init__`` that
   re-exports its submodules is fine, but then a submodule that imports its
   package (``from . import name`` of a re-export) closes a cycle. A module
   never imports the ``__init__`` of its own package.
2. Every module belongs to a layer of :data:`LAYERS` (low to high) and imports
   only from its own layer or lower ones. Packages with an internal order
   (:data:`INTERNAL`) are checked against it too, for imports inside them.
3. ``pinn`` and ``nashq`` are independent: neither imports the other.

A new module must be added to the tables below (the test names it); add it
to the lowest layer that holds everything it imports.
"""

from __future__ import annotations

import ast
import fnmatch
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("swarmocp", "pinn", "nashq")

#: Global layers, low to high. A pattern is a module name or an fnmatch
#: pattern (``pkg.*`` matches the submodules of ``pkg``, not ``pkg`` itself).
#: A module takes the layer of its exact name if listed, else of the first
#: pattern that matches it.
LAYERS: list[list[str]] = [
    # model data and helpers that import nothing from the project
    ["swarmocp._io", "swarmocp._workers", "swarmocp._version", "swarmocp.graph", "swarmocp.states",
     "swarmocp.algebra", "swarmocp.configfile", "swarmocp.bimatrix", "swarmocp._torch",
     "swarmocp._compiled", "swarmocp._compiled.*"],
    # the game value and its presets
    ["swarmocp.game", "swarmocp.cases"],
    # views of one game: CasADi functions, policies, exact flows, export
    ["swarmocp.symbolic", "swarmocp.policy", "swarmocp._pwc", "swarmocp.export"],
    # rollouts of any policy
    ["swarmocp.simulate"],
    # open-loop Nash ground truth (internal order below)
    ["swarmocp.groundtruth", "swarmocp.groundtruth.*"],
    # the public facade `import swarmocp`
    ["swarmocp"],
    # evaluation of policies against ground truth, audits of certificates
    ["swarmocp.evaluate", "swarmocp.audit", "swarmocp.audit.*", "swarmocp.exploit",
     "swarmocp.exploit.*"],
    # ground-truth datasets
    ["swarmocp.dataset", "swarmocp.dataset.*"],
    # the torch-based solvers (independent of each other, rule 3)
    ["pinn", "pinn.*", "nashq", "nashq.*"],
    # validation reports
    ["swarmocp.report", "swarmocp.report.*"],
    # the paper's pipeline end to end
    ["swarmocp.reproduce"],
    # the command line
    ["swarmocp.cli", "swarmocp.cli.*", "swarmocp.__main__"],
]

#: Internal orders, low to high, checked for imports between two modules of
#: the same package. Same matching rules as :data:`LAYERS`.
INTERNAL: dict[str, list[list[str]]] = {
    "swarmocp._compiled": [
        ["swarmocp._compiled._jit"],
        ["swarmocp._compiled.flows"],
        ["swarmocp._compiled.*"],
        ["swarmocp._compiled"],
    ],
    "swarmocp.groundtruth": [
        ["swarmocp.groundtruth._checks"],  # argument validation, no project imports
        ["swarmocp.groundtruth._sweep"],
        ["swarmocp.groundtruth._strategy", "swarmocp.groundtruth._candidate",
         "swarmocp.groundtruth._costate"],
        # candidate methods and best responses
        ["swarmocp.groundtruth._shooting", "swarmocp.groundtruth._collocation",
         "swarmocp.groundtruth._bestresponse", "swarmocp.groundtruth._bound"],
        ["swarmocp.groundtruth._multishoot"],  # reuses the collocation transcription
        # the options records of the pipeline's stages, the best-response
        # iteration and the double oracle
        ["swarmocp.groundtruth._options", "swarmocp.groundtruth._equilibrium",
         "swarmocp.groundtruth._iteration", "swarmocp.groundtruth._oracle"],
        ["swarmocp.groundtruth._result"],
        ["swarmocp.groundtruth._solve"],
        ["swarmocp.groundtruth"],
    ],
    "swarmocp.audit": [
        ["swarmocp.audit._nlp", "swarmocp.audit._dp"],
        ["swarmocp.audit._audit"],
        ["swarmocp.audit"],
    ],
    "swarmocp.exploit": [
        ["swarmocp.exploit._options", "swarmocp.exploit._result", "swarmocp.exploit._judge"],
        ["swarmocp.exploit._search"],
        ["swarmocp.exploit._starts", "swarmocp.exploit._shooting"],
        ["swarmocp.exploit._solve"],
        ["swarmocp.exploit"],
    ],
    "swarmocp.dataset": [
        ["swarmocp.dataset.format", "swarmocp.dataset.sample"],
        ["swarmocp.dataset.generate"],
        ["swarmocp.dataset"],
    ],
    "swarmocp.report": [
        ["swarmocp.report.figures", "swarmocp.report.render"],
        ["swarmocp.report.validate"],
        ["swarmocp.report"],
    ],
    "swarmocp.cli": [
        ["swarmocp.cli.common"],
        ["swarmocp.cli.*"],
        ["swarmocp.cli"],
    ],
    "pinn": [
        ["pinn.config", "pinn.coords", "pinn.ops", "pinn.data", "pinn._cache"],
        ["pinn.network"],
        ["pinn.residual", "pinn.casadi_model"],
        ["pinn.policy"],
        ["pinn.train"],
        ["pinn.select"],
        ["pinn.recipe"],
        ["pinn"],
    ],
    "nashq": [
        ["nashq.lemke", "nashq.replay", "nashq.env"],
        ["nashq.stage"],
        ["nashq.config"],
        ["nashq.agent"],
        ["nashq.policy"],
        ["nashq.train"],
        ["nashq"],
    ],
}


# --------------------------------------------------------------------- graph
def _modules() -> dict[str, tuple[Path, bool]]:
    """Module name -> (file, is_package) for every ``.py`` file of the packages."""
    mods: dict[str, tuple[Path, bool]] = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            is_pkg = parts[-1] == "__init__"
            if is_pkg:
                parts = parts[:-1]
            mods[".".join(parts)] = (f, is_pkg)
    return mods


def _resolve(name: str, mods: dict) -> str | None:
    """The longest prefix of ``name`` that is a project module (None: external)."""
    while name and name not in mods:
        name = name.rpartition(".")[0]
    return name or None


def import_graph() -> dict[str, set[str]]:
    """``{module: {project modules it imports}}`` read from the source."""
    mods = _modules()
    graph: dict[str, set[str]] = {}
    for name, (path, is_pkg) in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        package = name.split(".") if is_pkg else name.split(".")[:-1]
        targets: set[str] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package[: len(package) - node.level + 1]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                for alias in node.names:
                    sub = f"{module}.{alias.name}"
                    targets.add(sub if sub in mods else module)
        graph[name] = {m for t in targets if (m := _resolve(t, mods)) and m != name}
    return graph


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a list of modules, or None."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*stack[stack.index(nxt):], nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def _rank(module: str, layers: list[list[str]]) -> int | None:
    for i, layer in enumerate(layers):
        if module in layer:
            return i
    for i, layer in enumerate(layers):
        if any(("*" in p or "?" in p) and fnmatch.fnmatchcase(module, p) for p in layer):
            return i
    return None


def _in_package(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


GRAPH = import_graph()


# --------------------------------------------------------------------- tests
def test_graph_is_read():
    # A sanity check of the reader itself on edges that must be there.
    assert "swarmocp.game" in GRAPH["swarmocp.symbolic"]
    assert "swarmocp.groundtruth._sweep" in GRAPH["swarmocp.groundtruth._strategy"]
    assert "swarmocp.groundtruth" in GRAPH["swarmocp"]
    assert "swarmocp.report.figures" in GRAPH["swarmocp.report.validate"]  # `from . import`


def test_every_module_has_a_layer():
    unknown = sorted(m for m in GRAPH if _rank(m, LAYERS) is None)
    assert not unknown, (f"modules missing from LAYERS in {Path(__file__).name}: {unknown}; "
                         "add each to the lowest layer holding everything it imports")
    unknown = sorted(m for m in GRAPH for pkg, order in INTERNAL.items()
                     if _in_package(m, pkg) and _rank(m, order) is None)
    assert not unknown, (f"modules missing from INTERNAL in {Path(__file__).name}: {unknown}; "
                         "add each to its package's internal order")


def test_no_import_cycles():
    cycle = _find_cycle(GRAPH)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_no_module_imports_its_own_package_init():
    packages = {m for m, (_, is_pkg) in _modules().items() if is_pkg}
    bad = sorted(f"{m} -> {t}" for m, targets in GRAPH.items() for t in targets
                 if m not in packages and m.rpartition(".")[0] == t)
    assert not bad, f"submodules importing their own package's __init__: {bad}"


def test_layering():
    bad = []
    for m, targets in sorted(GRAPH.items()):
        rm = _rank(m, LAYERS)
        for t in sorted(targets):
            rt = _rank(t, LAYERS)
            if rm is not None and rt is not None and rt > rm:
                bad.append(f"{m} (layer {rm}) -> {t} (layer {rt})")
            for pkg, order in INTERNAL.items():
                if _in_package(m, pkg) and _in_package(t, pkg):
                    im, it = _rank(m, order), _rank(t, order)
                    if im is not None and it is not None and it > im:
                        bad.append(f"{m} -> {t} (inside {pkg}: {im} < {it})")
    assert not bad, "imports from a higher layer:\n  " + "\n  ".join(bad)


def test_pinn_and_nashq_are_independent():
    bad = sorted(f"{m} -> {t}" for m, targets in GRAPH.items() for t in targets
                 if (_in_package(m, "pinn") and _in_package(t, "nashq"))
                 or (_in_package(m, "nashq") and _in_package(t, "pinn")))
    assert not bad, f"pinn and nashq import each other: {bad}"


#: Packages whose modules are all implementation, behind the package's ``__init__``.
PRIVATE_PACKAGES = ("swarmocp/groundtruth", "swarmocp/audit", "swarmocp/exploit")


@pytest.mark.parametrize("folder", PRIVATE_PACKAGES)
def test_implementation_modules_are_private(folder):
    public = sorted(p.name for p in (ROOT / folder).glob("*.py")
                    if p.name != "__init__.py" and not p.name.startswith("_"))
    assert not public, f"public implementation modules in {folder}/: {public}"


# ---------------------------------------------------------------- public API
SWARMOCP_ALL = [
    "CASES", "BestResponse", "CombinedPolicy", "FeedbackPolicy", "GameAlgebra", "Graph",
    "NashGap", "NumpyOps", "OpenLoopResult", "OpenLoopSchedule", "Policy", "Status",
    "SwarmGame", "SymbolicModel", "Trajectory", "__version__", "best_response", "costates",
    "get_case", "load_game", "nash_gap", "propagate", "sample_states", "simulate",
    "solve_open_loop", "symbolic", "validate_density",
]

PINN_ALL = [
    "PRESETS", "RECIPES", "FunctionValue", "HJIResidual", "PINNConfig", "PINNModel", "Recipe",
    "RecipeResult", "Selection", "Supervision", "TorchOps", "TrainResult", "ValidationScore",
    "ValueEval", "ValueNetwork", "casadi_policy", "casadi_value", "casadi_value_and_grad",
    "default_recipe", "hji_residual", "horizon_schedule", "load_config", "load_model",
    "lr_schedule", "nash_controls", "preset", "sample_points", "supervision_from_dataset",
    "torch_algebra", "train", "train_best_of", "train_recipe",
]

NASHQ_ALL = [
    "DEFAULT_DT", "PRESETS", "STAGE_STATUS", "NashDQNAgent", "NashQConfig", "NashQPolicy",
    "QNetwork", "StageSolution", "SwarmEnv", "TrainResult", "control_vertices", "epsilon_at",
    "is_equilibrium", "load_config", "load_policy", "observation", "save_model", "solve_stage",
    "solve_stage_batch", "train",
]


@pytest.mark.parametrize("package, expected", [("swarmocp", SWARMOCP_ALL), ("pinn", PINN_ALL),
                                               ("nashq", NASHQ_ALL)])
def test_public_api(package, expected):
    if package != "swarmocp":
        pytest.importorskip("torch")
    mod = importlib.import_module(package)
    assert sorted(mod.__all__) == sorted(expected), (
        f"{package}.__all__ changed: added {sorted(set(mod.__all__) - set(expected))}, "
        f"removed {sorted(set(expected) - set(mod.__all__))} (update docs/api.md and this list)")
    missing = [name for name in mod.__all__ if not hasattr(mod, name)]
    assert not missing, f"{package}.__all__ lists names it does not define: {missing}"


def test_api_doc_lists_the_public_api():
    text = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    missing = [f"{pkg}.{name}" for pkg, names in
               (("swarmocp", SWARMOCP_ALL), ("pinn", PINN_ALL), ("nashq", NASHQ_ALL))
               for name in names if f"`{name}" not in text]
    assert not missing, f"docs/api.md does not mention: {missing}"

