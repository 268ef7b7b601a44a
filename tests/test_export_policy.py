"""``swarmocp export-policy``: the written functions reproduce the model; bad input is refused."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import casadi as ca  # noqa: E402

import swarmocp as so  # noqa: E402
from pinn import PINNConfig, PINNModel, ValueNetwork, load_model  # noqa: E402
from swarmocp.cli import main  # noqa: E402

FILES = ("pinn_value", "pinn_value_and_grad", "pinn_policy", "pinn_policy_smooth")
OUTPUTS_DOC = Path(__file__).resolve().parents[1] / "docs" / "outputs.md"


@pytest.fixture(scope="module")
def model_file(tmp_path_factory) -> Path:
    torch.set_num_threads(1)
    torch.manual_seed(3)
    game = so.get_case("four-region", alpha=2.0)
    net = ValueNetwork(game, width=12, depth=2, terminal="exact", share_players=False)
    cfg = PINNConfig(width=12, depth=2, terminal="exact", share_players=False, dtype="float64")
    path = tmp_path_factory.mktemp("model") / "tiny.pt"
    return PINNModel(net.double(), game, cfg).save(path)


def _documented_keys() -> list[str]:
    text = OUTPUTS_DOC.read_text(encoding="utf-8")
    rows = []
    for line in text[text.index("<!-- keys: policy_manifest -->"):].splitlines()[1:]:
        if not line.startswith("|"):
            if rows:
                break
            continue
        if m := re.match(r"\|\s*`([^`]+)`", line):
            rows.append(m.group(1))
    return rows


def test_written_functions_reproduce_the_model(model_file, tmp_path, capsys):
    out = tmp_path / "policy"
    assert main(["export-policy", str(model_file), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "wrote 4 functions" in printed and "four_region_pinn_policy.c" in printed
    model = load_model(model_file)
    rng = np.random.default_rng(0)
    M = model.game.n_vertices
    fns = {name: ca.Function.load(str(out / f"{name}.casadi")) for name in FILES}
    for _ in range(20):
        t = rng.uniform(0, model.game.horizon)
        x1, x2 = rng.dirichlet(np.ones(M)), rng.dirichlet(np.ones(M))
        ref = model.value_and_grad(t, x1, x2)
        V, d1, d2, dt = fns["pinn_value_and_grad"](t, x1, x2)
        value = np.asarray(fns["pinn_value"](t, x1, x2)).ravel()
        np.testing.assert_allclose(value, ref["value"], atol=1e-10)
        np.testing.assert_allclose(np.asarray(V).ravel(), ref["value"], atol=1e-10)
        np.testing.assert_allclose(np.asarray(d1), ref["grad_x1"], atol=1e-10)
        np.testing.assert_allclose(np.asarray(d2), ref["grad_x2"], atol=1e-10)
        np.testing.assert_allclose(np.asarray(dt).ravel(), ref["dV_dt"], atol=1e-10)
        u1, u2 = fns["pinn_policy"](t, x1, x2)
        r1, r2 = model.control(t, x1, x2)
        np.testing.assert_array_equal(np.asarray(u1).ravel(), r1)
        np.testing.assert_array_equal(np.asarray(u2).ravel(), r2)
        s1, s2 = fns["pinn_policy_smooth"](t, x1, x2, 50.0)
        w1, w2 = model.casadi_law()(t, x1, x2, 50.0)
        np.testing.assert_array_equal(np.asarray(s1), np.asarray(w1))
        np.testing.assert_array_equal(np.asarray(s2), np.asarray(w2))

    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["model_sha256"] == hashlib.sha256(model_file.read_bytes()).hexdigest()
    assert manifest["functions"]["pinn_value_and_grad"]["outputs"]["dV_dx1"] == [2, M]
    assert manifest["functions"]["pinn_policy_smooth"]["inputs"] == {
        "t": [1, 1], "x1": [M, 1], "x2": [M, 1], "k": [1, 1]}
    assert manifest["network"] == {"width": 12, "depth": 2, "terminal": "exact",
                                   "share_players": False, "dtype": "float64"}
    for key in _documented_keys():
        obj = manifest
        for part in key.split("."):
            assert part in obj, f"documented key {key!r} missing from manifest.json"
            obj = obj[part]
    assert _documented_keys()[0] == "version" and manifest["version"] == 1
    assert so.SwarmGame.from_toml_string((out / "game.toml").read_text()) == model.game

    assert main(["export-policy", str(model_file), "--out", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == manifest  # rerun overwrites, same result


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                    reason="no system C compiler")
def test_generated_c_code_compiles_and_matches(model_file, tmp_path, capsys):
    out = tmp_path / "policy"
    assert main(["export-policy", str(model_file), "--out", str(out), "--json"]) == 0
    manifest = json.loads(capsys.readouterr().out)
    cc = shutil.which("cc") or shutil.which("gcc")
    lib = tmp_path / "libpolicy.so"
    subprocess.run([cc, "-shared", "-fPIC", "-O1", "-o", str(lib),
                    str(out / manifest["c_source"]), "-lm"], check=True, capture_output=True)
    rng = np.random.default_rng(1)
    for name, info in manifest["functions"].items():
        ext = ca.external(info["c_symbol"], str(lib))
        fn = ca.Function.load(str(out / f"{name}.casadi"))
        M = fn.size1_in(1)
        args = [0.4, rng.dirichlet(np.ones(M)), rng.dirichlet(np.ones(M))] + [25.0] * (
            fn.n_in() - 3)
        for a, b in zip(fn.call(args), ext.call(args), strict=True):
            np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-12, atol=1e-14)


def test_bad_input_is_one_line_before_anything_is_written(model_file, tmp_path, capsys):
    not_model = tmp_path / "not_a_model.pt"
    torch.save({"format": "something-else"}, not_model)
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    cases = [
        ([str(tmp_path / "missing.pt"), "--out", str(tmp_path / "o1")], "missing.pt"),
        ([str(not_model), "--out", str(tmp_path / "o2")], "not a swarmocp PINN model"),
        ([str(model_file), "--out", str(a_file)], "not a directory"),
        ([str(tmp_path), "--out", str(tmp_path / "o3")], "no such model file"),
    ]
    for argv, needle in cases:
        assert main(["export-policy", *argv]) == 2
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1, err
    assert not any((tmp_path / d).exists() for d in ("o1", "o2", "o3"))
    assert a_file.read_text() == "x"
