"""The saddle stage of the risk lower bound (issue 14): the best row of the aggregate family by cutting planes.

Checked against exact sigma of 200 random feasible designs (every row and every certified value),
a brute-force grid over the weights of a tiny instance, Kelley's invariants (the master is an upper
bound that only falls) and, on a candidate set where adjacent vehicles are not linked, the bound
of the earlier stages.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from helpers import designs_around, random_feasible, simplex_grid_worst

import risk_core as rc
from netdesign.design.riskmin import bound_saddle as bs
from netdesign.design.riskmin import lower_bound as rb
from netdesign.design.riskmin.bound_certificate import _row_values
from netdesign.design.riskmin.bound_multipliers import kkt_pair_weights, with_floor
from netdesign.design.riskmin.bound_rows import _aggregate_parts
from netdesign.design.riskmin.uniform import uniform_weights
from netdesign.design.spec import make_spec

PARAMS = rc.PlatoonParameters()
C1 = rc.variance_constant(tau=PARAMS.tau, g=PARAMS.g)

SPREAD = [("geometric:14:5:2", 70.0), ("communities:12:2:1", 60.0)]


def _worst2(spec, w):
    """``max_j sigma_j^2 / c1`` by the risk core (independent of the bound's numerics)."""
    return float(rc.steady_state(spec.graph(w), tau=PARAMS.tau, beta=PARAMS.beta, g=PARAMS.g).sigma.max() ** 2 / C1)


def _saddle(spec, budget, w0, rounds, rho=bs.PROXIMAL):
    st = rb._setup(spec, budget, "worst", w0)
    agg = _aggregate_parts(spec, st.ref, with_floor(kkt_pair_weights(spec, st.ref, budget), 0.1), st.grid,
                           st.poles, st.ell)
    out = bs.saddle_bound(spec, budget, agg, st.poles, st.s, st.ref, st.ref_obj, deadline=time.perf_counter() + 60,
                          rho=rho, max_rounds=rounds)
    return st, out


@pytest.fixture(scope="module", params=SPREAD, ids=[c for c, _ in SPREAD])
def saddle(request):
    """Two rounds of plain Kelley cutting planes (``rho = 0``) from uniform weights."""
    candidates, budget = request.param
    spec = make_spec(candidates)
    st, out = _saddle(spec, budget, uniform_weights(spec, budget), 2, rho=0.0)
    return spec, budget, st, out


def test_every_row_and_the_certified_value_are_below_200_random_feasibledesigns_around(saddle):
    """Each round's row (free pair weights) and the certified value bound max_j sigma_j^2 from below.

    Half the designs are near the reference, where the rows come within a few tenths of the
    objective (the check is not vacuous).
    """
    spec, budget, st, out = saddle
    assert out.rounds == 2 and len(out.rows) == 2 and np.isfinite(out.value)
    checked, closest = 0, 0.0
    for w in designs_around(spec, budget, st.ref, np.random.default_rng(17)):
        worst = _worst2(spec, w)
        assert out.value <= worst * (1 + 1e-9)
        if np.linalg.eigvalsh(spec.laplacian(w))[1] < st.ell:  # the rows hold where lambda_2 >= ell
            assert min(out.value, st.split) <= worst
            continue
        checked += 1
        rows = _row_values(spec, w, out.rows, st.poles, st.s)
        assert np.all(rows <= worst * (1 + 1e-9))
        closest = max(closest, float(rows.max() / worst))
    assert checked > 150 and closest > 0.7
    assert out.value <= st.ref_obj * (1 + 1e-9)


def test_master_is_an_upper_bound_that_only_falls(saddle):
    """Kelley: the master value (h at the cut points only) is above every certified value, and more cuts lower it."""
    _, _, _, out = saddle
    masters = np.array([m for m, _ in out.history])
    certified = np.array([c for _, c in out.history])
    assert np.all(np.diff(masters) <= 1e-6 * masters[0])
    assert np.all(certified <= masters.min() * (1 + 1e-6))
    assert out.upper == pytest.approx(masters.min(), rel=1e-12)


def test_saddle_below_brute_force_optimum_on_tiny_communities():
    """communities:6:1:0 (7 edges), budget 8: a grid over the budget simplex (step B / 9).

    The certified value (proximal rounds) is below the grid's best design and not trivial: at least 0.7
    of it (the grid design, the reference, is not a KKT point).
    """
    spec = make_spec("communities:6:1:0")
    budget = 8.0
    grid, worst = simplex_grid_worst(spec, budget, 9)  # max_j sigma_j^2 / c1
    best = float(worst.min())
    w_best = grid[np.argmin(worst)]
    assert _worst2(spec, w_best) == pytest.approx(best, rel=1e-9)
    st, out = _saddle(spec, budget, w_best, 2)
    assert out.value <= best
    assert min(out.value, st.split) >= 0.7 * best


def test_stage_is_skipped_where_it_cannot_help():
    """Mean objective, a gap already within SADDLE_GAP, or too little time: no stage (None)."""
    spec, budget = make_spec("geometric:14:5:2"), 70.0
    w0 = random_feasible(spec, budget, np.random.default_rng(3))
    st = rb._setup(spec, budget, "worst", w0)
    p = kkt_pair_weights(spec, w0, budget)
    far = time.perf_counter() + 60
    assert bs.saddle_stage(spec, budget, st, p, st.reference_value(), far) is None  # gap 0
    assert bs.saddle_stage(spec, budget, st, p, 0.0, time.perf_counter() + 1.0) is None  # no time
    st_mean = rb._setup(spec, budget, "mean", w0)
    assert bs.saddle_stage(spec, budget, st_mean, np.ones(spec.n - 1), 0.0, far) is None


@pytest.mark.slow
@pytest.mark.parametrize("candidates, budget, gain", [("geometric:30:6:1", 180.0, 0.005),
                                                      ("geometric:60:6:3", 360.0, 0.01)])
def test_stage_improves_the_bound_on_a_geometric_local_optimum(candidates, budget, gain):
    """From the optimiser's local design the saddle stage lowers the gap; the bound stays below the design.

    geometric:30:6:1 (Clarabel master): about 7 % without the stage, about 6 % with it (the family cannot reach
    5 % there: its master value stays near 0.89 of sigma^2, see the theory note). geometric:60:6:3 (the SCS master
    above 40 vehicles): 9.2 % -> 7.1 % measured.
    """
    from netdesign.design.riskmin.minimize import minimize_risk

    spec = make_spec(candidates)
    local = minimize_risk(spec, budget=budget, random_starts=0, lower_bound=False)
    w = np.asarray(local.weights)
    saved = bs.SADDLE_GAP
    try:
        bs.SADDLE_GAP = 1.0  # disables the stage
        before = rb.risk_lower_bound(spec, budget, reference_weights=w, time_limit=300)
    finally:
        bs.SADDLE_GAP = saved
    after = rb.risk_lower_bound(spec, budget, reference_weights=w, time_limit=300)
    assert after.status == "certified" and after.value <= local.sigma_max
    assert after.gap(local.sigma_max) <= before.gap(local.sigma_max) - gain


def test_warm_start_from_the_sdp_row_beats_the_cold_start_and_stays_valid():
    """geometric:14:5:2 (budget 70): started from the SDP row of bound_xsdp (its ``(G, p)`` the first centre, its
    minimiser a second cut), one proximal round certifies at least what the cold start (the segment row) does in
    one round, never reports less than the start's own value, and its rows stay below 100 random feasible designs.
    """
    from netdesign.design.riskmin.bound_descent import certified_minimum
    from netdesign.design.riskmin.bound_xsdp import xsdp_candidates

    spec, budget = make_spec("geometric:14:5:2"), 70.0
    st = rb._setup(spec, budget, "worst", uniform_weights(spec, budget))
    agg = _aggregate_parts(spec, st.ref, with_floor(kkt_pair_weights(spec, st.ref, budget), 0.1), st.grid,
                           st.poles, st.ell)
    xr = xsdp_candidates(spec, budget, st.ref, agg, st.ref_obj)[0]
    row = rb._row_from_x(spec, agg, xr)
    value, w_at = certified_minimum(spec, budget, [row], st.poles, st.s, st.ref)
    warm = bs.SaddleStart(agg, xr, w_at, value)
    far = time.perf_counter() + 60
    cold = bs.saddle_bound(spec, budget, agg, st.poles, st.s, st.ref, st.ref_obj, deadline=far, max_rounds=1)
    hot = bs.saddle_bound(spec, budget, agg, st.poles, st.s, st.ref, st.ref_obj, deadline=far, max_rounds=1,
                          start=warm)
    assert hot.points[1] is w_at and hot.rounds == 1
    assert hot.w_best is None or hot.value > value  # only a round that beats the start is reported
    assert max(hot.value, value) >= cold.value * (1 - 1e-9)
    rng = np.random.default_rng(5)
    for w in designs_around(spec, budget, st.ref, rng):
        if np.linalg.eigvalsh(spec.laplacian(w))[1] < st.ell:
            continue
        assert np.all(_row_values(spec, w, hot.rows, st.poles, st.s) <= _worst2(spec, w) * (1 + 1e-9))
