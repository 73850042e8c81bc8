"""The resilient (N-1) design: scenario spectra, brute force, the bound's validity, exact after-failure risk."""

import itertools

import numpy as np
import pytest
from helpers import naive_resilient_r

import risk_core as rc
from netdesign import InfeasibleDesignError, make_spec
from netdesign.design.resilient import minimize_resilient_risk, resilient_lower_bound
from netdesign.design.resilient.scenarios import check_resilient, failure_scenarios, scenario_spectra
from netdesign.design.riskmin.uniform import random_weights, uniform_weights


def test_scenario_spectra_match_recomputation_with_fixed_edges():
    spec = make_spec("band:7:2", fixed=[(0, 1, 0.7), (2, 4, 1.3)])
    sc = failure_scenarios(spec)
    assert len(sc) == 1 + spec.m + 2
    w = np.random.default_rng(3).uniform(0.2, 2.0, spec.m)
    ss = scenario_spectra(spec, w, sc)
    p = spec.params
    edges = np.vstack([spec.edges, spec.fixed_edges]).astype(int)
    weights = np.concatenate([w, spec.fixed_weights])
    for s, scen in enumerate(sc):
        keep = np.ones(len(weights), dtype=bool)
        if scen.kind != "none":
            keep[scen.index + (spec.m if scen.kind == "fixed" else 0)] = False
        want = rc.steady_state(rc.PlatoonGraph(spec.n, edges[keep], weights[keep]), tau=p.tau, beta=p.beta, g=p.g)
        np.testing.assert_allclose(np.sqrt(ss.variance[s]), want.sigma, rtol=1e-10, atol=0)


def test_scenario_gradient_against_finite_differences():
    spec = make_spec("band:6:2")
    sc = failure_scenarios(spec)
    w = np.random.default_rng(0).uniform(0.5, 2.0, spec.m)
    pi = np.random.default_rng(1).uniform(size=(len(sc), spec.n - 1))
    grad = scenario_spectra(spec, w, sc).weighted_gradient(spec, pi)
    h = 1e-6
    for e in range(spec.m):
        d = np.zeros(spec.m)
        d[e] = h
        fd = (np.sum(pi * scenario_spectra(spec, w + d, sc).variance)
              - np.sum(pi * scenario_spectra(spec, w - d, sc).variance)) / (2 * h)
        assert grad[e] == pytest.approx(fd, rel=1e-6, abs=1e-12)


@pytest.mark.parametrize("candidates, bridge", [("path:5", "(0, 1)"), ("band:6:1", "(0, 1)")])
def test_bridge_is_a_one_line_error_naming_it(candidates, bridge):
    with pytest.raises(InfeasibleDesignError) as err:
        minimize_resilient_risk(candidates, budget=10.0)
    msg = str(err.value)
    assert bridge in msg and "bridge" in msg and "\n" not in msg
    assert isinstance(err.value, ValueError)


def test_pendant_vehicle_bridge_named():
    graph = rc.PlatoonGraph(5, np.array([[0, 1], [1, 2], [2, 3], [0, 3], [3, 4]]), np.ones(5))
    with pytest.raises(InfeasibleDesignError, match=r"\(3, 4\) is a bridge"):
        failure_scenarios(make_spec(graph))


@pytest.mark.parametrize("value", [2, -1, 1.5, "1", True, None])
def test_resilient_other_than_one_refused(value):
    with pytest.raises(rc.InvalidParameterError, match="resilient must be"):
        minimize_resilient_risk("cycle:5", budget=10.0, resilient=value)
    if value not in (True,):
        with pytest.raises(rc.InvalidParameterError):
            check_resilient(value)


def _simplex_grid(m, steps):
    for c in itertools.combinations(range(steps + m - 1), m - 1):
        parts = np.diff(np.r_[-1, c, steps + m - 1]) - 1
        yield parts / steps


@pytest.mark.slow
def test_against_brute_force_on_a_tiny_instance():
    """4 vehicles, a ring plus one chord (5 links): grid over the weight simplex, R by full recomputation."""
    graph = rc.PlatoonGraph(4, np.array([[0, 1], [1, 2], [2, 3], [0, 3], [0, 2]]), np.ones(5))
    spec = make_spec(graph)
    budget = 8.0
    grid = [budget * x for x in _simplex_grid(spec.m, 10)]
    best = min(naive_resilient_r(spec, w) for w in grid)  # inf where a scenario is disconnected
    r = minimize_resilient_risk(spec, budget=budget)
    assert r.resilient_value <= best * (1 + 1e-9)  # at least as good as every grid point
    assert r.resilient_value == pytest.approx(naive_resilient_r(spec, r.weights), rel=1e-10)
    assert r.lower_bound.status == "certified"
    assert 0 < r.lower_bound.value <= r.resilient_value
    assert r.lower_bound.value <= best  # the bound is below the brute-force optimum
    assert r.gap == pytest.approx(1 - r.lower_bound.value / r.resilient_value, rel=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("candidates, budget, ceiling", [("band:7:2", 16.0, "stability"), ("band:7:2", 40.0, 12.0),
                                                       ("band:7:2", 1e-4, "stability")])
def test_bound_below_200_random_feasible_designs(candidates, budget, ceiling):
    """The certified bound at the resilient design against R of random feasible designs (full recomputation).

    The second case has a binding ceiling (the bound's ceiling multiplier is used). The third is a tiny
    budget, where the minorants are proven on ``[ell, 2 budget]`` (before: no minorant, status failed).
    """
    spec = make_spec(candidates, ceiling=ceiling)
    sc = failure_scenarios(spec)
    r = minimize_resilient_risk(spec, budget=budget)
    bound = r.lower_bound
    assert bound.status == "certified" and bound.value <= r.resilient_value
    rng = np.random.default_rng(7)
    designs = [random_weights(spec, budget, rng) for _ in range(200)]
    designs[0] = uniform_weights(spec, budget)
    lowest = np.inf
    for w in designs:
        assert float(np.linalg.eigvalsh(spec.laplacian(w))[-1]) <= spec.ceiling * (1 + 1e-12)
        ss = scenario_spectra(spec, w, sc)
        value = float(np.sqrt(ss.worst))
        lowest = min(lowest, value)
        assert value >= bound.value
    assert naive_resilient_r(spec, designs[0]) == pytest.approx(float(np.sqrt(scenario_spectra(spec, designs[0], sc).worst)),
                                                       rel=1e-10)
    assert lowest >= r.resilient_value * (1 - 1e-9)  # and none beats the design


def test_after_failure_sigma_is_a_full_recomputation_and_beats_the_baselines():
    spec = make_spec("band:8:2")
    r = minimize_resilient_risk(spec, budget=20.0, lower_bound=False)
    p = spec.params
    graph = r.graph
    naive = []
    for i in range(len(graph.weights)):
        keep = np.arange(len(graph.weights)) != i
        naive.append(float(np.max(rc.steady_state(rc.PlatoonGraph(graph.n, graph.edges[keep], graph.weights[keep]),
                                                  tau=p.tau, beta=p.beta, g=p.g).sigma)))
    assert r.sigma_max_after_failure == pytest.approx(max(naive), rel=1e-12)
    assert r.sigma_max == pytest.approx(float(np.max(rc.steady_state(graph, tau=p.tau, beta=p.beta).sigma)), rel=1e-12)
    assert r.worst_failure.sigma_max == r.sigma_max_after_failure
    # never worse than the risk-minimal and the uniform design on R
    assert r.resilient_value <= naive_resilient_r(spec, r.riskmin.weights) * (1 + 1e-12)
    assert r.resilient_value <= naive_resilient_r(spec, uniform_weights(spec, 20.0)) * (1 + 1e-12)
    # the price of resilience and the risk-minimal design's own worst failure
    assert r.price_of_resilience == pytest.approx(r.sigma_max / r.riskmin.sigma_max, rel=1e-12)
    assert r.price_of_resilience >= 1 - 1e-6  # the risk-minimal design minimises sigma_max (locally)
    assert r.riskmin_worst_failure.sigma_max == pytest.approx(max(naive_resilient_r(spec, r.riskmin.weights),
                                                                  r.riskmin.sigma_max), rel=1e-10)
    assert r.riskmin_worst_failure.sigma_max > r.sigma_max_after_failure  # what resilience fixes
    d = r.to_dict()
    for key in ("sigma_max", "sigma_max_after_failure", "worst_failure", "lower_bound", "gap",
                "price_of_resilience", "riskmin_worst_failure", "failures"):
        assert key in d


def test_bound_on_a_ring_is_valid_and_without_multipliers():
    """The bound at uniform weights on a ring (fitted KKT multipliers) below 200 random designs' R."""
    spec = make_spec("cycle:5")
    sc = failure_scenarios(spec)
    w = uniform_weights(spec, 10.0)
    b = resilient_lower_bound(spec, 10.0, sc, w, trivial_edges=1)
    assert b.status == "certified" and b.multipliers == "kkt"
    assert 0 < b.value <= b.reference_value
    assert b.trivial_value is not None and b.trivial_value <= b.value
    rng = np.random.default_rng(0)
    for _ in range(200):
        x = random_weights(spec, 10.0, rng)
        assert float(np.sqrt(scenario_spectra(spec, x, sc).worst)) >= b.value


@pytest.mark.slow
def test_bounded_weights_and_fixed_edges():
    """Finite upper bounds (the engine's box mode) and a fixed edge that can fail too: feasible, exact, no worse."""
    spec = make_spec("band:6:2", max_weight=1.4, fixed=[(0, 1, 1.0)])
    budget = 9.0
    r = minimize_resilient_risk(spec, budget=budget, lower_bound=False, random_starts=0)
    assert np.all(r.weights <= 1.4 + 1e-12) and np.all(r.weights >= 0)
    assert float(r.weights.sum()) + spec.fixed_sum <= budget * (1 + 1e-12)
    assert r.resilient_value == pytest.approx(naive_resilient_r(spec, r.weights), rel=1e-10)  # the fixed link's failure counts
    assert any(f.edge == (0, 1) for f in r.contingency.failures)
    assert r.resilient_value <= naive_resilient_r(spec, uniform_weights(spec, budget)) * (1 + 1e-12)


def _two_edge_connected(n, p, seed):
    """A random graph on n vehicles with every link in a cycle (no bridge) and random weights."""
    import networkx as nx

    rng = np.random.default_rng(seed)
    for _ in range(200):
        g = nx.gnp_random_graph(n, p, seed=int(rng.integers(1 << 31)))
        if nx.is_connected(g) and not any(True for _ in nx.bridges(g)):
            edges = np.array(sorted(g.edges()))
            return rc.PlatoonGraph(n, edges, rng.uniform(0.3, 3.0, len(edges)))
    raise AssertionError("no bridgeless graph drawn")


@pytest.mark.parametrize("n, p, seed", [(16, 0.3, 0), (22, 0.2, 1), (30, 0.15, 2)])
def test_expansion_spectra_against_full_recomputation(n, p, seed):
    """The engine's evaluation (F from the certified expansion) against contingency(method="full"): every failure's
    worst sigma and the nominal one, on random bridgeless graphs; and its gradient against the exact one."""
    from netdesign.design.resilient.scenarios import EXPANSION_MIN_VALUES

    graph = _two_edge_connected(n, p, seed)
    spec = make_spec(graph)
    sc = failure_scenarios(spec)
    assert len(sc) * (n - 1) >= EXPANSION_MIN_VALUES  # the expansion is used, not the exact fall-back
    ss = scenario_spectra(spec, graph.weights, sc, expansion=True)
    full = rc.contingency(graph, method="full")
    worst = {f.edge: f.sigma_max for f in full.failures}
    np.testing.assert_allclose(float(np.sqrt(ss.variance[0].max())), full.nominal_sigma_max, rtol=1e-9, atol=0)
    got = {s.edge: float(np.sqrt(ss.variance[i].max())) for i, s in enumerate(sc) if s.edge is not None}
    assert set(got) == set(worst)
    for edge, value in got.items():
        assert value == pytest.approx(worst[edge], rel=1e-9, abs=0)
    exact = scenario_spectra(spec, graph.weights, sc)
    pi = np.random.default_rng(seed).uniform(size=ss.variance.shape)
    np.testing.assert_allclose(ss.weighted_gradient(spec, pi), exact.weighted_gradient(spec, pi), rtol=1e-6,
                               atol=1e-9 * float(np.abs(exact.weighted_gradient(spec, pi)).max()))


@pytest.mark.slow
def test_descent_certificate_valid_and_no_weaker():
    """The second-order certificate (rows minimised by SLSQP, tangents there) against the tangent certificate
    alone at the same reference, and against R of 200 random feasible designs (full recomputation)."""
    spec = make_spec("band:6:2")
    sc = failure_scenarios(spec)
    budget = 12.0
    r = minimize_resilient_risk(spec, budget=budget, lower_bound=False, random_starts=0)
    w, pi = r.weights, None
    plain = resilient_lower_bound(spec, budget, sc, w, multipliers=pi, trivial_edges=0, descent=0)
    second = resilient_lower_bound(spec, budget, sc, w, multipliers=pi, trivial_edges=0)
    early = resilient_lower_bound(spec, budget, sc, w, multipliers=pi, trivial_edges=0, descent=1e-9)  # stopped
    assert plain.status == second.status == early.status == "certified"
    assert second.scenario_value >= plain.scenario_value * (1 - 1e-12)
    assert early.scenario_value >= plain.scenario_value * (1 - 1e-12)
    assert second.scenario_value > plain.scenario_value * (1 + 1e-3)  # it tightens here
    rng = np.random.default_rng(11)
    for _ in range(200):
        x = random_weights(spec, budget, rng)
        assert float(np.sqrt(scenario_spectra(spec, x, sc).worst)) >= max(second.value, early.value)
    assert second.value <= r.resilient_value


def test_per_failure_route_is_off_by_default():
    """The per-failure route adds a risk_lower_bound per failure; by default it does not run (it failed on
    band:20:3 / 60 at 7-20 s a failure, and its value is capped by the reduced optima, below the scenario
    bound)."""
    spec = make_spec("cycle:4")
    sc = failure_scenarios(spec)
    w = uniform_weights(spec, 8.0)
    default = resilient_lower_bound(spec, 8.0, sc, w, rounds=0, descent=0)
    assert default.status == "certified"
    assert default.trivial_status == "not run" and default.trivial_value is None and default.trivial_edges == ()
    assert default.to_dict()["trivial_status"] == "not run"
    with pytest.raises(rc.InvalidParameterError, match="trivial_edges must be an integer >= 0"):
        resilient_lower_bound(spec, 8.0, sc, w, trivial_edges=-1)


@pytest.mark.slow
def test_per_failure_route_reports_its_failure():
    """Asked for on band:6:2 (where the reduced problems' risk bound fails), the route says so (status
    ``failed``, value None) instead of reporting 0.0 as its value; the bound is the scenario bound alone."""
    spec = make_spec("band:6:2")
    sc = failure_scenarios(spec)
    w = uniform_weights(spec, 12.0)
    default = resilient_lower_bound(spec, 12.0, sc, w, rounds=0, descent=0)
    asked = resilient_lower_bound(spec, 12.0, sc, w, rounds=0, descent=0, trivial_edges=1, time_limit=1.0)
    assert asked.trivial_status == "failed" and asked.trivial_value is None and len(asked.trivial_edges) == 1
    assert "per-failure bound failed" in asked.message
    assert asked.value == default.value  # the scenario bound alone
    assert asked.to_dict()["trivial_status"] == "failed"
