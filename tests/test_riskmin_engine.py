"""The scalable risk-minimal engine (issue 14): against the former method, finite differences, interior optima."""

from __future__ import annotations

import json

import numpy as np
import pytest

import risk_core as rc
from netdesign import make_spec, maximize_lambda2, minimize_risk, uniform_design
from netdesign.cli import main
from netdesign.design.riskmin import lower_bound as rb
from netdesign.design.riskmin import minimize as mz
from netdesign.design.riskmin.kkt import kkt_residual, kkt_residual_weighted
from netdesign.design.riskmin.result import KKT_TOL
from netdesign.design.riskmin.smooth import SmoothModel, _Lagrangian, descend
from netdesign.design.riskmin.starts import MAX_RANDOM_STARTS, estimate_risk_seconds
from netdesign.design.riskmin.uniform import uniform_weights


def _main(*argv: str) -> int:
    try:
        return main(list(argv))
    except SystemExit as exc:
        return int(exc.code)


@pytest.mark.parametrize("cand, budget", [("band:8:2", 12.0),
                                          pytest.param("pcycle:9:2", 14.0, marks=pytest.mark.slow)])
def test_smooth_descent_against_the_former_method(cand, budget):
    # the smooth descent alone (no exact refinement) reaches the former SLP/SQP optimum to solver accuracy
    spec = make_spec(cand)
    model = SmoothModel(spec, "worst", budget)
    pt = descend(model, uniform_weights(spec, budget), np.inf)
    old = minimize_risk(spec, budget=budget, random_starts=0, lower_bound=False, method="slp")
    np.testing.assert_allclose(np.sqrt(pt.value), old.sigma_max, rtol=2e-4, atol=0)
    new = minimize_risk(spec, budget=budget, random_starts=0, lower_bound=False)
    assert new.sigma_max <= old.sigma_max * (1 + 1e-6) and new.kkt_residual <= KKT_TOL
    lam2 = rc.assess_risk(maximize_lambda2(cand, budget=budget).graph).sigma.max()
    assert new.sigma_max <= min(lam2, uniform_design(spec, budget).sigma_max)
    # the multipliers are on the simplex and the weighted KKT residual accepts the smooth optimum
    assert pt.pair_weights.min() >= 0 and abs(pt.pair_weights.sum() - 1) < 1e-12
    assert kkt_residual_weighted(spec, "worst", pt.w, pt.ps, pt.pair_weights, budget) <= 10 * KKT_TOL


def _fd_check(fun, x, rng, h=1e-6):
    f0, g = fun(x)
    for _ in range(3):
        d = rng.standard_normal(x.size)
        fd = (fun(x + h * d)[0] - fun(x - h * d)[0]) / (2 * h)
        np.testing.assert_allclose(g @ d, fd, rtol=2e-5, atol=1e-9 * (1 + abs(f0)))


@pytest.mark.parametrize("scaled", [True, False])
@pytest.mark.parametrize("t", [10.0, 1e3])
def test_engine_gradient_against_finite_differences(scaled, t):
    # the gradient L-BFGS-B sees (soft-max weighted O(n^3) gradient, budget map or AL, chain rules)
    spec = make_spec("band:12:3")
    budget = 30.0
    model = SmoothModel(spec, "worst", budget)
    rng = np.random.default_rng(4)
    w = spec.lower + rng.uniform(0.5, 1.5, spec.m) * budget / spec.m
    w *= budget / w.sum()
    fun = _Lagrangian(model, model.value(model.spectrum(w)), t, 0.3, 10.0, scaled)
    x = np.log(w) if scaled else w / model.unit * 1.01  # free mode: slightly over budget (AL active)
    _fd_check(fun, x, rng)


def test_engine_gradient_above_the_ceiling_is_the_continuation():
    # above the ceiling the value is phi at the weights scaled onto the ceiling plus a quadratic penalty
    spec = make_spec("band:10:2", ceiling=6.0)
    model = SmoothModel(spec, "worst", 100.0)
    rng = np.random.default_rng(1)
    w = rng.uniform(1.0, 2.0, spec.m)
    top = float(np.linalg.eigvalsh(spec.laplacian(w))[-1])
    assert top > 6.0
    fun = _Lagrangian(model, 1e-3, 100.0, 0.0, 10.0, False)
    x = w / model.unit
    _, wt, ps = fun.spectra(x)
    np.testing.assert_allclose(wt, w * 6.0 * (1 - 1e-12) / top, rtol=1e-14, atol=0)
    assert float(ps.eigenvalues[-1]) <= 6.0
    _fd_check(fun, x, rng, h=1e-7)


@pytest.mark.slow
def test_complete_graph_interior_optimum_is_certified(capsys):
    # issue 14: budget 2000 does not bind; every eigenvalue sits at the argmin of F (F' = 0), where the former
    # residual divided rounding noise by a vanishing gradient (0.16). sigma equals the closed form there.
    code = _main("design", "--candidates", "complete:10", "--budget", "2000", "--random-starts", "0", "--json")
    out, err = capsys.readouterr()
    d = json.loads(out)
    assert code == 0, err
    assert d["status"] == "certified" and d["kkt_residual"] <= KKT_TOL and d["budget_used"] < 2000
    p = rc.PlatoonParameters()
    lam_star = rc.monotone_ceiling(p.beta, p.tau)
    closed = np.sqrt(rc.variance_constant(tau=p.tau, g=p.g) * 2 * rc.delay_integral(lam_star * p.tau, p.beta * p.tau))
    np.testing.assert_allclose(d["sigma_max"], closed, rtol=1e-6, atol=0)


@pytest.mark.slow
def test_stability_ceiling_binds_problem_is_certified(capsys):
    code = _main("design", "stability_ceiling_binds", "--json")
    out, err = capsys.readouterr()
    d = json.loads(out)
    assert code == 0, err
    assert d["status"] == "certified" and d["kkt_residual"] <= KKT_TOL and d["gap"] <= 0.01
    assert d["lambda_max"] <= d["ceiling"]


def test_kkt_scale_does_not_vanish():
    # at uniform weights on complete:10 with lambda = lambda* every gradient is ~0: the residual must be ~0 too
    p = rc.PlatoonParameters()
    lam_star = rc.monotone_ceiling(p.beta, p.tau)
    spec = make_spec("complete:10")
    w = np.full(spec.m, lam_star / 10)
    vg = rc.variance_gradient(10, spec.edges, w, tau=p.tau, beta=p.beta, g=p.g)
    res, mu = kkt_residual(spec, "worst", w, vg, 2000.0)
    assert res <= 1e-4 and abs(mu.sum() - 1) < 1e-9


@pytest.mark.slow
def test_pair_weights_reach_the_bound_when_it_takes_them(monkeypatch):
    seen = {}
    real = rb.risk_lower_bound

    def fake(spec, budget, *, objective="worst", reference_weights=None, solver=None, time_limit=None,
             pair_weights=None):
        seen["p"], seen["limit"] = pair_weights, time_limit
        return real(spec, budget, objective=objective, reference_weights=reference_weights, solver=solver,
                    time_limit=time_limit)

    monkeypatch.setattr(mz, "risk_lower_bound", fake)
    r = minimize_risk("band:6:2", budget=8.0, random_starts=0)
    p = seen["p"]
    assert p.shape == (5,) and p.min() >= 0 and abs(p.sum() - 1) < 1e-12 and seen["limit"] >= 60
    np.testing.assert_allclose(p, r.pair_weights / r.pair_weights.sum(), rtol=1e-12, atol=0)


def test_one_notion_of_uniform_weights():
    spec = make_spec("band:6:2", max_weight=1.0)
    w = uniform_weights(spec, 8.0)  # water-filled: 9 edges, 8/9 each is below the bound of 1
    np.testing.assert_allclose(w, 8.0 / 9, rtol=1e-9, atol=0)
    spec = make_spec("complete:5", ceiling=3.0)
    w = uniform_weights(spec, 100.0)  # scaled into the ceiling: every eigenvalue 5 w = 3
    np.testing.assert_allclose(w, 0.6, rtol=1e-9, atol=0)
    assert rb.uniform_weights is uniform_weights  # the bound's start is the same function
    np.testing.assert_allclose(uniform_design(spec, 100.0).weights, w, rtol=0, atol=0)


def test_random_starts_are_validated_and_counted(capsys):
    spec = make_spec("band:100:5")
    assert estimate_risk_seconds(spec, 30, lower_bound=False) > 2 * estimate_risk_seconds(spec, 3, lower_bound=False)
    with pytest.raises(rc.InvalidParameterError, match=f"random_starts must be an integer in \\[0, {MAX_RANDOM_STARTS}\\]"):
        minimize_risk("band:6:2", budget=8.0, random_starts=10**6)
    with pytest.raises(rc.InvalidParameterError, match="method must be one of auto, slp"):
        minimize_risk("band:6:2", budget=8.0, method="newton")
    code = _main("design", "--candidates", "band:6:2", "--budget", "8", "--random-starts", "1000000")
    err = capsys.readouterr().err
    assert code == 2 and "--random-starts must be at most 1000" in err and err.count("\n") == 1
