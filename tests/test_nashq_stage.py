"""Stage-game Nash: nashpy adapter vs the batched solver, selection rule, degenerate games."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("nashpy")

from hypothesis import given, settings
from hypothesis import strategies as st

from nashq.stage import (
    APPROXIMATE,
    DEGENERATE,
    FALLBACK,
    MULTIPLE,
    UNIQUE,
    is_equilibrium,
    n_support_pairs,
    solve_stage,
    solve_stage_batch,
)
from swarmocp.bimatrix import lemke_howson_batch


def _games(kind: str, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    if kind == "random":
        return rng.normal(size=(n, 4, 4)), rng.normal(size=(n, 4, 4))
    if kind == "integer":  # many ties: degenerate games
        return (rng.integers(0, 3, size=(n, 4, 4)).astype(float),
                rng.integers(0, 3, size=(n, 4, 4)).astype(float))
    if kind == "duplicate-rows":
        A, B = rng.normal(size=(n, 4, 4)), rng.normal(size=(n, 4, 4))
        A[:, 1] = A[:, 0]
        B[:, 3] = B[:, 2]
        return A, B
    A = rng.integers(-2, 3, size=(n, 4, 4)).astype(float)  # zero-sum integer games
    return A, -A


@pytest.mark.parametrize("kind", ["random", "integer", "duplicate-rows", "zero-sum"])
def test_batched_matches_nashpy_support_enumeration(kind: str) -> None:
    rng = np.random.default_rng({"random": 0, "integer": 1, "duplicate-rows": 2,
                                 "zero-sum": 3}[kind])
    A, B = _games(kind, 40, rng)
    batch = solve_stage_batch(A, B, method="support")
    for k in range(len(A)):
        one = solve_stage(A[k], B[k], method="support")
        assert one.n_equilibria == batch.n_equilibria[k]
        assert one.status == batch.status[k]
        np.testing.assert_allclose(batch.sigma1[k], one.sigma1, atol=1e-12)
        np.testing.assert_allclose(batch.sigma2[k], one.sigma2, atol=1e-12)
    assert np.all(is_equilibrium(A, B, batch.sigma1, batch.sigma2))
    if kind != "random":
        assert np.any(batch.status == DEGENERATE)


def test_support_pair_count() -> None:
    assert n_support_pairs(4, 4) == 69
    assert n_support_pairs(16, 16) == 601080389  # C(32, 16) - 1


def test_selection_prefers_welfare_then_enumeration_order() -> None:
    # Coordination game: pure equilibria (0,0) with welfare 2, (1,1) with welfare 4, one mixed.
    A = np.array([[1.0, 0.0], [0.0, 2.0]])
    sol = solve_stage(A, A, method="support")
    assert sol.n_equilibria == 3 and sol.status == MULTIPLE
    np.testing.assert_array_equal(sol.sigma1, [0.0, 1.0])
    np.testing.assert_allclose(sol.values, [2.0, 2.0])
    # A tie in welfare: the first equilibrium in enumeration order wins.
    A = np.array([[1.0, 0.0], [0.0, 1.0]])
    sol = solve_stage(A, A)
    np.testing.assert_array_equal(sol.sigma1, [1.0, 0.0])
    batch = solve_stage_batch(A[None], A[None])
    np.testing.assert_array_equal(batch.sigma1[0], [1.0, 0.0])


def test_lemke_howson_method_pure_first_then_path() -> None:
    rng = np.random.default_rng(4)
    A, B = rng.normal(size=(200, 16, 16)), rng.normal(size=(200, 16, 16))
    sol = solve_stage_batch(A, B)  # auto -> lemke-howson for 16x16
    assert sol.method == "lemke-howson"
    assert np.all(is_equilibrium(A, B, sol.sigma1, sol.sigma2))
    assert not np.any(sol.status == APPROXIMATE)
    pure = (sol.sigma1.max(1) == 1.0) & (sol.sigma2.max(1) == 1.0)
    assert 0 < pure.sum() < 200  # both pure selections and mixed Lemke-Howson paths occur
    k = int(np.argmin(pure))
    one = solve_stage(A[k], B[k])
    np.testing.assert_allclose(one.sigma1, sol.sigma1[k], atol=1e-12)


def test_fallback_when_support_enumeration_finds_nothing() -> None:
    rng = np.random.default_rng(0)
    A, B = rng.normal(size=(200, 4, 4)), rng.normal(size=(200, 4, 4))
    sol = solve_stage_batch(A, B, method="support")
    idx = np.nonzero(sol.status == FALLBACK)[0]
    assert idx.size > 0
    k = int(idx[0])
    one = solve_stage(A[k], B[k], method="support")
    assert one.status == FALLBACK and one.n_equilibria == 0
    assert is_equilibrium(A[k], B[k], one.sigma1, one.sigma2)
    assert one.epsilon < 1e-12


def test_unique_pure_equilibrium_prisoners_dilemma() -> None:
    A = np.array([[3.0, 0.0], [5.0, 1.0]])
    sol = solve_stage(A, A.T)
    assert sol.status == UNIQUE
    np.testing.assert_array_equal(sol.sigma1, [0.0, 1.0])
    np.testing.assert_array_equal(sol.sigma2, [0.0, 1.0])
    assert sol.message == "unique equilibrium"


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 4), m=st.integers(1, 4), seed=st.integers(0, 2**32 - 1),
       integer=st.booleans())
def test_stage_solutions_are_mutual_best_responses(n: int, m: int, seed: int,
                                                   integer: bool) -> None:
    rng = np.random.default_rng(seed)
    if integer:
        A, B = (rng.integers(-2, 3, size=(2, 3, n, m)).astype(float))
    else:
        A, B = rng.normal(size=(2, 3, n, m))
    for method in ("support", "lemke-howson"):
        sol = solve_stage_batch(A, B, method=method)
        ok = is_equilibrium(A, B, sol.sigma1, sol.sigma2)
        assert np.all(ok | (sol.status == APPROXIMATE))
        assert np.all((sol.status == APPROXIMATE) | (sol.epsilon < 1e-9))
        np.testing.assert_allclose(sol.sigma1.sum(-1), 1.0)
        np.testing.assert_allclose(sol.sigma2.sum(-1), 1.0)
        single = solve_stage(A[0], B[0], method=method)
        np.testing.assert_allclose(single.sigma1, sol.sigma1[0], atol=1e-12)
        np.testing.assert_allclose(single.sigma2, sol.sigma2[0], atol=1e-12)


def test_lemke_howson_batch_labels_and_errors() -> None:
    rng = np.random.default_rng(5)
    A, B = rng.normal(size=(2, 50, 5, 3))
    for label in range(8):
        res = lemke_howson_batch(A, B, label)
        s1, s2, ok = res.p, res.q, res.ok
        assert np.all(ok)
        assert np.all(is_equilibrium(A, B, s1, s2))
    with pytest.raises(ValueError, match="label"):
        lemke_howson_batch(A, B, 8)


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="same shape"):
        solve_stage(np.zeros((2, 2)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="method"):
        solve_stage(np.zeros((2, 2)), np.zeros((2, 2)), method="vertex")
    with pytest.raises(ValueError, match="finite"):
        solve_stage_batch(np.full((1, 2, 2), np.nan), np.zeros((1, 2, 2)))
