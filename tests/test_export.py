"""Serialized CasADi functions and generated C code reproduce the Python functions."""

from __future__ import annotations

import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

import swarmocp as so
from swarmocp.export import export_model


def _random_inputs(fn: ca.Function, rng: np.random.Generator) -> list[np.ndarray]:
    return [rng.dirichlet(np.ones(fn.size1_in(i))) if fn.name_in(i).startswith("x")
            else rng.uniform(0.1, 2.0, fn.size_in(i)) for i in range(fn.n_in())]


@pytest.mark.parametrize("case", ["two-region", "four-region"])
def test_serialized_functions_round_trip(case, tmp_path, rng):
    game = so.get_case(case)
    export_model(game, tmp_path)
    for name, fn in so.symbolic(game).functions.items():
        loaded = ca.Function.load(str(tmp_path / f"{name}.casadi"))
        args = _random_inputs(fn, rng)
        for a, b in zip(fn(*args) if fn.n_out() > 1 else [fn(*args)],
                        loaded(*args) if fn.n_out() > 1 else [loaded(*args)], strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                    reason="no system C compiler")
def test_generated_c_code_compiles_and_matches(tmp_path, rng):
    game = so.get_case("four-region", alpha=3.0)
    manifest = export_model(game, tmp_path)
    cc = shutil.which("cc") or shutil.which("gcc")
    lib = tmp_path / "libmodel.so"
    subprocess.run([cc, "-shared", "-fPIC", "-O1", "-o", str(lib),
                    str(tmp_path / manifest["c_source"]), "-lm"], check=True,
                   capture_output=True)
    sym = so.symbolic(game)
    for name, info in manifest["functions"].items():
        ext = ca.external(info["c_symbol"], str(lib))
        fn = sym[name]
        for _ in range(3):
            args = _random_inputs(fn, rng)
            want = fn.call(args)
            got = ext.call(args)
            for a, b in zip(want, got, strict=True):
                np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-12, atol=1e-14)
