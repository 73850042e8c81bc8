"""The sparse exact risk (pair coordinates + certified expansion of f) against closed forms and the dense method."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import risk_core as rc
from risk_core.expansion import certified_expansion
from risk_core.extreme_eigenvalues import spectrum_enclosure
from risk_core.sparse_statistics import _band_of_m, _band_to_sparse, pair_structure_problem

TAU, BETA = 0.01, 1 / 3
C1 = TAU**3 / (2 * math.pi)


def _path_closed_form(n: int, w: float, block: int = 500) -> np.ndarray:
    """Uniform path: lambda_k = 2w(1 - cos(pi k / n)), (e~_p^T q_k)^2 = (8/n) sin^2(pi k (p+1) / n) sin^2(pi k / 2n).

    ``lambda_k = 4 w sin^2(pi k / 2n)``: the cosine form loses 1e-9 to cancellation at k = 1, n = 10^4.
    """
    k = np.arange(1, n)
    lam = 4 * w * np.sin(np.pi * k / (2 * n)) ** 2
    weight_k = (8.0 / n) * np.sin(np.pi * k / (2 * n)) ** 2 * rc.delay_integral(lam * TAU, BETA * TAU)
    out = np.empty(n - 1)
    for start in range(0, n - 1, block):
        p = np.arange(start, min(start + block, n - 1))
        out[p] = C1 * (np.sin(np.pi * np.outer(p + 1, k) / n) ** 2) @ weight_k
    return out


def _ring_closed_form(n: int, w: float) -> float:
    """Uniform ring (circulant): every pair has sigma^2 = c1 sum_k (4/n) sin^2(pi k / n) f(2w(1 - cos(2 pi k / n)) tau)."""
    k = np.arange(1, n)
    lam = 4 * w * np.sin(np.pi * k / n) ** 2
    return float(C1 * np.sum(4.0 / n * np.sin(np.pi * k / n) ** 2 * rc.delay_integral(lam * TAU, BETA * TAU)))


def _line_geometric(n: int, radius: float, seed: int) -> list[tuple[int, int, float]]:
    """Vehicles at random positions on a road (numbered in order), linked within ``radius``, random weights."""
    rng = np.random.default_rng(seed)
    x = np.sort(rng.uniform(0, n, n))
    edges = [(i, j, float(rng.uniform(0.5, 2.0))) for i in range(n) for j in range(i + 1, min(n, i + 30))
             if x[j] - x[i] <= radius]
    edges += [(i, i + 1, 1.0) for i in range(n - 1) if x[i + 1] - x[i] > radius]  # keep it connected
    return edges


@pytest.mark.parametrize("w", [1.0, 3.0])
def test_path_every_pair_against_the_closed_form_n2000(w):
    g = rc.graph_from_spec("path:2000", weight=w)
    s = rc.steady_state(g, tau=TAU, beta=BETA)  # auto: sparse from 1500 vehicles
    exact = _path_closed_form(2000, w)
    assert s.method == "sparse" and 0 < s.error_bound <= 1e-10
    # the printed claim 'proven relative error of sigma_j^2 <= error_bound' (2.3e-11), plus 1e-11 for the rounding
    # of both sides (the test's tolerance was 1e-9: 40 times the claim, so a broken bound could not fail it)
    np.testing.assert_allclose(s.variance, exact, rtol=s.error_bound + 1e-11, atol=0)


def test_ring_every_pair_against_the_closed_form_n2000():
    s = rc.steady_state("pcycle:2000:2", tau=TAU, beta=BETA, method="sparse")
    assert 0 < s.error_bound <= 1e-10
    np.testing.assert_allclose(s.variance, _ring_closed_form(2000, 1.0), rtol=s.error_bound + 1e-11, atol=0)


@pytest.mark.slow
def test_path_and_ring_every_pair_against_the_closed_form_n10000():
    s = rc.steady_state("path:10000", tau=TAU, beta=BETA)  # auto picks the sparse method
    assert s.method == "sparse"
    np.testing.assert_allclose(s.variance, _path_closed_form(10000, 1.0), rtol=1e-9, atol=0)
    s = rc.steady_state("pcycle:10000:2", tau=TAU, beta=BETA)
    assert s.method == "sparse"
    np.testing.assert_allclose(s.variance, _ring_closed_form(10000, 1.0), rtol=1e-9, atol=0)


@pytest.mark.parametrize("spec, seed", [("band:400:5", 1), ("band:300:3", 2), ("pcycle:500:4", 3)])
def test_sparse_equals_dense_on_random_weighted_graphs(spec, seed):
    g = rc.with_random_weights(rc.graph_from_spec(spec), 0.3, 3.0, seed=seed)
    s = rc.steady_state(g, tau=TAU, beta=BETA, method="sparse")
    d = rc.steady_state(g, tau=TAU, beta=BETA, method="dense")
    np.testing.assert_allclose(s.variance, d.variance, rtol=1e-9, atol=0)
    assert s.stability.message == d.stability.message


def test_sparse_equals_dense_on_a_road_geometric_graph():
    edges = _line_geometric(600, 6.0, seed=4)
    s = rc.steady_state(edges, tau=0.05, beta=0.5, g=2.0, method="sparse")
    d = rc.steady_state(edges, tau=0.05, beta=0.5, g=2.0, method="dense")
    np.testing.assert_allclose(s.variance, d.variance, rtol=1e-9, atol=0)


def test_pair_coordinate_identities_against_the_pseudoinverse():
    """D L^+ D^T = M^{-1} and D L^{+2} D^T = (M T M)^{-1}, with long edges (the Woodbury part) too."""
    g = rc.with_random_weights(rc.graph_from_spec("pcycle:40:4"), 0.5, 2.0, seed=5)
    pinv = np.linalg.pinv(g.laplacian())
    n = g.n
    d = np.zeros((n - 1, n))
    d[np.arange(n - 1), np.arange(1, n)], d[np.arange(n - 1), np.arange(n - 1)] = 1.0, -1.0
    band, _, long_uv, long_w = _band_of_m(g)
    m = _band_to_sparse(band).toarray()
    for (u, v), w in zip(long_uv, long_w):
        c = np.zeros(n - 1)
        c[u:v] = 1.0
        m += w * np.outer(c, c)
    t = d @ d.T
    np.testing.assert_allclose(d @ pinv @ d.T, np.linalg.inv(m), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(d @ pinv @ pinv @ d.T, np.linalg.inv(m @ t @ m), rtol=1e-8, atol=1e-10)
    s = rc.steady_state(g, method="sparse")
    np.testing.assert_allclose(s.variance, rc.steady_state(g, method="dense").variance, rtol=1e-9)


def test_spectrum_enclosure_contains_the_dense_extremes():
    for seed in range(2):
        g = rc.with_random_weights(rc.graph_from_spec("band:300:4"), 0.2, 5.0, seed=seed)
        lam = np.linalg.eigvalsh(g.laplacian())
        c = spectrum_enclosure(g.laplacian_sparse())
        slack = 1e-14 * lam[-1]  # the dense eigenvalues' own rounding
        assert c.lambda2_low <= lam[1] + slack and lam[1] <= c.lambda2_high + slack
        assert c.lambda_max_low <= lam[-1] + slack and lam[-1] <= c.lambda_max_high + slack
        assert c.lambda_max_high - c.lambda_max_low <= 2e-6 * lam[-1]  # top_rtol = 1e-6 of the upper end


def test_disconnected_sparse_graph_gives_the_dense_messages():
    edges = [(i, i + 1, 1.0) for i in range(150)] + [(i, i + 1, 2.0) for i in range(151, 399)] + [(151, 153, 1.0)]
    s = rc.steady_state(edges, method="sparse")
    d = rc.steady_state(edges, method="dense")
    assert s.stability.message == d.stability.message and not s.stability.stable
    assert s.pair_notes == d.pair_notes and s.n_components == d.n_components == 2
    finite = np.isfinite(d.sigma)
    assert np.array_equal(finite, np.isfinite(s.sigma)) and not finite[150]
    np.testing.assert_allclose(s.variance[finite], d.variance[finite], rtol=1e-9)


def test_unstable_sparse_graph_gives_the_dense_messages():
    g = rc.graph_from_spec("band:300:3", weight=30.0)  # lambda_n about 300 > ceiling 156.9
    s = rc.steady_state(g, method="sparse")
    d = rc.steady_state(g, method="dense")
    assert s.stability.message == d.stability.message
    assert s.pair_notes == d.pair_notes and np.all(np.isinf(s.sigma))
    r = rc.assess_risk(g, method="sparse")
    assert not r.stable and r.to_dict()["method"]["name"] == "sparse"


def test_sparse_report_has_bounds_and_refuses_the_covariance():
    g = rc.with_random_weights(rc.graph_from_spec("band:400:5"), 2.0, 6.0, seed=8)
    r = rc.assess_risk(g, method="sparse")
    dense = rc.assess_risk(g, method="dense")
    assert r.steady.method == "sparse"
    for a, b in zip(r.pairs, dense.pairs):
        assert a.sigma == pytest.approx(b.sigma, rel=1e-9)
        for m in ("var", "cvar", "evar"):  # d/t - c amplifies sigma's rounding where t = d - k sigma is small
            assert getattr(a, m) == pytest.approx(getattr(b, m), rel=1e-6)
    assert r.bounds.theorem_valid == dense.bounds.theorem_valid
    assert r.bounds.upper == pytest.approx(dense.bounds.upper, rel=1e-5)
    assert r.bounds.lower == pytest.approx(dense.bounds.lower, rel=1e-5)
    assert r.bounds.spectrum_lower <= dense.bounds.spectrum_lower * (1 + 1e-9)  # valid, maybe weaker
    with pytest.raises(rc.InvalidParameterError, match="method='dense'"):
        r.steady.covariance()


def test_bad_method_and_inapplicable_graph_are_one_line_errors():
    with pytest.raises(rc.InvalidParameterError, match="method must be one of auto, dense, sparse, got 'fast'"):
        rc.steady_state("path:5", method="fast")
    g = rc.graph_from_spec("geometric:200:8:1")
    assert pair_structure_problem(g)
    with pytest.raises(rc.InvalidParameterError, match="method='sparse' does not apply"):
        rc.steady_state(g, method="sparse")
    assert rc.steady_state(g).method == "dense"  # auto falls back


@pytest.fixture(scope="module")
def expansion():
    return certified_expansion(1e-3, 40.0, tau=TAU, beta=BETA)


def test_expansion_error_below_its_proven_bound_against_quadrature(expansion):
    """Near both ends and at random points; the float reference is itself accurate to about 1e-11."""
    from reference_quadrature import reference_f

    rng = np.random.default_rng(7)
    lo, hi = 1e-3, 40.0
    for lam in [lo, lo * 1.01, hi * 0.99, hi, *np.exp(rng.uniform(np.log(lo), np.log(hi), 3))]:
        ref = reference_f(lam * TAU, BETA * TAU)
        assert abs(float(expansion(lam)) / ref - 1) <= expansion.eta + 2e-11, lam
    assert expansion.eta <= 1e-10


@pytest.mark.slow
def test_expansion_error_below_its_proven_bound_against_40_digit_quadrature(expansion):
    """mpmath at 40 digits (its peak finder needs s1 >= 0.01 here): the upper end and two random points."""
    from reference_quadrature import reference_f_mp

    rng = np.random.default_rng(8)
    for lam in [40.0, *rng.uniform(1.0, 40.0, 2)]:
        ref = reference_f_mp(lam * TAU, BETA * TAU)
        assert abs(float(expansion(lam)) / ref - 1) <= expansion.eta, lam


@pytest.mark.parametrize("low", [2.4673953591341952e-08, 2.46739e-08, 2.467e-08, 3e-08])
def test_expansion_from_a_tiny_lambda_2_is_proven_and_holds(low):
    """path:20000 (lambda_2 = 2.47e-8) had no sparse method: at s = lambda tau = 2.5e-10 the slope
    h' = 2 s f + s^2 f' cancels two terms of 1e13 and came out 1.577-1.581 (exact 1.5796), so the convexity
    check failed for these lower ends (and passed by chance for others). The slope there now comes from the
    small-s1 form without the cancellation."""
    from reference_quadrature import reference_f

    from risk_core.delay_integral import small_s1_h_slope
    from risk_core.expansion import _node_values

    expansion = certified_expansion(low, 4.0, tau=TAU, beta=BETA)
    assert expansion is not None and expansion.eta <= 1e-10
    for lam in [low, 1.01 * low, 1e-4, 0.3, 4.0]:
        ref = reference_f(lam * TAU, BETA * TAU)
        assert abs(float(expansion(lam)) / ref - 1) <= expansion.eta + 2e-11, lam
    s2 = BETA * TAU
    _, dh, _, dh_err = _node_values(np.array([low * TAU, 1e-3]), s2, rc.stability_limit_s1(s2))
    assert dh[0] == small_s1_h_slope(s2) and dh_err[0] < 1e-7 * dh[0]
    step = 1e-4  # the slope of h = s^2 f from the reference between 0 and 1e-4 (h is smooth at 0)
    secant = (step**2 * reference_f(step, s2) - (low * TAU) ** 2 * reference_f(low * TAU, s2)) / (step - low * TAU)
    assert abs(secant - dh[0]) < 1e-4 * dh[0]


def test_expansion_declines_too_close_to_the_ceiling():
    ceiling = rc.stability_ceiling(5.0, 0.1)
    assert certified_expansion(1e-3, 0.99 * ceiling, tau=0.1, beta=5.0) is None
    assert certified_expansion(1e-3, 1.01 * ceiling, tau=0.1, beta=5.0) is None


@pytest.mark.slow
def test_cli_method_option_and_json_keys():
    base = [sys.executable, "-m", "netdesign.cli", "risk", "--graph", "band:300:3", "--json"]
    out = {m: json.loads(subprocess.run(base + ["--method", m], capture_output=True, text=True, check=True).stdout)
           for m in ("dense", "sparse")}
    assert set(out["dense"]) == set(out["sparse"])
    assert out["sparse"]["method"]["name"] == "sparse" and out["dense"]["method"]["error_bound_variance"] == 0.0
    assert 0 < out["sparse"]["method"]["error_bound_variance"] <= 1e-10
    sig = np.array([p["sigma"] for p in out["sparse"]["pairs"]])
    np.testing.assert_allclose(sig, [p["sigma"] for p in out["dense"]["pairs"]], rtol=1e-9)



def test_certified_extremes_enclose_the_path_spectrum_without_slack():
    """The upper end of lambda_2 and the lower end of lambda_n were the bare Rayleigh quotients: on path:401 to
    path:458 the true lambda_2 lay above lambda2_high in 13 of 20 cases (by up to 1.9e-14 relative)."""
    import mpmath

    from risk_core.extreme_eigenvalues import certified_extremes

    mpmath.mp.dps = 30
    for n in range(401, 413):
        c = certified_extremes(rc.graph_from_spec(f"path:{n}").laplacian_sparse())
        assert c.method == "sparse"
        lam2 = 4 * mpmath.sin(mpmath.pi / (2 * n)) ** 2
        lamn = 4 * mpmath.cos(mpmath.pi / (2 * n)) ** 2
        assert c.lambda2_low <= lam2 <= c.lambda2_high and c.lambda_max_low <= lamn <= c.lambda_max_high, n
        assert all(type(getattr(c, k)) is float for k in ("lambda2_low", "lambda2_high", "lambda_max_low",
                                                           "lambda_max_high"))
