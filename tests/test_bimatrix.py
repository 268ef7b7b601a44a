"""swarmocp.bimatrix: Lemke-Howson (single, batched), the equilibrium check, solve_bimatrix.

Every returned equilibrium is re-checked here by an independent computation
(:func:`_mutual_best_response`), not only by :func:`is_equilibrium`.
"""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from swarmocp.bimatrix import (
    EQUILIBRIUM_TOL,
    LH_STATUS_MESSAGES,
    LHStatus,
    expected_payoffs,
    is_equilibrium,
    lemke_howson,
    lemke_howson_batch,
    payoff_scale,
    regret,
    solve_bimatrix,
    values_and_regrets,
)

SETTINGS = settings(max_examples=120, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
MAX = 6


def _mutual_best_response(A: np.ndarray, B: np.ndarray, p: np.ndarray, q: np.ndarray,
                          tol: float = EQUILIBRIUM_TOL) -> bool:
    """Plain-loop check: probability vectors, no pure deviation gains more than tol * scale."""
    n, m = A.shape
    scale = 1.0 + max(float(np.max(np.abs(A))), float(np.max(np.abs(B))))
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        return False
    if min(p.min(), q.min()) < -1e-12 or abs(p.sum() - 1) > 1e-9 or abs(q.sum() - 1) > 1e-9:
        return False
    v1 = sum(p[i] * A[i, j] * q[j] for i in range(n) for j in range(m))
    v2 = sum(p[i] * B[i, j] * q[j] for i in range(n) for j in range(m))
    best1 = max(sum(A[i, j] * q[j] for j in range(m)) for i in range(n))
    best2 = max(sum(p[i] * B[i, j] for i in range(n)) for j in range(m))
    return best1 <= v1 + tol * scale and best2 <= v2 + tol * scale


# --------------------------------------------------------------------------- strategies
@st.composite
def random_games(draw: st.DrawFn, n: int | None = None, m: int | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian games (nondegenerate with probability 1), any scale and offset."""
    n = draw(st.integers(1, MAX)) if n is None else n
    m = draw(st.integers(1, MAX)) if m is None else m
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    scale = 10.0 ** draw(st.integers(-3, 3))
    offset = draw(st.sampled_from([0.0, 1.0, -50.0, 1e3]))
    A, B = rng.normal(size=(2, n, m)) * scale + offset
    return A, B


@st.composite
def array_games(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    """Integer payoffs from a few values (many ties) or hypothesis floats (it likes repeats)."""
    n, m = draw(st.integers(1, MAX)), draw(st.integers(1, MAX))
    if draw(st.booleans()):
        elements = st.integers(-2, 2).map(float)
    else:
        elements = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
    A = draw(hnp.arrays(float, (n, m), elements=elements))
    B = draw(hnp.arrays(float, (n, m), elements=elements))
    return A, B


@st.composite
def degenerate_games(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    """A small game made degenerate on purpose: repeated rows/columns, constant payoffs,
    payoff ties of one player, zero-sum or common-interest copies, block (kron) repeats."""
    A, B = draw(st.one_of(random_games(n=draw(st.integers(1, 3)), m=draw(st.integers(1, 3))),
                          array_games()))
    A, B = A[:3, :3].copy(), B[:3, :3].copy()
    ops = draw(st.lists(st.sampled_from(["dup-row", "dup-col", "const-A", "const-B", "tie-A",
                                         "tie-B", "zero-sum", "common", "kron"]),
                        min_size=1, max_size=3))
    for op in ops:
        n, m = A.shape
        if op == "dup-row" and n < MAX:
            i = draw(st.integers(0, n - 1))
            A, B = np.vstack([A, A[i:i + 1]]), np.vstack([B, B[i:i + 1]])
        elif op == "dup-col" and m < MAX:
            j = draw(st.integers(0, m - 1))
            A, B = np.hstack([A, A[:, j:j + 1]]), np.hstack([B, B[:, j:j + 1]])
        elif op == "const-A":
            A = np.full_like(A, draw(st.sampled_from([0.0, 1.0, -3.5])))
        elif op == "const-B":
            B = np.full_like(B, draw(st.sampled_from([0.0, 2.0])))
        elif op == "tie-A" and n > 1:  # player 1 indifferent between two rows, B differs
            i, k = draw(st.permutations(range(n)))[:2]
            A[k] = A[i]
        elif op == "tie-B" and m > 1:
            j, k = draw(st.permutations(range(m)))[:2]
            B[:, k] = B[:, j]
        elif op == "zero-sum":
            B = -A
        elif op == "common":
            B = A.copy()
        elif op == "kron" and 2 * n <= MAX and 2 * m <= MAX:
            A, B = np.kron(A, np.ones((2, 2))), np.kron(B, np.ones((2, 2)))
    return A, B


any_games = st.one_of(random_games(), array_games(), degenerate_games())


# --------------------------------------------------------------------------- solve_bimatrix
@SETTINGS
@given(game=any_games)
def test_solve_bimatrix_returns_a_mutual_best_response(game) -> None:
    A, B = game
    sol = solve_bimatrix(A, B)
    assert sol.method in ("pure enumeration", "lemke-howson")
    assert sol.n_found >= 1
    assert sol.p.shape == (A.shape[0],) and sol.q.shape == (A.shape[1],)
    assert is_equilibrium(A, B, sol.p, sol.q)
    assert _mutual_best_response(A, B, sol.p, sol.q)
    np.testing.assert_allclose(sol.values, [sol.p @ A @ sol.q, sol.p @ B @ sol.q],
                               rtol=1e-12, atol=1e-12 * float(payoff_scale(A, B)))


@settings(max_examples=40, deadline=None)
@given(game=random_games())
def test_selection_is_the_largest_welfare_among_the_paths(game) -> None:
    """No pure equilibrium: the selected one has the largest welfare of all label paths."""
    A, B = game
    sol = solve_bimatrix(A, B, method="lemke-howson")
    if sol.method == "pure enumeration":
        pure = (sol.p.max() == 1.0) and (sol.q.max() == 1.0)
        assert pure
        return
    L = sum(A.shape)
    welfare = [float(np.sum(expected_payoffs(A, B, r.p, r.q)))
               for r in (lemke_howson(A, B, k) for k in range(L)) if r.ok]
    assert welfare and 1 <= sol.n_found <= len(welfare)
    assert sol.values.sum() >= max(welfare) - 1e-9 * float(payoff_scale(A, B))


def test_selection_rule_welfare_then_first_found() -> None:
    A = np.array([[2.0, 0.0], [0.0, 1.0]])  # coordination: (0, 0) has the larger welfare
    sol = solve_bimatrix(A, A)
    assert sol.method == "pure enumeration" and sol.n_found == 2
    np.testing.assert_array_equal(sol.p, [1.0, 0.0])
    sol = solve_bimatrix(A[::-1, ::-1], A[::-1, ::-1])
    np.testing.assert_array_equal(sol.p, [0.0, 1.0])
    A = np.eye(2)  # a welfare tie: the first in row-major order
    sol = solve_bimatrix(A, A)
    np.testing.assert_array_equal(sol.p, [1.0, 0.0])
    np.testing.assert_array_equal(sol.q, [1.0, 0.0])


def test_matching_pennies_and_degenerate_rock_paper_scissors() -> None:
    A = np.array([[1.0, -1.0], [-1.0, 1.0]])
    sol = solve_bimatrix(A, -A)
    assert sol.method == "lemke-howson"
    np.testing.assert_allclose(sol.p, [0.5, 0.5], atol=1e-12)
    np.testing.assert_allclose(sol.q, [0.5, 0.5], atol=1e-12)
    R = np.array([[0.0, -1.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 1.0, 0.0]])
    A = np.kron(R, np.ones((2, 2)))  # every strategy duplicated: degenerate, 6x6
    sol = solve_bimatrix(A, -A)
    assert sol.method == "lemke-howson"
    np.testing.assert_allclose(sol.values, 0.0, atol=1e-12)
    np.testing.assert_allclose(sol.p.reshape(3, 2).sum(1), 1 / 3, atol=1e-12)
    assert _mutual_best_response(A, -A, sol.p, sol.q)


@settings(max_examples=25, deadline=None)
@given(game=st.one_of(random_games(), degenerate_games()))
def test_support_method_is_nashpy_and_verified(game) -> None:
    pytest.importorskip("nashpy")
    A, B = game
    if max(A.shape) > 4:
        A, B = A[:4, :4], B[:4, :4]
    sol = solve_bimatrix(A, B, method="support")
    assert sol.method in ("pure enumeration", "support enumeration", "lemke-howson")
    assert _mutual_best_response(A, B, sol.p, sol.q)


def _support_enumeration(A: np.ndarray, B: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """All equilibria of a nondegenerate game: equal-size supports, indifference systems,
    nonnegativity to -1e-12 (nashpy demands >= 0 exactly and so misses some in rounding)."""
    n, m = A.shape
    out = []
    for k in range(1, min(n, m) + 1):
        for I in itertools.combinations(range(n), k):
            for J in itertools.combinations(range(m), k):
                # q on J makes rows I indifferent; p on I makes columns J indifferent
                AIJ, BIJ = A[np.ix_(I, J)], B[np.ix_(I, J)]
                Mq = np.vstack([(AIJ - AIJ[0])[1:], np.ones(k)])
                Mp = np.vstack([(BIJ - BIJ[:, :1]).T[1:], np.ones(k)])
                rhs = np.zeros(k)
                rhs[-1] = 1.0
                try:
                    qJ, pI = np.linalg.solve(Mq, rhs), np.linalg.solve(Mp, rhs)
                except np.linalg.LinAlgError:
                    continue
                p, q = np.zeros(n), np.zeros(m)
                p[list(I)], q[list(J)] = pI, qJ
                if min(p.min(), q.min()) >= -1e-12 and _mutual_best_response(A, B, p, q):
                    out.append((p, q))
    return out


@settings(max_examples=25, deadline=None)
@given(game=random_games(n=3, m=3))
def test_lemke_howson_equilibria_are_among_the_support_enumerations(game) -> None:
    """Nondegenerate games: every label's path ends at an equilibrium that support
    enumeration finds, and nashpy's support enumeration finds nothing else."""
    nashpy = pytest.importorskip("nashpy")
    A, B = game
    eqs = _support_enumeration(A, B)
    assert len(eqs) % 2 == 1  # nondegenerate: an odd number
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # nashpy's even-count warning
        for p, q in nashpy.Game(A, B).support_enumeration():
            assert any(np.allclose(p, a, atol=1e-9) and np.allclose(q, b, atol=1e-9)
                       for a, b in eqs)
    for label in range(6):
        res = lemke_howson(A, B, label)
        assert res.status == LHStatus.CONVERGED
        assert any(np.allclose(res.p, a, atol=1e-9) and np.allclose(res.q, b, atol=1e-9)
                   for a, b in eqs)


# --------------------------------------------------------------------------- Lemke-Howson
@SETTINGS
@given(game=any_games)
def test_every_label_ends_at_a_mutual_best_response(game) -> None:
    """The lexicographic ratio test cannot cycle: every path ends, degenerate games included."""
    A, B = game
    for label in range(sum(A.shape)):
        res = lemke_howson(A, B, label)
        assert isinstance(res.status, LHStatus)
        assert res.ok, res.message
        assert res.status in (LHStatus.CONVERGED, LHStatus.DEGENERATE)
        assert 1 <= res.n_pivots <= 20 * sum(A.shape)
        assert _mutual_best_response(A, B, res.p, res.q)


@settings(max_examples=60, deadline=None)
@given(data=st.data(), n=st.integers(1, MAX), m=st.integers(1, MAX), size=st.integers(1, 8),
       kind=st.sampled_from(["random", "integer", "duplicate"]))
def test_batch_agrees_with_single_bitwise(data, n: int, m: int, size: int, kind: str) -> None:
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    if kind == "random":
        A, B = rng.normal(size=(2, size, n, m))
    else:
        A, B = rng.integers(-1, 2, size=(2, size, n, m)).astype(float)
        if kind == "duplicate":
            A[:, -1], B[:, :, -1] = A[:, 0], B[:, :, 0]
    labels = np.array(data.draw(st.lists(st.integers(0, n + m - 1), min_size=size,
                                         max_size=size)))
    max_pivots = data.draw(st.sampled_from([None, 1, 2, 3]))
    batch = lemke_howson_batch(A, B, labels, max_pivots=max_pivots)
    assert batch.p.shape == (size, n) and batch.q.shape == (size, m)
    assert batch.status.shape == (size,) and batch.n_pivots.shape == (size,)
    for k in range(size):
        one = lemke_howson(A[k], B[k], int(labels[k]), max_pivots=max_pivots)
        assert one.status == batch.status[k]
        assert one.n_pivots == batch.n_pivots[k]
        np.testing.assert_array_equal(one.p, batch.p[k])
        np.testing.assert_array_equal(one.q, batch.q[k])
        assert batch.ok[k] == _mutual_best_response(A[k], B[k], batch.p[k], batch.q[k])


@SETTINGS
@given(game=st.one_of(random_games(), degenerate_games()), data=st.data())
def test_pivot_limit_is_a_status_never_a_wrong_pair(game, data) -> None:
    A, B = game
    label = data.draw(st.integers(0, sum(A.shape) - 1))
    full = lemke_howson(A, B, label)
    assert full.ok
    same = lemke_howson(A, B, label, max_pivots=int(full.n_pivots))
    assert same.status == full.status
    np.testing.assert_array_equal(same.p, full.p)
    if full.n_pivots > 1:
        cut = lemke_howson(A, B, label, max_pivots=int(full.n_pivots) - 1)
        assert cut.status == LHStatus.PIVOT_LIMIT and not cut.ok
        assert cut.n_pivots == full.n_pivots - 1
        assert np.all(np.isnan(cut.p)) and np.all(np.isnan(cut.q))
        assert not is_equilibrium(A, B, cut.p, cut.q)
        assert "pivot limit" in cut.message


def test_cycling_example_of_the_first_row_rule_converges() -> None:
    """With "first tied row" ratio tests (nashq's former solver) label 0 cycles on this game
    through labels 5 -> 2 -> 4 -> 5; the lexicographic rule ends in 5 pivots."""
    A = np.array([[-1, -1, -1], [1, -1, -1], [0, 0, 1]], dtype=float)
    B = np.array([[0, 0, 0], [0, -1, 1], [-1, 1, 0]], dtype=float)
    res = lemke_howson(A, B, 0)
    assert res.status == LHStatus.DEGENERATE and res.n_pivots == 5
    assert _mutual_best_response(A, B, res.p, res.q)
    batch = lemke_howson_batch(np.stack([A, A]), np.stack([B, B]), [0, 0], max_pivots=4)
    assert np.all(batch.status == LHStatus.PIVOT_LIMIT)
    assert batch.message == [LH_STATUS_MESSAGES[LHStatus.PIVOT_LIMIT]] * 2


# --------------------------------------------------------------------------- the check
@settings(max_examples=80, deadline=None)
@given(game=random_games(), seed=st.integers(0, 2**32 - 1))
def test_regret_and_values_match_a_plain_computation(game, seed: int) -> None:
    A, B = game
    rng = np.random.default_rng(seed)
    p, q = rng.dirichlet(np.ones(A.shape[0])), rng.dirichlet(np.ones(A.shape[1]))
    r = regret(A, B, p, q)
    v = expected_payoffs(A, B, p, q)
    atol = 1e-12 * float(payoff_scale(A, B))
    np.testing.assert_allclose(v, [p @ A @ q, p @ B @ q], rtol=1e-12, atol=atol)
    np.testing.assert_allclose(r, [max(np.max(A @ q) - v[0], 0), max(np.max(p @ B) - v[1], 0)],
                               rtol=1e-9, atol=atol)
    assert np.all(r >= 0)
    both = values_and_regrets(A, B, p, q)
    np.testing.assert_array_equal(both[0], v)
    np.testing.assert_array_equal(both[1], r)
    # batched: leading axes broadcast
    rb = regret(np.stack([A, A]), np.stack([B, B]), np.stack([p, p]), q)
    np.testing.assert_array_equal(rb, [r, r])


@settings(max_examples=60, deadline=None)
@given(game=random_games(), c=st.sampled_from([1e-3, 1.0, 1e4]),
       d=st.sampled_from([0.0, -7.0, 1e3]))
def test_is_equilibrium_under_affine_payoff_changes(game, c: float, d: float) -> None:
    """Equilibria stay equilibria under ``c A + d`` (the tolerance is relative to
    1 + max|payoff|, which grows with ``c`` and ``|d|``); a pure profile whose regret in the
    changed game is clearly above that tolerance is rejected."""
    A, B = game
    sol = solve_bimatrix(A, B)
    A2, B2 = c * A + d, c * B - d
    assert is_equilibrium(A2, B2, sol.p, sol.q)
    n, m = A.shape
    reg = np.maximum(A.max(0) - A, B.max(1, keepdims=True) - B)
    i, j = np.unravel_index(np.argmax(reg), reg.shape)
    p, q = np.eye(n)[i], np.eye(m)[j]
    if c * reg[i, j] > 10 * EQUILIBRIUM_TOL * float(payoff_scale(A2, B2)):
        assert not is_equilibrium(A2, B2, p, q)
    elif reg[i, j] == 0.0:
        assert is_equilibrium(A2, B2, p, q)


def test_is_equilibrium_requires_probability_vectors_and_uses_an_absolute_floor() -> None:
    A = np.array([[1.0, -1.0], [-1.0, 1.0]])
    half = np.array([0.5, 0.5])
    assert is_equilibrium(A, -A, half, half)
    assert not is_equilibrium(A, -A, np.zeros(2), half)  # zero "strategy": no regret, no pair
    assert not is_equilibrium(A, -A, 2 * half, half)
    assert not is_equilibrium(A, -A, np.array([1.5, -0.5]), half)
    assert not is_equilibrium(A, -A, np.full(2, np.nan), half)
    assert not is_equilibrium(A, -A, np.array([1.0, 0.0]), half)
    # tolerances are relative to 1 + max|payoff|: payoffs of 1e-12 are all ties
    assert is_equilibrium(1e-12 * A, -1e-12 * A, np.array([1.0, 0.0]), half)
    ok = is_equilibrium(np.stack([A, A]), np.stack([-A, -A]), np.stack([half, [1.0, 0.0]]),
                        half)
    np.testing.assert_array_equal(ok, [True, False])


# --------------------------------------------------------------------------- bad input
def test_bad_input_raises_value_error_naming_the_argument() -> None:
    A = np.zeros((2, 3))
    with pytest.raises(ValueError, match="same shape"):
        solve_bimatrix(A, np.zeros((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        solve_bimatrix(np.full((2, 2), np.inf), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="finite"):
        lemke_howson_batch(np.full((1, 2, 2), np.nan), np.zeros((1, 2, 2)))
    with pytest.raises(ValueError, match="method"):
        solve_bimatrix(A, A, method="vertex")
    with pytest.raises(ValueError, match="tol"):
        solve_bimatrix(A, A, tol=-1.0)
    with pytest.raises(ValueError, match="at least one"):
        solve_bimatrix(np.zeros((0, 2)), np.zeros((0, 2)))
    with pytest.raises(ValueError, match=r"\(N, n, m\)"):
        lemke_howson_batch(A, A)
    with pytest.raises(ValueError, match=r"\(n, m\)"):
        lemke_howson(A[None], A[None], 0)
    with pytest.raises(ValueError, match="label"):
        lemke_howson(A, A, 5)
    with pytest.raises(ValueError, match="label"):
        lemke_howson(A, A, -1)
    with pytest.raises(ValueError, match="label"):
        lemke_howson(A, A, 0.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="label"):
        lemke_howson_batch(A[None], A[None], [0, 1])
    with pytest.raises(ValueError, match="max_pivots"):
        lemke_howson(A, A, 0, max_pivots=0)
    with pytest.raises(ValueError, match="`p`"):
        is_equilibrium(A, A, np.ones(3) / 3, np.ones(3) / 3)
    with pytest.raises(ValueError, match="`q`"):
        regret(A, A, np.ones(2) / 2, np.ones(2) / 2)
    with pytest.raises(ValueError, match="tol"):
        is_equilibrium(A, A, np.ones(2) / 2, np.ones(3) / 3, tol=np.nan)


def test_nashq_uses_the_shared_solver_and_check() -> None:
    import nashq
    import nashq.stage

    assert nashq.is_equilibrium is is_equilibrium
    assert nashq.stage.lemke_howson_batch is lemke_howson_batch
