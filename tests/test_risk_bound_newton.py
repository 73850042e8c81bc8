"""The projected-Newton minimisation of the bound's convex rows (issue 14, the lower bound at scale).

Checked against finite differences of the row (gradient, Hessian: a different code path, the tangent of
:mod:`.bound_certificate`), a closed form (a symmetric row on a complete graph, minimised at uniform
weights), a second method (cvxpy's LMI programme of the same row, Clarabel), and the exact sigma of
random feasible designs and of designs near the certificate's point, where the bound is tight.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import random_feasible, symmetric_complete_row

import risk_core as rc
from netdesign.design.riskmin import lower_bound as rb
from netdesign.design.riskmin import smooth
from netdesign.design.riskmin.bound_certificate import _certified_at, _row_values
from netdesign.design.riskmin.bound_descent import _affine
from netdesign.design.riskmin.bound_multipliers import kkt_pair_weights, with_floor
from netdesign.design.riskmin.bound_newton import (
    GAP_RTOL,
    _Factor,
    frank_wolfe_gap,
    minimise_row,
    row_hessian,
    row_value_gradient,
)
from netdesign.design.riskmin.bound_relaxation import _Relaxation
from netdesign.design.riskmin.bound_rows import _aggregate_row
from netdesign.design.riskmin.uniform import uniform_weights
from netdesign.design.spec import make_spec
from risk_core.minorants import minorant_grid


def _sigma(spec, w):
    p = spec.params
    return rc.steady_state(spec.graph(w), tau=p.tau, beta=p.beta, g=p.g).sigma


def _row_at(spec, budget, w, p=None):
    """The aggregate row (segment X) at ``w`` with the KKT-fitted pair weights there; its setup."""
    st = rb._setup(spec, budget, "worst", w)
    p = with_floor(kkt_pair_weights(spec, w, budget)) if p is None else p
    return _aggregate_row(spec, w, p, st.grid, st.poles, st.ell), st


@pytest.fixture(scope="module")
def small_row():
    """band:12:3 (budget 40): the row at uniform weights (equal pair weights), and a perturbed design to start from."""
    spec, budget = make_spec("band:12:3"), 40.0
    w0 = uniform_weights(spec, budget)
    row, st = _row_at(spec, budget, w0, p=np.full(spec.n - 1, 1.0 / (spec.n - 1)))
    assert row is not None and _row_values(spec, w0, [row], st.poles, st.s)[0] > 0
    rng = np.random.default_rng(3)
    w = w0 * np.exp(rng.normal(0.0, 0.4, spec.m))
    w *= budget / w.sum()
    return spec, budget, row, st, w


def test_gradient_and_hessian_against_finite_differences(small_row):
    spec, _, row, st, w = small_row
    eig = np.linalg.eigh(spec.laplacian(w))
    value, grad = row_value_gradient(spec, row, st.poles, st.s, w, eig)
    assert value == pytest.approx(_row_values(spec, w, [row], st.poles, st.s)[0], rel=1e-12)
    hess = row_hessian(spec, row, st.poles, st.s, eig)
    np.testing.assert_allclose(hess, hess.T, rtol=0, atol=1e-12 * np.abs(hess).max())
    assert np.linalg.eigvalsh(hess)[0] >= -1e-9 * np.abs(hess).max()  # the row is convex

    def tangent_grad(x):  # the gradient as bound_descent computes it (the tangent of bound_certificate)
        return _affine(spec, [row], st.poles, st.s, x, np.linalg.eigh(spec.laplacian(x)))[1][0]

    h = 1e-6 * float(w.mean())
    for e in (0, 7, spec.m - 1):
        d = np.zeros(spec.m)
        d[e] = h
        vp, vm = (_row_values(spec, w + s * d, [row], st.poles, st.s)[0] for s in (1, -1))
        assert grad[e] == pytest.approx((vp - vm) / (2 * h), rel=1e-6, abs=1e-9 * abs(value))
        col = (tangent_grad(w + d) - tangent_grad(w - d)) / (2 * h)
        np.testing.assert_allclose(hess[:, e], col, rtol=0, atol=1e-5 * np.abs(col).max())


def test_single_precision_factor_with_refinement_solves_in_double():
    """The Newton systems: Jacobi scaling, a float32 Cholesky factor and two refinements against numpy's solve."""
    rng = np.random.default_rng(7)
    m = 300
    basis = np.linalg.qr(rng.standard_normal((m, m)))[0]
    scales = np.geomspace(1e-2, 1e4, m)  # badly scaled and conditioned (1e6 after scaling too)
    core = (basis * np.geomspace(1.0, 1e6, m)) @ basis.T
    hess = core * scales[:, None] * scales[None, :]
    free = np.ones(m, dtype=bool)
    free[rng.choice(m, 40, replace=False)] = False
    rhs = rng.standard_normal((int(free.sum()), 2))
    d = scales[free][:, None]
    exact = np.linalg.solve(core[np.ix_(free, free)], rhs / d) / d  # the scaled system is accurate in double
    got = _Factor(hess, free).solve(rhs)
    np.testing.assert_allclose(got, exact, rtol=0, atol=1e-10 * np.abs(exact).max())


def test_minimiser_matches_the_lmi_programme_of_the_same_row(small_row):
    """A second method: cvxpy's LMI programme ``min_w h(w)`` over the same box and budget (Clarabel)."""
    spec, budget, row, st, w = small_row
    w_min, gaps = minimise_row(spec, budget, row, st.poles, st.s, w)
    assert gaps[-1] <= GAP_RTOL and gaps[0] > 1e3 * GAP_RTOL  # started away from the minimiser, ended at it
    value = _certified_at(spec, budget, [row], st.poles, st.s, w_min)
    f_scale = float(abs(_row_values(spec, w, [row], st.poles, st.s)[0]))
    prog = _Relaxation(spec, budget, [row], st.poles, "worst", budget / (spec.n - 1), f_scale, 0.0)
    status, _ = prog.solve("clarabel", 60.0)
    assert status == "optimal"
    solver_opt = float(prog.problem.value) * f_scale
    assert value > 0
    assert value <= solver_opt * (1 + 1e-6)
    assert value >= solver_opt * (1 - 1e-6)
    # the tangent at the starting point is far weaker: that is what the minimisation is for
    assert _certified_at(spec, budget, [row], st.poles, st.s, w) < value * (1 - 1e-2)


def test_symmetric_row_on_a_complete_graph_is_minimised_at_uniform_weights():
    """``h(w) = sum_i a_i sum_k 1 / (lambda_k + c_i)`` is convex and symmetric under the complete graph's
    automorphisms: its minimum over the budget simplex is at uniform weights, ``lambda_k = 2B / (n - 1)``."""
    budget = 14.0
    spec, row, poles, exact = symmetric_complete_row(8, budget)
    start = random_feasible(spec, budget, np.random.default_rng(4))
    w, _ = minimise_row(spec, budget, row, poles, 1.0, start)
    value = _certified_at(spec, budget, [row], poles, 1.0, w)
    assert value <= exact * (1 + 1e-12)
    assert value == pytest.approx(exact, rel=GAP_RTOL)  # the minimiser stops at a Frank-Wolfe gap of GAP_RTOL
    np.testing.assert_allclose(w, budget / spec.m, rtol=1e-3)
    grad = row_value_gradient(spec, row, poles, 1.0, w, np.linalg.eigh(spec.laplacian(w)))[1]
    assert exact - value <= frank_wolfe_gap(spec, budget, grad, w) * (1 + 1e-9) <= GAP_RTOL * exact


def test_projection_and_active_edges_with_bounds_and_fixed_edges():
    """Lower and upper weight bounds and a fixed edge: the minimiser stays in the box and budget, and its
    certificate matches the LMI programme of the same row."""
    spec = make_spec("band:10:3", min_weight=0.2, max_weight=3.0, fixed=[(0, 1, 1.0)])
    budget = 20.0
    w0 = uniform_weights(spec, budget)
    row, st = _row_at(spec, budget, w0, p=np.full(spec.n - 1, 1.0 / (spec.n - 1)))
    w, gaps = minimise_row(spec, budget, row, st.poles, st.s, w0)
    assert np.all(w >= spec.lower - 1e-12) and np.all(w <= spec.implied_upper(budget) + 1e-12)
    assert w.sum() + spec.fixed_sum <= budget * (1 + 1e-12)
    assert gaps[-1] <= GAP_RTOL
    value = _certified_at(spec, budget, [row], st.poles, st.s, w)
    f_scale = float(abs(_row_values(spec, w0, [row], st.poles, st.s)[0]))
    prog = _Relaxation(spec, budget, [row], st.poles, "worst", budget / (spec.n - 1), f_scale, 0.0)
    assert prog.solve("clarabel", 60.0)[0] == "optimal"
    assert value == pytest.approx(float(prog.problem.value) * f_scale, rel=1e-6)


@pytest.fixture(scope="module")
def mid_band():
    """band:80:4 (budget 400): a short descent's point as the reference (not a KKT point), the bound there."""
    spec, budget = make_spec("band:80:4"), 400.0
    return (spec, budget, *_rough_bound(spec, budget, inner_iter=10))


def _rough_bound(spec, budget, *, inner_iter):
    """A short descent's point (not a KKT point) and the bound with it as the reference."""
    assert rb.minimises_rows(spec)
    model = smooth.SmoothModel(spec, "worst", budget)
    pt = smooth.descend(model, uniform_weights(spec, budget), math.inf, temperatures=(1e1, 1e2), inner_iter=inner_iter)
    bound = rb.risk_lower_bound(spec, budget, reference_weights=pt.w, pair_weights=kkt_pair_weights(spec, pt.w, budget))
    return pt, bound


def test_mid_size_bound_below_random_feasible_designs(mid_band):
    spec, budget, pt, bound = mid_band
    assert bound.status == "certified"
    sigma = float(np.sqrt(pt.value))
    assert bound.value <= sigma
    rng = np.random.default_rng(5)
    near = bound.sdp_weights
    for t in range(200):  # random designs, and designs around the certificate's point (where it is tight)
        if t % 2:
            w = random_feasible(spec, budget, rng)
        else:
            w = near * np.exp(rng.normal(0.0, 0.05, spec.m))
            w *= (budget - spec.fixed_sum) / w.sum() * rng.uniform(0.98, 1.0)
        assert bound.value <= _sigma(spec, w).max()


def test_mid_size_bound_is_tight_from_a_rough_reference(mid_band):
    _, _, pt, bound = mid_band
    sigma = float(np.sqrt(pt.value))
    tangent = bound.round_values[0]  # the tangent certificate at the reference, before the minimisation
    assert bound.value > tangent
    assert bound.gap(sigma) <= 0.02


@pytest.mark.slow
def test_geometric_bound_below_random_feasible_designs():
    spec, budget = make_spec("geometric:80:8:1"), 480.0
    pt, bound = _rough_bound(spec, budget, inner_iter=20)
    assert bound.status == "certified" and bound.value <= math.sqrt(pt.value)
    rng = np.random.default_rng(6)
    for _ in range(200):
        assert bound.value <= _sigma(spec, random_feasible(spec, budget, rng)).max()


@pytest.mark.slow
@pytest.mark.parametrize(("candidates", "budget"), [("band:100:5", 1000.0), ("band:300:5", 3000.0)])
def test_gap_of_the_risk_minimal_design_at_most_one_percent(candidates, budget):
    from netdesign.design.riskmin.minimize import minimize_risk

    grid_spec = make_spec(candidates)
    minorant_grid(grid_spec.params.tau, grid_spec.params.beta, grid_spec.ceiling)
    r = minimize_risk(candidates, budget=budget, random_starts=0)
    assert r.sigma_lower_bound is not None and r.sigma_lower_bound <= r.sigma_max
    assert r.gap <= 0.01
