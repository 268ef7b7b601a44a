"""PINN core: torch algebra, reduced coordinates, network gradients, HJI residual."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import swarmocp as so  # noqa: E402
from pinn import FunctionValue, ValueNetwork, hji_residual, torch_algebra  # noqa: E402
from pinn.coords import lift_gradient, reduce_gradient, to_full, to_reduced  # noqa: E402

D64 = torch.float64


def _states(game: so.SwarmGame, n: int, seed: int) -> tuple[torch.Tensor, ...]:
    a, b = so.sample_states(game.n_vertices, n, seed=seed)
    tau = np.random.default_rng(seed + 1).uniform(0, game.horizon, (n, 1))
    return (torch.tensor(a, dtype=D64), torch.tensor(b, dtype=D64), torch.tensor(tau, dtype=D64))


def closed_form(game: so.SwarmGame, rate: float | None = None) -> FunctionValue:
    """``V = d* tanh(alpha d*)``, ``d* = 1 - exp(-tau u_max)(1 - |x - y|)``.

    (docs/model.md, "Two-region closed form")
    """
    u = game.graph.u_max[0] if rate is None else rate

    def fn(x1: torch.Tensor, x2: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
        d = x1[:, :1] - x2[:, :1]
        ds = 1 - torch.exp(-tau * u) * (1 - d.abs())
        v = ds * torch.tanh(game.alpha * ds)
        return torch.cat([v, v], -1)

    return FunctionValue(fn)


def test_torch_algebra_matches_numpy(four_region: so.SwarmGame) -> None:
    x1, x2, _ = _states(four_region, 20, 0)
    u = torch.rand(20, four_region.n_edges, dtype=D64, generator=torch.Generator().manual_seed(0))
    lam = torch.randn(20, 4, dtype=D64, generator=torch.Generator().manual_seed(1))
    ta, na = torch_algebra(four_region, "cpu", D64), four_region.algebra
    a, b, uu, ll = (v.numpy() for v in (x1, x2, u, lam))
    np.testing.assert_allclose(ta.dynamics(x1, u).numpy(), na.dynamics(a, uu), atol=1e-14)
    np.testing.assert_allclose(ta.switching(x1, lam).numpy(), na.switching(a, ll), atol=1e-14)
    np.testing.assert_allclose(torch.cat(ta.payoffs(x1, x2), -1).numpy(),
                               four_region.payoffs(a, b), atol=1e-14)
    for p, q in zip(ta.payoff_gradients(x1, x2), na.payoff_gradients(a, b), strict=True):
        np.testing.assert_allclose(p.numpy(), q, atol=1e-14)


@pytest.mark.parametrize(("alpha", "u_max"), [(1.0, 1.0), (20.0, 1.0), (1.0, 0.5)])
def test_closed_form_residual_vanishes_away_from_kink(alpha: float, u_max: float) -> None:
    graph = so.Graph.bidirected(2, [(0, 1)], u_max=u_max)
    game = so.SwarmGame(graph=graph, alpha=alpha)
    x1, x2, tau = _states(game, 2000, 3)
    keep = (x1[:, 0] - x2[:, 0]).abs() > 1e-3
    r = hji_residual(closed_form(game), game, x1[keep], x2[keep], tau[keep]).residual
    assert r.abs().max().item() < 1e-12
    # ...and a wrong value (wrong rate) leaves a clear residual: the check can fail.
    r_bad = hji_residual(closed_form(game, rate=0.8 * u_max), game, x1[keep], x2[keep],
                         tau[keep]).residual
    assert r_bad.abs().mean().item() > 1e-2


def test_closed_form_controls_separate_the_swarms(two_region: so.SwarmGame) -> None:
    x1, x2, tau = _states(two_region, 500, 4)
    res = hji_residual(closed_form(two_region), two_region, x1, x2, tau)
    ahead = (x1[:, 0] > x2[:, 0]).double()  # player 1 leads in region 1: gather there
    # edges: 0 = 1->2, 1 = 2->1
    np.testing.assert_array_equal(res.u1[:, 1].numpy(), ahead.numpy())
    np.testing.assert_array_equal(res.u2[:, 0].numpy(), ahead.numpy())


def test_reduced_chain_rule_matches_finite_differences(four_region: so.SwarmGame) -> None:
    x1, x2, _ = _states(four_region, 8, 5)
    alg = torch_algebra(four_region, "cpu", D64)
    g_full = alg.payoff_gradients(x1, x2)[0]  # dg1/dx1, full coordinates
    r = to_reduced(x1)
    np.testing.assert_allclose(to_full(r).numpy(), x1.numpy(), atol=1e-15)
    h = 1e-6
    fd = torch.zeros_like(r)
    for k in range(r.shape[1]):
        e = torch.zeros_like(r)
        e[:, k] = h
        fp = alg.payoffs(to_full(r + e), x2)[0]
        fm = alg.payoffs(to_full(r - e), x2)[0]
        fd[:, k] = ((fp - fm) / (2 * h))[:, 0]
    np.testing.assert_allclose(reduce_gradient(g_full).numpy(), fd.numpy(), atol=1e-8)
    lam = lift_gradient(reduce_gradient(g_full))
    # the lift differs from the full gradient by a constant vector: same switching functions
    np.testing.assert_allclose(alg.switching(x1, lam).numpy(),
                               alg.switching(x1, g_full).numpy(), atol=1e-14)


@pytest.mark.parametrize("terminal", ["exact", "soft"])
@pytest.mark.parametrize("share", [False, True])
def test_network_gradients_match_autograd(terminal: str, share: bool,
                                          four_region: so.SwarmGame) -> None:
    torch.manual_seed(0)
    net = ValueNetwork(four_region, width=16, depth=2, terminal=terminal,
                       share_players=share).double()
    x1, x2, tau = _states(four_region, 30, 6)
    mine, ref = net.evaluate(x1, x2, tau), FunctionValue(net).evaluate(x1, x2, tau)
    for a, b in zip(mine, ref, strict=True):
        np.testing.assert_allclose(a.detach().numpy(), b.detach().numpy(), atol=1e-12)


def test_network_gradients_match_finite_differences(two_region: so.SwarmGame) -> None:
    torch.manual_seed(1)
    net = ValueNetwork(two_region, width=16, depth=2).double()
    x1, x2, tau = _states(two_region, 10, 7)
    ev = net.evaluate(x1, x2, tau)
    h = 1e-6
    v = lambda a, b, t: net(a, b, t).detach()  # noqa: E731
    e = torch.tensor([[h, -h]], dtype=D64)
    np.testing.assert_allclose(ev.lam1[:, :, 0].detach().numpy(),
                               ((v(x1 + e, x2, tau) - v(x1 - e, x2, tau)) / (2 * h)).numpy(),
                               atol=1e-7)
    np.testing.assert_allclose(ev.lam2[:, :, 0].detach().numpy(),
                               ((v(x1, x2 + e, tau) - v(x1, x2 - e, tau)) / (2 * h)).numpy(),
                               atol=1e-7)
    np.testing.assert_allclose(ev.dtau.detach().numpy(),
                               ((v(x1, x2, tau + h) - v(x1, x2, tau - h)) / (2 * h)).numpy(),
                               atol=1e-7)


def test_residual_matches_finite_difference_numpy_reference(four_region: so.SwarmGame) -> None:
    """Torch residual vs one built from finite differences with the numpy algebra."""
    torch.manual_seed(2)
    game = four_region
    net = ValueNetwork(game, width=16, depth=2).double()
    x1, x2, tau = _states(game, 12, 8)
    r = hji_residual(net, game, x1, x2, tau).residual.detach().numpy()
    v = lambda a, b, t: net(a, b, t).detach().numpy()  # noqa: E731
    h, m = 1e-6, game.n_vertices
    g1 = np.zeros((12, 2, m))
    g2 = np.zeros((12, 2, m))
    for k in range(m - 1):  # reduced coordinate k: +h at k, -h at the last vertex
        e = torch.zeros(1, m, dtype=D64)
        e[0, k], e[0, -1] = h, -h
        g1[:, :, k] = (v(x1 + e, x2, tau) - v(x1 - e, x2, tau)) / (2 * h)
        g2[:, :, k] = (v(x1, x2 + e, tau) - v(x1, x2 - e, tau)) / (2 * h)
    dtau = (v(x1, x2, tau + h) - v(x1, x2, tau - h)) / (2 * h)
    alg, a, b = game.algebra, x1.numpy(), x2.numpy()
    u1 = alg.bang_bang(alg.switching(a, g1[:, 0]))
    u2 = alg.bang_bang(alg.switching(b, g2[:, 1]))
    ref = np.concatenate([-dtau[:, i:i + 1] + alg.hamiltonian(a, g1[:, i], u1)
                          + alg.hamiltonian(b, g2[:, i], u2) for i in range(2)], -1)
    np.testing.assert_allclose(r, ref, atol=1e-6)


def test_exact_terminal_and_player_symmetry(four_region: so.SwarmGame) -> None:
    torch.manual_seed(3)
    net = ValueNetwork(four_region, width=16, depth=2, share_players=True).double()
    x1, x2, tau = _states(four_region, 40, 9)
    g = torch.cat(torch_algebra(four_region, "cpu", D64).payoffs(x1, x2), -1)
    np.testing.assert_allclose(net(x1, x2, 0 * tau).detach().numpy(), g.numpy(), atol=1e-15)
    v, w = net(x1, x2, tau).detach(), net(x2, x1, tau).detach()
    np.testing.assert_allclose(v[:, 1].numpy(), w[:, 0].numpy(), atol=1e-15)


def test_network_rejects_bad_arguments(two_region: so.SwarmGame) -> None:
    with pytest.raises(ValueError, match="terminal"):
        ValueNetwork(two_region, terminal="hard")
    with pytest.raises(ValueError, match="width"):
        ValueNetwork(two_region, width=0)
