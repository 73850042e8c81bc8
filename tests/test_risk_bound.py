"""The certified lower bound on the risk-minimal design (issue 7, section 2).

Every check compares against an independent computation: ``risk_core.delay_integral`` for
the minorant inequality, ``risk_core.steady_state`` for sigma of random and brute-force
designs, and the exact closed form of the ceiling-binding case.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from helpers import random_feasible
from hypothesis import given, settings
from hypothesis import strategies as st

import risk_core as rc
from netdesign.design.riskmin import lower_bound as rb
from netdesign.design.riskmin.lower_bound import RiskLowerBound, risk_lower_bound
from netdesign.design.riskmin.uniform import uniform_weights
from netdesign.design.spec import make_spec
from netdesign.exceptions import InfeasibleDesignError
from risk_core.minorants import fit_minorant, minorant_grid, prove_minorant, small_s1_lower_bound

PARAMS = rc.PlatoonParameters()


def _sigma(spec, w):
    return rc.steady_state(spec.graph(w), tau=PARAMS.tau, beta=PARAMS.beta, g=PARAMS.g).sigma


# ---------------------------------------------------------------- minorant proof, checked independently

@pytest.mark.parametrize("s2", [1e-3, 1 / 300, 0.05, 0.2])
def test_small_s1_lower_bound_below_f(s2):
    rng = np.random.default_rng(1)
    s1 = 10 ** rng.uniform(-9, np.log10(min(0.5, 1 / (4 * s2))), 400)
    s1 = s1[s1 < rc.stability_limit_s1(s2)]
    low = small_s1_lower_bound(s1, s2)
    exact = rc.delay_integral(s1, s2)
    assert np.all(low <= exact)
    # and it is within a factor ~3 / (1 - s2) of the asymptote for small s1 (so it is useful)
    tiny = s1 < 1e-6
    assert np.all(low[tiny] >= 0.3 * (1 - s2) * exact[tiny])


@pytest.fixture(scope="module")
def band():
    spec = make_spec("band:12:3")
    return spec, 30.0


@pytest.mark.parametrize("ceiling", ["stability", 20.0])
def test_proven_minorant_below_f_on_dense_random_points(ceiling):
    spec = make_spec("band:12:3", ceiling=ceiling)
    grid = minorant_grid(PARAMS.tau, PARAMS.beta, spec.ceiling)
    rng = np.random.default_rng(7)
    w = random_feasible(spec, 30.0, rng)
    lam, q = np.linalg.eigh(spec.laplacian(w))
    poles = rb._pole_family(lam, spec.ceiling, 10)
    lam_points = np.r_[10 ** rng.uniform(-12, np.log10(spec.ceiling), 20000),
                       spec.ceiling * (1 - 10 ** rng.uniform(-12, -1, 2000)), spec.ceiling]
    exact = rc.delay_integral(lam_points * PARAMS.tau, PARAMS.beta * PARAMS.tau)
    for j in (0, 5, 10):
        psi = prove_minorant(fit_minorant(lam[1:], (q[j + 1, 1:] - q[j, 1:]) ** 2, grid, poles), grid)
        assert psi is not None and psi.proven_on == spec.ceiling
        assert np.all(psi(lam_points) <= exact)
        # near its touching points it is tight: the fit loses little on the design's own spectrum
        mass = (q[j + 1, 1:] - q[j, 1:]) ** 2
        f = rc.delay_integral(lam[1:] * PARAMS.tau, PARAMS.beta * PARAMS.tau)
        assert mass @ psi(lam[1:]) <= mass @ f
        assert mass @ psi(lam[1:]) >= 0.5 * (mass @ f)


def test_prove_minorant_lowers_an_invalid_minorant():
    """A minorant that exceeds F somewhere is shifted down until the proof holds."""
    grid = minorant_grid(PARAMS.tau, PARAMS.beta, 100.0)
    f10 = float(grid.f(np.array([10.0]))[0])
    psi = rc.Minorant(0.0, 0.0, np.array([0.0]), np.array([10.0 * f10 * 1.2]))  # 1.2 F(10) at lam = 10
    proven = prove_minorant(psi, grid)
    x = np.geomspace(1e-3, 100.0, 5000)
    assert proven.shift > 0 and np.all(proven(x) <= grid.f(x))


# ---------------------------------------------------------------- the bound against feasible designs

@pytest.fixture(scope="module")
def band_bound(band):
    spec, budget = band
    return risk_lower_bound(spec, budget)


def test_bound_is_certified_and_below_uniform(band, band_bound):
    spec, budget = band
    r = band_bound
    assert isinstance(r, RiskLowerBound) and r.status == "certified" and r.value > 0
    w = uniform_weights(spec, budget)
    assert r.value <= _sigma(spec, w).max()
    assert r.reference_sigma_max == pytest.approx(_sigma(spec, w).max(), rel=1e-12)
    # the certified value never exceeds the solver's own optimum by more than its tolerance
    for certified, claimed in zip(r.round_values[1:], r.solver_values):
        assert certified <= claimed * (1 + 1e-6)
    # and the local search's designs it met are no better than the bound (the bound is close to them)
    sdp = _sigma(spec, r.sdp_weights).max()
    assert r.value <= sdp <= 1.05 * r.value
    d = r.to_dict()
    assert d["status"] == "certified" and d["value"] == r.value and len(d["sdp_weights"]) == spec.m


@pytest.mark.slow
def test_bound_without_a_reference_is_the_same_at_every_budget():
    """Near zero ``sigma ~ 1 / budget`` (``f ~ pi / (s1^2 s2 (1 - s2))``), so ``budget * bound`` must not
    depend on the budget. Before, the relaxation's aggregate LMIs carried ``V`` unnormalised (it grows like
    1 / budget): Clarabel's answer at budget 1e-2 lay above the design's sigma and the certificate was 0
    (status failed); and minorants were proven up to the stability ceiling, not to ``2 budget``."""
    spec = make_spec("band:8:2")
    scaled = [risk_lower_bound(spec, b) for b in (1.0, 1e-2, 1e-5)]
    assert all(r.status == "certified" for r in scaled)
    values = np.array([r.value * b for r, b in zip(scaled, (1.0, 1e-2, 1e-5))])
    # the rounds may stop one apart (6.3475 / 6.3117 on two machines at 1e-5): within 1 %, where main gave 0
    np.testing.assert_allclose(values, values[0], rtol=1e-2)
    w = uniform_weights(spec, 1e-5)
    assert scaled[-1].value <= _sigma(spec, w).max()


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_bound_below_sigma_max_of_random_feasible_designs(band, band_bound, seed):
    spec, budget = band
    w = random_feasible(spec, budget, np.random.default_rng(seed))
    assert band_bound.value <= _sigma(spec, w).max()


@pytest.mark.slow
def test_mean_bound_below_sum_of_variances(band):
    spec, budget = band
    r = risk_lower_bound(spec, budget, objective="mean")
    assert r.status == "certified" and r.objective == "mean"
    rng = np.random.default_rng(3)
    for _ in range(50):
        w = random_feasible(spec, budget, rng)
        assert r.value <= float(np.sum(_sigma(spec, w) ** 2))
    assert r.value <= r.reference_sigma_max


@pytest.mark.slow
def test_bound_with_fixed_edges_and_weight_bounds():
    spec = make_spec("band:8:2", min_weight=0.1, max_weight=3.0, fixed=[(0, 1, 0.5), (2, 4, 0.0)])
    budget = 12.0
    r = risk_lower_bound(spec, budget)
    assert r.status == "certified"
    rng = np.random.default_rng(9)
    room = budget - spec.fixed_sum - spec.lower.sum()
    for _ in range(100):
        w = spec.lower + rng.dirichlet(np.full(spec.m, 0.5)) * room * rng.uniform(0.3, 1.0)
        w = np.minimum(w, spec.upper)
        assert np.linalg.eigvalsh(spec.laplacian(w))[-1] <= spec.ceiling
        assert r.value <= _sigma(spec, w).max()


@pytest.mark.slow
def test_bound_below_brute_force_optimum_on_tiny_instance():
    """n = 4, complete candidates (6 edges): dense search over the budget simplex."""
    spec = make_spec("complete:4")
    budget = 4.0
    r = risk_lower_bound(spec, budget)
    steps = 12
    grid = np.array([np.diff(np.r_[-1, c, steps + spec.m - 1]) - 1
                     for c in itertools.combinations(range(steps + spec.m - 1), spec.m - 1)]) * budget / steps
    laps = np.array([spec.laplacian(w) for w in grid])
    lam, q = np.linalg.eigh(laps)
    ok = lam[:, 1] > 1e-9
    f = rc.delay_integral(lam[ok, 1:] * PARAMS.tau, PARAMS.beta * PARAMS.tau)
    mass = (q[ok, 1:, 1:] - q[ok, :-1, 1:]) ** 2  # (designs, pairs, modes)
    c1 = rc.variance_constant(tau=PARAMS.tau, g=PARAMS.g)
    sig = np.sqrt(c1 * np.einsum("dpk,dk->dp", mass, f)).max(axis=1)
    best = float(sig.min())
    np.testing.assert_allclose(best, _sigma(spec, grid[ok][np.argmin(sig)]).max(), rtol=1e-10)
    assert r.value <= best
    assert r.value >= 0.7 * best  # and it is not a trivial bound


def test_certificate_is_valid_for_any_dual_point(band):
    """The weak-duality bound holds for perturbed row weights, tangent points and ceiling duals."""
    spec, budget = band
    grid = minorant_grid(PARAMS.tau, PARAMS.beta, spec.ceiling)
    w0 = uniform_weights(spec, budget)
    lam0 = np.linalg.eigvalsh(spec.laplacian(w0))
    poles = rb._pole_family(lam0, spec.ceiling, 6)
    rng = np.random.default_rng(11)
    ell = 0.25 * lam0[1]
    rows = rb._pair_rows(spec, w0, grid, poles)
    rows.append(rb._aggregate_row(spec, w0, rng.dirichlet(np.ones(spec.n - 1)), grid, poles, ell))
    c1 = rc.variance_constant(tau=PARAMS.tau, g=PARAMS.g)
    upper = min(_sigma(spec, random_feasible(spec, budget, rng)).max() for _ in range(20))
    upper = min(upper, _sigma(spec, w0).max())
    n = spec.n
    for _ in range(20):
        pi = rng.dirichlet(np.ones(len(rows)))
        w_at = random_feasible(spec, budget, rng)
        y = rng.normal(size=(n, n))
        y = y @ y.T * rng.uniform(0, 1e3)
        zl = rng.normal(size=(n, n))
        zl = zl @ zl.T * rng.uniform(0, 1e3)
        g = rb._certified(spec, budget, rows, poles, float(rng.uniform(0.1, 10)), pi, w_at, y, zl, ell)
        assert g <= upper**2 / c1


def test_aggregate_row_is_below_the_weighted_variance(band):
    """h(w) <= sum_j p_j sigma_j(w)^2 / c1 for feasible designs with lambda_2 >= ell, and tight at its point."""
    spec, budget = band
    grid = minorant_grid(PARAMS.tau, PARAMS.beta, spec.ceiling)
    rng = np.random.default_rng(5)
    c1 = rc.variance_constant(tau=PARAMS.tau, g=PARAMS.g)
    w0 = random_feasible(spec, budget, rng)
    lam0 = np.linalg.eigvalsh(spec.laplacian(w0))
    poles = rb._pole_family(lam0, spec.ceiling, 6)
    p = rng.dirichlet(np.ones(spec.n - 1))
    ell = 0.25 * lam0[1]
    row = rb._aggregate_row(spec, w0, p, grid, poles, ell)
    assert rb._row_values(spec, w0, [row], poles, 1.0)[0] <= p @ _sigma(spec, w0) ** 2 / c1
    checked = 0
    for _ in range(100):
        w = random_feasible(spec, budget, rng)
        if np.linalg.eigvalsh(spec.laplacian(w))[1] < ell:
            continue
        checked += 1
        assert rb._row_values(spec, w, [row], poles, float(rng.uniform(0.1, 10)))[0] <= p @ _sigma(spec, w) ** 2 / c1
    assert checked > 20


def test_aggregate_row_is_tight_where_sym_psi_p_is_psd():
    """Uniform complete graph: L commutes with every P, X = psi(L) is admissible and h = tr(psi(L)^2 P) ~ exact."""
    spec = make_spec("complete:8")
    grid = minorant_grid(PARAMS.tau, PARAMS.beta, spec.ceiling)
    w = np.full(spec.m, 0.7)
    lam = np.linalg.eigvalsh(spec.laplacian(w))
    poles = rb._pole_family(lam, spec.ceiling, 6)
    p = np.random.default_rng(4).dirichlet(np.ones(spec.n - 1))
    row = rb._aggregate_row(spec, w, p, grid, poles, 0.25 * lam[1])
    c1 = rc.variance_constant(tau=PARAMS.tau, g=PARAMS.g)
    exact = p @ _sigma(spec, w) ** 2 / c1
    h = rb._row_values(spec, w, [row], poles, 1.0)[0]
    assert exact * (1 - 1e-3) <= h <= exact


def test_split_bound_below_designs_with_small_lambda2():
    """Designs with lambda_2 < ell have max_j sigma_j^2 / c1 >= the split bound."""
    spec = make_spec("band:12:3")
    c1 = rc.variance_constant(tau=PARAMS.tau, g=PARAMS.g)
    rng = np.random.default_rng(2)
    for _ in range(30):
        w = rng.uniform(0.5, 2.0, spec.m)
        cut = rng.integers(1, spec.n - 1)
        across = (spec.edges[:, 0] < cut) & (spec.edges[:, 1] >= cut)
        w[across] *= 10 ** rng.uniform(-6, -2)
        lam2 = np.linalg.eigvalsh(spec.laplacian(w))[1]
        ell = lam2 * rng.uniform(1.0, 3.0)
        sig2 = _sigma(spec, w) ** 2 / c1
        assert sig2.max() >= rb._split_bound(spec, ell, "worst")
        assert sig2.sum() >= rb._split_bound(spec, ell, "mean")


def test_proven_sqrt_minorant_squared_below_f():
    spec = make_spec("band:12:3")
    grid = minorant_grid(PARAMS.tau, PARAMS.beta, spec.ceiling)
    rng = np.random.default_rng(8)
    w = random_feasible(spec, 30.0, rng)
    lam = np.linalg.eigvalsh(spec.laplacian(w))
    poles = rb._pole_family(lam, spec.ceiling, 6)
    ell = 0.25 * lam[1]
    mass = rng.dirichlet(np.ones(spec.n - 1))
    psi = prove_minorant(fit_minorant(lam[1:], mass, grid, poles, power=0.5, lower=ell), grid, power=0.5, lower=ell)
    assert psi is not None and psi.lam0 <= ell and not psi.from_zero
    x = np.r_[10 ** rng.uniform(np.log10(ell), np.log10(spec.ceiling), 20000), spec.ceiling]
    assert np.all(psi(x) >= 0)
    assert np.all(psi(x) ** 2 <= rc.delay_integral(x * PARAMS.tau, PARAMS.beta * PARAMS.tau))


def test_ceiling_binding_case_is_tight():
    """complete:11, budget 55, ceiling 5: uniform weights 5/11 put every eigenvalue at 5."""
    spec = make_spec("complete:11", ceiling=5.0)
    r = risk_lower_bound(spec, 55.0)
    w = np.full(spec.m, 5.0 / 11.0)
    np.testing.assert_allclose(np.linalg.eigvalsh(spec.laplacian(w))[1:], 5.0, rtol=1e-12)
    c1 = rc.variance_constant(tau=PARAMS.tau, g=PARAMS.g)
    exact = np.sqrt(2.0 * c1 * rc.delay_integral(5.0 * PARAMS.tau, PARAMS.beta * PARAMS.tau))  # |e_j|^2 = 2
    assert r.value <= exact
    assert r.value >= exact * (1 - 1e-3)
    # given the optimum as the reference, the tangent certificate alone (no solver) is as tight
    given = risk_lower_bound(spec, 55.0, reference_weights=w * (1 - 1e-12))
    assert given.solver == "none" and exact * (1 - 1e-3) <= given.value <= exact


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"budget": -1.0}, "budget must be positive and finite, got -1.0"),
    ({"budget": 10.0, "objective": "median"}, "objective must be one of worst, mean, got 'median'"),
    ({"budget": 10.0, "reference_weights": np.ones(3)}, r"reference_weights must have shape \(30,\)"),
    ({"budget": 10.0, "reference_weights": -np.ones(30)}, "reference_weights must be finite and >= 0"),
    ({"budget": 10.0, "solver": "mosek"}, "solver must be one of clarabel, scs, got 'mosek'"),
    ({"budget": 10.0, "time_limit": 0.0}, "time_limit must be positive and finite, got 0.0"),
])
def test_bad_input_is_one_line_error(band, kwargs, match):
    spec, _ = band
    budget = kwargs.pop("budget")
    with pytest.raises(rc.InvalidParameterError, match=match) as info:
        risk_lower_bound(spec, budget, **kwargs)
    assert "\n" not in str(info.value)


def test_budget_below_the_fixed_weights_is_infeasible():
    spec = make_spec("band:6:2", fixed=[(0, 1, 5.0)])
    with pytest.raises(InfeasibleDesignError, match="budget 1 is below the minimum 5"):
        risk_lower_bound(spec, 1.0)
    with pytest.raises(rc.InvalidParameterError, match="spec must be a DesignSpec"):
        risk_lower_bound("band:6:2", 1.0)


# ---------------------------------------------------------------- issue 14: scale, pair weights, spread measures

def _naive_tangent(spec, rows, poles, mu, pi, w_at):
    """The tangent of the module notes with explicit inverses (the implementation before issue 14)."""
    n = spec.n
    lap = spec.laplacian(w_at)
    kmat, lin, alpha = np.zeros((n, n)), np.zeros(spec.m), 0.0
    for r, wt in zip(rows, pi):
        alpha += wt * r.const
        lin += wt * r.lin
    for i, c in enumerate(poles):
        extra = rb._shifted(n, c, mu)
        m_inv = np.linalg.inv(lap + extra)
        for r, wt in zip(rows, pi):
            if r.a[i] > 0 and wt > 0:
                u = m_inv @ r.vz
                alpha += wt * r.a[i] * (2.0 * float(np.sum(u * r.vz)) - float(np.sum(u * (extra @ u))))
                kmat -= wt * r.a[i] * (u @ u.T)
    return alpha, kmat, lin


def _nnls_pair_weights(spec, w, budget):
    """Today's multipliers before issue 14: NNLS on the full Jacobian of every pair (the reference)."""
    import scipy.optimize

    vg = rc.variance_gradient(spec.n, spec.edges, w, tau=PARAMS.tau, beta=PARAMS.beta, g=PARAMS.g,
                              extra_laplacian=spec.laplacian(np.zeros(spec.m)))
    sig2, grad = vg.variance, vg.gradient
    hi = spec.implied_upper(budget)
    free = (w > spec.lower + 1e-9 * max(1.0, w.max())) & (w < hi * (1 - 1e-9))
    k = spec.n - 1
    scale = float(np.abs(grad[:, free]).max()) or 1.0
    amat = np.hstack([grad[:, free].T / scale, np.ones((free.sum(), 1)), -np.ones((free.sum(), 1))])
    amat = np.vstack([amat, np.r_[np.ones(k), 0.0, 0.0] * 10.0])
    sol, resid = scipy.optimize.nnls(amat, np.r_[np.zeros(free.sum()), 10.0])
    p = sol[:k]
    if p.sum() > 0 and resid < 1e-2 * np.sqrt(free.sum()):
        return 0.98 * p / p.sum() + 0.02 / k
    p = (sig2 / sig2.max()) ** 20
    return 0.98 * p / p.sum() + 0.02 / k


def test_eigenbasis_tangent_equals_the_inverse_formula(band):
    """Any rows (the algebra does not care whether they bound anything): random V orthogonal to 1, a >= 0."""
    spec, budget = band
    rng = np.random.default_rng(21)
    lam0 = np.linalg.eigvalsh(spec.laplacian(random_feasible(spec, budget, rng)))
    poles = rb._pole_family(lam0, spec.ceiling, 6)
    rows = []
    for r in (1, 3, spec.n - 1):
        vz = rng.normal(size=(spec.n, r))
        vz -= vz.mean(axis=0)
        rows.append(rb._Row(-1, float(rng.normal()), rng.normal(size=spec.m), rng.uniform(0, 1, poles.size), vz))
    for _ in range(5):
        pi, w_at, mu = rng.dirichlet(np.ones(len(rows))), random_feasible(spec, budget, rng), rng.uniform(0.1, 10)
        got, ref = rb._tangent(spec, rows, poles, mu, pi, w_at), _naive_tangent(spec, rows, poles, mu, pi, w_at)
        np.testing.assert_allclose(got[0], ref[0], rtol=1e-10)
        np.testing.assert_allclose(got[1], ref[1], rtol=1e-9, atol=1e-9 * np.abs(ref[1]).max())
        np.testing.assert_allclose(got[2], ref[2], rtol=1e-12)


def test_low_rank_pair_gradients_equal_the_daleckii_krein_jacobian():
    from netdesign.design.riskmin.bound_multipliers import _pair_gradients
    from risk_core.sensitivity import pair_spectrum

    for candidates in ("band:15:3", "geometric:14:5:2", "communities:10:2:3"):
        spec = make_spec(candidates)
        w = np.random.default_rng(4).uniform(0.3, 3.0, spec.m)
        exact = rc.variance_gradient(spec.n, spec.edges, w).gradient
        got = _pair_gradients(spec, pair_spectrum(spec.n, spec.edges, w), np.arange(spec.n - 1))
        np.testing.assert_allclose(got, exact, rtol=1e-8, atol=1e-9 * np.abs(exact).max())


@pytest.fixture(scope="module")
def band_local():
    """A local optimum of band:10:2 at budget 25 (the optimiser's, without its bound)."""
    from netdesign.design.riskmin.minimize import minimize_risk

    spec = make_spec("band:10:2")
    r = minimize_risk("band:10:2", budget=25.0, random_starts=0, lower_bound=False)
    return spec, 25.0, np.asarray(r.weights, dtype=float), float(r.sigma_max)


def test_scalable_multipliers_match_the_full_nnls_at_a_local_optimum(band, band_local):
    from netdesign.design.riskmin.bound_multipliers import kkt_pair_weights

    spec, budget, w, _ = band_local  # every pair is active there: the restriction keeps them all
    np.testing.assert_allclose(kkt_pair_weights(spec, w, budget), _nnls_pair_weights(spec, w, budget), atol=1e-6)
    spec, budget = band  # far from KKT: a valid point of the simplex, every pair weighted
    p = kkt_pair_weights(spec, random_feasible(spec, budget, np.random.default_rng(0)), budget)
    assert p.shape == (spec.n - 1,) and np.all(p > 0) and p.sum() == pytest.approx(1.0, rel=1e-12)


def test_given_pair_weights_reproduce_the_fitted_ones(band_local):
    from netdesign.design.riskmin.bound_multipliers import FLOOR, kkt_pair_weights

    spec, budget, w, sigma = band_local
    p = kkt_pair_weights(spec, w, budget)
    raw = (p - FLOOR / p.size) / (1 - FLOOR)  # what an optimiser would pass: its multipliers on the simplex
    fitted = risk_lower_bound(spec, budget, reference_weights=w)
    passed = risk_lower_bound(spec, budget, reference_weights=w, pair_weights=3.0 * np.clip(raw, 0, None))
    assert passed.value == pytest.approx(fitted.value, rel=1e-8)
    assert fitted.value <= sigma and fitted.gap(sigma) <= 0.01
    # any pair weights give a valid (weaker) bound
    other = risk_lower_bound(spec, budget, reference_weights=w, pair_weights=np.eye(spec.n - 1)[0])
    assert other.value <= fitted.value * (1 + 1e-9)


@pytest.mark.parametrize(("value", "match"), [
    (np.ones(3), r"pair_weights must have shape \(11,\) \(one per adjacent pair\), got \(3,\)"),
    (-np.ones(11), "pair_weights must be finite and >= 0 with a positive sum"),
    (np.zeros(11), "pair_weights must be finite and >= 0 with a positive sum"),
    (np.r_[np.nan, np.ones(10)], "pair_weights must be finite and >= 0 with a positive sum"),
    ("many", "pair_weights must be numeric, got 'many'"),
])
def test_bad_pair_weights_are_one_line_errors(band, value, match):
    spec, budget = band
    with pytest.raises(rc.InvalidParameterError, match=match) as info:
        risk_lower_bound(spec, budget, pair_weights=value)
    assert "\n" not in str(info.value)


SPREAD = [("geometric:14:5:2", 70.0), ("communities:12:2:1", 60.0)]


@pytest.fixture(scope="module", params=SPREAD, ids=[c for c, _ in SPREAD])
def spread_bound(request):
    """Bounds on candidates whose adjacent vehicles are not always linked (uniform reference)."""
    candidates, budget = request.param
    spec = make_spec(candidates)
    return spec, budget, risk_lower_bound(spec, budget)


@pytest.mark.slow
@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_spread_bound_below_random_feasible_designs(spread_bound, seed):
    spec, budget, r = spread_bound
    assert r.status == "certified"
    w = random_feasible(spec, budget, np.random.default_rng(seed))
    assert r.value <= _sigma(spec, w).max()


def test_tangent_optimal_row_is_below_the_weighted_variance():
    """The X of the small SDP (not symmetric) still gives h(w) <= sum_j p_j sigma_j(w)^2 / c1."""
    from netdesign.design.riskmin.bound_rows import _aggregate_parts, _row_from_x
    from netdesign.design.riskmin.bound_xsdp import tangent_x

    spec, budget = make_spec("geometric:14:5:2"), 70.0
    grid = minorant_grid(PARAMS.tau, PARAMS.beta, spec.ceiling)
    c1 = rc.variance_constant(tau=PARAMS.tau, g=PARAMS.g)
    rng = np.random.default_rng(6)
    w0 = random_feasible(spec, budget, rng)
    lam0 = np.linalg.eigvalsh(spec.laplacian(w0))
    poles, ell = rb._pole_family(lam0, spec.ceiling, 6), 0.25 * lam0[1]
    p = rng.dirichlet(np.ones(spec.n - 1))
    agg = _aggregate_parts(spec, w0, p, grid, poles, ell)
    xr = tangent_x(spec, budget, w0, agg, float(p @ _sigma(spec, w0) ** 2 / c1))
    assert xr is not None and np.abs(xr - xr.T).max() > 1e-6 * np.abs(xr).max()  # genuinely non-symmetric
    row = _row_from_x(spec, agg, xr)
    segment = rb._aggregate_row(spec, w0, p, grid, poles, ell)
    at0 = rb._row_values(spec, w0, [row, segment], poles, 1.0)
    assert at0[0] <= p @ _sigma(spec, w0) ** 2 / c1
    checked = 0
    for _ in range(60):
        w = random_feasible(spec, budget, rng)
        if np.linalg.eigvalsh(spec.laplacian(w))[1] < ell:
            continue
        checked += 1
        assert rb._row_values(spec, w, [row], poles, float(rng.uniform(0.1, 10)))[0] <= p @ _sigma(spec, w) ** 2 / c1
    assert checked > 20


@pytest.mark.slow
def test_bound_below_brute_force_optimum_on_tiny_communities():
    """communities:6:1:0 (two triangles and one bridge, 7 edges): dense search over the budget simplex.

    From the best grid design (not a KKT point: the grid step is B / 9) the bound is 0.73 of the grid's best.
    """
    spec = make_spec("communities:6:1:0")
    budget = 8.0
    steps = 9
    grid = np.array([np.diff(np.r_[-1, c, steps + spec.m - 1]) - 1
                     for c in itertools.combinations(range(steps + spec.m - 1), spec.m - 1)]) * budget / steps
    laps = np.array([spec.laplacian(w) for w in grid])
    lam, q = np.linalg.eigh(laps)
    ok = lam[:, 1] > 1e-9
    f = rc.delay_integral(lam[ok, 1:] * PARAMS.tau, PARAMS.beta * PARAMS.tau)
    mass = (q[ok, 1:, 1:] - q[ok, :-1, 1:]) ** 2
    c1 = rc.variance_constant(tau=PARAMS.tau, g=PARAMS.g)
    sig = np.sqrt(c1 * np.einsum("dpk,dk->dp", mass, f)).max(axis=1)
    best = float(sig.min())
    r = risk_lower_bound(spec, budget, reference_weights=grid[ok][np.argmin(sig)])
    assert r.value <= best
    assert r.value >= 0.7 * best  # and it is not a trivial bound


@pytest.mark.slow
@pytest.mark.parametrize(("candidates", "budget"), [("geometric:20:6:1", 120.0), ("communities:12:2:1", 72.0)])
def test_bound_is_tight_where_adjacent_vehicles_are_not_linked(candidates, budget):
    """From the optimiser's local design the bound certifies it within 5 % (the segment X alone: 15-40 %)."""
    from netdesign.design.riskmin.minimize import minimize_risk

    spec = make_spec(candidates)
    local = minimize_risk(candidates, budget=budget, random_starts=0, lower_bound=False)
    r = risk_lower_bound(spec, budget, reference_weights=np.asarray(local.weights))
    assert r.status == "certified" and r.value <= local.sigma_max
    assert r.gap(local.sigma_max) <= 0.05
    assert r.minorants >= 2  # the tangent-optimal X row was needed and used
