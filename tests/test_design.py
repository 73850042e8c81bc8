"""Max-lambda_2 and min-budget designs against closed forms and independent formulations."""

from __future__ import annotations

import time

import networkx as nx
import numpy as np
import pytest
import scipy.linalg

import risk_core as rc
from netdesign import (
    Designer,
    InfeasibleDesignError,
    make_spec,
    maximize_lambda2,
    minimize_budget,
    resolve_ceiling,
)
from netdesign.design.lambda2.sdp import MaxLambda2Program, projected_max_lambda2_problem
from netdesign.design.solvers import choose_solver, laplacian_operator
from netdesign.design.spec import STABILITY_MARGIN

SOLVERS = ["clarabel", "scs"]
PARAMS = rc.PlatoonParameters()


def nx_lambda(graph: rc.PlatoonGraph) -> np.ndarray:
    """Eigenvalues via networkx's Laplacian and scipy's dense solver (independent of the package)."""
    g = nx.Graph()
    g.add_nodes_from(range(graph.n))
    g.add_weighted_edges_from(graph.edge_list())
    return scipy.linalg.eigh(nx.laplacian_matrix(g, weight="weight").toarray().astype(float), eigvals_only=True)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("n, budget", [(6, 15.0), (9, 4.0), (11, 55.0)])
def test_complete_budget_only_is_uniform(solver, n, budget):
    r = maximize_lambda2(f"complete:{n}", budget=budget, solver=solver)
    assert r.status == "optimal"
    lam = nx_lambda(r.graph)
    np.testing.assert_allclose(lam[1], 2 * budget / (n - 1), rtol=1e-4, atol=0)
    np.testing.assert_allclose(r.lambda2, lam[1], rtol=1e-12, atol=0)
    m = n * (n - 1) // 2
    np.testing.assert_allclose(r.weights, np.full(m, budget / m), rtol=1e-3, atol=0)
    np.testing.assert_allclose(sum(w for *_, w in r.edge_list()), budget, rtol=1e-9, atol=0)


@pytest.mark.parametrize("solver", SOLVERS)
def test_complete_stability_ceiling_binds(solver):
    params = rc.PlatoonParameters(tau=0.05)
    n, budget = 8, 400.0
    ceiling = (1 - STABILITY_MARGIN) * rc.stability_ceiling(params.beta, params.tau)
    assert 2 * budget / (n - 1) > ceiling
    r = maximize_lambda2(f"complete:{n}", budget=budget, params=params, solver=solver)
    assert r.status == "optimal"
    lam = nx_lambda(r.graph)
    np.testing.assert_allclose(lam[1:], ceiling, rtol=1e-4, atol=0)  # every eigenvalue at the ceiling
    assert lam[-1] <= ceiling * (1 + 1e-12)
    np.testing.assert_allclose(r.weights, ceiling / n, rtol=1e-3, atol=0)
    np.testing.assert_allclose(r.certificate.budget_used, ceiling * (n - 1) / 2, rtol=1e-4, atol=0)


def test_numeric_and_monotone_ceilings_bind():
    r = maximize_lambda2("complete:7", budget=1000.0, ceiling=40.0)
    np.testing.assert_allclose(nx_lambda(r.graph)[1:], 40.0, rtol=1e-6, atol=0)
    r = maximize_lambda2("complete:7", budget=1000.0, ceiling="monotone")
    lam_star = rc.monotone_ceiling(PARAMS.beta, PARAMS.tau)
    lam = nx_lambda(r.graph)
    np.testing.assert_allclose(lam[1], lam_star, rtol=1e-6, atol=0)
    assert lam[-1] <= lam_star and r.risk.bounds.theorem_valid


@pytest.mark.parametrize("n, budget", [(8, 7.0), (10, 9.0)])
def test_path_fiedler_optimum(n, budget):
    # Fiedler (1990): lambda_2* = 12 B / (n (n^2 - 1)), w_k proportional to k (n - k).
    r = maximize_lambda2(f"path:{n}", budget=budget)
    k = np.arange(1, n)
    np.testing.assert_allclose(r.lambda2, 12 * budget / (n * (n * n - 1)), rtol=1e-6, atol=0)
    np.testing.assert_allclose(r.weights, 6 * budget * k * (n - k) / (n * (n * n - 1)), rtol=1e-3, atol=0)


def test_cycle_uniform_by_symmetry():
    n, budget = 9, 18.0
    r = maximize_lambda2(f"cycle:{n}", budget=budget)
    np.testing.assert_allclose(r.lambda2, budget / n * (2 - 2 * np.cos(2 * np.pi / n)), rtol=1e-6, atol=0)


@pytest.mark.parametrize("spec, budget", [("band:10:3", 20.0), ("pcycle:10:4", 30.0), ("band:9:2", 300.0)])
def test_solvers_agree_and_match_projected_formulation(spec, budget):
    a = maximize_lambda2(spec, budget=budget, solver="clarabel")
    b = maximize_lambda2(spec, budget=budget, solver="scs")
    assert a.status == b.status == "optimal"
    np.testing.assert_allclose(b.lambda2, a.lambda2, rtol=1e-4, atol=0)
    g = rc.graph_from_spec(spec)
    ceiling, _ = resolve_ceiling("stability", PARAMS)
    problem, w, t = projected_max_lambda2_problem(g.n, g.edges, budget=budget, ceiling=ceiling)
    problem.solve(solver="CLARABEL")
    np.testing.assert_allclose(a.lambda2, t.value, rtol=1e-6, atol=0)
    lam = nx_lambda(rc.PlatoonGraph(g.n, g.edges, np.clip(w.value, 0, None)))
    np.testing.assert_allclose(a.lambda2, lam[1], rtol=1e-6, atol=0)


def test_max_min_duality():
    """The minimum budget for lambda_2 >= lambda_2*(B) is B (the budget binds when the ceiling does not)."""
    for spec, budget in [("band:8:2", 12.0), ("pcycle:10:4", 25.0)]:
        best = maximize_lambda2(spec, budget=budget)
        back = minimize_budget(spec, target_lambda2=best.lambda2)
        assert back.status == "optimal"
        np.testing.assert_allclose(back.budget, budget, rtol=1e-5, atol=0)
        assert back.lambda2 >= best.lambda2 * (1 - 1e-9)
        assert back.certificate.budget_lower_bound <= budget * (1 + 1e-6)


@pytest.mark.parametrize("solver", SOLVERS)
def test_min_budget_complete_closed_form(solver):
    n, target = 7, 9.0
    r = minimize_budget(f"complete:{n}", target_lambda2=target, solver=solver)
    assert r.status == "optimal"
    np.testing.assert_allclose(r.budget, target * (n - 1) / 2, rtol=1e-5, atol=0)
    assert nx_lambda(r.graph)[1] >= target * (1 - 1e-9)


def test_bounds_and_fixed_edges_respected():
    fixed = [(0, 1, 2.0), (2, 5, 0.0), (0, 7, 0.5)]  # (2, 5) forbidden, (0, 7) not a candidate
    r = maximize_lambda2("band:8:3", budget=20.0, min_weight=0.2, max_weight=1.5, fixed=fixed)
    assert r.status == "optimal"
    w = {(u, v): x for u, v, x in r.edge_list()}
    assert w[(0, 1)] == 2.0 and w[(0, 7)] == 0.5 and (2, 5) not in w
    free = [x for e, x in w.items() if e not in {(0, 1), (0, 7)}]
    assert min(free) >= 0.2 - 1e-12 and max(free) <= 1.5 + 1e-12
    assert len(free) == rc.graph_from_spec("band:8:3").weights.size - 2
    np.testing.assert_allclose(sum(w.values()), r.certificate.budget_used, rtol=1e-12, atol=0)
    assert r.certificate.budget_used <= 20.0 * (1 + 1e-9)
    # the same optimum from the other solver
    s = maximize_lambda2("band:8:3", budget=20.0, min_weight=0.2, max_weight=1.5, fixed=fixed, solver="scs")
    np.testing.assert_allclose(s.lambda2, r.lambda2, rtol=1e-4, atol=0)


def test_pruning_removes_useless_edges_and_recertifies():
    # With a leaf-like candidate set, the optimum leaves some candidates unused.
    r = maximize_lambda2("band:10:3", budget=5.0)
    assert r.status == "optimal"
    assert np.all((r.weights == 0) | (r.weights >= 1e-6 * r.weights.max()))
    assert r.certificate.edges_used == int(np.count_nonzero(r.weights)) == r.graph.weights.size
    np.testing.assert_allclose(nx_lambda(r.graph)[1], r.lambda2, rtol=1e-12, atol=0)


def test_laplacian_operator_matches_graph_laplacian():
    g = rc.with_random_weights(rc.graph_from_spec("band:7:3"), 0.1, 2.0, seed=3)
    a = laplacian_operator(g.n, g.edges)
    assert a.shape == (49, g.weights.size) and a.nnz == 4 * g.weights.size
    np.testing.assert_allclose((a @ g.weights).reshape(7, 7, order="F"), nx.laplacian_matrix(g.to_networkx()).toarray(),
                               rtol=0, atol=1e-14)


def test_program_is_dpp_and_resolves_without_recompiling():
    spec = make_spec("band:10:3")
    designer = Designer(spec)
    first = designer.maximize(10.0)
    program = designer.max_program
    assert program.problem.is_dpp()
    cvx_problem = program.problem
    start = time.perf_counter()
    second = designer.maximize(20.0)
    assert designer.max_program is program and program.problem is cvx_problem
    assert first.status == second.status == "optimal"
    assert second.lambda2 > first.lambda2
    # the re-solve matches a fresh build
    fresh = maximize_lambda2("band:10:3", budget=20.0)
    np.testing.assert_allclose(second.lambda2, fresh.lambda2, rtol=1e-6, atol=0)
    assert time.perf_counter() - start < 30


def test_shift_bound_is_an_upper_bound():
    # mu / s = 1.5 must exceed every attainable lambda_2: lambda_2 <= 2B/(n-1) and <= ceiling.
    spec = make_spec("complete:6")
    assert MaxLambda2Program.scale(spec, 15.0) == pytest.approx(6.0, rel=1e-15)
    assert MaxLambda2Program.scale(spec, 1e6) == spec.ceiling


def test_solver_choice():
    assert choose_solver(10) == "clarabel" and choose_solver(200) == "scs"
    r = maximize_lambda2("complete:5", budget=10.0)
    assert r.solver == "clarabel"


# ----------------------------------------------------------------------------------- infeasible and invalid


def test_budget_below_fixed_is_infeasible():
    with pytest.raises(InfeasibleDesignError, match=r"budget 1 is smaller than the fixed edge weights \(2\)"):
        maximize_lambda2("band:6:2", budget=1.0, fixed=[(0, 1, 2.0)])
    with pytest.raises(InfeasibleDesignError, match="minimum weights"):
        maximize_lambda2("complete:6", budget=1.0, min_weight=0.5)


def test_target_above_ceiling_is_infeasible():
    with pytest.raises(InfeasibleDesignError, match=r"above the stability ceiling 156\.7"):
        minimize_budget("complete:6", target_lambda2=200.0)


def test_target_unreachable_under_bounds_names_constraints():
    # max_weight 1 on a path: lambda_2 <= that of the Fiedler-weighted... bounded well below 2.
    with pytest.raises(InfeasibleDesignError, match=r"max_weight.*allow at most lambda_2 = ") as err:
        minimize_budget("path:6", target_lambda2=2.0, max_weight=1.0)
    bound = float(str(err.value).split("at most lambda_2 = ")[1].split()[0])
    # the unit path is the largest design within max_weight = 1 (Loewner order): its lambda_2 is the optimum
    np.testing.assert_allclose(bound, 2 - 2 * np.cos(np.pi / 6), rtol=1e-4, atol=0)


def test_path_cannot_meet_ceiling_and_target():
    # On a path lambda_n / lambda_2 is bounded below, so lambda_2 = 30 forces lambda_n above 40.
    with pytest.raises(InfeasibleDesignError, match="value ceiling"):
        minimize_budget("path:6", target_lambda2=30.0, ceiling=40.0)


def test_disconnected_candidates_and_unstable_parameters():
    with pytest.raises(InfeasibleDesignError, match="do not connect all 6 vehicles"):
        maximize_lambda2([(0, 1), (1, 2), (3, 4), (4, 5)], budget=10.0)
    with pytest.raises(InfeasibleDesignError, match="beta\\*tau = 1.5 >= 1"):
        maximize_lambda2("complete:5", budget=10.0, params=rc.PlatoonParameters(tau=1.5, beta=1.0))


def test_fixed_edges_above_ceiling():
    with pytest.raises(InfeasibleDesignError, match="fixed edges and the minimum weights alone"):
        maximize_lambda2("complete:5", budget=1000.0, fixed=[(0, 1, 100.0)])


@pytest.mark.parametrize("kwargs, message", [
    ({"budget": -1.0}, "budget must be positive and finite, got -1.0"),
    ({"budget": float("nan")}, "budget must be finite"),
    ({"budget": 10.0, "ceiling": "sky"}, "ceiling must be 'stability', 'monotone' or a positive number, got 'sky'"),
    ({"budget": 10.0, "ceiling": 500.0}, r"ceiling must be below the stability ceiling 156\.867"),
    ({"budget": 10.0, "ceiling": -3.0}, "ceiling must be positive"),
    ({"budget": 10.0, "solver": "mosek"}, "solver must be one of clarabel, scs, got 'mosek'"),
    ({"budget": 10.0, "fixed": [(0, 9, 1.0)]}, r"fixed\[0\]: node 9 must be an integer in 0..4"),
    ({"budget": 10.0, "fixed": [(0, 1, -1.0)]}, r"fixed\[0\]: weight must be a finite number >= 0"),
    ({"budget": 10.0, "max_weight": [1.0, 2.0]}, r"max_weight must be a number or an array of shape \(10,\)"),
    ({"budget": 10.0, "min_weight": -0.5}, "min_weight must be a number >= 0"),
])
def test_invalid_input_messages(kwargs, message):
    with pytest.raises(rc.InvalidParameterError, match=message):
        maximize_lambda2("complete:5", **kwargs)


def test_min_above_max_weight():
    with pytest.raises(InfeasibleDesignError, match="min_weight 2 exceeds max_weight 1"):
        maximize_lambda2("complete:5", budget=10.0, min_weight=2.0, max_weight=1.0)
