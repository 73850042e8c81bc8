"""Risk targets: inverting Theorem 2's EVaR bound and the minimum budget for a target."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference_quadrature import reference_f

import risk_core as rc
from netdesign import InfeasibleDesignError, minimize_budget_for_risk, required_lambda2, worst_case_evar_bound

PARAMS = rc.PlatoonParameters()


def theorem1(sigma: float, p: rc.PlatoonParameters) -> float:
    """Theorem 1 straight from the paper: kappa = d_eps / (sqrt 2 sigma), three branches."""
    kappa = p.d / math.sqrt(-math.log(p.eps)) / (math.sqrt(2) * sigma)
    if kappa >= p.c / (p.c - 1):
        return 0.0
    if kappa > 1:
        return 1 / (1 - 1 / kappa) - p.c
    return math.inf


def reference_required(delta: float, p: rc.PlatoonParameters) -> float:
    """lambda_delta by bisection on the reference quadrature of f (no code shared with netdesign)."""
    c1 = p.g**2 * p.tau**3 / (2 * math.pi)

    def bound(lam: float) -> float:
        return theorem1(math.sqrt(2 * c1 * reference_f(lam * p.tau, p.beta * p.tau)), p)

    lo, hi = 0.5, rc.monotone_ceiling(p.beta, p.tau)
    assert bound(lo) > delta >= bound(hi)
    for _ in range(45):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if bound(mid) > delta else (lo, mid)
    return hi


@pytest.mark.parametrize("delta", [0.1, 1.0])
def test_required_lambda2_against_reference_quadrature(delta):
    lam = required_lambda2(delta, PARAMS)
    np.testing.assert_allclose(lam, reference_required(delta, PARAMS), rtol=1e-8, atol=0)


def test_required_lambda2_zero_risk_threshold():
    # delta = 0: sigma <= d (c - 1) / (c sqrt(-2 ln eps)), i.e. kappa = c / (c - 1) exactly
    lam = required_lambda2(0.0, PARAMS)
    c1 = rc.variance_constant(tau=PARAMS.tau, g=PARAMS.g)
    sigma = math.sqrt(2 * c1 * reference_f(lam * PARAMS.tau, PARAMS.beta * PARAMS.tau))
    kappa = PARAMS.d / math.sqrt(-math.log(PARAMS.eps)) / (math.sqrt(2) * sigma)
    np.testing.assert_allclose(kappa, PARAMS.c / (PARAMS.c - 1), rtol=1e-9, atol=0)


def test_worst_case_bound_matches_spectral_bounds():
    for lam2 in (4.0, 11.0, 40.0):
        n = 9
        g = rc.graph_from_spec(f"complete:{n}", weight=lam2 / n)
        b = rc.spectral_bounds(np.linalg.eigvalsh(g.laplacian()), tau=PARAMS.tau, beta=PARAMS.beta)
        np.testing.assert_allclose(worst_case_evar_bound(lam2, PARAMS), b.upper, rtol=1e-10, atol=1e-12)
        c1 = rc.variance_constant(tau=PARAMS.tau, g=PARAMS.g)
        expected = theorem1(math.sqrt(2 * c1 * reference_f(lam2 * PARAMS.tau, PARAMS.beta * PARAMS.tau)), PARAMS)
        np.testing.assert_allclose(worst_case_evar_bound(lam2, PARAMS), expected, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("solver", ["clarabel", "scs"])
def test_min_budget_for_risk_complete_closed_form(solver):
    n, delta = 9, 0.1
    r = minimize_budget_for_risk(f"complete:{n}", target_risk=delta, solver=solver)
    lam = required_lambda2(delta, PARAMS)
    assert r.status == "optimal" and r.kind == "min_budget_risk"
    np.testing.assert_allclose(r.target_lambda2, lam, rtol=1e-15, atol=0)
    np.testing.assert_allclose(r.budget, lam * (n - 1) / 2, rtol=1e-5, atol=0)  # uniform weights
    assert r.risk.bounds.theorem_valid
    assert r.risk.bounds.upper <= delta * (1 + 1e-9)
    assert r.risk.worst("evar") <= r.risk.bounds.upper + 1e-12
    assert r.certificate.ceiling_mode == "monotone"
    assert r.certificate.lambda_max <= rc.monotone_ceiling(PARAMS.beta, PARAMS.tau)


def test_min_budget_for_risk_pcycle_certified():
    r = minimize_budget_for_risk("pcycle:10:4", target_risk=0.5)
    assert r.status == "optimal"
    b = r.risk.bounds
    assert b.theorem_valid and b.upper <= 0.5 * (1 + 1e-9)
    # every pair's exact EVaR is below the target, as Theorem 2 promises
    assert max(p.evar for p in r.risk.pairs) <= 0.5
    # lower budgets fail: 0.99 of the weights gives lambda_2 below the requirement
    lam = np.linalg.eigvalsh(rc.PlatoonGraph(r.graph.n, r.graph.edges, 0.99 * r.graph.weights).laplacian())
    assert lam[1] < r.target_lambda2


def test_numeric_ceiling_below_monotone_is_kept():
    r = minimize_budget_for_risk("complete:7", target_risk=0.1, ceiling=100.0)
    assert r.certificate.ceiling == 100.0 and r.certificate.ceiling_mode == "value"
    r = minimize_budget_for_risk("complete:7", target_risk=0.1, ceiling="stability")
    assert r.certificate.ceiling_mode == "monotone"


def test_unreachable_risk_target():
    p = rc.PlatoonParameters(d=0.03)
    with pytest.raises(InfeasibleDesignError, match=r"target_risk = 1 cannot be certified.*lambda\* = 151\.4"):
        required_lambda2(1.0, p)
    with pytest.raises(InfeasibleDesignError, match="cannot be certified"):
        minimize_budget_for_risk("complete:6", target_risk=1.0, params=p)


def test_risk_target_with_path_candidates_infeasible_under_monotone_ceiling():
    # lambda_delta ~ 15.6 needs lambda_n far above lambda* on a 10-vehicle path.
    with pytest.raises(InfeasibleDesignError, match=r"target_risk = 0\.1 needs lambda_2 >= 15\.5797.*monotone ceiling"):
        minimize_budget_for_risk("path:10", target_risk=0.1)


@pytest.mark.parametrize("bad", [-0.1, float("inf"), "x"])
def test_invalid_risk_target(bad):
    with pytest.raises(rc.InvalidParameterError, match="target_risk must be"):
        required_lambda2(bad)
