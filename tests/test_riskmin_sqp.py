"""The large engine's exact finish (issue 14): low-rank Jacobian rows, the minimax SQP, the lambda_2-start test."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import path_plus_chords

from netdesign import make_spec
from netdesign.design.riskmin import minimax_sqp, slp, smooth
from netdesign.design.riskmin.kkt import kkt_residual_weighted
from netdesign.design.riskmin.starts import adjacent_pairs_linked, lambda2_start_useful, start_points
from netdesign.design.riskmin.uniform import uniform_weights
from risk_core.sensitivity import pair_spectrum, variance_gradient


@pytest.mark.parametrize("case", ["random-12", "random-40", "complete-7", "near-equal"])
def test_low_rank_jacobian_against_the_daleckii_krein_gradient(case):
    # every row of PairSpectrum.jacobian (Gamma truncated to its numerical rank) against
    # risk_core.variance_gradient's O(n^2 m)-per-pair formula: random graphs, the complete graph (one
    # eigenvalue of multiplicity n - 1) and a ring whose weights split its double eigenvalues by 1e-9
    rng = np.random.default_rng(len(case))
    if case.startswith("random"):
        n = int(case.split("-")[1])
        edges, w = path_plus_chords(n, 3 * n, rng)
    elif case == "complete-7":
        n = 7
        edges = np.array([(i, j) for i in range(n) for j in range(i + 1, n)])
        w = np.ones(edges.shape[0])
    else:
        n = 10
        edges = np.array([(i, (i + 1) % n) for i in range(n)])
        w = 1.0 + 1e-9 * rng.standard_normal(n)
    exact = variance_gradient(n, edges, w).gradient
    ps = pair_spectrum(n, edges, w)
    np.testing.assert_allclose(ps.jacobian(edges), exact, rtol=1e-8, atol=1e-11 * np.abs(exact).max())
    rows = np.array([0, n - 2])
    np.testing.assert_allclose(ps.jacobian(edges, rows), exact[rows], rtol=1e-8, atol=1e-11 * np.abs(exact).max())
    assert ps.low_rank_divided()[0].size < n - 1


def test_dual_step_against_a_conic_solver():
    # min t + 1/2 d^T H d s.t. v + J d <= t (H = diag(h)) solved by cvxpy/Clarabel in the primal: the same
    # level t, the same step d = -H^{-1} J^T p, and the pairs the solver leaves slack get p = 0
    import cvxpy as cp

    rng = np.random.default_rng(3)
    k, m = 12, 30
    jac = rng.standard_normal((k, m))
    v = rng.uniform(0.8, 1.0, k)
    h = rng.uniform(0.5, 2.0, m)
    p, t = minimax_sqp.dual_step(jac @ (jac.T / h[:, None]), v)
    d_var, t_var = cp.Variable(m), cp.Variable()
    prob = cp.Problem(cp.Minimize(t_var + 0.5 * cp.sum(cp.multiply(h, cp.square(d_var)))), [v + jac @ d_var <= t_var])
    prob.solve(solver="CLARABEL")
    d = -(jac.T @ p) / h
    assert abs(t - t_var.value) < 1e-6
    np.testing.assert_allclose(d, d_var.value, atol=1e-6)
    slack = (v + jac @ d_var.value) < t_var.value - 1e-5
    assert np.all(p[slack] == 0) and abs(p.sum() - 1) < 1e-12 and np.all(p >= 0)


@pytest.mark.parametrize("cand, budget", [("band:12:3", 30.0), ("band:20:3", 60.0)])
def test_sqp_polish_reaches_the_exact_slp_optimum(cand, budget):
    # the polish from a short smooth warm-up against the exact SLP/SQP of slp.py (full Daleckii-Krein Jacobian,
    # an LP per step) from the same point: the same worst sigma to 1e-5, a KKT point, budget spent exactly
    spec = make_spec(cand)
    model = smooth.SmoothModel(spec, "worst", budget)
    warm = smooth.descend(model, uniform_weights(spec, budget), math.inf, temperatures=(10.0,), inner_iter=20)
    pt = minimax_sqp.polish(model, warm.w, math.inf)
    exact = slp.ExactModel(spec, "worst")
    ref = slp.finish(exact, slp.local_search(exact, warm.w, budget, math.inf, max_iter=slp.SLP_WARMUP), budget,
                     math.inf)
    sigma_ref = math.sqrt(exact.value(ref.vg))
    assert abs(math.sqrt(pt.value) - sigma_ref) <= 1e-5 * sigma_ref, (math.sqrt(pt.value), sigma_ref)
    assert kkt_residual_weighted(spec, "worst", pt.w, pt.ps, pt.pair_weights, budget) <= minimax_sqp.SQP_KKT
    assert abs(pt.w.sum() - budget) <= 1e-9 * budget and np.all(pt.w >= 0)
    assert "KKT residual" in pt.message


def test_sqp_polish_steps_aside_where_it_does_not_apply():
    # the objective "mean", and finite upper bounds (budget not exact by the parametrisation): the start is returned
    spec = make_spec("band:10:2")
    w0 = uniform_weights(spec, 20.0)
    pt = minimax_sqp.polish(smooth.SmoothModel(spec, "mean", 20.0), w0, math.inf)
    assert pt.message == "SQP polish not applicable" and np.array_equal(pt.w, w0)
    boxed = make_spec("band:10:2", max_weight=3.0)
    model = smooth.SmoothModel(boxed, "worst", 20.0)
    assert not minimax_sqp.applies(model, w0, model.spectrum(w0))


def test_lambda2_start_is_skipped_only_where_every_adjacent_pair_is_linked():
    assert adjacent_pairs_linked(make_spec("band:30:2")) and adjacent_pairs_linked(make_spec("pcycle:20:4"))
    assert not adjacent_pairs_linked(make_spec("geometric:30:6:1"))
    assert lambda2_start_useful(make_spec("band:30:2"))  # small: always computed
    assert lambda2_start_useful(make_spec("geometric:400:8:1"))
    spec = make_spec("band:400:2")
    assert not lambda2_start_useful(spec)
    points = start_points(spec, 2000.0, solver=None, progress=False, seed=0, random_starts=1, initial_weights=())
    assert points[0][0] == "lambda2" and points[0][1] is None and "skipped" in points[0][2]
    assert [name for name, _, _ in points] == ["lambda2", "uniform", "random-0"]


def test_compact_inverse_hessian_against_the_bfgs_recursion():
    # InverseHessian (compact form) against the dense BFGS inverse update H+ = (I - r s y^T) H (I - r y s^T) + r s s^T
    # started from gam I (gam of the newest pair, as L-BFGS does), memory 4 of 6 pairs: H g and J H J^T
    rng = np.random.default_rng(5)
    m, k = 15, 4
    a = rng.standard_normal((m, m))
    hess_true = a @ a.T + m * np.eye(m)
    pairs = [(s, hess_true @ s) for s in rng.standard_normal((6, m))]
    h = minimax_sqp.InverseHessian(memory=4, first=1.0)
    for s, y in pairs:
        h.update(s, y)
    kept = pairs[-4:]
    gam = float(kept[-1][0] @ kept[-1][1]) / float(kept[-1][1] @ kept[-1][1])
    dense = gam * np.eye(m)
    for s, y in kept:
        r = 1.0 / float(y @ s)
        dense = (np.eye(m) - r * np.outer(s, y)) @ dense @ (np.eye(m) - r * np.outer(y, s)) + r * np.outer(s, s)
    g = rng.standard_normal(m)
    np.testing.assert_allclose(h.apply(g), dense @ g, rtol=1e-10, atol=1e-12)
    jac = rng.standard_normal((k, m))
    np.testing.assert_allclose(h.k_matrix(jac, jac @ jac.T), jac @ dense @ jac.T, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(h.apply(kept[-1][1]), kept[-1][0], rtol=1e-10)  # the secant condition
