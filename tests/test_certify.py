"""Every certificate field against an independent computation; Lagrangian bounds; status and retries."""

from __future__ import annotations

import dataclasses
import json
import math

import networkx as nx
import numpy as np
import pytest
import scipy.linalg
from helpers import strict_json
from reference_quadrature import reference_f

import risk_core as rc
from netdesign import (
    SolverFailedError,
    certify_design,
    make_spec,
    maximize_lambda2,
    minimize_budget,
    minimize_budget_for_risk,
)
from netdesign.design.certify import budget_lower_bound, lambda2_upper_bound
from netdesign.design.lambda2.sdp import MaxLambda2Program, projected_max_lambda2_problem
from netdesign.design.solvers import Duals

PARAMS = rc.PlatoonParameters()


def eig(graph: rc.PlatoonGraph) -> tuple[np.ndarray, np.ndarray]:
    g = nx.Graph()
    g.add_nodes_from(range(graph.n))
    g.add_weighted_edges_from(graph.edge_list())
    return scipy.linalg.eigh(nx.laplacian_matrix(g, weight="weight").toarray().astype(float))


@pytest.fixture(scope="module")
def design():
    return maximize_lambda2("band:8:3", budget=40.0)


def test_spectrum_budget_and_edges(design):
    c = design.certificate
    lam, _ = eig(design.graph)
    np.testing.assert_allclose([c.lambda2, c.lambda_max], [lam[1], lam[-1]], rtol=1e-12, atol=0)
    np.testing.assert_allclose(c.budget_used, sum(w for *_, w in design.graph.edge_list()), rtol=1e-14, atol=0)
    assert c.budget == 40.0 and c.budget_used <= 40.0 * (1 + 1e-9)
    assert c.edges_used == design.graph.weights.size == int(np.count_nonzero(design.weights))
    assert c.bound_violation == 0.0 and c.kind == "max_lambda2" and c.status == "optimal"


def test_stability_and_monotone_fields(design):
    c = design.certificate
    lam, _ = eig(design.graph)
    report = rc.check_spectrum(lam, beta=PARAMS.beta, tau=PARAMS.tau)
    assert c.stable == report.stable is True
    np.testing.assert_allclose(c.stability_ceiling, rc.stability_ceiling(PARAMS.beta, PARAMS.tau), rtol=1e-15, atol=0)
    np.testing.assert_allclose(c.monotone_ceiling, rc.monotone_ceiling(PARAMS.beta, PARAMS.tau), rtol=1e-15, atol=0)
    assert c.monotone_regime == bool(lam[-1] <= c.monotone_ceiling)
    np.testing.assert_allclose(c.ceiling, 0.999 * c.stability_ceiling, rtol=1e-15, atol=0)
    assert c.ceiling_mode == "stability"


def test_dual_bound_and_gap_against_projected_formulation(design):
    c = design.certificate
    g = rc.graph_from_spec("band:8:3")
    problem, _w, t = projected_max_lambda2_problem(8, g.edges, budget=40.0, ceiling=c.ceiling)
    problem.solve(solver="CLARABEL")
    optimum = float(t.value)
    assert c.lambda2 <= optimum * (1 + 1e-7)  # feasible
    assert c.lambda2_upper_bound >= optimum * (1 - 1e-7)  # a valid upper bound
    np.testing.assert_allclose(c.gap, (c.lambda2_upper_bound - c.lambda2) / c.lambda2, rtol=1e-12, atol=1e-15)
    assert 0 <= c.gap <= c.rtol
    np.testing.assert_allclose(c.solver_value, optimum, rtol=1e-6, atol=0)


def test_pairs_against_naive_variance_formula(design):
    """sigma_j^2 = c1 sum_k (e_j^T q_k)^2 f(lambda_k tau, beta tau), f by reference quadrature."""
    c = design.certificate
    lam, q = eig(design.graph)
    c1 = PARAMS.g**2 * PARAMS.tau**3 / (2 * math.pi)
    f = np.array([reference_f(x * PARAMS.tau, PARAMS.beta * PARAMS.tau) for x in lam[1:]])
    k = math.sqrt(-2 * math.log(PARAMS.eps))
    for j in (1, 4, 7):
        proj = q[j, 1:] - q[j - 1, 1:]
        sigma = math.sqrt(c1 * np.sum(proj**2 * f))
        pair = c.risk.pairs[j - 1]
        assert pair.pair == j
        np.testing.assert_allclose(pair.sigma, sigma, rtol=1e-8, atol=0)
        t = PARAMS.d - k * sigma  # EVaR threshold
        expected = 0.0 if t >= PARAMS.d / PARAMS.c else (PARAMS.d / t - PARAMS.c if t > 0 else math.inf)
        assert 0 < expected < math.inf  # the middle branch of Theorem 1
        np.testing.assert_allclose(pair.evar, expected, rtol=1e-8, atol=1e-12)
    d = c.to_dict()
    b = rc.spectral_bounds(lam, tau=PARAMS.tau, beta=PARAMS.beta, g=PARAMS.g, d=PARAMS.d, c=PARAMS.c, eps=PARAMS.eps)
    for key, value in (("evar_upper", b.upper), ("evar_lower", b.lower), ("spectrum_upper", b.spectrum_upper),
                       ("spectrum_lower", b.spectrum_lower)):
        assert math.isfinite(value)
        np.testing.assert_allclose(d["bounds"][key], value, rtol=1e-9, atol=1e-12)
    assert d["bounds"]["theorem_valid"] == b.theorem_valid


def test_to_dict_is_strict_json(design):
    d = strict_json(json.dumps(design.certificate.to_dict(), allow_nan=False))
    for key in ("status", "lambda2", "lambda_max", "lambda2_upper_bound", "budget_used", "ceiling", "pairs", "bounds",
                "checks", "gap"):
        assert key in d
    assert [c["name"] for c in d["checks"]] == ["connected", "budget", "bounds", "ceiling", "stable",
                                                "solver_agreement", "dual_gap"]


def test_lagrangian_bound_exact_at_analytic_dual():
    n, budget = 7, 21.0
    spec = make_spec(f"complete:{n}")
    z = (np.eye(n) - np.full((n, n), 1 / n)) / (n - 1)
    mu = 1.5 * MaxLambda2Program.scale(spec, budget)
    ub = lambda2_upper_bound(spec, Duals(z, np.zeros((n, n)), 0.0, mu), budget)
    np.testing.assert_allclose(ub, 2 * budget / (n - 1), rtol=1e-12, atol=0)


def test_lagrangian_bounds_valid_for_random_dual_points():
    """Weak duality: any dual point gives ub >= the optimum and lb <= the minimum budget."""
    rng = np.random.default_rng(7)
    n, budget, target = 6, 15.0, 4.0
    spec = make_spec(f"complete:{n}", min_weight=0.01, max_weight=3.0)
    opt = 2 * budget / (n - 1)  # uniform 1.0 lies within the bounds
    min_budget = target * (n - 1) / 2
    for _ in range(200):
        a = rng.normal(size=(n, n)) * rng.uniform(0, 1)
        b = rng.normal(size=(n, n)) * rng.uniform(0, 0.05)
        duals = Duals(a @ a.T, b @ b.T, float(rng.uniform(0, 1)), 1.5 * opt)
        assert lambda2_upper_bound(spec, duals, budget) >= opt * (1 - 1e-12)
        duals = Duals(a @ a.T, b @ b.T, 0.0, 2 * target)
        assert budget_lower_bound(spec, duals, target) <= min_budget * (1 + 1e-12)


def test_status_inaccurate_and_infeasible(design):
    spec = make_spec("complete:6")
    best = maximize_lambda2("complete:6", budget=15.0)
    c = certify_design(spec, best.weights, budget=15.0, output=None)  # no solver claim: at best inaccurate
    assert c.status == "inaccurate" and c.lambda2_upper_bound is None and math.isinf(c.gap)
    assert strict_json(json.dumps(c.to_dict()))["gap"] == "inf"
    # suboptimal weights, real solver output: the independent check disagrees with the solver
    prog = MaxLambda2Program(spec)
    output = prog.solve(15.0, solver="clarabel")
    c = certify_design(spec, 0.9 * output.weights, budget=15.0, output=output)
    assert c.status == "inaccurate"
    assert {x.name for x in c.failed()} == {"solver_agreement", "dual_gap"}
    np.testing.assert_allclose(c.gap, 1 / 0.9 - 1, rtol=1e-6, atol=0)
    # over budget
    c = certify_design(spec, 1.1 * output.weights, budget=15.0, output=output)
    assert c.status == "infeasible" and "budget" in {x.name for x in c.failed()}
    # above the ceiling (and unstable)
    c = certify_design(spec, np.full(15, 40.0), budget=1000.0, output=output)
    assert c.status == "infeasible" and {"ceiling", "stable"} <= {x.name for x in c.failed()}
    assert not c.stable


def test_min_budget_certificate():
    r = minimize_budget("band:8:2", target_lambda2=1.0)
    c = r.certificate
    assert c.kind == "min_budget" and c.status == "optimal"
    lam, _ = eig(r.graph)
    assert lam[1] >= 1.0 * (1 - 1e-9)
    assert c.budget_lower_bound <= c.budget_used
    np.testing.assert_allclose(c.gap, (c.budget_used - c.budget_lower_bound) / c.budget_used, rtol=1e-12, atol=1e-15)
    assert c.lambda2_upper_bound is None and c.budget is None
    assert "target_lambda2" in {x.name for x in c.checks}


def test_risk_certificate_detects_short_design():
    r = minimize_budget_for_risk("complete:6", target_risk=0.2)
    assert "risk_target" in {x.name for x in r.certificate.checks}
    short = certify_design(r.spec, 0.95 * r.weights, target_lambda2=r.target_lambda2, target_risk=0.2)
    assert short.status == "infeasible"
    assert {"target_lambda2", "risk_target"} <= {x.name for x in short.failed()}
    assert short.risk.bounds.upper > 0.2


def test_certify_argument_errors():
    spec = make_spec("complete:4")
    with pytest.raises(rc.InvalidParameterError, match="exactly one of budget"):
        certify_design(spec, np.ones(6))
    with pytest.raises(rc.InvalidParameterError, match=r"weights must have shape \(6,\), got \(5,\)"):
        certify_design(spec, np.ones(5), budget=6.0)


def test_retry_with_other_solver(monkeypatch):
    original = MaxLambda2Program.solve

    def sabotaged(self, budget, *, solver, tight=False):
        out = original(self, budget, solver=solver, tight=tight)
        return dataclasses.replace(out, weights=out.weights * 0.8) if solver == "clarabel" else out

    monkeypatch.setattr(MaxLambda2Program, "solve", sabotaged)
    r = maximize_lambda2("complete:6", budget=15.0, solver="clarabel")
    assert r.status == "optimal" and r.solver == "scs"
    assert [(a.solver, a.certificate_status) for a in r.attempts] == [("clarabel", "inaccurate"), ("scs", "optimal")]
    np.testing.assert_allclose(r.lambda2, 6.0, rtol=1e-4, atol=0)


def test_all_solvers_fail(monkeypatch):
    def broken(self, budget, *, solver, tight=False):
        from netdesign.design.solvers import SolverOutput
        return SolverOutput(solver, "error", None, None, None, 0.0, "SolverError: boom")

    monkeypatch.setattr(MaxLambda2Program, "solve", broken)
    with pytest.raises(SolverFailedError, match=r"clarabel: error/none, scs \(tight\): error/none.*try the other"):
        maximize_lambda2("complete:6", budget=15.0)


def test_inaccurate_result_is_returned_when_no_attempt_is_optimal(monkeypatch):
    original = MaxLambda2Program.solve

    def always_short(self, budget, *, solver, tight=False):
        out = original(self, budget, solver=solver, tight=tight)
        return dataclasses.replace(out, weights=out.weights * (0.99 if solver == "clarabel" else 0.9))

    monkeypatch.setattr(MaxLambda2Program, "solve", always_short)
    r = maximize_lambda2("complete:6", budget=15.0)
    assert r.status == "inaccurate" and r.solver == "clarabel"  # the smaller gap wins
    np.testing.assert_allclose(r.lambda2, 0.99 * 6.0, rtol=1e-6, atol=0)


def test_scs_stopped_at_a_limit_skips_the_tight_retry(monkeypatch):
    original = MaxLambda2Program.solve

    def limited(self, budget, *, solver, tight=False):
        out = original(self, budget, solver=solver, tight=tight)
        if solver == "scs":
            return dataclasses.replace(out, status="optimal_inaccurate", weights=out.weights * 0.9)
        return out

    monkeypatch.setattr(MaxLambda2Program, "solve", limited)
    r = maximize_lambda2("complete:6", budget=15.0, solver="scs")
    assert [(a.solver, a.tight) for a in r.attempts] == [("scs", False), ("clarabel", False)]
    assert r.status == "optimal" and r.solver == "clarabel"


@pytest.mark.parametrize("budget", [1e-10, 1e-30])
def test_tiny_budgets_are_certified_and_scale_exactly(budget):
    """max lambda_2 is homogeneous of degree 1 in (budget, weights) while the ceiling does not bind, so a
    budget of 1e-30 must give the budget-1 optimum scaled by 1e-30 (it said 'disconnected' and failed)."""
    from netdesign.design.lambda2.designer import maximize_lambda2

    one = maximize_lambda2("band:10:2", budget=1.0)
    tiny = maximize_lambda2("band:10:2", budget=budget)
    assert tiny.certificate.status == "optimal"
    assert tiny.lambda2 / budget == pytest.approx(one.lambda2, rel=1e-6)
    assert tiny.risk.stable


def test_tiny_weights_are_connected_but_missing_edges_are_not():
    p = rc.PlatoonParameters()
    lam = np.linalg.eigvalsh(rc.graph_from_spec("band:8:2").laplacian()) * 1e-25
    assert rc.check_spectrum(lam, beta=p.beta, tau=p.tau).stable
    split = np.concatenate([[0.0, 1e-40], lam[2:]])  # a second zero mode, at this tiny scale
    rep = rc.check_spectrum(split, beta=p.beta, tau=p.tau)
    assert not rep.stable and "disconnected" in rep.message
    assert rc.delay_margin(lam).tau_max > 0


def test_min_budget_certificate_at_tiny_targets_scales_like_the_target():
    """Without bounds or fixed edges and below the ceiling, the minimum budget is linear in the target:
    ``B*(T) = T B*(1)``. At T = 1e-9 and 1e-12 the certificate used to call optimal designs inaccurate
    (relative gap 1.4e-3, then a negative lower bound): the box ``w_e <= ceiling / 2`` priced a dual residue
    at the scale of the ceiling instead of that of the design."""
    from netdesign import minimize_budget

    unit = minimize_budget("band:6:2", target_lambda2=1.0)
    assert unit.status == "optimal"
    for target in (1e-9, 1e-12):
        r = minimize_budget("band:6:2", target_lambda2=target)
        lower = r.certificate.budget_lower_bound
        assert r.status == "optimal" and r.certificate.gap <= 1e-4
        np.testing.assert_allclose(r.budget, target * unit.budget, rtol=1e-5)
        assert lower <= target * unit.budget * (1 + 1e-7) and lower >= target * unit.budget * (1 - 1e-4)
