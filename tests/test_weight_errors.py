"""Weight errors: exact robust stability, the certified worst-case bound against sampled perturbations, Monte Carlo."""

import numpy as np
import pytest

import risk_core as rc
import risk_core.weight_errors as we

CASE = rc.PlatoonParameters()


def _sigma_max(graph, delta, p=CASE):
    g = rc.PlatoonGraph(graph.n, graph.edges, graph.weights * (1 + delta))
    return float(np.max(rc.steady_state(g, tau=p.tau, beta=p.beta, g=p.g).sigma))


def test_robust_stability_is_exact():
    p = rc.PlatoonParameters()
    g = rc.with_random_weights(rc.graph_from_spec("pcycle:11:6"), seed=3)
    lam = np.linalg.eigvalsh(g.laplacian())
    rho_max = rc.stability_ceiling(p.beta, p.tau) / lam[-1] - 1
    g = rc.PlatoonGraph(g.n, g.edges, g.weights * (1 + rho_max) / 1.5)  # so that rho_max becomes 0.5
    rs = rc.robust_stability(g, 0.5 * (1 - 1e-9))
    assert rs.stable and rs.rho_max == pytest.approx(0.5, rel=1e-9)
    assert not rc.robust_stability(g, 0.5 * (1 + 1e-9)).stable
    # the worst perturbation delta = rho 1 is attained, and random ones stay inside the eigenvalue bands
    rng = np.random.default_rng(0)
    lam = np.linalg.eigvalsh(g.laplacian())
    for _ in range(50):
        delta = rng.uniform(-0.4, 0.4, len(g.weights))
        mu = np.linalg.eigvalsh(rc.PlatoonGraph(g.n, g.edges, g.weights * (1 + delta)).laplacian())
        assert np.all(mu[1:] <= 1.4 * lam[1:] * (1 + 1e-12)) and np.all(mu[1:] >= 0.6 * lam[1:] * (1 - 1e-12))
    assert rc.robust_stability(g, 0.4).delay_margin == pytest.approx(rc.mode_delay_margin(1.4 * lam[-1], p.beta))


def _sigma_max_fast(graph, delta, p=CASE):
    return float(np.sqrt(np.max(rc.pair_spectrum(graph.n, graph.edges, graph.weights * (1 + delta), tau=p.tau,
                                                 beta=p.beta, g=p.g).variance)))


@pytest.mark.parametrize("spec, rho", [("band:8:2", 0.2), pytest.param("pcycle:9:4", 0.1, marks=pytest.mark.slow),
                                       pytest.param("complete:6", 0.3, marks=pytest.mark.slow)])
def test_upper_bound_holds_at_sampled_perturbations_and_above_the_worst_found(spec, rho):
    g = rc.with_random_weights(rc.graph_from_spec(spec), seed=5)
    r = rc.worst_case_sigma(g, rho, starts=4, iterations=25)
    rng = np.random.default_rng(1)
    m = len(g.weights)
    samples = [rho * rng.choice([-1.0, 1.0], m) for _ in range(250)] + [rng.uniform(-rho, rho, m) for _ in range(250)]
    batch = np.sqrt(_batch_pair_variances(g, samples).max(axis=1))
    np.testing.assert_allclose(batch[[0, -1]], [_sigma_max_fast(g, samples[0]), _sigma_max_fast(g, samples[-1])],
                               rtol=1e-10)  # the batched helper against pair_spectrum
    worst_sampled = float(batch.max())
    assert worst_sampled <= r.sigma_upper
    assert r.sigma_found <= r.sigma_upper
    assert r.sigma_nominal <= r.sigma_found
    assert _sigma_max(g, r.delta_found) == pytest.approx(r.sigma_found, rel=1e-10)  # found is exact at delta_found
    assert np.all(np.abs(r.delta_found) <= rho)


def test_majorant_is_a_majorant_between_the_grid_points():
    """G_dec + G_inc >= F at 3000 random points of the interval (independent of the cell argument)."""
    p = rc.PlatoonParameters()
    g = rc.with_random_weights(rc.graph_from_spec("band:10:3"), seed=2)
    r = rc.worst_case_sigma(g, 0.2, p, starts=1, iterations=1)
    m = r.majorant
    a, b = m["interval"]
    x = np.random.default_rng(3).uniform(a, b, 3000)
    dec = m["constant"] + sum(c / (x + s) for c, s in zip(m["dec_coefficients"], m["dec_shifts"]))
    inc = m["inc_linear"] * x + sum(c / (q - x) for c, q in zip(m["inc_coefficients"], m["inc_poles"]))
    f = rc.delay_integral(x * p.tau, p.beta * p.tau)
    assert np.all(dec + inc >= f)
    assert all(c >= 0 for c in m["dec_coefficients"] + m["inc_coefficients"]) and m["inc_linear"] >= 0
    assert all(s > -a for s in m["dec_shifts"]) and all(q > b for q in m["inc_poles"])


def test_rho_zero_bound_is_close_to_the_exact_sigma():
    r = rc.worst_case_sigma("pcycle:11:4", 0.0, starts=1)
    assert r.sigma_found == pytest.approx(r.sigma_nominal, rel=1e-12)
    assert r.sigma_nominal <= r.sigma_upper <= 1.05 * r.sigma_nominal
    r = rc.worst_case_sigma("complete:11", 0.2)  # equal eigenvalues: uniform scaling delta = -rho 1 is the worst
    assert r.sigma_upper == pytest.approx(r.sigma_found, rel=1e-6)


def test_not_robustly_stable_has_an_infinite_bound():
    p = rc.PlatoonParameters()
    g = rc.graph_from_spec("complete:6", weight=0.9 * rc.stability_ceiling(p.beta, p.tau) / 6)
    r = rc.worst_case_sigma(g, 0.2, p)
    assert r.sigma_upper == np.inf and r.sigma_found == np.inf


def test_monte_carlo_is_seeded_and_exact_per_draw():
    g = rc.graph_from_spec("band:7:2")
    s = rc.weight_error_distribution(g, 0.2, draws=15, seed=9)
    rng = np.random.default_rng(9)
    again = [_sigma_max(g, rng.uniform(-0.2, 0.2, len(g.weights))) for _ in range(15)]
    assert np.allclose(s.samples, again, rtol=1e-12)
    for est, lo, hi in s.quantiles.values():
        assert lo <= est <= hi
    assert s.mean_low < s.mean < s.mean_high
    assert np.array_equal(rc.weight_error_distribution(g, 0.2, draws=15, seed=9).samples, s.samples)


def test_quantile_intervals_cover(monkeypatch):
    """The toolkit's order-statistic interval of the median covers it in about 95 % of 400 seeds, on draws of known
    law: the per-draw variance is replaced so that sigma = (delta_0 + rho) / (2 rho) ~ U(0, 1), median 0.5.

    (This test used to recompute the binomial ranks itself without calling the toolkit, so it could not fail; see
    also test_audit_quantile_intervals.py.)
    """
    monkeypatch.setattr(we, "_variance", lambda pg, delta, p: np.array([((delta[0] + 0.2) / 0.4) ** 2]))
    hits = 0
    for seed in range(400):
        est, lo, hi = rc.weight_error_distribution("path:3", 0.2, draws=60, seed=seed, quantiles=(0.5,)).quantiles[0.5]
        hits += lo <= 0.5 <= hi
    assert hits >= 0.92 * 400


@pytest.mark.parametrize("rho", [-0.1, 1.0, 2.0, float("nan"), "0.1"])
def test_bad_rho(rho):
    with pytest.raises(rc.InvalidParameterError, match="rho"):
        rc.worst_case_sigma("path:3", rho)
    with pytest.raises(rc.InvalidParameterError, match="rho"):
        we.check_rho(rho)


def _batch_pair_variances(graph, deltas, p=CASE):
    """Exact sigma_j^2 for a batch of perturbations: stacked dense eigh and f (independent of pair_spectrum)."""
    n, u, v = graph.n, graph.edges[:, 0], graph.edges[:, 1]
    w = graph.weights[None, :] * (1 + np.asarray(deltas))
    lap = np.zeros((w.shape[0], n, n))
    for k in range(len(u)):
        lap[:, u[k], v[k]] -= w[:, k]
        lap[:, v[k], u[k]] -= w[:, k]
        lap[:, u[k], u[k]] += w[:, k]
        lap[:, v[k], v[k]] += w[:, k]
    lam, q = np.linalg.eigh(lap)
    f = rc.delay_integral(lam[:, 1:] * p.tau, p.beta * p.tau)
    coords = q[:, 1:, 1:] - q[:, :-1, 1:]  # (batch, pairs, modes)
    return rc.variance_constant(tau=p.tau, g=p.g) * np.einsum("bjk,bk->bj", coords**2, f)


def _box_samples(m, rho, count, seed):
    rng = np.random.default_rng(seed)
    half = count // 2
    return np.vstack([rho * rng.choice([-1.0, 1.0], (half, m)), rng.uniform(-rho, rho, (count - half, m)),
                      np.full((1, m), rho), np.full((1, m), -rho)])


def test_band_20_3_bracket_is_within_ten_percent_and_holds_at_500_perturbations():
    g = rc.graph_from_spec("band:20:3")
    r = rc.worst_case_sigma(g, 0.2)
    sampled = np.sqrt(_batch_pair_variances(g, _box_samples(len(g.weights), 0.2, 500, 7)).max())
    assert sampled <= r.sigma_upper and r.sigma_found <= r.sigma_upper
    assert r.width <= 0.10
    assert _sigma_max(g, r.delta_found) == pytest.approx(r.sigma_found, rel=1e-10)


@pytest.mark.parametrize("spec, seed", [("band:10:3", 1), ("pcycle:9:4", 2), ("geometric:10:4:3", 3)])
def test_inverse_square_certificate_per_pair_against_500_perturbations(spec, seed):
    """Every pair's certified bound (whole box, then after branch and bound) >= that pair at 500 perturbations."""
    from risk_core._inverse_square_bound import inverse_square_bound, refine_bounds

    g = rc.with_random_weights(rc.graph_from_spec(spec), seed=seed)
    rho = 0.25
    ps = rc.pair_spectrum(g.n, g.edges, g.weights, tau=CASE.tau, beta=CASE.beta, g=CASE.g)
    cert = inverse_square_bound(ps.eigenvalues[1:], ps.pair_coordinates, rho, tau=CASE.tau, beta=CASE.beta,
                                c1=ps.c1)
    sampled = _batch_pair_variances(g, _box_samples(len(g.weights), rho, 500, seed)).max(axis=0)
    assert np.all(sampled <= cert.bound)
    refined, leaves = refine_bounds(g.edges, g.weights, rho, cert, cert.bound, target=0.0, budget=60)
    assert leaves >= 59 and np.all(sampled <= refined) and np.all(refined <= cert.bound)
    assert refined.max() < cert.bound.max()  # the branch and bound did tighten the worst pair


def test_sub_box_trust_region_holds_inside_its_box_and_matches_the_diagonal_form():
    from risk_core._inverse_square_bound import _general_trust_region, _trust_region

    g = rc.with_random_weights(rc.graph_from_spec("band:9:3"), seed=4)
    m, rho = len(g.weights), 0.3
    e = np.zeros(g.n)
    e[5], e[4] = 1.0, -1.0

    def lap(w):
        return rc.PlatoonGraph(g.n, g.edges, w).laplacian()

    # whole box: the general (sub-box) form reduces to the diagonal one
    lam, q = np.linalg.eigh(lap(g.weights))
    diag = _trust_region((1 - rho) * lam[1:], (q[:, 1:].T @ e)[None, :], rho)[0]
    general, _ = _general_trust_region(lap(g.weights * (1 - rho)), lap(g.weights * (1 + rho)), e)
    assert general == pytest.approx(diag, rel=1e-9)
    # a random sub-box: the bound holds at its vertices and inside
    rng = np.random.default_rng(0)
    lo = rng.uniform(-rho, 0.1, m)
    hi = np.minimum(lo + rng.uniform(0.0, 0.3, m), rho)
    bound, _ = _general_trust_region(lap(g.weights * (1 + lo)), lap(g.weights * (1 + hi)), e)
    t = np.vstack([rng.integers(0, 2, (150, m)), rng.uniform(0, 1, (150, m))])
    worst = 0.0
    for x in lo + t * (hi - lo):
        pinv = np.linalg.pinv(lap(g.weights * (1 + x)))
        worst = max(worst, float(e @ pinv @ pinv @ e))
    assert worst <= bound


def test_whole_box_trust_region_is_attained_by_a_matrix_in_the_sandwich():
    """The dual bound on e^T X^-2 e equals the value at X = A^(1/2) (I - s w w^T)^(-1) A^(1/2), A <= X <= B:
    the certificate is the exact supremum over the Loewner sandwich (a smaller ball would be below it)."""
    from scipy.optimize import brentq

    from risk_core._inverse_square_bound import _trust_region

    g = rc.with_random_weights(rc.graph_from_spec("band:12:3"), seed=8)
    rho = 0.2
    lam, q = np.linalg.eigh(g.laplacian())
    a = (1 - rho) * lam[1:]
    e = np.zeros(g.n)
    e[11], e[10] = 1.0, -1.0
    u = (q[:, 1:].T @ e) / np.sqrt(a)
    bound = _trust_region(a, (q[:, 1:].T @ e)[None, :], rho)[0]
    s = 2 * rho / (1 + rho)
    c, radius, w = (1 - s / 2) * u, s / 2 * np.linalg.norm(u), 1 / a
    mu = brentq(lambda t: np.linalg.norm(w / (t - w) * c) - radius, w.max() * (1 + 1e-12), w.max() * 1e9,
                xtol=1e-14, rtol=1e-15)
    y = u - mu / (mu - w) * c
    direction = y / np.linalg.norm(y)
    t_mat = np.eye(a.size) - s * np.outer(direction, direction)  # T = A^(1/2) X^-1 A^(1/2), in [(1-rho)/(1+rho), 1]
    assert np.all(np.linalg.eigvalsh(t_mat) >= (1 - rho) / (1 + rho) - 1e-12)
    x_inv_e = (t_mat @ u) / np.sqrt(a)  # X^-1 e in the eigenbasis of L
    assert float(x_inv_e @ x_inv_e) == pytest.approx(bound, rel=1e-8)


@pytest.mark.slow
def test_bracket_with_another_delay_and_gain_holds_at_500_perturbations():
    """tau = 0.1, beta = 2 (the expansion needs degree 32; its certification takes seconds)."""
    p = rc.PlatoonParameters(tau=0.1, beta=2.0)
    g0 = rc.with_random_weights(rc.graph_from_spec("band:10:3"), seed=6)
    scale = 0.5 * rc.stability_ceiling(p.beta, p.tau) / np.linalg.eigvalsh(g0.laplacian())[-1]
    g = rc.PlatoonGraph(g0.n, g0.edges, g0.weights * scale)
    r = rc.worst_case_sigma(g, 0.2, p, refine=64)
    sampled = np.sqrt(_batch_pair_variances(g, _box_samples(len(g.weights), 0.2, 500, 3), p).max())
    assert sampled <= r.sigma_upper and r.sigma_found <= r.sigma_upper
    assert r.majorant["pair_bound_inverse_square"] is not None
