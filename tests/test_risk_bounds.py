"""Spectral bounds (Theorem 2, corrected): bracket the true risk when valid; spectrum bounds always."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_quadrature import reference_f

import risk_core as rc


def test_bound_formula_is_theorem_1_at_kappa_star(case):
    """PAPER-NOTES item 2: E* = 1/(1 - 1/kappa*) - c, kappa* = d_eps / (2 sqrt(c1 f(lambda* tau, beta tau)))."""
    lam = rc.steady_state("pcycle:11:8").eigenvalues
    b = rc.spectral_bounds(lam, **case)
    c1 = case["tau"] ** 3 / (2 * math.pi)
    d_eps = case["d"] / math.sqrt(-math.log(case["eps"]))
    for value, kappa_value, lam_k in ((b.upper, b.kappa_upper, lam[1]), (b.lower, b.kappa_lower, lam[-1])):
        kappa = d_eps / (2 * math.sqrt(c1 * reference_f(lam_k * case["tau"], case["beta"] * case["tau"])))
        assert kappa_value == pytest.approx(kappa, rel=1e-9)
        assert 1 < kappa < case["c"] / (case["c"] - 1)  # middle branch for this graph
        assert value == pytest.approx(1 / (1 - 1 / kappa) - case["c"], rel=1e-8)


def test_paper_ordering_of_graphs(case):
    """Section VI: risk falls from the 4-cycle to the 6-, 8-cycle and the complete graph; ring and path diverge."""
    worst = [rc.assess_risk(f"pcycle:11:{p}").worst("evar") for p in (4, 6, 8, 10)]
    assert worst == sorted(worst, reverse=True) and all(math.isfinite(w) for w in worst)
    assert math.isinf(rc.assess_risk("cycle:11").worst("evar"))
    assert math.isinf(rc.assess_risk("path:11").worst("evar"))


def test_invalid_outside_the_monotone_regime_and_spectrum_bounds_still_hold():
    """Triangle with lambda_2 = lambda* and lambda_3 just below the stability ceiling: f(lambda_2) is the
    minimum of f, so Theorem 2's 'upper' bound from lambda_2 is below the true EVaR (PAPER-NOTES item 4)."""
    lam_star = rc.monotone_ceiling(1 / 3, 0.01)
    lam_bar = rc.stability_ceiling(1 / 3, 0.01)
    a = lam_star / 3
    c = (0.9995 * lam_bar - a) / 2  # eigenvalues 3a and a + 2c
    g = rc.as_graph([(0, 1, a), (1, 2, a), (0, 2, c)])
    r = rc.assess_risk(g, d=0.05)
    assert r.stable and not r.bounds.theorem_valid
    true_worst = r.worst("evar")
    assert r.bounds.upper < true_worst  # the uncorrected theorem would be wrong here
    assert r.bounds.spectrum_lower <= min(p.evar for p in r.pairs) and true_worst <= r.bounds.spectrum_upper


def _random_graph(draw_n, weights, extra_edges):
    n = draw_n
    edges = {(i, i + 1) for i in range(n - 1)}  # keep it connected
    edges |= {(min(u, v), max(u, v)) for u, v in extra_edges if u != v and u < n and v < n}
    edges = sorted(edges)
    return rc.as_graph([(u, v, weights[i % len(weights)]) for i, (u, v) in enumerate(edges)], n=n)


graphs = st.builds(
    _random_graph,
    st.integers(2, 9),
    st.lists(st.floats(0.05, 60.0), min_size=1, max_size=12),
    st.lists(st.tuples(st.integers(0, 8), st.integers(0, 8)), max_size=12),
)


@settings(max_examples=40, deadline=None)
@given(g=graphs, d=st.floats(0.02, 3.0), eps=st.floats(0.01, 0.5))
def test_bounds_bracket_true_risk_on_random_graphs(g, d, eps):
    r = rc.assess_risk(g, d=d, eps=eps)
    b = r.bounds
    s = r.steady
    if not r.stable:
        assert all(math.isinf(p.sigma) for p in r.pairs)
        return
    # per pair variance lies between 2 c1 min f and 2 c1 max f
    c1 = rc.variance_constant(tau=0.01, g=1.0)
    f = s.f_values[1:]
    assert np.all(s.variance <= 2 * c1 * f.max() * (1 + 1e-9))
    assert np.all(s.variance >= 2 * c1 * f.min() * (1 - 1e-9))
    tol = 1e-9
    for p in r.pairs:
        assert p.var <= p.cvar * (1 + tol) + tol and p.cvar <= p.evar * (1 + tol) + tol
        assert b.spectrum_lower <= p.evar * (1 + tol) + tol
        assert p.evar <= b.spectrum_upper * (1 + tol) + tol
        if b.theorem_valid:
            assert b.lower <= p.evar * (1 + tol) + tol
            assert p.evar <= b.upper * (1 + tol) + tol


def test_bounds_validate_arguments():
    with pytest.raises(rc.InvalidParameterError, match="eps"):
        rc.spectral_bounds([0.0, 1.0], eps=0)
    with pytest.raises(rc.InvalidParameterError, match="eigenvalues"):
        rc.spectral_bounds([0.0, np.nan])
    disconnected = rc.spectral_bounds([0.0, 0.0, 1.0])
    assert math.isinf(disconnected.upper) and not disconnected.theorem_valid
