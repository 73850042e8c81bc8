"""The SQP in the weights (issue 14, geometric:500:8:10): its bounded QP, the finish on ceiling-binding designs, and
the KKT residual with the ceiling's and the bounds' multipliers."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import linprog

from netdesign import make_spec
from netdesign.design.riskmin import ceiling_sqp, slp, smooth
from netdesign.design.riskmin.bounded_qp import CompactHessian, minimax_qp
from netdesign.design.riskmin.kkt import kkt_residual_weighted
from netdesign.design.riskmin.uniform import into_ceiling, uniform_weights


def _random_qp(seed: int):
    """A random instance with two active ceiling-like rows, a third one slack, weights at zero and upper bounds."""
    rng = np.random.default_rng(seed)
    k, m = 15, 40
    jac = rng.standard_normal((k, m))
    v = rng.uniform(0.8, 1.0, k)
    w = rng.uniform(0.0, 1.0, m)
    w[:15] = 0.0  # at the lower bound 0: the step can only raise them
    upper = np.where(rng.uniform(size=m) < 0.2, w + rng.uniform(0.0, 0.5, m), np.inf)
    hess = CompactHessian(6, 1.5)
    for _ in range(6):
        s = rng.standard_normal(m)
        hess.update(s, (1.0 + rng.uniform()) * s + 0.3 * rng.standard_normal(m))
    # eigenvalue gradients are squares (nonnegative); the first two rows grow along the step taken without them
    free = minimax_qp(hess, jac, v, np.zeros((0, m)), np.zeros(0), -w, upper - w).step
    rows = np.abs(rng.standard_normal((3, m))) * np.vstack([free > 0, free > 0, np.ones(m, dtype=bool)])
    values = np.array([0.0, 0.0, -0.1 - float(rows[2] @ np.abs(free))])
    return jac, v, rows, values, -w, upper - w, hess


def _dense(hess: CompactHessian, m: int) -> np.ndarray:
    return np.column_stack([hess.matvec(e) for e in np.eye(m)])


@pytest.mark.parametrize("seed", range(4))
def test_bounded_qp_against_clarabel(seed):
    # the same QP posed for cvxpy/Clarabel with the dense Hessian (built column by column from matvec, not from
    # the compact parts the solver uses): the same step, level and multipliers of pairs, rows and bounds
    import cvxpy as cp

    jac, v, rows, values, lo, hi, hess = _random_qp(seed)
    m = jac.shape[1]
    b = _dense(hess, m)
    assert np.allclose(b, b.T, atol=1e-10) and np.linalg.eigvalsh(b).min() > 0
    sol = minimax_qp(hess, jac, v, rows, values, lo, hi)
    d, t = cp.Variable(m), cp.Variable()
    fin = np.isfinite(hi)
    cons = [v + jac @ d <= t, values + rows @ d <= 0, d >= lo, d[fin] <= hi[fin]]
    prob = cp.Problem(cp.Minimize(t + 0.5 * cp.quad_form(d, cp.psd_wrap(0.5 * (b + b.T)))), cons)
    prob.solve(solver="CLARABEL")
    assert sol.converged
    assert abs(sol.level - t.value) < 1e-6
    np.testing.assert_allclose(sol.step, d.value, atol=1e-5)
    np.testing.assert_allclose(sol.pair_weights, cons[0].dual_value, atol=1e-5)
    np.testing.assert_allclose(sol.row_weights, cons[1].dual_value, atol=1e-5)
    upper_dual = np.zeros(m)
    upper_dual[fin] = cons[3].dual_value
    np.testing.assert_allclose(sol.bound_weights, cons[2].dual_value - upper_dual, atol=1e-5)
    assert (sol.row_weights[:2] > 1e-6).any() and sol.row_weights[2] == 0.0  # the ceiling rows bind, the slack not
    assert (sol.step[:15] == 0.0).any() and (sol.step[:15] > 1e-6).any()  # some zeros stay, some revive


def test_compact_hessian_secant_and_woodbury():
    # B s = y for the newest pair, and the free block's inverse (Sherman-Morrison-Woodbury) against a dense solve
    from netdesign.design.riskmin.bounded_qp import _FreeBlock

    rng = np.random.default_rng(5)
    m = 12
    hess = CompactHessian(4, 2.0)
    for _ in range(5):
        s = rng.standard_normal(m)
        hess.update(s, 1.5 * s + 0.2 * rng.standard_normal(m))
    np.testing.assert_allclose(hess.matvec(hess.s[-1]), hess.y[-1], rtol=1e-10)
    free = np.array([0, 2, 3, 7, 8, 11])
    x = rng.standard_normal((free.size, 3))
    b = _dense(hess, m)
    np.testing.assert_allclose(_FreeBlock(hess, free).solve(x), np.linalg.solve(b[np.ix_(free, free)], x),
                               rtol=1e-9, atol=1e-12)


def _ceiling_case(cand: str, budget: float, fraction: float):
    """The spec with its ceiling at ``fraction`` of lambda_n of a short free descent, and that point scaled into it."""
    spec0 = make_spec(cand)
    free = smooth.descend(smooth.SmoothModel(spec0, "worst", budget), uniform_weights(spec0, budget), math.inf,
                          temperatures=(10.0,), inner_iter=20)
    spec = make_spec(cand, ceiling=fraction * float(free.ps.eigenvalues[-1]))
    return spec, into_ceiling(spec, free.w, budget)


@pytest.fixture(scope="module")
def finished():
    """geometric:20:6:4 at budget 100 with the ceiling at 0.8 of its free lambda_n: spec, start, model, finish."""
    spec, w0 = _ceiling_case("geometric:20:6:4", 100.0, 0.8)
    model = smooth.SmoothModel(spec, "worst", 100.0)
    return spec, w0, model, ceiling_sqp.polish(model, w0, math.inf)


def test_finish_on_a_ceiling_binding_geometric_case_is_a_kkt_point(finished):
    spec, w0, model, pt = finished
    assert "KKT residual" in pt.message
    assert kkt_residual_weighted(spec, "worst", pt.w, pt.ps, pt.pair_weights, 100.0) <= 5e-5
    assert 1 - 1e-9 <= pt.ps.eigenvalues[-1] / spec.ceiling <= 1.0  # the ceiling binds
    assert pt.w.sum() <= 100.0 * (1 + 1e-12) and np.all(pt.w >= 0)
    assert (pt.w == 0).sum() >= 3  # weights the start had positive are switched off exactly
    assert pt.value < model.value(model.spectrum(w0))


@pytest.mark.slow
@pytest.mark.parametrize("cand, budget", [("geometric:20:5:2", 80.0), ("geometric:20:6:4", 100.0)])
def test_finish_reaches_the_exact_slp_optimum_with_the_ceiling_binding(cand, budget, monkeypatch):
    # slp.py (full Daleckii-Krein Jacobian, the ceiling as the exact LMI, ~12 s) from the same point: the same
    # worst sigma to 1e-3 (the SLP stops at its iteration limit slightly above; measured 3e-5 and 9e-4 relative).
    # The SLP's finish polishes with this SQP near the ceiling since; the reference is the SLP without it.
    monkeypatch.setattr(slp, "_ceiling_polish", lambda model, local, budget, deadline: local)
    spec, w0 = _ceiling_case(cand, budget, 0.8)
    model = smooth.SmoothModel(spec, "worst", budget)
    pt = ceiling_sqp.polish(model, w0, math.inf)
    exact = slp.ExactModel(spec, "worst")
    ref = slp.finish(exact, slp.local_search(exact, w0, budget, math.inf, max_iter=slp.SLP_WARMUP), budget,
                     math.inf)
    sigma, sigma_ref = math.sqrt(pt.value), math.sqrt(ref.value)
    assert sigma <= sigma_ref * (1 + 1e-6), (sigma, sigma_ref)
    assert sigma >= sigma_ref * (1 - 1e-3), (sigma, sigma_ref)
    assert ref.vg.eigenvalues[-1] >= spec.ceiling * (1 - 1e-6)  # the SLP's optimum is on the ceiling too


def _finite_difference_residual(spec, w, p, budget, h=1e-6):
    """min ||sum_j p_j grad sigma_j^2 + nu 1 + s grad lambda_n - z||_inf / scale by an LP, every gradient by
    central differences of the exact variances and of the top eigenvalue (numpy eigvalsh)."""
    from netdesign.design.riskmin.kkt import stationarity_scale
    from risk_core.sensitivity import pair_spectrum

    kw = {"tau": spec.params.tau, "beta": spec.params.beta, "g": spec.params.g}
    m = spec.m
    g, g_lam = np.zeros(m), np.zeros(m)
    for e in range(m):
        up, down = w.copy(), w.copy()
        up[e] += h
        down[e] = max(down[e] - h, 0.0)
        span = up[e] - down[e]
        vu = pair_spectrum(spec.n, spec.edges, up, **kw).variance
        vd = pair_spectrum(spec.n, spec.edges, down, **kw).variance
        g[e] = float(p @ (vu - vd)) / span
        top_up, top_down = (scipy.linalg.eigvalsh(spec.laplacian(x))[-1] for x in (up, down))
        g_lam[e] = (top_up - top_down) / span
    value = float(pair_spectrum(spec.n, spec.edges, w, **kw).variance.max())
    scale = stationarity_scale(spec, budget, value, float(np.abs(g).max()))
    low = np.flatnonzero(w <= 1e-3 * budget / m)
    # variables nu, s, z (low), t: -t <= (g + nu + s g_lam - z) / scale <= t
    a = np.hstack([np.ones((m, 1)), g_lam[:, None], -np.eye(m)[:, low]]) / scale
    k = a.shape[1]
    a_ub = np.vstack([np.hstack([a, -np.ones((m, 1))]), np.hstack([-a, -np.ones((m, 1))])])
    res = linprog(np.r_[np.zeros(k), 1.0], A_ub=a_ub, b_ub=np.r_[-g / scale, g / scale],
                  bounds=[(0, None)] * (k + 1), method="highs")
    return float(res.x[-1])


def test_kkt_residual_with_ceiling_and_bounds_against_finite_differences(finished):
    # at the finish's point (ceiling binding with a simple top eigenvalue, weights at zero, budget spent) the
    # stationarity residual from finite-difference gradients agrees with kkt_residual_weighted's; at the same
    # point with uniform pair multipliers the stationarity fails (the test can fail)
    spec, _, _, pt = finished
    lam = pt.ps.eigenvalues
    assert lam[-1] >= spec.ceiling * (1 - 1e-9) and lam[-2] < spec.ceiling * (1 - 1e-2)  # one eigenvalue at C
    ours = kkt_residual_weighted(spec, "worst", pt.w, pt.ps, pt.pair_weights, 100.0)
    fd = _finite_difference_residual(spec, pt.w, pt.pair_weights, 100.0)
    assert ours <= 5e-5 and fd <= 5e-4, (ours, fd)
    flat = np.full(spec.n - 1, 1.0 / (spec.n - 1))
    ours_flat = kkt_residual_weighted(spec, "worst", pt.w, pt.ps, flat, 100.0)
    fd_flat = _finite_difference_residual(spec, pt.w, flat, 100.0)
    assert fd_flat > 1e-2 and ours_flat >= 0.95 * fd_flat, (ours_flat, fd_flat)  # ours adds complementarity


def test_kkt_ceiling_multiplier_between_the_diagonal_and_the_full_psd_fit(monkeypatch):
    # an odd ring with equal weights has its top eigenvalue double; with the ceiling there, the weighted residual's S
    # (rank-one directions mixing the two eigenvalues) is a feasible PSD multiplier, so its residual lies between
    # the least residual over every PSD S (cvxpy/Clarabel, the same LP with S a 2x2 PSD variable) and the
    # residual with a diagonal S (the former fit)
    import cvxpy as cp

    from netdesign.design.riskmin import kkt
    from netdesign.design.riskmin.kkt import stationarity_scale
    from risk_core.sensitivity import pair_spectrum

    n = 7
    w = np.full(n, 2.0)
    lam_top = float(np.linalg.eigvalsh(make_spec(f"cycle:{n}").laplacian(w))[-1])
    spec = make_spec(f"cycle:{n}", ceiling=lam_top * (1 + 1e-6))
    budget = float(w.sum())
    ps = pair_spectrum(n, spec.edges, w, tau=spec.params.tau, beta=spec.params.beta, g=spec.params.g)
    assert (ps.eigenvalues >= spec.ceiling * (1 - 1e-3)).sum() == 2
    p = np.random.default_rng(0).dirichlet(np.ones(n - 1))
    mixed = kkt.kkt_residual_weighted(spec, "worst", w, ps, p, budget)
    monkeypatch.setattr(kkt, "_cluster_directions", lambda r: np.eye(r))
    diagonal = kkt.kkt_residual_weighted(spec, "worst", w, ps, p, budget)
    g = ps.weighted_gradient(spec.edges, p)
    scale = stationarity_scale(spec, budget, float(ps.variance.max()), float(np.abs(g).max()))
    u = ps.eigenvectors[:, -2:]
    bu = u[spec.edges[:, 0]] - u[spec.edges[:, 1]]
    s_mat, nu = cp.Variable((2, 2), PSD=True), cp.Variable(nonneg=True)
    terms = g + nu + cp.hstack([bu[e] @ s_mat @ bu[e] for e in range(spec.m)])
    prob = cp.Problem(cp.Minimize(cp.norm(terms, "inf") / scale))
    prob.solve(solver="CLARABEL")
    var = ps.variance
    comp = float(p @ ((var.max() - var) / var.max()))
    full = max(float(prob.value), comp)
    # measured: 0.327856 (full), 0.327856 (mixed), 0.370516 (diagonal)
    assert full <= mixed + 1e-7 <= 1.05 * full and mixed < 0.95 * diagonal, (full, mixed, diagonal)


def test_kkt_residual_refuses_multipliers_off_the_simplex(finished):
    """Zero, negative or NaN pair multipliers are no KKT certificate: inf, not the 0 a NaN or an empty
    combination gave before (a NaN start had ended `local` with KKT 0); a rescaled simplex point is the same."""
    spec, _, model, pt = finished
    p = np.asarray(pt.pair_weights, dtype=float)
    base = kkt_residual_weighted(spec, "worst", pt.w, pt.ps, p, model.budget)
    assert math.isfinite(base)
    assert kkt_residual_weighted(spec, "worst", pt.w, pt.ps, 3.0 * p, model.budget) == pytest.approx(base, rel=1e-9)
    for bad in (np.zeros_like(p), np.full_like(p, np.nan), -p):
        assert kkt_residual_weighted(spec, "worst", pt.w, pt.ps, bad, model.budget) == math.inf
    # the gradient of the empty combination is zero (it called dsyrk with no rows)
    assert np.array_equal(pt.ps.weighted_gradient(spec.edges, np.zeros_like(p)), np.zeros(spec.m))


def test_slp_on_the_ceiling_solves_one_lmi_per_step(monkeypatch):
    # The SLP's subproblem near the ceiling is the exact LMI C I - L(w + d) >= 0: the cuts it used to add and
    # re-solve with (four times a step, the same programme each time) were wasted (band:12:4 at ceiling 1.5:
    # 170 Clarabel solves in 34 steps, 14 s; now one a step). The pull-back by convexity keeps the ceiling exact.
    spec = make_spec("band:8:3", ceiling=1.5)
    w0 = into_ceiling(spec, uniform_weights(spec, 40.0), 40.0)  # on the ceiling (budget far from binding)
    model = slp.ExactModel(spec, "worst")
    calls = []
    real = slp._CeilingStep.solve
    monkeypatch.setattr(slp._CeilingStep, "solve", lambda self, *a: calls.append(1) or real(self, *a))
    local = slp.local_search(model, w0, 40.0, math.inf, max_iter=8)
    assert local.iterations == 8 and len(calls) <= local.iterations  # 40 before
    assert np.linalg.eigvalsh(spec.laplacian(local.w))[-1] <= spec.ceiling
    assert local.value < model.value(model.evaluate(w0, gradient=False))


@pytest.mark.slow
def test_exact_refinement_near_the_ceiling_converges():
    # geometric:16:5:3 at budget 400: lambda_n within 0.1 % of the stability ceiling, where the SLP (exact LMI, no
    # SLSQP polish there) ran to its iteration limit with KKT residual 4.7e-3 (status unconverged); the SLP's
    # finish now takes the SQP in the weights near the ceiling: a KKT point, lower.
    from netdesign import minimize_risk

    r = minimize_risk("geometric:16:5:3", budget=400.0, random_starts=0, lower_bound=False)
    assert r.kkt_residual <= 1e-3, r.kkt_residual
    assert r.sigma_max < 0.0778723 * (1 - 1e-4)
