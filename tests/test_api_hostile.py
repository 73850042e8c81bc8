"""Hostile values into the public Python functions: a result, or ``risk_core.InvalidParameterError`` (a
``ValueError``) whose one-line message names the argument; never a TypeError, an OverflowError, a
multi-line message or a NaN returned as a number.

Each case here failed before the fix it checks (found by a pass over ``risk_core.__all__`` and
``netdesign.__all__`` with NaN, inf, huge integers, matrices, strings and None).
"""

from __future__ import annotations

import numpy as np
import pytest

import risk_core as rc

G = rc.graph_from_spec("path:4")
P = rc.PlatoonParameters()


def raises_naming(call, *fragments):
    with pytest.raises(rc.InvalidParameterError) as info:
        call()
    message = str(info.value)
    assert "\n" not in message and len(message) < 400, message
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    return message


@pytest.mark.parametrize("seed", [-1, 1.5, float("nan"), "3", 2.0])
@pytest.mark.parametrize("call", [
    lambda s: rc.with_random_weights(G, 0.8, 1.2, seed=s),
    lambda s: rc.worst_case_sigma(G, 0.1, P, seed=s, starts=1, iterations=1, refine=0),
    lambda s: rc.weight_error_distribution(G, 0.1, P, draws=2, seed=s),
])
def test_seeds_are_checked_by_the_shared_validator(call, seed):
    """A negative or float seed used to reach numpy's SeedSequence (TypeError, or 'expected non-negative integer')."""
    raises_naming(lambda: call(seed), "seed must be an integer >= 0")


def test_a_valid_seed_still_draws_the_same_weights():
    a = rc.with_random_weights(G, 0.8, 1.2, seed=np.int64(7)).weights
    b = rc.with_random_weights(G, 0.8, 1.2, seed=7).weights
    np.testing.assert_array_equal(a, b)
    assert np.all((a >= 0.8) & (a <= 1.2))


def test_integers_beyond_floating_point_are_not_finite():
    """``float(10**400)`` raises OverflowError; the validator calls it 'not finite'."""
    raises_naming(lambda: rc.assess_risk(G, tau=10**400), "tau must be finite", "an integer of 401 digits")
    raises_naming(lambda: rc.evar(0.2, d=10**400), "d must be finite")
    raises_naming(lambda: rc.delay_integral(10**400, 0.1), "s1")


def test_a_matrix_in_a_message_stays_on_one_line():
    raises_naming(lambda: rc.assess_risk(G, tau=np.ones((3, 3))), "tau must be a real number",
                  "array of shape (3, 3)")


@pytest.mark.parametrize(("call", "fragment"), [
    (lambda: rc.threshold("evar", float("nan"), d=1.01, eps=0.1), "sigma must be >= 0"),
    (lambda: rc.threshold("evar", [0.2, None], d=1.01, eps=0.1), "sigma must be >= 0"),
    (lambda: rc.threshold("evar", 0.2, d=float("nan"), eps=0.1), "d must be finite"),
    (lambda: rc.risk_from_threshold(float("nan"), d=1.01, c=1.21), "t must not contain NaN"),
    (lambda: rc.risk_from_threshold(0.5, d=1.01, c=0.0), "c must be >= 1"),
    (lambda: rc.risk_from_threshold(0.5, d=float("nan"), c=1.21), "d must be finite"),
    (lambda: rc.chernoff_bound(float("nan"), 0.2), "x must not contain NaN"),
    (lambda: rc.chernoff_bound(0.5, [0.2, float("nan")]), "sigma must be >= 0"),
])
def test_risk_formulas_refuse_nan_instead_of_returning_it(call, fragment):
    """These returned NaN (or raised ZeroDivisionError for c = 0)."""
    raises_naming(call, fragment)


def test_risk_formulas_still_give_the_closed_forms():
    # d / t - c for 0 < t < d / c; 0 above; inf for t <= 0 (PAPER-NOTES, Risk measures)
    np.testing.assert_allclose(rc.risk_from_threshold([0.9, 0.5, -0.1, -np.inf], d=1.01, c=1.21),
                               [0.0, 1.01 / 0.5 - 1.21, np.inf, np.inf], rtol=1e-15)
    assert rc.threshold("evar", np.inf, d=1.01, eps=0.1) == -np.inf
    assert rc.chernoff_bound(0.5, 0.2) == pytest.approx(np.exp(-(0.51 ** 2) / 0.08), rel=1e-14)


@pytest.mark.parametrize("s2", ["abc", None, [0.1, float("nan")], 1j])
def test_stability_functions_refuse_non_numbers(s2):
    """``stability_limit_s1('abc')`` raised TypeError from a comparison."""
    with pytest.raises(rc.InvalidParameterError, match="s2"):
        if isinstance(s2, list):
            rc.stability_limit_s1_array(s2)
        else:
            rc.stability_limit_s1(s2)


def test_stability_region_answers_outside_points_and_refuses_nan():
    assert rc.stability_limit_s1_array(np.array([-1.0, 1.5, np.inf]))[0] == 0.0
    assert not rc.in_stability_region(np.inf, 0.1) and not rc.in_stability_region(1.0, np.inf)
    raises_naming(lambda: rc.in_stability_region(float("nan"), 0.1), "s1 must not contain NaN")


def test_variance_constant_names_its_argument():
    raises_naming(lambda: rc.variance_constant(tau="abc", g=1.0), "tau must be a real number")
    assert rc.variance_constant(tau=0.01, g=2.0) == pytest.approx(4e-6 / (2 * np.pi), rel=1e-15)


def test_f_and_its_derivative_beyond_floating_point_is_an_error_not_nan():
    """``delay_integral_and_derivative(1e-310, 0.1)`` returned (nan, nan); ``delay_integral`` raised already."""
    raises_naming(lambda: rc.delay_integral(1e-310, 0.1), "beyond floating point")
    raises_naming(lambda: rc.delay_integral_and_derivative(np.array([1e-310]), 0.1), "beyond floating point")


@pytest.mark.parametrize("path", [True, 0, None, 1.5, ""])
def test_file_functions_want_a_path(path, tmp_path, capfd):
    """``write_edge_csv(graph, True)`` opened file descriptor 1 (stdout), wrote the CSV there and closed it;
    the others raised TypeError."""
    from netdesign.problems import load_problem

    import netdesign as nd

    for call in (lambda: rc.write_edge_csv(G, path), lambda: rc.read_edge_csv(path), lambda: load_problem(path),
                 lambda: nd.load_study(path)):
        raises_naming(call, "must be a path")
    assert "u,v,weight" not in capfd.readouterr().out


def test_write_edge_csv_round_trip_and_graph_likes(tmp_path):
    target = tmp_path / "w.csv"
    rc.write_edge_csv("pcycle:6:2", target)  # a SPEC is a graph too
    back = rc.read_edge_csv(target)
    np.testing.assert_array_equal(back.edges, rc.graph_from_spec("pcycle:6:2").edges)
    np.testing.assert_array_equal(back.weights, np.ones(6))


@pytest.mark.parametrize(("n", "edges", "weights", "fragment"), [
    (3, [[0, 1], [1, 2]], [1.0, float("nan")], "finite and >= 0"),
    (3, [[0, 1], [1, 2]], [1.0, -1.0], "finite and >= 0"),
    (3, [[0, 1], [1, 5]], [1.0, 1.0], "two different vehicles of 0..2"),
    (3, [[0, 1], [1, 1]], [1.0, 1.0], "self-loop"),
    (3, [[0, 1]], [1.0, 1.0], "shape (1,)"),
    (3, [[0.5, 1]], [1.0], "integer array of shape (m, 2)"),
    (float("nan"), [[0, 1]], [1.0], "n (number of vehicles)"),
    (0, [[0, 1]], [1.0], "n (number of vehicles)"),
])
def test_platoon_graph_checks_its_fields(n, edges, weights, fragment):
    """Built directly, these graphs were accepted and failed later (IndexError, or NaN in the eigensolver)."""
    raises_naming(lambda: rc.PlatoonGraph(n, np.array(edges), np.array(weights)), fragment)


def test_platoon_graph_built_directly_gives_the_path_laplacian():
    g = rc.PlatoonGraph(3, [[0, 1], [1, 2]], [2.0, 3.0])
    np.testing.assert_array_equal(g.laplacian(), [[2, -2, 0], [-2, 5, -3], [0, -3, 3]])
    assert rc.PlatoonGraph(1, np.zeros((0, 2), dtype=int), np.zeros(0)).n == 1  # a one-vehicle component


def test_spectral_bounds_need_two_eigenvalues():
    raises_naming(lambda: rc.spectral_bounds([]), "n >= 2", "got 0")  # was IndexError


def test_certify_design_checks_budget_and_weights():
    import netdesign as nd

    spec = nd.make_spec("complete:4")
    raises_naming(lambda: nd.certify_design(spec, np.full(6, 0.5), budget=float("nan")), "budget must be finite")
    raises_naming(lambda: nd.certify_design(spec, np.full(6, 0.5), budget="3"), "budget must be a real number")
    raises_naming(lambda: nd.certify_design(spec, ["a"] * 6, budget=3.0), "weights must be numeric")
    cert = nd.certify_design(spec, np.full(6, 0.5), budget=3.0)  # uniform on K4: lambda_2 = 4 w = 2
    assert cert.lambda2 == pytest.approx(2.0, rel=1e-12)


def test_huge_minimum_weights_are_infeasible_not_an_eigensolver_error():
    """``make_spec(min_weight=1e308)``: an infinite degree reached scipy's eigh ('array must not contain infs')."""
    import netdesign as nd

    with pytest.raises(nd.InfeasibleDesignError, match="largest weighted degree = inf"):
        nd.make_spec("path:4", min_weight=1e308)
    with pytest.raises(nd.InfeasibleDesignError, match="lambda_n = 204.853"):  # 60 (2 - 2 cos(3 pi / 4))
        nd.make_spec("path:4", min_weight=60.0)
    raises_naming(lambda: nd.make_spec("path:4", params=np.zeros(0)), "params must be a PlatoonParameters")


@pytest.mark.parametrize(("kwargs", "fragment"), [
    ({"horizon": 1e308}, "at most 9.01e+15 steps"),        # OverflowError: cannot convert float infinity
    ({"dt": 1e-310}, "tau/about 1e308"),                   # OverflowError in the message itself
    ({"paths": 10 ** 400}, "an integer of 401 digits"),    # OverflowError in the memory message
])
def test_simulate_extreme_sizes_are_one_line_errors(kwargs, fragment):
    import netdesign as nd

    raises_naming(lambda: nd.simulate("path:3", **{"paths": 2, "horizon": 2.0, "seed": 0, **kwargs}), fragment)


@pytest.mark.parametrize("call", [
    lambda v: rc.assess_risk(G, method=v),
    lambda v: rc.assess_risk(G).worst(v),
    lambda v: rc.measure_factor(v, 0.1),
    lambda v: rc.minimal_spacing([0.2], target=0.5, measure=v),
    lambda v: rc.sample_threshold(np.ones(10), v, eps=0.1),
])
@pytest.mark.parametrize("value", [np.zeros(0), np.ones((2, 2)), None, "nope"])
def test_choices_go_through_one_validator(call, value):
    """An array as a method or measure name raised 'truth value of an array is ambiguous' in some of these."""
    raises_naming(lambda: call(value), "must be one of")


def test_solver_and_formulation_choices():
    import netdesign as nd

    spec = nd.make_spec("complete:4")
    raises_naming(lambda: nd.Designer(spec, solver=np.ones((2, 2))), "solver must be one of clarabel, scs",
                  "array of shape (2, 2)")
    raises_naming(lambda: nd.Designer(spec, formulation="Foo"), "formulation must be one of dense, sparse")
    raises_naming(lambda: nd.Designer("complete:4"), "spec must be a DesignSpec")  # was AttributeError later
    assert nd.Designer(spec, solver="SCS", formulation="DENSE").formulation == "dense"


def test_boundary_frequency_outside_its_domain_is_an_error_not_nan():
    for s2 in (0.0, -1.0, 1.0, 1e308):
        raises_naming(lambda: rc.boundary_frequency(s2), "s2 = beta*tau must be in (0, 1)")
    assert rc.stability_limit_s1(1.5) == 0.0  # no s1 is stable: still an answer
    a = rc.boundary_frequency(1 / 300)  # a / tan a = s2
    assert a / np.tan(a) == pytest.approx(1 / 300, rel=1e-12)


@pytest.mark.parametrize(("call", "fragment"), [
    (lambda: rc.graph_from_spec("path:4", weight=10 ** 400), "weight an integer of 401 digits must be finite"),
    (lambda: rc.graph_from_spec("path:4", weight=True), "weight True must be finite"),
    (lambda: rc.minimal_spacing([10 ** 400], target=0.5), "sigma"),
    (lambda: __import__("netdesign").worst_case_evar_bound("abc"), "lambda2 must be positive and finite"),
    (lambda: __import__("netdesign").make_spec("path:4", min_weight=10 ** 400), "min_weight must be"),
    (lambda: __import__("netdesign").make_spec("path:4", ceiling=np.ones((3, 3))), "array of shape (3, 3)"),
])
def test_more_overflows_and_types(call, fragment):
    raises_naming(call, fragment)


@pytest.mark.parametrize("lap", [5.0, None, "L", np.zeros((2, 3)), np.zeros((1, 1)), np.full((3, 3), np.nan)])
def test_eigenvalue_enclosures_want_a_laplacian(lap):
    """AttributeError ('float' object has no attribute 'shape'), scipy's TypeError 'k >= N', a NaN matrix..."""
    for call in (rc.certified_extremes, rc.spectrum_enclosure):
        raises_naming(lambda: call(lap), "lap must")


def test_eigenvalue_enclosures_of_a_path_contain_the_closed_form():
    import scipy.sparse as sp

    n = 6  # path: lambda_k = 2 - 2 cos(pi (k - 1) / n)
    lap = sp.csr_matrix(rc.graph_from_spec(f"path:{n}").laplacian())
    c = rc.certified_extremes(lap)  # dense at this size: exact to rounding
    assert c.lambda2 == pytest.approx(2 - 2 * np.cos(np.pi / n), rel=1e-12)
    assert c.lambda_max == pytest.approx(2 - 2 * np.cos(np.pi * (n - 1) / n), rel=1e-12)


def test_result_arguments_of_the_plots_and_the_margin():
    import netdesign as nd

    raises_naming(lambda: rc.report_delay_margin(5.0), "report must be a RiskReport")
    raises_naming(lambda: nd.plot_budgets(5.0, "/tmp/x.png"), "comparison must be a result or its to_dict()")
    raises_naming(lambda: nd.plot_design([1, 2], "/tmp/x.png"), "design must be a result or its to_dict()")
    margin = rc.report_delay_margin(rc.assess_risk("path:3"))  # lambda_n = 3, beta = 1/3 (PAPER-NOTES 11)
    omega = np.sqrt((9 + np.sqrt(81 + 4 * 9 / 9)) / 2)
    assert margin.tau_max == pytest.approx(np.arctan(3 * omega) / omega, rel=1e-12)


def test_delay_margin_for_a_huge_gain_is_one_over_beta_without_overflow():
    """``crossing_frequency`` squared beta / lam: at beta = 1e300 it overflowed (RuntimeWarning on the CLI's
    stderr), omega = inf and tau* = 0. For beta >> lam, omega ~ sqrt(lam beta) << beta, so
    tau* = arctan(omega / beta) / omega -> 1 / beta."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert rc.mode_delay_margin(1.48666, beta=1e300) == pytest.approx(1e-300, rel=1e-12)
        assert rc.crossing_frequency(1.48666, beta=1e300) == pytest.approx(np.sqrt(1.48666) * 1e150, rel=1e-12)
    lam, beta = 3.0, 1 / 3  # the closed form of PAPER-NOTES item 11 where nothing overflows
    omega = np.sqrt((lam ** 2 + np.sqrt(lam ** 4 + 4 * beta ** 2 * lam ** 2)) / 2)
    assert rc.crossing_frequency(lam, beta=beta) == pytest.approx(omega, rel=1e-15)


def test_huge_budgets_give_the_same_uniform_design_and_a_finite_resilient_estimate():
    """Budgets above (n - 1) C / 2 cannot be spent under the ceiling (2 sum w = tr L <= (n - 1) C): the uniform
    weights are the same to rounding up to 1e308 (1e100 was a LinAlgError, and the scaling into the ceiling
    bisected from 0 and kept 7 digits at 1e14), and the resilient run-time estimate of the CLI's gate is finite at
    1e300 (an OverflowError in the ceiling continuation)."""
    import netdesign
    from netdesign import make_spec
    from netdesign.design.resilient.design import estimate_resilient_seconds
    from netdesign.design.riskmin.uniform import uniform_weights

    spec = make_spec("band:6:2")
    ref = uniform_weights(spec, 1e4)
    for budget in (1e8, 1e14, 1e100, 1e308):
        np.testing.assert_allclose(uniform_weights(spec, budget), ref, rtol=1e-12)
    assert 2 * ref.sum() <= (spec.n - 1) * spec.ceiling
    r = netdesign.uniform_design("band:6:2", 1e308)
    assert r.budget == 1e308 and np.isfinite(r.sigma_max)
    assert np.isclose(r.sigma_max, netdesign.uniform_design("band:6:2", 1e4).sigma_max, rtol=1e-12)
    assert 0 < estimate_resilient_seconds(spec, 1e300) < 1e4


@pytest.mark.slow
def test_tiny_budget_is_the_same_problem_in_rescaled_time_units():
    """Budget 1e-9 on path:4: before, the design spent 87 times the budget (status unconverged, KKT residual
    86; band:20:3 at 1e-12: 6 % over, residual inf); now solved in rescaled time units (an exact invariance)
    and re-evaluated in the original ones. Checked against the unscaled engine at budget 0.5 and the proven
    small-budget scaling sigma ~ 1 / budget (f ~ pi / (s1^2 s2 (1 - s2)); next order s1 s2 < 1e-5 here)."""
    from netdesign import minimize_risk
    from netdesign.design.riskmin.uniform import uniform_design

    tiny = minimize_risk("path:4", budget=1e-9, random_starts=0, lower_bound=False)
    normal = minimize_risk("path:4", budget=0.5, random_starts=0, lower_bound=False)
    assert tiny.status == "local" and normal.status == "local"
    assert float(tiny.weights.sum()) <= 1e-9 * (1 + 1e-9)
    assert tiny.sigma_max == pytest.approx(normal.sigma_max * 0.5 / 1e-9, rel=1e-4)
    assert tiny.sigma_max <= uniform_design("path:4", 1e-9).sigma_max
    sigma = rc.assess_risk(tiny.graph, rc.PlatoonParameters()).sigma  # exact, in the original units
    np.testing.assert_allclose(tiny.sigma, sigma, rtol=1e-12)
    assert "time units" not in normal.message and "time units" in tiny.message


@pytest.mark.slow
def test_tiny_budget_design_is_certified_on_the_implied_ceiling():
    """band:8:2 at budget 1e-4: before, the bound found no minorant (the spectrum sits five decades below
    the stability ceiling) and the design stayed `local` with no gap. Every design within the budget has
    lambda_n <= 2 sum(w) <= 2 budget, so the bound may prove its minorants on [ell, 2 budget]; now
    certified. Checked against the design at budget 1 (sigma ~ 1 / budget, f ~ pi / (s1^2 s2 (1 - s2)))
    and 100 random designs that spend the budget (the bound lies below each)."""
    from netdesign import minimize_risk
    from netdesign.design.riskmin.lower_bound import implied_ceiling
    from netdesign.design.spec import make_spec

    spec = make_spec("band:8:2")
    assert implied_ceiling(spec, 1e-4).ceiling == 2e-4 and implied_ceiling(spec, 1.0) is spec
    tiny = minimize_risk("band:8:2", budget=1e-4, random_starts=0)
    normal = minimize_risk("band:8:2", budget=1.0, random_starts=0, lower_bound=False)
    assert tiny.status == "certified" and tiny.gap < 0.01
    bound = tiny.sigma_lower_bound
    assert bound <= tiny.sigma_max and bound * 1e-4 >= 0.99 * normal.sigma_max
    rng = np.random.default_rng(3)
    for _ in range(100):
        w = rng.dirichlet(np.full(spec.m, 0.5)) * 1e-4
        assert rc.assess_risk(spec.graph(w), spec.params).sigma.max() >= bound


def test_min_budget_for_a_tiny_lambda2_target_is_the_scaled_design():
    """target_lambda2 = 1e-140: before, 'inaccurate' after 78 s with lambda_2 1e21 times the target (the
    programme, scaled by the target, posed a ceiling of 1e142); now optimal. Closed form on complete:11
    (uniform weights t / n, budget (n - 1) t / 2) and homogeneity on band:10:2 (budget(t) = t budget(1)
    while the ceiling does not bind)."""
    from netdesign import minimize_budget

    r = minimize_budget("complete:11", target_lambda2=1e-140)
    assert r.status == "optimal"
    assert r.certificate.budget_used == pytest.approx(5e-140, rel=1e-5)
    one, tiny = (minimize_budget("band:10:2", target_lambda2=t) for t in (1.0, 1e-140))
    assert tiny.status == "optimal" and one.status == "optimal"
    assert tiny.certificate.budget_used == pytest.approx(1e-140 * one.certificate.budget_used, rel=1e-5)


def test_fixed_edges_on_the_ceiling_that_lock_the_platoon_apart_are_infeasible():
    # fixed (0, 1) at weight 2 gives lambda_n = 4 = the ceiling with eigenvector e_0 - e_1: every free edge at
    # vehicle 0 or 1 would raise lambda_n above 4, so no design connects them to the rest. This was
    # "solver error: no start point could be built" (exit 1 with no reason) from minimize_risk.
    from netdesign import InfeasibleDesignError, make_spec

    with pytest.raises(InfeasibleDesignError, match="on the value ceiling 4") as info:
        make_spec("band:8:2", ceiling=4.0, fixed=[(0, 1, 2.0)])
    assert "\n" not in str(info.value)
    make_spec("band:8:2", ceiling=4.0 * (1 + 1e-9), fixed=[(0, 1, 2.0)])  # a margin of 1e-9 leaves room
    spec = make_spec("band:4:2", ceiling=(2 + 2**0.5) * (1 + 1e-14), fixed=[(0, 1, 1.0), (1, 2, 1.0), (2, 3, 1.0)])
    assert spec.m == 2  # on the ceiling but connected by the fixed edges: feasible (every free weight 0)


def test_initial_weights_with_nan_say_so():
    # the message named the (right) shape as what was wrong: "must be finite with shape (9,), got shape (9,)"
    from netdesign import minimize_risk

    message = raises_naming(lambda: minimize_risk("band:6:2", budget=10.0, initial_weights=[np.full(9, np.nan)],
                                                  random_starts=0, lower_bound=False),
                            "initial_weights[0]", "non-finite")
    assert "got shape (9,) with non-finite entries" in message
    raises_naming(lambda: minimize_risk("band:6:2", budget=10.0, initial_weights=[np.ones(4)], random_starts=0,
                                        lower_bound=False), "got shape (4,)")


def test_a_bound_stopped_by_its_time_limit_says_so():
    # geometric:500:8:1 at budget 5000 had "no bound" without a reason: its certificate at the design is 0 (the rows
    # reach 0.17 of the weighted variance there) and the later rounds need ~150 CPU s, more than a 60 s limit gives
    from netdesign import make_spec
    from netdesign.design.riskmin import risk_lower_bound

    r = risk_lower_bound(make_spec("band:8:2"), 20.0, time_limit=1e-6)
    assert r.status == "failed" and r.value == 0.0
    assert "within the time limit of 1e-06 s" in r.message and "a longer time limit" in r.message
    assert "\n" not in r.message
    assert "time limit" not in risk_lower_bound(make_spec("band:8:2"), 20.0).message  # certified: no such note
