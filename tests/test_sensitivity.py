"""The exact gradient of the pair variances against central differences of risk_core's sigma."""

from __future__ import annotations

import numpy as np
import pytest

import risk_core as rc
from risk_core.sensitivity import divided_differences, variance_gradient


def _sigma2(n: int, edges: np.ndarray, w: np.ndarray, extra: list[tuple[int, int, float]] = (), **kw) -> np.ndarray:
    """sigma_j**2 from risk_core.steady_state of the Laplacian: independent of the gradient code."""
    lap = np.zeros((n, n))
    for (u, v), x in zip([tuple(e) for e in edges] + [(u, v) for u, v, _ in extra],
                         list(w) + [x for *_, x in extra], strict=True):
        lap[u, u] += x
        lap[v, v] += x
        lap[u, v] -= x
        lap[v, u] -= x
    return rc.steady_state(lap, **kw).sigma ** 2


def _central(n, edges, w, extra=(), **kw) -> np.ndarray:
    out = np.zeros((n - 1, w.size))
    for e in range(w.size):
        h = 1e-5 * max(w[e], 1.0)
        up, dn = w.copy(), w.copy()
        up[e] += h
        dn[e] -= h
        out[:, e] = (_sigma2(n, edges, up, extra, **kw) - _sigma2(n, edges, dn, extra, **kw)) / (2 * h)
    return out


@pytest.mark.parametrize("spec, weights", [
    ("complete:5", "unit"),      # lambda = 5 four times: the divided differences all sit on the diagonal
    ("cycle:6", "unit"),         # pairs of repeated eigenvalues
    ("cycle:7", "random"),
    ("band:8:3", "random"),
    ("path:6", "random"),
])
def test_gradient_matches_central_differences(spec, weights):
    g = rc.graph_from_spec(spec)
    w = g.weights if weights == "unit" else np.random.default_rng(1).uniform(0.5, 1.5, g.weights.size)
    vg = variance_gradient(g.n, g.edges, w)
    fd = _central(g.n, g.edges, w)
    np.testing.assert_allclose(vg.gradient, fd, rtol=0, atol=1e-6 * np.abs(fd).max())
    np.testing.assert_allclose(vg.variance, _sigma2(g.n, g.edges, w), rtol=1e-12, atol=0)


def test_gradient_beyond_the_monotone_ceiling_and_with_fixed_edges():
    # weights of ~30.4 on the complete graph put lambda_n ~ 153 > lambda* = 151.4: f increases there
    base = rc.graph_from_spec("complete:5")
    w = np.random.default_rng(2).uniform(30.3, 30.5, base.weights.size)
    extra = [(0, 4, 0.4)]  # a fixed weight on top of the free edge (0, 4), through the Laplacian
    lap = np.zeros((5, 5))
    lap[0, 0] = lap[4, 4] = 0.4
    lap[0, 4] = lap[4, 0] = -0.4
    vg = variance_gradient(5, base.edges, w, extra_laplacian=lap, tau=0.01, beta=1 / 3)
    assert vg.eigenvalues[-1] > rc.monotone_ceiling(1 / 3, 0.01)
    fd = _central(5, base.edges, w, extra)
    assert np.any(fd > 0)  # the ceiling side: more weight can raise a variance
    np.testing.assert_allclose(vg.gradient, fd, rtol=0, atol=1e-6 * np.abs(fd).max())


def test_other_parameters_and_pair_subset():
    g = rc.graph_from_spec("band:7:2")
    w = np.random.default_rng(3).uniform(0.5, 2.0, g.weights.size)
    kw = {"tau": 0.05, "beta": 2.0, "g": 0.7}
    vg = variance_gradient(g.n, g.edges, w, pairs=np.array([0, 3]), **kw)
    fd = _central(g.n, g.edges, w, **kw)
    np.testing.assert_allclose(vg.gradient[[0, 3]], fd[[0, 3]], rtol=0, atol=1e-6 * np.abs(fd).max())
    assert np.all(vg.gradient[[1, 2, 4, 5]] == 0.0)


def test_divided_differences_near_equal_points():
    # F(x) = 1/x^2: (F(a) - F(b)) / (a - b) = -(a + b) / (a^2 b^2) exactly
    a = 3.0
    for h in (1e-3, 1e-7, 1e-12, 0.0):
        lam = np.array([a, a + h])
        gamma = divided_differences(lam, lam**-2.0, -2.0 * lam**-3.0)
        exact = -(lam[0] + lam[1]) / (lam[0] ** 2 * lam[1] ** 2)
        np.testing.assert_allclose(gamma[0, 1], exact, rtol=1e-9, atol=0)
        np.testing.assert_allclose(np.diag(gamma), -2.0 * lam**-3.0, rtol=1e-15, atol=0)


def test_unstable_and_disconnected_give_inf():
    g = rc.graph_from_spec("complete:4")
    vg = variance_gradient(4, g.edges, np.full(6, 100.0))  # lambda = 400 > stability ceiling 157
    assert np.all(np.isinf(vg.variance)) and np.all(np.isnan(vg.gradient))
    vg = variance_gradient(4, np.array([[0, 1], [2, 3]]), np.array([1.0, 1.0]))
    assert np.all(np.isinf(vg.variance))


def test_bad_input():
    with pytest.raises(rc.InvalidParameterError, match="one entry per edge"):
        variance_gradient(3, np.array([[0, 1]]), np.array([1.0, 2.0]))
    with pytest.raises(rc.InvalidParameterError, match="weights must be >= 0"):
        variance_gradient(3, np.array([[0, 1], [1, 2]]), np.array([1.0, -2.0]))
    with pytest.raises(rc.InvalidParameterError, match="tau must be positive"):
        variance_gradient(3, np.array([[0, 1], [1, 2]]), np.array([1.0, 2.0]), tau=0.0)


@pytest.mark.parametrize("spec", ["complete:6", "cycle:8", "band:12:3", "path:9"])
def test_weighted_gradient_is_the_weighted_sum_of_the_jacobian(spec):
    """The O(n^3) congruence against the per-pair Daleckii-Krein rows (repeated eigenvalues included)."""
    from risk_core.sensitivity import pair_spectrum

    g = rc.graph_from_spec(spec)
    rng = np.random.default_rng(7)
    w = g.weights if spec.startswith(("complete", "cycle")) else rng.uniform(0.5, 1.5, g.weights.size)
    full = variance_gradient(g.n, g.edges, w).gradient
    ps = pair_spectrum(g.n, g.edges, w)
    for p in (rng.uniform(0, 1, g.n - 1), np.eye(g.n - 1)[2], rng.normal(size=g.n - 1)):
        np.testing.assert_allclose(ps.weighted_gradient(g.edges, p), p @ full, rtol=1e-9,
                                   atol=1e-12 * np.abs(full).max())


def test_weighted_gradient_against_central_differences_near_equal_eigenvalues():
    """Weights 1 +- 1e-9 on a cycle: near-equal eigenvalue pairs, checked against finite differences."""
    from risk_core.sensitivity import pair_spectrum

    g = rc.graph_from_spec("cycle:7")
    w = 1.0 + 1e-9 * np.random.default_rng(3).normal(size=g.weights.size)
    p = np.random.default_rng(4).uniform(0, 1, g.n - 1)
    fd = p @ _central(g.n, g.edges, w)
    got = pair_spectrum(g.n, g.edges, w).weighted_gradient(g.edges, p)
    np.testing.assert_allclose(got, fd, rtol=0, atol=1e-6 * np.abs(fd).max())
