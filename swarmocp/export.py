"""Export the game's CasADi functions: serialized ``.casadi`` files and generated C code."""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca

from .game import SwarmGame
from .symbolic import build_functions, symbolic

__all__ = ["export_model"]


def _c_name(game: SwarmGame) -> str:
    return "".join(c if c.isalnum() else "_" for c in game.name)


def export_model(game: SwarmGame, out_dir: str | Path) -> dict[str, object]:
    """Write the game's functions to ``out_dir``.

    Files written:

    - ``<function>.casadi``: each function serialized (``casadi.Function.load``);
    - ``<case>_model.c`` and ``<case>_model.h``: C code of every function, each
      exported as ``<case>_<function>`` with CasADi's standard calling
      convention (compile with ``cc -shared -fPIC``; load with
      ``casadi.external``);
    - ``game.toml``: the game definition; ``manifest.json``: the list of
      functions with their input and output names and shapes.

    Existing files of the same names are overwritten; other files are left alone.
    Returns the manifest.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    model = symbolic(game)
    prefix = _c_name(game) + "_"
    cname = f"{_c_name(game)}_model"
    cg = ca.CodeGenerator(f"{cname}.c", {"with_header": True})
    prefixed = build_functions(game, prefix)
    manifest: dict[str, object] = {"game": game.name, "c_source": f"{cname}.c",
                                   "c_prefix": prefix, "functions": {}}
    for name, fn in model.functions.items():
        fn.save(str(out / f"{name}.casadi"))
        cg.add(prefixed[name])
        manifest["functions"][name] = {  # type: ignore[index]
            "c_symbol": prefix + name,
            "inputs": {fn.name_in(i): list(fn.size_in(i)) for i in range(fn.n_in())},
            "outputs": {fn.name_out(i): list(fn.size_out(i)) for i in range(fn.n_out())},
        }
    cg.generate(str(out) + "/")
    (out / "game.toml").write_text(game.to_toml(), encoding="utf-8")
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    return manifest
