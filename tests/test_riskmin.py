"""Risk-minimal design (issue 7): brute force on tiny instances, closed forms, starts, budgets, CLI."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

import risk_core as rc
from netdesign import (
    InfeasibleDesignError,
    make_spec,
    maximize_lambda2,
    minimize_risk,
    minimum_budget_for_risk,
    uniform_design,
)
from netdesign.cli import main
from netdesign.design.riskmin.budget import sigma_threshold
from netdesign.design.riskmin.minimize import KKT_TOL

P = rc.PlatoonParameters()


def _batch_sigma_max(n: int, edges: np.ndarray, w: np.ndarray) -> np.ndarray:
    """max_j sigma_j for a batch of weight vectors (rows of w), straight from eq. (steady_state_var)."""
    lap = np.zeros((w.shape[0], n, n))
    for e, (u, v) in enumerate(edges):
        lap[:, u, u] += w[:, e]
        lap[:, v, v] += w[:, e]
        lap[:, u, v] -= w[:, e]
        lap[:, v, u] -= w[:, e]
    lam, q = np.linalg.eigh(lap)
    f = rc.delay_integral(np.maximum(lam[:, 1:], 0.0) * P.tau, P.beta * P.tau)  # inf if disconnected/unstable
    proj = (q[:, 1:, 1:] - q[:, :-1, 1:]) ** 2  # (batch, pair, mode)
    with np.errstate(invalid="ignore"):
        var = rc.variance_constant(tau=P.tau, g=P.g) * np.einsum("bjk,bk->bj", proj, f)
    return np.sqrt(np.where(np.isnan(var), np.inf, var).max(axis=1))


def _simplex(dim: int, steps: int) -> np.ndarray:
    """All points of the (dim-1)-simplex with coordinates in multiples of 1/steps."""
    pts = [c for c in itertools.product(range(steps + 1), repeat=dim - 1) if sum(c) <= steps]
    a = np.array(pts, dtype=float)
    return np.hstack([a, steps - a.sum(axis=1, keepdims=True)]) / steps


def _brute_force(n: int, edges: np.ndarray, budget: float) -> float:
    """min over sum(w) <= B of max_j sigma_j by a coarse-to-fine grid (a slack coordinate for sum(w) < B)."""
    m = edges.shape[0]
    grid = _simplex(m + 1, 14)
    pts = budget * grid[:, :m]
    best = pts[np.argmin(_batch_sigma_max(n, edges, pts))]
    width = budget / 14
    for _ in range(5):  # refine: a local box around the best point, clipped to the feasible set
        offs = np.array(list(itertools.product(np.linspace(-width, width, 7), repeat=m)))
        cand = np.maximum(best + offs, 0.0)
        cand = cand[cand.sum(axis=1) <= budget * (1 + 1e-12)]
        vals = _batch_sigma_max(n, edges, cand)
        best = cand[np.argmin(vals)]
        width /= 4
    return float(_batch_sigma_max(n, edges, best[None, :])[0])


@pytest.mark.parametrize("n, edges, budget", [
    (4, [(0, 1), (1, 2), (2, 3), (0, 2), (1, 3)], 3.0),
    (5, [(0, 1), (1, 2), (2, 3), (3, 4), (0, 4)], 4.0),
    (4, [(0, 1), (1, 2), (2, 3), (0, 3)], 1.5),
])
@pytest.mark.slow
def test_tiny_instances_against_brute_force(n, edges, budget):
    edges = np.array(edges)
    brute = _brute_force(n, edges, budget)
    r = minimize_risk(rc.PlatoonGraph(n, edges, np.ones(len(edges))), budget=budget, random_starts=2)
    assert r.sigma_max <= brute * (1 + 1e-9)  # the grid cannot beat the local optimum ...
    np.testing.assert_allclose(r.sigma_max, brute, rtol=1e-3, atol=0)  # ... and finds the same value
    assert r.kkt_residual <= KKT_TOL and r.status in ("certified", "local")
    if r.sigma_lower_bound is not None:
        assert r.sigma_lower_bound <= brute * (1 + 1e-9)


def test_ceiling_binding_complete_graph_closed_form():
    # budget 55 cannot be spent: lambda_n <= 5 binds, the optimum is uniform 5/11 with every eigenvalue 5,
    # and then sigma_j^2 = c1 * 2 * f(5 tau, beta tau) (the projections of e_j sum to |e_j|^2 = 2).
    r = minimize_risk("complete:11", budget=55.0, ceiling=5.0, random_starts=1, lower_bound=False)
    np.testing.assert_allclose(r.weights, 5 / 11, rtol=1e-6, atol=0)
    np.testing.assert_allclose(r.risk.eigenvalues[1:], 5.0, rtol=1e-7, atol=0)
    exact = np.sqrt(rc.variance_constant(tau=P.tau, g=P.g) * 2 * rc.delay_integral(5 * P.tau, P.beta * P.tau))
    np.testing.assert_allclose(r.sigma, exact, rtol=1e-9, atol=0)
    assert r.kkt_residual <= KKT_TOL and r.lambda_max <= 5.0
    u = uniform_design("complete:11", 55.0, ceiling=5.0)
    np.testing.assert_allclose(u.weights, 5 / 11, rtol=1e-9, atol=0)
    assert u.status == "baseline" and u.budget_used <= 55.0


@pytest.mark.parametrize("objective", ["worst", "mean"])
def test_never_worse_than_lambda2_and_uniform(objective):
    cand, budget = "band:10:2", 15.0
    r = minimize_risk(cand, budget=budget, objective=objective, random_starts=1, seed=3, lower_bound=False)
    lam2 = maximize_lambda2(cand, budget=budget)
    uni = uniform_design(cand, budget)
    s_l2 = rc.assess_risk(lam2.graph).sigma  # independent of the optimiser
    s_un = rc.assess_risk(uni.graph).sigma
    if objective == "worst":
        assert r.sigma_max <= min(s_l2.max(), s_un.max()) * (1 + 1e-12)
    else:
        assert r.objective_value <= min((s_l2**2).sum(), (s_un**2).sum()) * (1 + 1e-12)
        np.testing.assert_allclose(r.objective_value, (r.sigma**2).sum(), rtol=1e-12, atol=0)
    names = [s.name for s in r.starts]
    assert names == ["lambda2", "uniform", "random-0"]
    assert r.kkt_residual <= KKT_TOL
    # feasibility and the independent re-evaluation
    assert r.budget_used <= budget * (1 + 1e-12) and np.all(r.weights >= 0)
    np.testing.assert_allclose(r.sigma, rc.steady_state(r.graph).sigma, rtol=1e-12, atol=0)


def test_issue_reference_value_band20():
    # issue 7: a prototype local minimum of max_j sigma_j on band:20:3 at budget 60 is 0.2805
    r = minimize_risk("band:20:3", budget=60.0, random_starts=0, lower_bound=False)
    np.testing.assert_allclose(r.sigma_max, 0.2805, rtol=0, atol=5e-4)
    assert r.sigma_max < 0.3747 and r.kkt_residual <= KKT_TOL  # better than uniform weights (0.3747)


def test_every_measure_is_minimised_with_sigma():
    r = minimize_risk("band:8:2", budget=12.0, random_starts=0, lower_bound=False)
    u = uniform_design("band:8:2", 12.0)
    for measure in ("var", "cvar", "evar"):
        assert r.risk.worst(measure) <= u.risk.worst(measure)
    d = json.loads(json.dumps(r.to_dict(), allow_nan=False))
    assert {"objective", "sigma_max", "sigma_lower_bound", "gap", "kkt_residual", "starts", "weights", "pairs",
            "eigenvalues", "bounds", "status"} <= set(d)


def test_bad_input_and_infeasible():
    with pytest.raises(rc.InvalidParameterError, match="budget must be positive"):
        minimize_risk("band:6:2", budget=0.0)
    with pytest.raises(rc.InvalidParameterError, match="objective must be one of worst, mean, got 'median'"):
        minimize_risk("band:6:2", budget=5.0, objective="median")
    with pytest.raises(rc.InvalidParameterError, match="random_starts"):
        minimize_risk("band:6:2", budget=5.0, random_starts=-1)
    with pytest.raises(InfeasibleDesignError, match="smaller than the fixed"):
        minimize_risk("band:6:2", budget=1.0, min_weight=1.0)
    with pytest.raises(InfeasibleDesignError):
        uniform_design("complete:4", 3.0, fixed=[(0, 1, 100.0)])  # lambda_n alone above the ceiling


@pytest.mark.parametrize("measure", ["var", "cvar", "evar"])
def test_sigma_threshold_inverts_the_measures(measure):
    fn = {"var": rc.var, "cvar": rc.cvar, "evar": rc.evar}[measure]
    for delta in (0.05, 0.5, 3.0):
        s = sigma_threshold(delta, P, measure)
        np.testing.assert_allclose(fn(s, d=P.d, c=P.c, eps=P.eps), delta, rtol=1e-10, atol=0)
        assert fn(s * 1.001, d=P.d, c=P.c, eps=P.eps) > delta


@pytest.mark.slow
def test_minimum_budget_is_monotone_and_bracketed():
    cand = "band:6:2"
    spec = make_spec(cand)
    found = {}
    for delta, bound in ((0.3, True), (1.0, False)):
        res = minimum_budget_for_risk(cand, target_risk=delta, rtol=1e-3, lower_bound=bound)
        found[delta] = res.budget
        # the upper end is achieved: the returned design's exact worst-pair EVaR meets the target
        assert rc.assess_risk(res.design.graph).worst("evar") <= delta * (1 + 1e-9)
        assert res.design.budget_used <= res.budget * (1 + 1e-12)
        lo = res.budget_lower_bound
        if lo is not None:  # the proven lower end is below and its bound exceeds the threshold
            assert lo < res.budget
            probe = next(p for p in res.probes if p.budget == lo)
            assert probe.sigma_lower_bound > res.sigma_target
        # minimality up to rtol: the best design found 1 % below the budget misses the target
        below = minimize_risk(spec, budget=res.budget * 0.99, random_starts=2, lower_bound=False)
        assert below.sigma_max > res.sigma_target
        verdicts = {p.verdict for p in res.probes}
        assert "enough" in verdicts
    assert found[0.3] > found[1.0]


def test_minimum_budget_bracket_is_tight_on_a_single_link():
    """path:2 has one weight, so sigma(B) is exact and decreasing: the minimum budget is the root of
    sigma(B) = threshold. The proven lower end was 4.04 against 4.44 (a 9 % bracket: four halvings in log budget
    from a first probe at 1); the interpolated steps end within 0.5 %, and the lower end is really too small."""
    from scipy.optimize import brentq

    res = minimum_budget_for_risk("path:2", target_risk=0.5)
    root = brentq(lambda b: rc.assess_risk([(0, 1, b)]).worst("sigma") - res.sigma_target, 1.0, 10.0, xtol=1e-12)
    assert res.budget_lower_bound < root <= res.budget * (1 + 1e-9)
    assert (res.budget - res.budget_lower_bound) / res.budget < 5e-3


def _run(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = int(exc.code)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.slow
def test_cli_default_is_the_risk_design(capsys, tmp_path):
    png = tmp_path / "d.png"
    code, out, err = _run(capsys, "design", "--json", "--spacing-target", "0.5", "--plot", str(png))
    assert code == 0, err
    d = json.loads(out)
    assert d["objective"] == "risk" and d["problem"] == "paper-case-study" and d["budget"] == 55.0
    assert d["status"] in ("certified", "local") and d["kkt_residual"] <= KKT_TOL
    sigma = [p["sigma"] for p in d["pairs"]]
    assert d["sigma_max"] == max(sigma)
    k = rc.measure_factor("evar", P.eps)
    np.testing.assert_allclose(d["d_min"], (0.5 + P.c) * k * max(sigma) / (0.5 + P.c - 1), rtol=1e-12, atol=0)
    # the uniform unit design of the paper (lambda_2 optimum, sigma 0.1577) is beaten
    assert d["sigma_max"] < 0.1577 and png.read_bytes()[:4] == b"\x89PNG"


def test_cli_text_says_what_each_number_is(capsys):
    code, out, _ = _run(capsys, "design", "--candidates", "band:6:2", "--budget", "8", "--random-starts", "0")
    assert code == 0
    assert "sigma_max = " in out and "exact" in out and "KKT residual" in out
    assert "NOT proven optimal" in out or "certified: within" in out


def test_cli_lambda2_objective_keeps_its_json(capsys):
    code, out, _ = _run(capsys, "design", "--objective", "lambda2", "--candidates", "complete:6", "--budget", "15",
                        "--json")
    d = json.loads(out)
    assert code == 0 and d["objective"] == "lambda2" and d["status"] == "optimal"
    np.testing.assert_allclose(d["lambda2"], 6.0, rtol=1e-6, atol=0)
    assert d["sigma_max"] == max(p["sigma"] for p in d["pairs"])


@pytest.mark.slow
def test_cli_target_risk_is_the_exact_minimum_budget(capsys):
    code, out, err = _run(capsys, "design", "--candidates", "band:6:2", "--target-risk", "1.0", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["objective"] == "risk" and max(p["evar"] for p in d["pairs"]) <= 1.0
    s = d["budget_search"]
    assert s["budget"] == d["budget"] and s["measure"] == "evar"


@pytest.mark.parametrize("argv, code, message", [
    (["design", "--budget", "0"], 2, "budget must be positive"),
    (["design", "--risk-objective", "median"], 2, "invalid choice: 'median'"),
    (["design", "--objective", "risk", "--target-lambda2", "2"], 2, "--target-lambda2 is a lambda_2 goal"),
    (["design", "--random-starts", "-1"], 2, "--random-starts must be an integer >= 0"),
    (["design", "--candidates", "band:6:2", "--target-risk", "0", "--c", "1"], 1, "needs sigma = 0"),
    (["design", "--candidates", "complete:6", "--budget", "1", "--min-weight", "1"], 1, "smaller than the fixed"),
])
def test_cli_errors(capsys, argv, code, message):
    got, out, err = _run(capsys, *argv)
    assert got == code and out == "" and message in err and err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.slow
def test_run_time_estimate_against_measured_times_and_the_notice(capsys):
    from netdesign.design import make_spec
    from netdesign.design.riskmin.starts import estimate_risk_seconds, risk_notice

    # measured (benchmarks/bench_riskmin.py, issue 14 engine with the SQP polish, CPU seconds of one BLAS thread =
    # quiet wall): band:100:5 B=1000 4.2 s with the lower bound, 2.1 s without; band:1000:5 B=10000 84 s with it;
    # geometric:500:8:1 B=5000 170 s with it (that graph is geometric:500:8:10 since the seed fix: seeds 1-9 fell
    # through to seed 10); band:2000:5 B=20000 581 s with it; the real geometric:500:8:1 B=5000 417 CPU s with it
    # (netdesign design, user + system time; the estimate was 214 s: the SQP steps in the weights and the bound's
    # later rounds were undercounted)
    for cand, bound, seconds in (("band:100:5", True, 4.2), ("band:100:5", False, 2.1),
                                 ("band:1000:5", True, 84.0), ("geometric:500:8:10", True, 170.0),
                                 ("band:2000:5", True, 581.0), ("geometric:500:8:1", True, 417.0)):
        est = estimate_risk_seconds(make_spec(cand), lower_bound=bound)
        assert seconds / 2 <= est <= seconds * 2, (cand, bound, est, seconds)
    risk_notice(make_spec("band:20:3"), 3)
    assert capsys.readouterr().err == ""
    risk_notice(make_spec("band:1000:5"), 3)
    err = capsys.readouterr().err
    assert "risk-minimal design of 1000 vehicles, 4985 candidate edges: estimated about" in err and "min" in err
    spec = make_spec("band:1000:5")
    # the starts are counted: above 300 vehicles each costs one evaluation (far ones are not warmed up)
    assert estimate_risk_seconds(spec, 1000) > 3 * estimate_risk_seconds(spec, 3)
    risk_notice(spec, 1000)
    assert "(1002 starts" in capsys.readouterr().err
    r = minimize_risk("band:6:2", budget=10.0, random_starts=0, lower_bound=False, progress=True)
    assert r.status in ("certified", "local") and "risk-minimal design of" not in capsys.readouterr().err
