"""Export the game's CasADi functions: serialized ``.casadi`` files and generated C code."""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Any

import casadi as ca

from ._io import atomic_path, atomic_write_text
from .game import SwarmGame
from .symbolic import build_functions, symbolic

__all__ = ["MANIFEST_VERSION", "c_prefix", "export_model", "write_function_set"]

#: Version of ``manifest.json`` (docs/outputs.md).
MANIFEST_VERSION = 1


def _c_name(game: SwarmGame) -> str:
    return "".join(c if c.isascii() and c.isalnum() else "_" for c in game.name)


def c_prefix(game: SwarmGame) -> str:
    """The C symbol prefix of the game's functions; ValueError if it is not a C identifier."""
    name = _c_name(game)
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
        raise ValueError(f"game name {game.name!r} gives the C prefix {name!r}, which is not a "
                         "C identifier (it must start with a letter or _); rename the game "
                         "(`name` in the game file)")
    return name


def export_model(game: SwarmGame, out_dir: str | Path) -> dict[str, Any]:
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
    base = c_prefix(game)  # before anything is created
    model = symbolic(game)
    prefix = base + "_"
    cname = f"{base}_model"
    prefixed = build_functions(game, prefix)
    from ._version import __version__

    manifest: dict[str, Any] = {"version": MANIFEST_VERSION, "swarmocp_version": __version__,
                                   "game": game.name, "c_source": f"{cname}.c",
                                   "c_header": f"{cname}.h", "c_prefix": prefix,
                                   "functions": {}}
    return write_function_set(out, model.functions, prefixed, cname=cname, prefix=prefix,
                              manifest=manifest, game=game)


def write_function_set(out: Path, functions: dict[str, ca.Function],
                       prefixed: dict[str, ca.Function], *, cname: str, prefix: str,
                       manifest: dict[str, Any], game: SwarmGame) -> dict[str, Any]:
    """Write ``functions`` as ``.casadi`` files, C code of ``prefixed``, game and manifest.

    Shared by :func:`export_model` and :func:`pinn.casadi_model.export_policy`.
    ``manifest["functions"]`` receives each function's C symbol and input/output
    shapes. A directory this call creates is removed again if writing fails.
    """
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        cg = ca.CodeGenerator(f"{cname}.c", {"with_header": True})
        for name, fn in functions.items():
            with atomic_path(out / f"{name}.casadi") as tmp:
                fn.save(str(tmp))
            cg.add(prefixed[name])
            manifest["functions"][name] = {
                "c_symbol": prefix + name,
                "inputs": {fn.name_in(i): list(fn.size_in(i)) for i in range(fn.n_in())},
                "outputs": {fn.name_out(i): list(fn.size_out(i)) for i in range(fn.n_out())},
            }
        tmpdir = Path(tempfile.mkdtemp(prefix=".export-", dir=out))
        try:
            cg.generate(str(tmpdir) + "/")
            for f in sorted(tmpdir.iterdir()):
                os.replace(f, out / f.name)
        finally:
            shutil.rmtree(tmpdir, ignore_errors=True)
        atomic_write_text(out / "game.toml", game.to_toml())
        atomic_write_text(out / "manifest.json", json.dumps(manifest, indent=2) + "\n")
    except BaseException:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise
    return manifest
