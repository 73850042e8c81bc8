"""Canned design problems: their known optima (checked independently) and the loader's errors."""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest
from netdesign.problems import available_problems, load_problem
from reference_quadrature import reference_f
from scipy.optimize import linprog

import risk_core as rc
from netdesign import design_from_problem, maximize_lambda2
from netdesign.design.spec import STABILITY_MARGIN

DESIGN_PROBLEMS = ["band20_range_limited", "leader_fixed_links", "paper_case_study", "path_fiedler", "pcycle_ring",
                   "risk_target_complete", "stability_ceiling_binds"]


def test_all_canned_problems_load_and_are_listed():
    assert set(DESIGN_PROBLEMS) <= set(available_problems())
    for name in DESIGN_PROBLEMS:
        p = load_problem(name)
        assert p.design and p.expected.get("source"), name


def test_paper_case_study_expected():
    p = load_problem("paper_case_study")
    n = int(p.design["candidates"].split(":")[1])
    assert p.expected["lambda2"] == 2 * p.design["budget"] / (n - 1)  # the cited closed form
    r = design_from_problem(p, objective="lambda2")
    assert r.status == "optimal"
    np.testing.assert_allclose(r.lambda2, p.expected["lambda2"], rtol=1e-6, atol=0)
    np.testing.assert_allclose(r.weights, 1.0, rtol=1e-4, atol=0)  # the unit complete graph


def test_path_fiedler_expected():
    p = load_problem("path_fiedler")
    n, b = 10, p.design["budget"]
    np.testing.assert_allclose(p.expected["lambda2"], 12 * b / (n * (n * n - 1)), rtol=1e-15, atol=0)
    r = design_from_problem(p, objective="lambda2")
    np.testing.assert_allclose(r.lambda2, p.expected["lambda2"], rtol=1e-6, atol=0)


def test_pcycle_ring_expected_by_symmetry_lp():
    p = load_problem("pcycle_ring")
    n, offsets, budget = 12, (1, 2), p.design["budget"]
    # variables a_1, a_2, t: maximise t s.t. t <= lambda_j(a) for j = 1..n-1 and n (a_1 + a_2) <= B
    a_ub = [[-2 * (1 - math.cos(2 * math.pi * j * k / n)) for k in offsets] + [1.0] for j in range(1, n)]
    a_ub.append([n, n, 0.0])
    lp = linprog([0, 0, -1], A_ub=a_ub, b_ub=[0.0] * (n - 1) + [budget],
                 bounds=[(0, None), (0, None), (None, None)], method="highs")
    np.testing.assert_allclose(p.expected["lambda2"], -lp.fun, rtol=1e-9, atol=0)
    for solver in ("clarabel", "scs"):
        r = design_from_problem(p, solver=solver, objective="lambda2")
        np.testing.assert_allclose(r.lambda2, -lp.fun, rtol=1e-4, atol=0)
    # the design is circulant: every edge of one offset has the same weight
    w = {(u, v): x for u, v, x in r.edge_list()}
    for k, a in zip(offsets, lp.x[:2]):
        np.testing.assert_allclose([w[(min(u, (u + k) % n), max(u, (u + k) % n))] for u in range(n)], a,
                                   rtol=1e-3, atol=1e-6)


def test_stability_ceiling_binds_expected():
    p = load_problem("stability_ceiling_binds")
    ceiling = (1 - STABILITY_MARGIN) * rc.stability_ceiling(p.params.beta, p.params.tau)
    np.testing.assert_allclose(p.expected["lambda2"], ceiling, rtol=1e-14, atol=0)
    np.testing.assert_allclose(p.expected["budget"], ceiling * 10 / 2, rtol=1e-14, atol=0)
    assert 2 * p.design["budget"] / 10 > ceiling  # the ceiling really binds
    r = design_from_problem(p, objective="lambda2")
    np.testing.assert_allclose(r.lambda2, p.expected["lambda2"], rtol=1e-6, atol=0)
    np.testing.assert_allclose(r.certificate.budget_used, p.expected["budget"], rtol=1e-5, atol=0)


def test_risk_target_expected_with_reference_quadrature():
    p = load_problem("risk_target_complete")
    par, delta = p.params, p.design["target_risk"]
    c1 = par.tau**3 / (2 * math.pi)
    lam = p.expected["lambda2"]
    # at lambda_delta the reference-quadrature EVaR bound equals delta (middle branch of Theorem 1)
    sigma = math.sqrt(2 * c1 * reference_f(lam * par.tau, par.beta * par.tau))
    t = par.d - math.sqrt(-2 * math.log(par.eps)) * sigma
    np.testing.assert_allclose(par.d / t - par.c, delta, rtol=1e-8, atol=0)
    np.testing.assert_allclose(p.expected["budget"], lam * 10 / 2, rtol=1e-14, atol=0)
    r = design_from_problem(p, objective="lambda2")
    assert r.status == "optimal"
    np.testing.assert_allclose(r.budget, p.expected["budget"], rtol=1e-5, atol=0)


@pytest.mark.parametrize("name", ["band20_range_limited", "leader_fixed_links"])
def test_numerical_problems_cross_checked(name):
    p = load_problem(name)
    a = design_from_problem(p, solver="clarabel", objective="lambda2")
    b = design_from_problem(p, solver="scs", objective="lambda2")
    assert a.status == b.status == "optimal"
    np.testing.assert_allclose(b.lambda2, a.lambda2, rtol=1e-4, atol=0)
    if name == "leader_fixed_links":
        w = {(u, v): x for u, v, x in a.edge_list()}
        assert w[(0, 1)] == w[(0, 2)] == 1.0
        assert min(x for e, x in w.items() if e not in {(0, 1), (0, 2)}) >= 0.1 - 1e-12
        assert a.certificate.lambda_max <= rc.monotone_ceiling(p.params.beta, p.params.tau)
    else:
        assert max(a.weights) <= 4.0 + 1e-12
        # without the cap the optimum can only improve
        free = maximize_lambda2("band:20:3", budget=60.0)
        assert free.lambda2 >= a.lambda2 * (1 - 1e-6)


# ------------------------------------------------------------------------------------------- loader errors


def write(tmp_path, body: str):
    path = tmp_path / "problem.toml"
    path.write_text(textwrap.dedent(body), encoding="utf-8")
    return path


@pytest.mark.parametrize("body, key, what", [
    ('name = "x"\n[design]\nbudjet = 3.0\n', "design.budjet", "unknown key; allowed: budget, budgets, candidates"),
    ('name = "x"\n[design]\nbudget = "ten"\n', "design.budget", "must be a positive number, got 'ten'"),
    ('name = "x"\n[design]\nbudget = -5.0\n', "design.budget", "must be a positive finite number, got -5.0"),
    ('name = "x"\n[design]\ntarget_risk = -1\n', "design.target_risk", "must be a finite number >= 0"),
    ('name = "x"\n[design]\nceiling = "max"\n', "design.ceiling", "must be 'stability', 'monotone' or a positive"),
    ('name = "x"\n[design]\nceiling = 500.0\n', "design.ceiling", "must be below the stability ceiling 156.867"),
    ('name = "x"\n[design]\nsolver = "mosek"\n', "design.solver", "must be 'clarabel' or 'scs'"),
    ('name = "x"\n[design]\nbudgets = [1.0, 0.0]\n', "design.budgets[1]", "must be a positive number, got 0.0"),
    ('name = "x"\n[design]\nbudget = 1.0\ntarget_lambda2 = 2.0\n', "design", "give at most one of budget"),
    ('name = "x"\n[design]\nfixed = [[0, 1]]\n', "design.fixed[0]", "must be [u, v, weight]"),
    ('name = "x"\n[design]\ncandidates = "band:6:2"\nfixed = [[0, 9, 1.0]]\n', "design.fixed[0]",
     "nodes must be two different integers in 0..5"),
    ('name = "x"\n[design]\ncandidates = "ring:6"\n', "design.candidates", "unknown graph SPEC 'ring:6'"),
    ('name = "x"\n[design]\nmin_weight = 2.0\nmax_weight = 1.0\n', "design.min_weight", "must not exceed"),
    ('name = "x"\n[expected]\nlambda2 = "big"\n', "expected.lambda2", "must be a number, got 'big'"),
    ('name = "x"\n[platoon]\ntau = -1.0\n', "platoon.tau", "tau must be positive"),
])
def test_loader_errors_name_file_and_key(tmp_path, body, key, what):
    path = write(tmp_path, body)
    with pytest.raises(rc.ProblemFileError) as err:
        load_problem(path)
    message = str(err.value)
    assert str(path) in message and f"key '{key}'" in message and what in message, message


def test_design_problem_without_goal(tmp_path):
    path = write(tmp_path, 'name = "nogoal"\n[design]\ncandidates = "complete:5"\n')
    with pytest.raises(rc.InvalidParameterError, match="problem 'nogoal' has no design goal"):
        design_from_problem(path)


def test_default_candidates_are_complete_on_the_graphs_vehicles(tmp_path):
    path = write(tmp_path, 'name = "g"\n[graph]\nspec = "path:6"\n[design]\nbudget = 15.0\n')
    r = design_from_problem(path, objective="lambda2")
    assert r.spec.label == "complete:6"
    np.testing.assert_allclose(r.lambda2, 2 * 15.0 / 5, rtol=1e-6, atol=0)
