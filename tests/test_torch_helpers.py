"""swarmocp._torch: devices, dtypes, safe loading, atomic saving, threads; import hygiene."""

from __future__ import annotations

import argparse
import ast
import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

import swarmocp as so  # noqa: E402
from swarmocp._torch import (  # noqa: E402
    apply_threads,
    atomic_save,
    auto_threads,
    resolve_device,
    resolve_dtype,
    resolve_threads,
    safe_load,
    use_threads,
)
from swarmocp.cli.train_pinn import parse_threads  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


class _Evil:
    marker = ""

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_device_and_dtype_resolution() -> None:
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device(None).type == resolve_device("auto").type
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="CUDA is not available"):
            resolve_device("cuda:0")
    with pytest.raises(ValueError, match=r"`device`.*'tpu:9'"):
        resolve_device("tpu:9")
    assert resolve_dtype("float64") is torch.float64
    assert resolve_dtype(torch.float32) is torch.float32
    for bad in ("float16", torch.int64, 32):
        with pytest.raises(ValueError, match="`dtype`"):
            resolve_dtype(bad)


def test_safe_load_round_trip_and_refusals(tmp_path: Path) -> None:
    good = atomic_save({"w": torch.arange(3.0), "name": "x"}, tmp_path / "good.pt")
    blob = safe_load(good)
    assert blob["name"] == "x" and torch.equal(blob["w"], torch.arange(3.0))
    with pytest.raises(ValueError, match=r"nope\.pt.*does not exist"):
        safe_load(tmp_path / "nope.pt")
    marker = tmp_path / "pwned"
    _Evil.marker = str(marker)
    for name, write in (("raw.pt", lambda p: p.write_bytes(pickle.dumps({"a": _Evil()}))),
                        ("torch.pt", lambda p: torch.save({"a": _Evil()}, p))):
        path = tmp_path / name
        write(path)
        with pytest.raises(ValueError, match=rf"refusing to load .*{name}.*not a plain tensor"):
            safe_load(path)
    assert not marker.exists()
    cut = tmp_path / "cut.pt"
    cut.write_bytes(good.read_bytes()[:40])
    with pytest.raises(ValueError, match=r"cut\.pt"):
        safe_load(cut)


def test_atomic_save_leaves_the_old_file_on_failure(tmp_path: Path) -> None:
    path = atomic_save({"v": torch.ones(2)}, tmp_path / "f.pt")
    before = path.read_bytes()
    with pytest.raises((pickle.PicklingError, AttributeError, TypeError)):
        atomic_save({"v": lambda: 0}, path)  # not picklable
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.pt"]


def test_thread_rule(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert [auto_threads(n) for n in (1, 2, 4, 6, 8, 16, 64)] == [1, 1, 1, 3, 4, 8, 8]
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    assert auto_threads(64) == 3 and resolve_threads("auto") == 3 and resolve_threads(None) == 3
    monkeypatch.setenv("OMP_NUM_THREADS", "junk")
    assert auto_threads(2) == 1
    assert resolve_threads(5) == 5
    for bad in (0, -1, 2.0, True, "4", "many"):
        with pytest.raises(ValueError, match="`threads`"):
            resolve_threads(bad)


def test_apply_and_use_threads_restore() -> None:
    start = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        with use_threads(2) as n:
            assert n == 2 == torch.get_num_threads()
        assert torch.get_num_threads() == 1
        assert apply_threads(2) == 1 and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(start)


def test_cli_threads_argument() -> None:
    assert parse_threads("auto") == "auto" and parse_threads("AUTO") == "auto"
    assert parse_threads("3") == 3
    for bad in ("0", "-2", "1.5", "x"):
        with pytest.raises(argparse.ArgumentTypeError, match="positive integer"):
            parse_threads(bad)


def test_configs_take_threads() -> None:
    from nashq import NashQConfig
    from pinn import PINNConfig

    for cls in (PINNConfig, NashQConfig):
        assert cls().threads == "auto" and cls(threads=3).threads == 3
        for bad in (0, "1", 1.0, True):
            with pytest.raises(ValueError, match="`threads`"):
                cls(threads=bad)
    assert "threads" not in PINNConfig(threads=2).training_json()
    assert PINNConfig(threads=2).training_json() == PINNConfig().training_json()


def test_pinn_and_nashq_train_use_and_restore_the_thread_count(monkeypatch) -> None:
    import importlib

    pt = importlib.import_module("pinn.train")
    nt = importlib.import_module("nashq.train")
    seen = []
    for mod, name in ((pt, "_adam_loop"), (nt, "_train")):
        monkeypatch.setattr(mod, name, _recording(seen, getattr(mod, name)))
    start = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        cfg = pt.PINNConfig(width=4, depth=1, batch_size=8, steps=2, device="cpu", threads=2)
        pt.train(so.get_case("two-region"), cfg, progress=False)
        assert seen == [2] and torch.get_num_threads() == 1
        qcfg = nt.NashQConfig(dt=0.5, episodes=1, n_envs=2, batch_size=4, learning_starts=4,
                              buffer_size=50, hidden=(4,), threads=2)
        nt.train(so.get_case("two-region"), qcfg, progress=False)
        assert seen == [2, 2] and torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(start)


def _recording(seen: list, fn):
    def wrapped(*a, **k):
        seen.append(torch.get_num_threads())
        return fn(*a, **k)
    return wrapped


def test_import_swarmocp_does_not_import_torch() -> None:
    code = "import sys, swarmocp, swarmocp.cli; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert out.stdout.strip() == "False"


def _package_imports(pkg: str) -> dict[str, set[str]]:
    """Intra-package imports of every module of ``pkg``, at any depth (lazy ones too)."""
    graph: dict[str, set[str]] = {}
    for f in sorted((ROOT / pkg).glob("*.py")):
        mod = f.stem
        deps = graph.setdefault(mod, set())
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                if node.module:
                    deps.add(node.module.split(".")[0])
                else:
                    deps.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith(pkg + "."):
                deps.add(node.module.split(".")[1])
        deps.discard("__init__")
    graph.pop("__init__", None)
    return graph


@pytest.mark.parametrize("pkg", ["pinn", "nashq"])
def test_no_import_cycles(pkg: str) -> None:
    graph = _package_imports(pkg)
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                raise AssertionError(f"{pkg} import cycle: {' -> '.join([*path, m, d])}")
            if d in graph and not state.get(d):
                visit(d, [*path, m])
        state[m] = 2

    for m in graph:
        if not state.get(m):
            visit(m, [])


def test_blockwise_rows_do_not_depend_on_their_batch() -> None:
    # a float32 MLP evaluated in batches of different sizes differs in the last bits
    # (BLAS and vectorized kernels choose paths by shape); block-wise it is bitwise the same
    from swarmocp._torch import BLOCK_ROWS, blockwise

    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(7, 128), torch.nn.Tanh(),
                              torch.nn.Linear(128, 128), torch.nn.Tanh(),
                              torch.nn.Linear(128, 2))
    x = torch.rand(3 * BLOCK_ROWS + 17, 7)
    with torch.no_grad():
        ref = blockwise(net, x)
        pair = blockwise(lambda v: (net(v), 2 * net(v)), x[5:40])
        assert ref.shape == (x.shape[0], 2)
        for lo, hi in ((0, 1), (11, 12), (3, 300), (200, x.shape[0]), (0, 0)):
            assert torch.equal(blockwise(net, x[lo:hi]), ref[lo:hi])
        perm = torch.randperm(x.shape[0])
        assert torch.equal(blockwise(net, x[perm]), ref[perm])
        assert isinstance(pair, tuple) and torch.equal(pair[0], ref[5:40])
        assert torch.equal(pair[1], 2 * ref[5:40])


def test_policies_give_a_state_the_same_control_in_any_batch() -> None:
    # what makes a simulated payoff independent of the states simulated with it
    import numpy as np

    from nashq import NashQConfig
    from nashq.agent import NashDQNAgent
    from nashq.env import control_vertices
    from nashq.policy import NashQPolicy
    from pinn import PINNConfig, PINNModel, ValueNetwork

    game = so.get_case("four-region")
    torch.manual_seed(0)
    cfg = PINNConfig(width=64, depth=3, device="cpu")
    pinn = PINNModel(ValueNetwork(game, width=64, depth=3), game, cfg)
    n_act = control_vertices(game).shape[0]
    agent = NashDQNAgent(2 * game.n_vertices + 1, n_act, NashQConfig(device="cpu"))
    dqn = NashQPolicy.from_agent(agent, game)
    x1, x2 = so.sample_states(game.n_vertices, 600, seed=4)
    for pol in (pinn, dqn):
        u1, u2 = pol.control(0.8, x1, x2)
        for lo, hi in ((0, 1), (37, 38), (100, 420), (599, 600)):
            a, b = pol.control(0.8, x1[lo:hi], x2[lo:hi])
            assert np.array_equal(a, u1[lo:hi]) and np.array_equal(b, u2[lo:hi])
        v = pinn.value_and_grad(0.8, x1, x2)["grad_x1"]
        assert np.array_equal(pinn.value_and_grad(0.8, x1[7:8], x2[7:8])["grad_x1"], v[7:8])
