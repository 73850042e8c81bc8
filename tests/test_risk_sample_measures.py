"""Sample-based measures: convergence to the closed forms, exact small cases, numerical robustness."""

import math

import numpy as np
import pytest
from scipy import stats

import risk_core as rc


@pytest.mark.parametrize("measure", rc.MEASURES)
@pytest.mark.parametrize("eps", [0.05, 0.2])
def test_converges_to_gaussian_closed_forms(measure, eps):
    rng = np.random.default_rng(11)
    d, sigma = 1.01, 0.15
    errors = []
    for n in (2_000, 40_000, 800_000):
        x = rng.normal(d, sigma, n)
        errors.append(abs(rc.sample_threshold(x, measure, eps=eps)[0] - rc.threshold(measure, sigma, d=d, eps=eps)))
    assert errors[-1] < 5e-3 * sigma * 2  # a few standard errors at N = 8e5
    assert errors[-1] < errors[0]
    x = rng.normal(d, sigma, 800_000)
    assert rc.sample_risk(x, measure, d=d, eps=eps)[0] == pytest.approx(
        rc.__dict__[measure](sigma, d=d, eps=eps), abs=0.01)


def test_small_exact_cases():
    x = np.array([3.0, 1.0, 2.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0])
    # eps N = 2.5: VaR threshold is x_(3); CVaR averages x_(1), x_(2) and half of x_(3)
    assert rc.sample_threshold(x, "var", eps=0.25)[0] == 3.0
    assert rc.sample_threshold(x, "cvar", eps=0.25)[0] == pytest.approx((1 + 2 + 0.5 * 3) / 2.5)
    # EVaR threshold by brute force on a tilt grid (no optimiser)
    s = np.geomspace(1e-4, 1e3, 200_001)
    log_m = np.log(np.mean(np.exp(-np.outer(s, x - x.min())), axis=1)) - s * x.min()
    brute = np.max((math.log(0.25) - log_m) / s)
    assert rc.sample_threshold(x, "evar", eps=0.25)[0] == pytest.approx(brute, abs=1e-6)
    # eps below 1/N: the EVaR threshold is the sample minimum
    assert rc.sample_threshold(x, "evar", eps=0.01)[0] == pytest.approx(1.0, abs=1e-9)


def test_non_gaussian_uniform_distribution():
    """Uniform[a, b]: EVaR threshold from the exact MGF, maximised over s by brute force."""
    a, b, eps = 0.5, 1.5, 0.1
    s = np.geomspace(1e-3, 1e3, 400_001)
    log_m = -s * a + np.log(-np.expm1(-s * (b - a))) - np.log(s * (b - a))
    exact = np.max((math.log(eps) - log_m) / s)
    x = np.random.default_rng(5).uniform(a, b, 1_000_000)
    assert rc.sample_threshold(x, "evar", eps=eps)[0] == pytest.approx(exact, abs=2e-3)
    assert rc.sample_threshold(x, "var", eps=eps)[0] == pytest.approx(a + eps * (b - a), abs=2e-3)
    assert rc.sample_threshold(x, "cvar", eps=eps)[0] == pytest.approx(a + eps * (b - a) / 2, abs=2e-3)


def test_no_overflow_for_large_values_and_tilts():
    rng = np.random.default_rng(2)
    x = rng.normal(0, 1, 200_000)
    base = rc.sample_threshold(x, "evar", eps=1e-4)[0]
    for shift, scale in ((1e6, 1.0), (0.0, 1e8), (5e3, 1e-6)):
        got = rc.sample_threshold(shift + scale * x, "evar", eps=1e-4)[0]
        assert math.isfinite(got)
        assert (got - shift) / scale == pytest.approx(base, rel=1e-6)


def test_columns_and_errors():
    x = np.random.default_rng(1).normal(1.0, [0.1, 0.2, 0.3], (50_000, 3))
    got = rc.sample_threshold(x, "var", eps=0.1)
    assert got.shape == (3,) and got[0] > got[1] > got[2]
    assert rc.sample_threshold(np.full(10, 2.0), "evar", eps=0.1)[0] == 2.0
    with pytest.raises(rc.InvalidParameterError, match="finite"):
        rc.sample_risk([1.0, np.nan, 2.0], "evar")
    with pytest.raises(rc.InvalidParameterError, match="N >= 2"):
        rc.sample_risk([1.0], "evar")
    with pytest.raises(rc.InvalidParameterError, match="measure"):
        rc.sample_risk([1.0, 2.0], "evr")
    with pytest.raises(rc.InvalidParameterError, match="eps"):
        rc.sample_risk([1.0, 2.0], "var", eps=1.5)


def test_sample_ordering_var_cvar_evar():
    x = stats.t(df=4).rvs(size=100_000, random_state=3) * 0.1 + 1.0  # heavy-ish tails
    v, cv, ev = (rc.sample_risk(x, m)[0] for m in rc.MEASURES)
    assert v <= cv <= ev
