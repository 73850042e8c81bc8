"""VaR, CVaR, EVaR and the Chernoff certificate against independent computations from the definitions."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate, optimize, stats

import risk_core as rc


def _risk_from_definition(t, d, c):
    """Smallest delta >= 0 with d / (delta + c) <= t, by bisection on delta (independent of the closed form)."""
    if t <= 0:
        return math.inf
    if d / c <= t:
        return 0.0
    return optimize.brentq(lambda delta: d / (delta + c) - t, 0.0, 1e12, xtol=1e-14, rtol=1e-14)


def _evar_from_lemma(sigma, d, c, eps):
    """Lemma 1 with the Gaussian MGF: smallest delta with inf_s [s alpha + ln M(-s)] <= ln eps."""
    def condition(alpha):
        res = optimize.minimize_scalar(lambda s: s * alpha - s * d + 0.5 * s * s * sigma**2,
                                       bounds=(0, 1e6), method="bounded", options={"xatol": 1e-12})
        return res.fun - math.log(eps)
    # condition(alpha) is increasing in alpha; the largest admissible alpha is the threshold
    t = optimize.brentq(condition, -10 * d - 10 * sigma, d, xtol=1e-13)
    return _risk_from_definition(t, d, c)


@pytest.mark.parametrize("sigma", [0.05, 0.2, 0.35, 0.6])
@pytest.mark.parametrize("eps", [0.01, 0.1, 0.3])
def test_three_measures_from_their_definitions(sigma, eps):
    d, c = 1.01, 1.21
    x = stats.norm(d, sigma)
    q = x.ppf(eps)
    tail_mean = integrate.quad(lambda u: u * x.pdf(u), -np.inf, q, epsabs=1e-13)[0] / eps
    assert rc.var(sigma, d=d, c=c, eps=eps) == pytest.approx(_risk_from_definition(q, d, c), rel=1e-10, abs=1e-12)
    assert rc.cvar(sigma, d=d, c=c, eps=eps) == pytest.approx(_risk_from_definition(tail_mean, d, c), rel=1e-8, abs=1e-10)
    assert rc.evar(sigma, d=d, c=c, eps=eps) == pytest.approx(_evar_from_lemma(sigma, d, c, eps), rel=1e-7, abs=1e-9)


def test_theorem_1_branches_and_their_edges():
    d, c, eps = 1.01, 1.21, 0.1
    d_eps = d / math.sqrt(-math.log(eps))

    def sigma_at(kappa):
        return d_eps / (math.sqrt(2) * kappa)

    kappa0 = c / (c - 1)
    assert rc.evar(sigma_at(kappa0 * (1 + 1e-9)), d=d, c=c, eps=eps) == 0.0
    assert rc.evar(sigma_at(kappa0), d=d, c=c, eps=eps) == pytest.approx(0.0, abs=1e-12)
    for kappa in (1.05, 2.0, 5.0):
        paper = 1 / (1 - 1 / kappa) - c  # Theorem 1, middle branch
        assert rc.evar(sigma_at(kappa), d=d, c=c, eps=eps) == pytest.approx(paper, rel=1e-12)
    assert math.isinf(rc.evar(sigma_at(1.0), d=d, c=c, eps=eps))
    assert math.isinf(rc.evar(sigma_at(0.5), d=d, c=c, eps=eps))
    assert rc.evar(sigma_at(1 + 1e-6), d=d, c=c, eps=eps) > 1e5  # diverges at kappa -> 1+
    assert rc.evar(0.0) == 0.0 and math.isinf(rc.evar(math.inf))


@settings(max_examples=200, deadline=None)
@given(sigma=st.floats(0, 5), eps=st.floats(1e-6, 1 - 1e-6), d=st.floats(0.01, 100), c=st.floats(1, 10))
def test_ordering_var_cvar_evar(sigma, eps, d, c):
    v, cv, ev = (f(sigma, d=d, c=c, eps=eps) for f in (rc.var, rc.cvar, rc.evar))
    assert v <= cv * (1 + 1e-12) + 1e-12
    assert cv <= ev * (1 + 1e-12) + 1e-12
    for r in (v, cv, ev):
        assert r >= 0 and not math.isnan(r)


def test_measures_vectorise_and_validate():
    got = rc.evar(np.array([0.0, 0.2, np.inf]))
    assert got.shape == (3,) and got[0] == 0 and math.isinf(got[2])
    for kwargs, match in (({"eps": 0.0}, "eps"), ({"eps": 1.0}, "eps"), ({"c": 0.5}, "c must"),
                          ({"d": -1.0}, "d must"), ({"d": math.nan}, "d must")):
        with pytest.raises(rc.InvalidParameterError, match=match):
            rc.evar(0.1, **kwargs)
    with pytest.raises(rc.InvalidParameterError, match="sigma"):
        rc.var(-0.1)
    with pytest.raises(rc.InvalidParameterError, match="measure"):
        rc.measure_factor("foo", 0.1)


@pytest.mark.parametrize("sigma", [0.1, 0.4])
def test_chernoff_bound_dominates_the_gaussian_tail(sigma):
    d = 1.01
    x = np.linspace(-1.0, d + 0.5, 200)
    bound = rc.chernoff_bound(x, sigma, d=d)
    exact = stats.norm(d, sigma).cdf(x)
    assert np.all(bound >= exact)
    assert np.all(bound[x >= d] == 1.0)
    # EVaR's threshold is exactly where the Chernoff bound equals eps
    t = rc.threshold("evar", sigma, d=d, eps=0.1)
    assert rc.chernoff_bound(t, sigma, d=d) == pytest.approx(0.1, rel=1e-12)
