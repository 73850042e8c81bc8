"""Spacing certificates: d_min makes the worst risk equal the target; eps_min is the level where it does."""

import math

import numpy as np
import pytest

import risk_core as rc

FN = {"var": rc.var, "cvar": rc.cvar, "evar": rc.evar}


@pytest.mark.parametrize("measure", rc.MEASURES)
@pytest.mark.parametrize("target", [0.0, 0.3, 2.0])
def test_minimal_spacing_is_tight(measure, target):
    sigma = rc.steady_state("pcycle:11:6").sigma
    cert = rc.minimal_spacing(sigma, target=target, eps=0.1, c=1.21, measure=measure)
    d = cert.d_min
    assert math.isfinite(d) and d > 0
    worst = FN[measure](sigma, d=d, c=1.21, eps=0.1).max()
    assert worst == pytest.approx(target, abs=1e-9)
    assert FN[measure](sigma, d=d * (1 - 1e-6), c=1.21, eps=0.1).max() > target
    assert FN[measure](sigma, d=d * (1 + 1e-6), c=1.21, eps=0.1).max() <= target + 1e-12


@pytest.mark.parametrize("measure", rc.MEASURES)
def test_minimal_eps_is_tight(measure):
    sigma = np.array([0.15, 0.2])
    d, target = 1.01, 0.4
    e = rc.minimal_eps(sigma, d=d, target=target, measure=measure)
    assert 0 < e < 1
    assert FN[measure](sigma, d=d, eps=e).max() == pytest.approx(target, abs=1e-8)
    assert FN[measure](sigma, d=d, eps=e * 0.99).max() > target
    assert FN[measure](sigma, d=d, eps=min(0.999, e * 1.01)).max() <= target


def test_evar_certificate_bounds_collision_probability():
    """At d_min the Chernoff bound on P(d_j <= alpha(target)) equals eps (the meaning of the certificate)."""
    sigma = rc.steady_state("pcycle:11:8").sigma
    target, eps, c = 0.5, 0.05, 1.21
    d = rc.minimal_spacing(sigma, target=target, eps=eps, c=c).d_min
    alpha = d / (target + c)
    assert rc.chernoff_bound(alpha, sigma.max(), d=d) == pytest.approx(eps, rel=1e-9)


def test_degenerate_cases():
    assert math.isinf(rc.minimal_spacing([0.1, math.inf], target=1.0).d_min)
    assert math.isinf(rc.minimal_spacing([0.1], target=0.0, c=1.0).d_min)  # delta + c = 1 needs t >= d
    assert rc.minimal_spacing([0.0], target=0.0).d_min == 0.0
    assert rc.minimal_spacing([0.1], target=0.0, eps=0.7, measure="var").d_min == 0.0  # quantile above the mean
    assert rc.minimal_eps([0.1, math.inf], d=1.0, target=1.0) == 1.0
    assert rc.minimal_eps([0.0], d=1.0, target=0.0) == 0.0
    for kwargs, match in (({"target": -1.0}, "target"), ({"target": 1.0, "measure": "x"}, "measure"),
                          ({"target": 1.0, "c": 0.9}, "c must")):
        with pytest.raises(rc.InvalidParameterError, match=match):
            rc.minimal_spacing([0.1], **kwargs)
    with pytest.raises(rc.InvalidParameterError, match="sigma"):
        rc.minimal_spacing([np.nan], target=1.0)
