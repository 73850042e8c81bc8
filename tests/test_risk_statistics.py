"""Steady-state statistics against closed forms and a naive implementation of eq. (steady_state_var)."""

import math

import networkx as nx
import numpy as np
import pytest
from reference_quadrature import reference_f

import risk_core as rc


def _naive_sigma2(laplacian, tau, beta, g):
    """Straight from the paper: sigma_j^2 = c1 sum_{k>=2} (e~_j^T q_k)^2 f(lambda_k tau, beta tau), f by quadrature."""
    n = laplacian.shape[0]
    lam, q = np.linalg.eigh(laplacian)
    c1 = g**2 * tau**3 / (2 * math.pi)
    out = []
    for j in range(n - 1):
        e = np.zeros(n)
        e[j + 1], e[j] = 1.0, -1.0
        out.append(c1 * sum((e @ q[:, k]) ** 2 * reference_f(lam[k] * tau, beta * tau) for k in range(1, n)))
    return np.array(out)


@pytest.mark.parametrize("w", [0.5, 1.0, 30.0])
def test_two_vehicles(w, case):
    s = rc.steady_state([(0, 1, w)], tau=case["tau"], beta=case["beta"], g=case["g"])
    c1 = case["g"] ** 2 * case["tau"] ** 3 / (2 * math.pi)
    assert s.sigma[0] ** 2 == pytest.approx(2 * c1 * reference_f(2 * w * case["tau"], case["beta"] * case["tau"]), rel=1e-9)


def test_against_naive_formula_random_weights():
    g = rc.with_random_weights(rc.graph_from_spec("pcycle:7:4"), 0.8, 1.2, seed=3)
    s = rc.steady_state(g, tau=0.05, beta=0.5, g=2.0)
    np.testing.assert_allclose(s.sigma**2, _naive_sigma2(g.laplacian(), 0.05, 0.5, 2.0), rtol=1e-9, atol=0)


def test_complete_graph_closed_form_covariance():
    """Uniform complete graph: every nonzero eigenvalue is n w, so Sigma = c1 f(n w tau, beta tau) D^T (I - J/n) D."""
    n, w, tau, beta = 6, 1.5, 0.02, 0.4
    s = rc.steady_state(rc.graph_from_spec(f"complete:{n}", weight=w), tau=tau, beta=beta, g=1.0)
    c1 = tau**3 / (2 * math.pi)
    f = reference_f(n * w * tau, beta * tau)
    d = np.zeros((n, n - 1))
    for j in range(n - 1):
        d[j, j], d[j + 1, j] = -1.0, 1.0
    expected = c1 * f * d.T @ (np.eye(n) - np.ones((n, n)) / n) @ d  # = c1 f * (2 on diagonal, -1 off by one)
    np.testing.assert_allclose(s.covariance(), expected, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(np.diag(s.covariance()), s.variance, rtol=1e-12)


def test_every_graph_form_gives_the_same_answer():
    g = rc.with_random_weights(rc.graph_from_spec("band:6:2"), seed=1)
    lap = g.laplacian()
    adj = np.diag(np.diag(lap)) - lap
    forms = [g, lap, adj, g.to_networkx(), g.edge_list(), [list(e) for e in g.edge_list()]]
    sig = [rc.steady_state(f).sigma for f in forms]
    for s in sig[1:]:
        np.testing.assert_allclose(s, sig[0], rtol=1e-12)
    ng = nx.Graph()
    ng.add_edges_from([(0, 1), (1, 2)])
    np.testing.assert_allclose(rc.steady_state(ng).sigma, rc.steady_state("path:3").sigma, rtol=1e-12)


def test_disconnected_graph_pairs_across_components_are_infinite():
    # components {0, 1} and {2, 3, 4}: pair 2 (vehicles 1, 2) straddles them
    s = rc.steady_state([(0, 1, 1.0), (2, 3, 1.0), (3, 4, 2.0)], tau=0.01, beta=1 / 3)
    assert not s.stability.stable and "components" in s.stability.message
    assert math.isinf(s.sigma[1]) and "different connected components" in s.pair_notes[1]
    # pairs inside a component have the stationary law of that component alone
    alone = rc.steady_state([(0, 1, 1.0), (1, 2, 2.0)], tau=0.01, beta=1 / 3)
    np.testing.assert_allclose(s.sigma[2:], alone.sigma, rtol=1e-9)
    assert s.sigma[0] == pytest.approx(rc.steady_state([(0, 1, 1.0)]).sigma[0], rel=1e-9)
    assert not np.any(np.isnan(s.covariance()))


def test_isolated_vehicle():
    s = rc.steady_state(rc.as_graph([(0, 1, 1.0)], n=3))
    assert math.isfinite(s.sigma[0]) and math.isinf(s.sigma[1])


def test_unstable_spectrum_gives_infinite_variance():
    ceiling = rc.stability_ceiling(1 / 3, 0.01)
    s = rc.steady_state(rc.graph_from_spec("complete:4", weight=ceiling / 4 * 1.01))  # lambda = 4 w > ceiling
    assert not s.stability.stable
    assert s.stability.first_unstable_index == 2
    assert np.all(np.isinf(s.sigma)) and all("unstable" in note for note in s.pair_notes)
    rep = rc.assess_risk(rc.graph_from_spec("complete:4", weight=ceiling / 4 * 1.01))
    assert not rep.stable and all(math.isinf(p.evar) for p in rep.pairs)


def test_sum_of_squared_projections_is_two():
    g = rc.with_random_weights(rc.graph_from_spec("pcycle:9:4"), seed=2)
    s = rc.steady_state(g)
    np.testing.assert_allclose((s._modes[:, 1:] ** 2).sum(axis=1), 2.0, rtol=1e-12)


def test_large_platoon_runs_and_is_finite():
    s = rc.steady_state("band:300:5")
    assert s.stability.stable and np.all(np.isfinite(s.sigma))
    # interior pairs of a long uniform band platoon are nearly identical
    assert s.sigma[150] == pytest.approx(s.sigma[149], rel=1e-3)
