"""The first-order (SCS) master of the saddle stage (issue 14, ``geometric:60:6:S``) and the numpy rebuild of its rows.

The SCS master only proposes ``(G, p)``; every row is rebuilt in numpy (``sym G`` projected on the PSD cone,
``p`` re-optimised for ``G``) and every value certified there. Checked against the Clarabel master (Kelley's
values), the exact sigma of random feasible designs and of a brute-force grid design, and a direct SLSQP
solution of the pair-weight problem.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import scipy.optimize
from helpers import designs_around, simplex_grid_worst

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


def _start(spec, budget, w0):
    st = rb._setup(spec, budget, "worst", w0)
    agg = _aggregate_parts(spec, st.ref, with_floor(kkt_pair_weights(spec, st.ref, budget), 0.1), st.grid,
                           st.poles, st.ell)
    return st, agg


def _run(spec, budget, st, agg, master, rho, rounds):
    return bs.saddle_bound(spec, budget, agg, st.poles, st.s, st.ref, st.ref_obj, deadline=time.perf_counter() + 60,
                           rho=rho, max_rounds=rounds, master=master)


@pytest.mark.parametrize(("candidates", "budget"), SPREAD, ids=[c for c, _ in SPREAD])
def test_scs_kelley_master_agrees_with_clarabel(candidates, budget):
    """Plain Kelley (rho = 0), one round (the same cut, at the reference): the SCS master's value matches the
    interior-point master's to 1e-3, and so do the certified values of their rows."""
    spec = make_spec(candidates)
    st, agg = _start(spec, budget, uniform_weights(spec, budget))
    scs = _run(spec, budget, st, agg, "scs", 0.0, 1)
    ipm = _run(spec, budget, st, agg, "clarabel", 0.0, 1)
    assert scs.rounds == ipm.rounds == 1
    (m_scs, v_scs), (m_ipm, v_ipm) = scs.history[0], ipm.history[0]
    assert m_scs == pytest.approx(m_ipm, rel=1e-3)
    assert v_scs == pytest.approx(v_ipm, rel=1e-2, abs=1e-2 * abs(m_ipm))


@pytest.mark.parametrize(("candidates", "budget"), SPREAD, ids=[c for c, _ in SPREAD])
def test_scs_rows_and_certified_value_are_below_200_random_feasibledesigns_around(candidates, budget):
    """Proximal rounds with the SCS master: each row and the certified value bound max_j sigma_j^2 from below."""
    spec = make_spec(candidates)
    st, agg = _start(spec, budget, uniform_weights(spec, budget))
    out = _run(spec, budget, st, agg, "scs", None, 3)
    assert out.rounds >= 1 and out.rows
    checked = 0
    for w in designs_around(spec, budget, st.ref, np.random.default_rng(23)):
        worst = _worst2(spec, w)
        assert out.value <= worst * (1 + 1e-9)
        if np.linalg.eigvalsh(spec.laplacian(w))[1] < st.ell:  # the rows hold where lambda_2 >= ell
            continue
        checked += 1
        assert np.all(_row_values(spec, w, out.rows, st.poles, st.s) <= worst * (1 + 1e-9))
    assert checked > 150


def test_the_masters_value_is_no_bound_the_certified_value_is():
    """communities:6:1:0 (7 edges), budget 8, from uniform weights: Kelley's master value (SCS, two cuts) lies
    *above* the best design of a grid over the budget simplex (step B / 9), so reporting the master's output
    would be wrong; the value certified in numpy is below that design."""
    spec = make_spec("communities:6:1:0")
    budget = 8.0
    best = float(simplex_grid_worst(spec, budget, 9)[1].min())  # max_j sigma_j^2 / c1 of the best grid design
    st, agg = _start(spec, budget, uniform_weights(spec, budget))
    out = _run(spec, budget, st, agg, "scs", 0.0, 2)
    assert min(model for model, _ in out.history) > 1.2 * best  # the master's model: not a bound
    assert np.isfinite(out.value) and out.value <= best


def test_perturbed_proposal_is_rebuilt_into_a_valid_higher_row():
    """An SCS proposal made worse on purpose (``sym G`` indefinite, 90 % of ``p`` on one pair): the rebuilt row is
    convex-admissible, stays below 200 random feasible designs, and is at least the row of the projected ``G``
    with the perturbed ``p`` at every design (the re-optimised ``p`` lowers only the cost term)."""
    spec, budget = make_spec("geometric:14:5:2"), 70.0
    st, agg = _start(spec, budget, uniform_weights(spec, budget))
    root = float(np.sqrt(st.ref_obj))
    coords = agg.q_nz[1:, :] - agg.q_nz[:-1, :]
    mats = [bs._psi_in_basis(spec, agg, st.ref) / root]
    _, g, p = bs._WarmMaster(coords, 0.0, 1).solve(mats, (np.zeros_like(coords), agg.p))
    k = p.size
    g_bad = g - 0.05 * np.linalg.norm(g, 2) * np.eye(k)
    assert np.linalg.eigvalsh(0.5 * (g_bad + g_bad.T))[0] < 0
    p_bad = 0.1 * p + 0.9 * np.eye(k)[0]
    row = bs._row_of(spec, agg, coords, g_bad, p_bad, root, repair=True)
    assert row is not None
    # the projected G, with the perturbed p: h(w) = 2 tr(psi(L(w)) sym G) - sum_j |H e_j|^2 / p_j (scaled units)
    sym = 0.5 * (g_bad + g_bad.T)
    ev, vec = np.linalg.eigh(sym)
    g_proj = g_bad + (vec * np.clip(-ev, 0.0, None)) @ vec.T
    cost_bad = float(np.sum(np.linalg.solve(coords.T, g_proj.T) ** 2 / p_bad[:, None]))
    sym_proj = 0.5 * (g_proj + g_proj.T)
    assert np.linalg.eigvalsh(sym_proj)[0] >= -1e-12 * np.linalg.norm(sym_proj, 2)
    higher = 0
    for w in designs_around(spec, budget, st.ref, np.random.default_rng(8)):
        if np.linalg.eigvalsh(spec.laplacian(w))[1] < st.ell:
            continue
        value = float(_row_values(spec, w, [row], st.poles, st.s)[0])
        naive = st.ref_obj * (2.0 * float(np.sum(bs._psi_in_basis(spec, agg, w) / root * sym_proj)) - cost_bad)
        assert value <= _worst2(spec, w) * (1 + 1e-9)
        assert value >= naive - 1e-9 * abs(naive)
        higher += value > naive + 1e-6 * abs(naive)
    assert higher > 100


def test_best_pair_weights_against_slsqp():
    """``argmin sum_j a_j^2 / p_j`` over the floored simplex, against scipy's SLSQP on the same problem."""
    rng = np.random.default_rng(4)
    for k, floor in ((8, 0.02), (20, 1e-4), (5, 0.19)):
        a = rng.random(k) ** 3
        a[0] = 0.0
        p = bs.best_pair_weights(a, floor)
        assert p.sum() == pytest.approx(1.0, abs=1e-12) and p.min() >= floor * (1 - 1e-12)
        res = scipy.optimize.minimize(lambda x, a=a: float(np.sum(a**2 / x)), np.full(k, 1.0 / k), method="SLSQP",
                                      bounds=[(floor, 1.0)] * k,
                                      constraints=[{"type": "eq", "fun": lambda x: x.sum() - 1.0}],
                                      options={"ftol": 1e-15, "maxiter": 1000})
        assert float(np.sum(a**2 / p)) == pytest.approx(res.fun, rel=1e-6)
        assert float(np.sum(a**2 / p)) <= res.fun * (1 + 1e-9)
