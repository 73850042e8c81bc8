"""The second-order certificate of the risk lower bound (issue 14): convex rows minimised over the budget polytope.

Checked against a closed form (a symmetric row on a complete graph, minimised at uniform weights),
a second method (the cvxpy LMI relaxation of the same rows), a grid over the row weights, exact
sigma of random feasible designs, and the gaps measured on the issue's candidate sets.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import random_feasible, symmetric_complete_row

import risk_core as rc
from netdesign.design.certify import _min_over_nu
from netdesign.design.riskmin import lower_bound as rb
from netdesign.design.riskmin.bound_certificate import _row_values
from netdesign.design.riskmin.bound_descent import _affine, certified_minimum, row_weights
from netdesign.design.riskmin.bound_multipliers import kkt_pair_weights, with_floor
from netdesign.design.riskmin.bound_relaxation import _Relaxation
from netdesign.design.riskmin.bound_rows import _aggregate_parts, _pole_family, _row_from_x
from netdesign.design.riskmin.bound_xsdp import VALUE_WEIGHT, tangent_x
from netdesign.design.riskmin.uniform import uniform_weights
from netdesign.design.spec import make_spec
from risk_core.minorants import minorant_grid

PARAMS = rc.PlatoonParameters()


def _sigma2(spec, w):
    c1 = rc.variance_constant(tau=PARAMS.tau, g=PARAMS.g)
    return rc.steady_state(spec.graph(w), tau=PARAMS.tau, beta=PARAMS.beta, g=PARAMS.g).sigma ** 2 / c1


@pytest.fixture(scope="module")
def spread_rows():
    """The tangent-optimal and the value-weighted X rows (:mod:`.bound_xsdp`) on geometric:14:5:2 (budget 70) at uniform weights, KKT-fitted p."""
    spec, budget = make_spec("geometric:14:5:2"), 70.0
    grid = minorant_grid(PARAMS.tau, PARAMS.beta, spec.ceiling)
    w0 = uniform_weights(spec, budget)
    lam0 = np.linalg.eigvalsh(spec.laplacian(w0))
    poles, ell = _pole_family(lam0, spec.ceiling, 6), 0.25 * lam0[1]
    p = with_floor(kkt_pair_weights(spec, w0, budget), 0.1)
    agg = _aggregate_parts(spec, w0, p, grid, poles, ell)
    scale = float(p @ _sigma2(spec, w0))
    rows = [_row_from_x(spec, agg, tangent_x(spec, budget, w0, agg, scale, value_weight=v)) for v in (0.0, VALUE_WEIGHT)]
    mu = 1.0
    value, w_min = certified_minimum(spec, budget, rows, poles, mu, w0)
    return spec, budget, rows, poles, mu, ell, p, w0, value, w_min


def test_certificate_is_below_the_rows_and_the_weighted_variance_of_random_designs(spread_rows):
    spec, budget, rows, poles, mu, ell, p, _, value, w_min = spread_rows
    assert len(rows) == 2 and np.isfinite(value) and value > 0
    rng = np.random.default_rng(11)
    checked = 0
    for t in range(200):  # random feasible designs, and designs near the minimiser (where the bound is tight)
        if t % 2:
            w = random_feasible(spec, budget, rng)
        else:
            w = w_min * np.exp(rng.normal(0.0, 0.3, spec.m))
            w *= (budget - spec.fixed_sum) / w.sum() * rng.uniform(0.9, 1.0)
        lam = np.linalg.eigvalsh(spec.laplacian(w))
        if lam[1] < ell or lam[-1] > spec.ceiling:
            continue
        checked += 1
        assert value <= _row_values(spec, w, rows, poles, mu).max() * (1 + 1e-9)
        assert value <= p @ _sigma2(spec, w) * (1 + 1e-9)
    assert checked > 100


def test_certificate_matches_the_lmi_relaxation_of_the_same_rows(spread_rows):
    """A second method: cvxpy's LMI programme min_w max_r h_r(w) (Clarabel) over the same box and budget."""
    spec, budget, rows, poles, mu, _, _, w0, value, _ = spread_rows
    s = float(budget / (spec.n - 1))
    f_scale = float(np.abs(_row_values(spec, w0, rows, poles, mu)).max())
    prog = _Relaxation(spec, budget, rows, poles, "worst", s, f_scale, 0.0)
    status, _ = prog.solve("clarabel", 60.0)
    assert status == "optimal"
    solver_opt = float(prog.problem.value) * f_scale
    assert value <= solver_opt * (1 + 1e-6)
    assert value >= solver_opt * (1 - 2e-3)
    # and it beats the tangent at the reference, which is why it is there
    assert value > rb._certified_at(spec, budget, rows, poles, mu, w0) + 1e-3 * abs(value)


def test_complete_graph_symmetric_row_is_minimised_at_uniform_weights():
    """h(w) = sum_i a_i sum_k 1 / (lambda_k + c_i): convex and symmetric under the complete graph's
    automorphisms, so its minimum over the budget simplex is at uniform weights, ``lambda_k = 2B/(n-1)``."""
    budget = 12.0
    spec, row, poles, exact = symmetric_complete_row(7, budget)
    start = random_feasible(spec, budget, np.random.default_rng(2))
    value, w = certified_minimum(spec, budget, [row], poles, 1.0, start)
    assert value <= exact * (1 + 1e-12)
    assert value == pytest.approx(exact, rel=1e-6)
    np.testing.assert_allclose(w, budget / spec.m, rtol=1e-3)


def test_row_weights_lp_beats_a_grid_of_row_weights(spread_rows):
    spec, budget, rows, poles, mu, _, _, _, _, w_min = spread_rows
    vals, grads = _affine(spec, rows, poles, mu, w_min, np.linalg.eigh(spec.laplacian(w_min)))
    const = vals - grads @ w_min
    lo, hi, room = spec.lower, spec.implied_upper(budget), budget - spec.fixed_sum

    def bound(pi):  # exact min over the box and budget of the pi-combination of the tangents
        return float(pi @ const) - _min_over_nu(-(pi @ grads), lo, hi, room)

    grid = max(bound(np.array([t, 1 - t])) for t in np.linspace(0, 1, 2001))
    pi = row_weights(spec, budget, rows, poles, mu, w_min)
    assert pi.min() >= 0 and pi.sum() == pytest.approx(1.0, abs=1e-12)
    assert bound(pi) >= grid - 1e-9 * abs(grid)


@pytest.mark.slow
@pytest.mark.parametrize(("candidates", "budget", "max_gap"), [
    ("geometric:30:6:1", 180.0, 0.075),  # 7.1 % measured (tangent certificate alone: 9.9 %)
    ("communities:24:3:1", 150.0, 0.05),
])
def test_gap_on_candidates_where_adjacent_vehicles_are_not_linked(candidates, budget, max_gap):
    from netdesign.design.riskmin.minimize import minimize_risk

    spec = make_spec(candidates)
    local = minimize_risk(candidates, budget=budget, random_starts=0, lower_bound=False)
    r = rb.risk_lower_bound(spec, budget, reference_weights=np.asarray(local.weights))
    assert r.status == "certified" and r.value <= local.sigma_max
    assert r.gap(local.sigma_max) <= max_gap
