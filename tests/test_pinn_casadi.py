"""The PINN as CasADi functions: value, gradients and laws equal the torch model's."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import casadi as ca  # noqa: E402

import swarmocp as so  # noqa: E402
from pinn import (  # noqa: E402
    PINNConfig,
    PINNModel,
    ValueNetwork,
    casadi_policy,
    casadi_value,
    casadi_value_and_grad,
)

N_POINTS = 1000

#: (case, width, depth, terminal, share_players): every mode and two depths.
CONFIGS = [
    ("four-region", 16, 2, "exact", False),
    ("four-region", 12, 3, "soft", True),
    ("two-region", 10, 1, "exact", True),
    ("ten-region", 8, 4, "soft", False),
]


def make_model(case: str, width: int, depth: int, terminal: str, share: bool, *,
               dtype: torch.dtype = torch.float64, alpha: float = 3.0) -> PINNModel:
    torch.set_num_threads(1)
    torch.manual_seed(7)
    game = so.get_case(case, alpha=alpha)
    net = ValueNetwork(game, width=width, depth=depth, terminal=terminal, share_players=share)
    with torch.no_grad():  # nonzero biases, so that every parameter is exercised
        for p in net.parameters():
            p.add_(0.3 * torch.randn_like(p))
    cfg = PINNConfig(width=width, depth=depth, terminal=terminal, share_players=share,
                     dtype="float64" if dtype == torch.float64 else "float32")
    return PINNModel(net.to(dtype), game, cfg)


def points(game: so.SwarmGame, n: int = N_POINTS, seed: int = 0):
    rng = np.random.default_rng(seed)
    M = game.n_vertices
    return (rng.uniform(0.0, game.horizon, n), rng.dirichlet(np.ones(M), n),
            rng.dirichlet(np.ones(M), n))


def call_map(fn: ca.Function, t, x1, x2, *extra) -> list[np.ndarray]:
    """Evaluate ``fn`` on ``n`` points; output ``j`` as ``(n, *size_out(j))``."""
    n = len(t)
    outs = fn.map(n)(t[None, :], x1.T, x2.T, *extra)
    outs = outs if isinstance(outs, tuple) else (outs,)
    res = []
    for j, o in enumerate(outs):
        r, c = fn.size_out(j)
        a = np.asarray(o)  # (r, c * n): point p in columns p*c .. p*c + c - 1
        res.append(a.reshape(r, n, c).transpose(1, 0, 2).squeeze(-1) if c == 1
                   else a.reshape(r, n, c).transpose(1, 0, 2))
    return res


@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: "-".join(map(str, c)))
def test_value_and_gradient_equal_torch(config):
    model = make_model(*config)
    t, x1, x2 = points(model.game)
    ref = model.value_and_grad(t, x1, x2)
    (V,) = call_map(casadi_value(model), t, x1, x2)
    np.testing.assert_allclose(V, ref["value"], rtol=0, atol=1e-10)
    V, d1, d2, dt = call_map(casadi_value_and_grad(model), t, x1, x2)
    np.testing.assert_allclose(V, ref["value"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(d1, ref["grad_x1"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(d2, ref["grad_x2"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(dt, ref["dV_dt"], rtol=0, atol=1e-10)
    assert np.abs(ref["grad_x1"]).max() > 1e-2  # the comparison is not of zeros
    assert np.all(d1[..., -1] == 0) and np.all(d2[..., -1] == 0)  # the lifted costate


def test_sx_and_mx_agree():
    model = make_model(*CONFIGS[0])
    t, x1, x2 = points(model.game, 50)
    for a, b in zip(call_map(casadi_value_and_grad(model, kind="MX"), t, x1, x2),
                    call_map(casadi_value_and_grad(model, kind="SX"), t, x1, x2), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_gradient_matches_finite_differences_off_the_last_region():
    # dV/dx of the CasADi function is the costate lifted with last entry 0 (pinn.coords):
    # V depends on x only through x[:M-1]; a step in x_k (k < M) is a step in r_k.
    model = make_model(*CONFIGS[0])
    f = casadi_value(model)
    fg = casadi_value_and_grad(model)
    t, x1, x2 = 0.7, np.array([0.1, 0.2, 0.3, 0.4]), np.array([0.4, 0.3, 0.2, 0.1])
    _, d1, _, _ = fg(t, x1, x2)
    h = 1e-6
    for k in range(4):
        e = np.zeros(4)
        e[k] = h
        fd = (np.asarray(f(t, x1 + e, x2)) - np.asarray(f(t, x1 - e, x2))).ravel() / (2 * h)
        np.testing.assert_allclose(fd, np.asarray(d1)[:, k], rtol=1e-6, atol=1e-8)


def _away_from_ties(model: PINNModel, t, x1, x2, margin: float) -> np.ndarray:
    """Points where no switching function is within ``margin`` of 0 (a bang-bang tie)."""
    fns = so.symbolic(model.game)
    g = model.value_and_grad(t, x1, x2)
    sig1 = np.asarray(fns.switching.map(len(t))(x1.T, g["grad_x1"][:, 0].T)).T
    sig2 = np.asarray(fns.switching.map(len(t))(x2.T, g["grad_x2"][:, 1].T)).T
    return np.minimum(np.abs(sig1).min(axis=1), np.abs(sig2).min(axis=1)) > margin


@pytest.mark.parametrize("config", CONFIGS[:2], ids=lambda c: "-".join(map(str, c)))
def test_hard_policy_equals_model_control(config):
    model = make_model(*config)
    t, x1, x2 = points(model.game, seed=1)
    keep = _away_from_ties(model, t, x1, x2, 1e-8)
    assert keep.mean() > 0.9
    u1, u2 = call_map(casadi_policy(model, smooth=False), t, x1, x2)
    r1, r2 = model.control(t, x1, x2)  # one time per point (``t`` broadcasts)
    np.testing.assert_array_equal(u1[keep], r1[keep])
    np.testing.assert_array_equal(u2[keep], r2[keep])
    assert len(np.unique(u1[keep])) > 1  # both control values occur


def test_smooth_law_tends_to_the_hard_one():
    model = make_model(*CONFIGS[0])
    t, x1, x2 = points(model.game, 300, seed=2)
    keep = _away_from_ties(model, t, x1, x2, 1e-3)
    hard = np.concatenate(call_map(casadi_policy(model, smooth=False), t, x1, x2), axis=1)
    law = model.casadi_law()
    errs = []
    for k in (1e1, 1e3, 1e5):
        soft = np.concatenate(call_map(law, t, x1, x2, np.full((1, len(t)), k)), axis=1)
        errs.append(np.abs(soft - hard)[keep].max())
    assert errs[0] > 1e-3 and errs[1] < errs[0] and errs[2] < 1e-12, errs


def test_model_methods_are_cached_contract_functions():
    model = make_model(*CONFIGS[1])
    law = model.casadi_law()
    assert law is model.casadi_law()
    assert [law.name_in(i) for i in range(law.n_in())] == ["t", "x1", "x2", "k"]
    assert [law.name_out(i) for i in range(law.n_out())] == ["u1", "u2"]
    E = model.game.n_edges
    assert law.size_out(0) == (E, 1) and law.size_out(1) == (E, 1)
    v = model.casadi_value()
    assert v.name() == "pinn_value" and v.size_out(0) == (2, 1)
    t, x1, x2 = points(model.game, 5, seed=3)
    np.testing.assert_allclose(call_map(v, t, x1, x2)[0], model.value(t, x1, x2), atol=1e-10)
    # The law's Jacobian (what an NLP solver asks for) exists and is finite.
    jac = law.jacobian()
    J = jac(0.5, x1[0], x2[0], 20.0, *law(0.5, x1[0], x2[0], 20.0))
    assert all(np.all(np.isfinite(np.asarray(j))) for j in J)


def test_serialization_round_trip(tmp_path):
    model = make_model(*CONFIGS[0])
    t, x1, x2 = points(model.game, 100, seed=4)
    k = np.full((1, len(t)), 30.0)
    for fn, extra in ((casadi_value(model), ()), (casadi_value_and_grad(model), ()),
                      (casadi_policy(model, smooth=False), ()),
                      (casadi_policy(model, smooth=True), (k,))):
        path = tmp_path / f"{fn.name()}.casadi"
        fn.save(str(path))
        back = ca.Function.load(str(path))
        for a, b in zip(call_map(fn, t, x1, x2, *extra), call_map(back, t, x1, x2, *extra),
                        strict=True):
            np.testing.assert_array_equal(a, b)


def test_float32_model_uses_its_weights_in_double():
    # A float32 model's weights become float64 constants: the functions equal the same
    # network cast to float64, and differ from float32 torch only by float32 rounding.
    m32 = make_model(*CONFIGS[0], dtype=torch.float32)
    m64 = PINNModel(m32.network.to(torch.float64), m32.game, m32.config)
    f = casadi_value(m32)
    m32 = make_model(*CONFIGS[0], dtype=torch.float32)
    t, x1, x2 = points(m32.game, 200, seed=5)
    (V,) = call_map(f, t, x1, x2)
    np.testing.assert_allclose(V, m64.value(t, x1, x2), rtol=0, atol=1e-10)
    assert np.abs(V - m32.value(t, x1, x2)).max() < 1e-5


def test_bad_arguments():
    model = make_model(*CONFIGS[0])
    with pytest.raises(ValueError, match="kind"):
        casadi_value(model, kind="XX")
    with pytest.raises(ValueError, match="smooth"):
        casadi_policy(model, smooth="yes")
    with pytest.raises(TypeError, match="PINNModel"):
        casadi_value(object())
