"""The modal scheme of the simulator (issue 9, item 1.1) against independent facts: a naive loop over the
whole network, the exact chain of the scheme (a dense Lyapunov equation), Hermite quadrature's exactness
on cubics, the order of its bias, and Monte Carlo within its own interval.

Split from ``test_simulate.py`` (the Euler scheme, the CLI and the guards stay there); the same
conventions: seeded runs, intervals widened to 99.9 % when several pairs are checked at once.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from helpers import WIDEN
from helpers import half_width as _half

import risk_core as rc
from risk_core.simulation import (
    BIAS_TOL,
    euler_stationary_sigma,
    modal_stationary_sigma,
    simulate,
    simulate_distances,
)


def _designed_stiff_network() -> rc.PlatoonGraph:
    """band:20:3 with lambda_2 maximised at budget 600: lambda_n sits 0.1 % below the stability ceiling."""
    import netdesign

    graph = netdesign.maximize_lambda2("band:20:3", budget=600.0).graph
    lam_n = rc.steady_state(graph).eigenvalues[-1]
    assert 0.998 < lam_n / rc.stability_ceiling(1 / 3, 0.01) < 1.0
    return graph


def _naive_modal_network(lap, *, tau, beta, g, k, steps, paths, seed):
    """The modal scheme written on the whole network (no decoupling): L acts on the history vectors.

    The noise is the simulator's modal noise mapped back by Q (``Q^T g dW`` is standard per mode).
    """
    n = lap.shape[0]
    h = tau / k
    _, q = np.linalg.eigh(lap)  # the eigenvectors risk_core.steady_state uses
    xi = np.random.default_rng(seed).standard_normal((steps, n - 1, 2, paths))
    out = np.empty((steps, paths, n - 1))
    for p in range(paths):
        hz = [np.zeros(n)] * (k + 1)  # x - y at n-k, ..., n (zero history)
        hv = [np.zeros(n)] * (k + 1)
        for i in range(steps):
            dw = q[:, 1:] @ (g * math.sqrt(h) * xi[i, :, 1, p])
            dz = h / 2 * dw + q[:, 1:] @ (g * h**1.5 / (2 * math.sqrt(3)) * xi[i, :, 0, p])
            za, va, zb, vb = hz[0], hv[0], hz[1], hv[1]
            big_i = h * (za + zb) / 2 + h * h * (va - vb) / 12  # int_a^b z, cubic Hermite
            big_k = h * h * (7 * za + 3 * zb) / 20 + h**3 * (va / 20 - vb / 30)  # int_a^b (b - s) z(s) ds
            v_new = hv[-1] - lap @ (zb - za) - beta * (lap @ big_i) + dw
            z_new = hz[-1] + h * hv[-1] - lap @ (big_i - h * za) - beta * (lap @ big_k) + dz
            hz = hz[1:] + [z_new]
            hv = hv[1:] + [v_new]
            out[i, p] = z_new[1:] - z_new[:-1]
    return out


@pytest.mark.parametrize("k", [1, 3])
def test_modal_kernel_equals_the_scheme_on_the_whole_network(k):
    """Per-mode stepping reproduces the same scheme applied to the network, path by path."""
    graph = rc.with_random_weights(rc.graph_from_spec("band:5:2"), seed=4)
    tau, beta, g = 0.05, 0.4, 1.3
    fast = simulate_distances(graph, tau=tau, beta=beta, g=g, dt=tau / k, steps=300, paths=3, seed=9,
                              method="modal")
    slow = _naive_modal_network(graph.laplacian(), tau=tau, beta=beta, g=g, k=k, steps=300, paths=3, seed=9)
    np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-12)


def test_hermite_weights_integrate_cubics_exactly():
    """The quadrature weights of the modal step are exact for cubics (the scheme's fourth order)."""
    from risk_core.simulation.euler_bias import modal_coefficients

    rng = np.random.default_rng(0)
    h, lam, beta = 0.3, 1.0, 1.0
    cza, cva, czb, cvb, dza, dva, dzb, dvb = modal_coefficients(lam, h=h, beta=beta)
    for _ in range(3):
        c = rng.standard_normal(4)
        z = np.polynomial.Polynomial(c)
        v = z.deriv()
        zi = z.integ()
        exact_i = zi(h) - zi(0)
        exact_k = (np.polynomial.Polynomial([h, -1]) * z).integ()(h) - (np.polynomial.Polynomial([h, -1]) * z).integ()(0)
        # v-update: -lam (z_b - z_a) - beta lam I ; z-update: -lam (I - h z_a) - beta lam K
        np.testing.assert_allclose(cza * z(0) + cva * v(0) + czb * z(h) + cvb * v(h),
                                   -(z(h) - z(0)) - exact_i, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(dza * z(0) + dva * v(0) + dzb * z(h) + dvb * v(h),
                                   -(exact_i - h * z(0)) - exact_k, rtol=1e-12, atol=1e-12)


def _full_modal_chain_sigma(lap, *, tau, beta, g, k, normals=2):
    """Stationary distance sigma of the modal scheme's chain on the whole network (no modal decomposition).

    State (a_n, b_n, ..., a_{n-k}, b_{n-k}) in an orthonormal basis U of 1-perp, a = U^T (x - y), b = U^T v.
    """
    from risk_core.simulation.euler_bias import modal_coefficients

    n = lap.shape[0]
    h = tau / k
    u = scipy.linalg.null_space(np.ones((1, n)))
    lr = u.T @ lap @ u
    m = n - 1
    eye = np.eye(m)
    dim = 2 * m * (k + 1)
    blk = lambda i: slice(i * m, (i + 1) * m)
    a = np.zeros((dim, dim))
    # the coefficients are linear in lambda (times powers of h): evaluate them at lambda = 1 and multiply by L
    cza, cva, czb, cvb, dza, dva, dzb, dvb = modal_coefficients(1.0, h=h, beta=beta)
    za, va, zb, vb = blk(2 * k), blk(2 * k + 1), blk(2 * k - 2), blk(2 * k - 1)
    a[blk(0), blk(0)] = eye
    a[blk(0), blk(1)] = h * eye
    a[blk(1), blk(1)] = eye
    for rows, coefs in ((blk(0), (dza, dva, dzb, dvb)), (blk(1), (cza, cva, czb, cvb))):
        for cols, c in zip((za, va, zb, vb), coefs):
            a[rows, cols] += c * lr
    for i in range(2, 2 * (k + 1)):
        a[blk(i), blk(i - 2)] = eye
    q = np.zeros((dim, dim))
    q[blk(0), blk(0)] = g * g * h**3 / (3 if normals == 2 else 4) * eye
    q[blk(0), blk(1)] = q[blk(1), blk(0)] = g * g * h * h / 2 * eye
    q[blk(1), blk(1)] = g * g * h * eye
    cov = scipy.linalg.solve_discrete_lyapunov(a, q)[blk(0), blk(0)]
    dmat = u[1:] - u[:-1]
    return np.sqrt(np.diag(dmat @ cov @ dmat.T))


@pytest.mark.parametrize("k", [1, 3])
def test_modal_sigma_matches_full_chain(k):
    """The per-mode Lyapunov equations against one Lyapunov equation of the whole network's chain."""
    graph = rc.with_random_weights(rc.graph_from_spec("pcycle:7:4"), seed=2)
    tau, beta, g = 0.05, 0.5, 1.2
    sig, ks, normals = modal_stationary_sigma(graph, tau=tau, beta=beta, g=g, dt=tau / k)
    assert set(ks) == {k} and set(normals) == {2}
    np.testing.assert_allclose(sig, _full_modal_chain_sigma(graph.laplacian(), tau=tau, beta=beta, g=g, k=k),
                               rtol=1e-8)


def test_one_normal_modal_chain_matches_full_chain():
    """The one-normal noise (dZ = h dW / 2) of the coarse rung, per mode against the whole network."""
    from risk_core.simulation.euler_bias import mode_variance

    graph = rc.with_random_weights(rc.graph_from_spec("pcycle:7:4"), seed=2)
    tau, beta, g = 0.05, 0.5, 1.2
    ss = rc.steady_state(graph, tau=tau, beta=beta, g=g)
    var = [mode_variance(x, h=tau, k=1, beta=beta, g=g, method="modal", normals=1)[0] for x in ss.eigenvalues[1:]]
    np.testing.assert_allclose(np.sqrt((ss._modes[:, 1:] ** 2) @ var),
                               _full_modal_chain_sigma(graph.laplacian(), tau=tau, beta=beta, g=g, k=1, normals=1),
                               rtol=1e-8)


def test_modal_bias_is_fourth_order():
    """Near the boundary (0.99 of the ceiling) the modal chain's bias falls 16-fold per halving of dt."""
    tau, beta = 0.01, 1 / 3
    w = 0.99 * rc.stability_ceiling(beta, tau) / 2
    exact = rc.steady_state([(0, 1, w)], tau=tau, beta=beta).sigma[0]
    bias = [abs(modal_stationary_sigma([(0, 1, w)], tau=tau, beta=beta, dt=tau / k)[0][0] / exact - 1)
            for k in (4, 8, 16)]
    assert bias[0] / bias[1] == pytest.approx(16, rel=0.15)
    assert bias[1] / bias[2] == pytest.approx(16, rel=0.15)


def test_monte_carlo_follows_the_modal_chain_not_the_continuous_law():
    """tau = 0.3, lambda tau at 0.98 of the ceiling, dt = tau: the modal chain's sigma is 9.6 % low.

    The simulator agrees with the chain's exact sigma (discrete Lyapunov) and not with the continuous one.
    """
    params = rc.PlatoonParameters(tau=0.3)
    w = 0.98 * rc.stability_ceiling(params.beta, params.tau) / 2
    r = simulate([(0, 1, w)], params, paths=1000, horizon=200.0, dt=0.3, seed=8, progress=False)
    p = r.pairs[0]
    assert p.sigma_scheme / p.sigma_exact - 1 == pytest.approx(-0.0964, abs=2e-3)
    assert abs(p.sigma_mc - p.sigma_scheme) <= WIDEN * _half(p)
    assert abs(p.sigma_mc - p.sigma_exact) > 3 * WIDEN * _half(p)


@pytest.mark.slow
def test_modal_and_euler_agree_on_a_non_stiff_network(case):
    """The same network with both schemes: each follows its own exact chain, and the two agree."""
    graph = rc.with_random_weights(rc.graph_from_spec("pcycle:11:4"), 0.8, 1.2, seed=0)
    runs = {m: simulate(graph, paths=200, horizon=40.0, seed=21, progress=False, method=m) for m in ("modal", "euler")}
    np.testing.assert_allclose([p.sigma_scheme for p in runs["euler"].pairs],
                               euler_stationary_sigma(graph, dt=case["tau"]), rtol=1e-12)
    for a, b in zip(runs["modal"].pairs, runs["euler"].pairs):
        assert a.sigma_exact == b.sigma_exact
        assert abs(a.sigma_scheme / a.sigma_exact - 1) < 1e-4  # one normal per step: second order, still tiny
        for p in (a, b):
            assert abs(p.sigma_mc - p.sigma_scheme) <= WIDEN * _half(p)
        assert abs(a.sigma_mc - b.sigma_mc) <= WIDEN * math.hypot(_half(a), _half(b))
    assert runs["modal"].method == "modal" and runs["euler"].mode_steps_per_delay == (1,) * 10
    assert runs["modal"].mode_normals == (1,) * 10  # the coarsest rung suffices away from the boundary


@pytest.mark.slow
def test_designed_stiff_network_steps_and_bias():
    """Euler cannot simulate the designed network at any dt >= tau/128; the modal scheme refines only what it must."""
    graph = _designed_stiff_network()
    with pytest.raises(rc.InvalidParameterError, match="too close to the stability boundary"):
        simulate(graph, paths=20, horizon=1.0, progress=False, method="euler")
    exact = rc.steady_state(graph).sigma
    coarse, _, _ = modal_stationary_sigma(graph, dt=0.01)
    assert np.max(np.abs(coarse / exact - 1)) > BIAS_TOL  # one step for all modes would not do
    sig, ks, normals = modal_stationary_sigma(graph)
    assert np.max(np.abs(sig / exact - 1)) <= BIAS_TOL
    assert np.all(normals[ks > 1] == 2) and np.sum(normals == 1) >= 15  # the slow modes draw one normal
    from risk_core.simulation.constants import MODE_BIAS_TOL
    from risk_core.simulation.euler_bias import mode_variance

    ss = rc.steady_state(graph)
    for lam, f, k, m in zip(ss.eigenvalues[1:], ss.f_values[1:], ks, normals):  # each mode's own sigma, too
        var = mode_variance(lam, h=0.01 / k, k=int(k), beta=1 / 3, g=1.0, method="modal", normals=int(m))[0]
        assert abs(math.sqrt(var / (ss._c1 * f)) - 1) <= MODE_BIAS_TOL
    assert 1 < ks.max() <= 16 and np.sum(ks > 1) <= 2  # only the stiff modes near the ceiling are sub-stepped


@pytest.mark.slow
def test_designed_stiff_network_simulates_within_its_interval():
    """Issue 9, item 1.1: the lambda_2-optimal band:20:3 at budget 600 simulates, every sigma within its CI."""
    graph = _designed_stiff_network()
    r = simulate(graph, paths=120, horizon=40.0, seed=3, progress=False)
    assert r.steps_per_delay == 1 and max(r.mode_steps_per_delay) > 1
    assert r.time_constant > 10  # the stiff mode's slow oscillation sets the burn-in
    for p in r.pairs:
        assert abs(p.sigma_mc - p.sigma_exact) <= WIDEN * _half(p) + abs(p.sigma_scheme - p.sigma_exact)
        assert _half(p) / p.sigma_exact < 0.05  # the check has teeth
