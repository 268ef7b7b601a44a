"""Packaging: swarmocp imports without torch; samplers are seeded and on the simplex."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

import swarmocp as so


def test_import_swarmocp_without_torch():
    code = textwrap.dedent("""
        import sys
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name == "torch" or name.startswith("torch."):
                    raise ImportError("torch is blocked in this test")
                return None
        sys.meta_path.insert(0, Block())
        import swarmocp
        from swarmocp.cli import main
        assert main(["cases"]) == 0
        assert "torch" not in sys.modules
        print("ok", swarmocp.__version__)
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    assert "ok" in proc.stdout


def test_public_api_is_curated():
    for name in so.__all__:
        assert hasattr(so, name), name
    assert "GameAlgebra" in so.__all__ and "simulate" in so.__all__


@pytest.mark.parametrize("method", ["dirichlet", "lhs", "grid"])
def test_samplers_on_simplex_and_seeded(method):
    a1, a2 = so.sample_states(4, 50, seed=11, method=method)
    b1, b2 = so.sample_states(4, 50, seed=11, method=method)
    assert a1.shape == (50, 4)
    np.testing.assert_array_equal(a1, b1)
    np.testing.assert_array_equal(a2, b2)
    for x in (a1, a2):
        np.testing.assert_allclose(x.sum(1), 1.0, atol=1e-12)
        assert np.all(x >= 0)
        so.validate_density(x, 4)


def test_dirichlet_is_uniform_on_the_simplex():
    x1, _ = so.sample_states(3, 20000, seed=0)
    # Dirichlet(1) marginal of one coordinate is Beta(1, M-1): mean 1/3, var 2/36.
    assert abs(x1[:, 0].mean() - 1 / 3) < 0.01
    assert abs(x1[:, 0].var() - 2 / 36) < 0.003
    c1, _ = so.sample_states(3, 5, seed=1)
    assert not np.allclose(c1, so.sample_states(3, 5, seed=2)[0])


def test_grid_sampler_covers_the_two_region_square():
    x1, x2 = so.sample_states(2, 121, method="grid")
    pts = {(round(a, 6), round(b, 6)) for a, b in zip(x1[:, 0], x2[:, 0], strict=True)}
    assert len(pts) == 121
    assert (0.0, 1.0) in pts and (1.0, 0.0) in pts
