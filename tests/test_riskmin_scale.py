"""The risk-minimal engine at scale (issue 14): fast gradients, the finish's stopping rule, the bound's reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import path_plus_chords

import risk_core as rc
from netdesign import make_spec
from netdesign.design.riskmin import smooth
from netdesign.design.riskmin.bound_multipliers import with_floor
from netdesign.design.riskmin.kkt import kkt_residual_weighted
from netdesign.design.riskmin.lower_bound import risk_lower_bound
from netdesign.design.riskmin.uniform import uniform_weights
from risk_core.sensitivity import pair_spectrum, variance_gradient


@pytest.mark.parametrize("n, m", [(12, 8 + 3), (15, 60), (30, 200)])
def test_weighted_gradient_against_the_jacobian(n, m):
    # both paths of the weighted gradient (edge gathering for m < n, the full N matrix for m >= n) against the
    # Daleckii-Krein Jacobian of risk_core.variance_gradient contracted with the pair weights
    rng = np.random.default_rng(n)
    edges, w = path_plus_chords(n, max(m, n - 1), rng)
    p = rng.dirichlet(np.ones(n - 1))
    p[rng.choice(n - 1, n // 3, replace=False)] = 0.0  # pairs with zero weight are skipped
    ps = pair_spectrum(n, edges, w)
    full = variance_gradient(n, edges, w).gradient
    np.testing.assert_allclose(ps.weighted_gradient(edges, p), p @ full, rtol=1e-9, atol=1e-12 * np.abs(full).max())


def test_weighted_gradient_with_repeated_eigenvalues_against_finite_differences():
    # the complete graph (one eigenvalue of multiplicity n - 1) with m >= n edges: central differences of
    # sum_j p_j sigma_j^2 computed by risk_core.steady_state
    n = 7
    edges = np.array([(i, j) for i in range(n) for j in range(i + 1, n)])
    w = np.ones(edges.shape[0])
    p = np.random.default_rng(2).dirichlet(np.ones(n - 1))
    g = pair_spectrum(n, edges, w).weighted_gradient(edges, p)

    def total(x: np.ndarray) -> float:
        sigma = rc.steady_state(rc.PlatoonGraph(n, edges, x)).sigma
        return float(p @ sigma**2)

    h = 1e-5
    for e in (0, 5, 20):
        d = np.zeros(edges.shape[0])
        d[e] = h
        np.testing.assert_allclose(g[e], (total(w + d) - total(w - d)) / (2 * h), rtol=1e-6, atol=0)


def test_descend_stops_at_the_tolerance_with_a_kkt_point():
    # the stopping rule: the returned point's KKT residual (with the returned multipliers) is at most the
    # tolerance, and an untouched stage list runs every stage
    spec = make_spec("band:30:3")
    budget = 150.0
    model = smooth.SmoothModel(spec, "worst", budget)
    w0 = uniform_weights(spec, budget)
    pt = smooth.descend(model, w0, math.inf, temperatures=(1e1, 1e2, 1e3, 1e4, 1e4), inner_iter=40,
                        tolerance=1e-3)
    assert "KKT residual" in pt.message
    assert kkt_residual_weighted(spec, "worst", pt.w, pt.ps, pt.pair_weights, budget) <= 1e-3
    assert abs(pt.pair_weights.sum() - 1) < 1e-12
    full = smooth.descend(model, w0, math.inf, temperatures=(1e1,), inner_iter=5)
    assert full.message == "smooth descent: all stages done"


def test_weighted_minimiser_lowers_the_weighted_sum_and_stays_feasible():
    spec = make_spec("band:40:3")
    budget = 200.0
    model = smooth.SmoothModel(spec, "worst", budget)
    pt = smooth.descend(model, uniform_weights(spec, budget), math.inf, temperatures=(1e1, 1e2))
    p = with_floor(pt.pair_weights)
    w, ps = smooth.minimize_weighted(model, pt.w, p, math.inf, iterations=20)
    assert float(p @ ps.variance) <= float(p @ pt.ps.variance)
    assert w.sum() <= budget * (1 + 1e-12) and np.all(w >= 0)
    assert np.linalg.eigvalsh(spec.laplacian(w))[-1] <= spec.ceiling
    # ps is the spectrum of w: the variances agree with risk_core's independent evaluation
    np.testing.assert_allclose(np.sqrt(ps.variance), rc.steady_state(spec.graph(w)).sigma, rtol=1e-9, atol=0)


@pytest.mark.slow
def test_bound_at_the_weighted_minimiser_is_tighter_and_valid():
    # band:150:5: the bound taken at the minimiser of the weighted sum (what minimize_risk does) against the
    # bound at the minimax point, and both below 200 random feasible designs
    spec = make_spec("band:150:5")
    budget = 1500.0
    model = smooth.SmoothModel(spec, "worst", budget)
    pt = smooth.descend(model, uniform_weights(spec, budget), math.inf, temperatures=(1e1, 1e2, 1e3), inner_iter=40)
    p = with_floor(pt.pair_weights)
    sigma = math.sqrt(pt.value)
    at_point = risk_lower_bound(spec, budget, reference_weights=pt.w, pair_weights=p)
    w_at, _ = smooth.minimize_weighted(model, pt.w, p, math.inf, iterations=40)
    at_dual = risk_lower_bound(spec, budget, reference_weights=w_at, pair_weights=p)
    assert at_dual.status == "certified" and at_dual.value >= at_point.value
    assert at_dual.gap(sigma) <= 0.02
    rng = np.random.default_rng(8)
    for _ in range(200):
        share = rng.dirichlet(np.full(spec.m, 0.3)) * budget * rng.uniform(0.5, 1.0)
        top = np.linalg.eigvalsh(spec.laplacian(share))[-1]
        w = share * min(1.0, spec.ceiling / top)
        s = rc.steady_state(spec.graph(w)).sigma.max()
        assert at_dual.value <= s
