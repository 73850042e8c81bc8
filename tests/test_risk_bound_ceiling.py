"""The bound's row minimisation where the eigenvalue ceiling binds, and the memory-light Newton (issue 14).

Checked against a second method (cvxpy's LMI programme of the same row with the ceiling LMI, Clarabel),
a closed form (a symmetric row on a complete graph whose constrained minimiser puts every eigenvalue on the
ceiling), the exact sigma of random feasible designs (ceiling included) and of designs near the
certificate's point, and, for the memory-light Newton, a naive dense assembly and double-precision solve.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from helpers import random_feasible

import risk_core as rc
from netdesign.design.riskmin import bound_newton, smooth
from netdesign.design.riskmin import lower_bound as rb
from netdesign.design.riskmin.bound_ceiling import KAPPA_FINAL, minimise_barrier, minimise_row_in_ceiling
from netdesign.design.riskmin.bound_certificate import _certified_at, _row_values
from netdesign.design.riskmin.bound_newton import hadamard_hessian, minimise_row
from netdesign.design.riskmin.bound_relaxation import _Relaxation
from netdesign.design.riskmin.bound_rows import _aggregate_row, _Row
from netdesign.design.riskmin.uniform import uniform_weights
from netdesign.design.spec import make_spec


def _sigma(spec, w):
    p = spec.params
    return rc.steady_state(spec.graph(w), tau=p.tau, beta=p.beta, g=p.g).sigma


def _into_ceiling(spec, w):
    top = np.linalg.eigvalsh(spec.laplacian(w))[-1]
    return w * min(1.0, spec.ceiling / top * (1 - 1e-9))


@pytest.fixture(scope="module")
def ceiling_row():
    """band:12:3 (budget 800) under the stability ceiling (156.7; uniform weights would reach 178): the row at the
    uniform design, which sits on the ceiling, with equal pair weights."""
    spec, budget = make_spec("band:12:3"), 800.0
    w0 = uniform_weights(spec, budget)
    assert np.linalg.eigvalsh(spec.laplacian(w0))[-1] == pytest.approx(spec.ceiling, rel=1e-9)
    st = rb._setup(spec, budget, "worst", w0)
    row = _aggregate_row(spec, w0, np.full(spec.n - 1, 1.0 / (spec.n - 1)), st.grid, st.poles, st.ell)
    assert row is not None
    return spec, budget, row, st, w0


def test_barrier_minimum_matches_the_lmi_programme_with_the_ceiling(ceiling_row):
    spec, budget, row, st, w0 = ceiling_row
    w, gaps = minimise_barrier(spec, budget, row, st.poles, st.s, w0)
    assert gaps and gaps[-1] <= 1e-6
    assert np.linalg.eigvalsh(spec.laplacian(w))[-1] < spec.ceiling
    value = _certified_at(spec, budget, [row], st.poles, st.s, w, barrier_dual=True)
    f_scale = float(abs(_row_values(spec, w0, [row], st.poles, st.s)[0]))
    prog = _Relaxation(spec, budget, [row], st.poles, "worst", budget / (spec.n - 1), f_scale, 0.0)
    assert prog.solve("clarabel", 60.0)[0] == "optimal"
    solver_opt = float(prog.problem.value) * f_scale
    assert value <= solver_opt * (1 + 1e-6)
    assert value >= solver_opt * (1 - 2 * KAPPA_FINAL)  # the barrier gives up kappa (n - 1) = KAPPA_FINAL |h|
    # the ceiling binds at the minimiser (the budget does not), and the tangent at w0 alone is far weaker
    assert np.linalg.eigvalsh(spec.laplacian(w))[-1] >= spec.ceiling * (1 - 1e-4)
    assert w.sum() < budget * 0.95
    assert _certified_at(spec, budget, [row], st.poles, st.s, w0) < value * (1 - 1e-2)


def test_certificate_below_the_row_and_the_objective_at_random_feasible_designs(ceiling_row):
    spec, budget, row, st, w0 = ceiling_row
    w = minimise_row_in_ceiling(spec, budget, row, st.poles, st.s, w0)
    value = _certified_at(spec, budget, [row], st.poles, st.s, w, barrier_dual=True)
    rng = np.random.default_rng(11)
    for t in range(200):
        x = random_feasible(spec, budget, rng) if t % 2 else _into_ceiling(spec, w * np.exp(rng.normal(0, 0.05, spec.m)))
        if x.sum() > budget:
            x *= budget / x.sum()
        assert value <= _row_values(spec, x, [row], st.poles, st.s)[0] * (1 + 1e-12)
        assert value <= _sigma(spec, x).max() ** 2 / st.c1


def test_complete_graph_on_the_ceiling_closed_form():
    """``h = tr(L^+)`` on complete:6 with ceiling 2 and a budget that could buy eigenvalues of 4: the constrained
    minimiser puts all five eigenvalues on the ceiling, ``min h = 5 / 2``; started from a random design."""
    spec, budget = make_spec("complete:6", ceiling=2.0), 15.0
    q = np.linalg.eigh(spec.laplacian(np.ones(spec.m)))[1][:, 1:]
    row = _Row(-1, 0.0, np.zeros(spec.m), np.array([1.0]), q)
    start = random_feasible(spec, budget, np.random.default_rng(2))
    w = minimise_row_in_ceiling(spec, budget, row, np.zeros(1), 1.0, start)
    value = _certified_at(spec, budget, [row], np.zeros(1), 1.0, w, barrier_dual=True)
    assert 2.5 * (1 - 2 * KAPPA_FINAL) <= value <= 2.5 * (1 + 1e-12)
    np.testing.assert_allclose(w, 2.0 / spec.n, rtol=1e-3)  # L = (2/6) * 6 (I - 11^T/6): every eigenvalue 2


def _naive_hessian(spec, terms):
    b = np.zeros((spec.n, spec.m))
    b[spec.edges[:, 0], np.arange(spec.m)] = 1.0
    b[spec.edges[:, 1], np.arange(spec.m)] = -1.0
    return sum(c * (b.T @ a @ b) * (b.T @ d @ b) for c, a, d in terms)


def test_block_assembly_against_the_dense_formula():
    rng = np.random.default_rng(8)
    spec = make_spec("band:30:4")
    x = rng.standard_normal((spec.n, spec.n))
    a, d = x @ x.T, np.cov(rng.standard_normal((spec.n, 3 * spec.n)))
    terms = [(0.7, a, d), (1.3, d, d)]
    old_block = bound_newton._BLOCK
    try:
        bound_newton._BLOCK = 17  # several blocks and a ragged last one (m = 110)
        got = hadamard_hessian(spec, terms)
    finally:
        bound_newton._BLOCK = old_block
    want = _naive_hessian(spec, terms)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())


class _DenseFactor:
    """The Newton systems solved in double by numpy on the explicitly formed free block (the reference)."""

    def __init__(self, hess, free, double=False):
        self.block = hess[np.ix_(free, free)]

    def solve(self, rhs):
        return np.linalg.solve(self.block, rhs)


def test_memory_light_newton_same_minimiser_as_the_dense_one(monkeypatch):
    """band:30:4 (budget 120), a synthetic convex row ``sum_i a_i tr(V^T (L + c_i I)^{-1} V)`` from a perturbed start:
    the block-assembled Hessian with the float32 factor refined in double, against the naive dense Hessian solved by
    numpy in double; both run to a relative gap of 1e-10."""
    spec, budget = make_spec("band:30:4"), 120.0
    rng = np.random.default_rng(3)
    v = rng.standard_normal((spec.n, spec.n))
    row = _Row(-1, 0.0, rng.uniform(0.0, 0.05, spec.m), np.array([1.0, 0.5, 2.0]), v - v.mean(axis=0))
    st = SimpleNamespace(poles=np.array([0.0, 1.0, 10.0]), s=1.0)
    start = uniform_weights(spec, budget) * np.exp(rng.normal(0.0, 0.4, spec.m))
    start *= budget / start.sum()
    light, gaps_light = minimise_row(spec, budget, row, st.poles, st.s, start, gap_rtol=1e-10, max_steps=30)
    monkeypatch.setattr(bound_newton, "_factor", lambda hess, free, double=False: _DenseFactor(hess, free))
    monkeypatch.setattr(bound_newton, "row_hessian", lambda spec, row, poles, mu, eig: _naive_hessian(
        spec, bound_newton._row_terms(row, poles, mu, eig)))
    dense, gaps_dense = minimise_row(spec, budget, row, st.poles, st.s, start, gap_rtol=1e-10, max_steps=30)
    assert gaps_light[0] > 1e-3 and gaps_light[-1] <= 1e-10 and gaps_dense[-1] <= 1e-10
    np.testing.assert_allclose(light, dense, rtol=0, atol=1e-8 * float(np.abs(dense).max()))


@pytest.fixture(scope="module")
def band80_ceiling():
    """band:80:4 (budget 400) with ceiling 12: a short descent's point, on the ceiling, as the reference."""
    spec, budget = make_spec("band:80:4", ceiling=12.0), 400.0
    assert rb.minimises_rows(spec)
    model = smooth.SmoothModel(spec, "worst", budget)
    pt = smooth.descend(model, uniform_weights(spec, budget), math.inf, temperatures=(1e1, 1e2), inner_iter=10)
    assert np.linalg.eigvalsh(spec.laplacian(pt.w))[-1] >= spec.ceiling * (1 - 1e-6)  # the ceiling binds
    return spec, budget, pt, rb.risk_lower_bound(spec, budget, reference_weights=pt.w)


@pytest.mark.slow
def test_ceiling_binding_bound_below_random_feasible_designs(band80_ceiling):
    spec, budget, pt, bound = band80_ceiling
    assert bound.status == "certified"
    sigma = float(np.sqrt(pt.value))
    assert 0 < bound.value <= sigma
    assert bound.gap(sigma) <= 0.10  # 86-100 % before the barrier path (the tangent at the reference: 0)
    rng = np.random.default_rng(12)
    near = bound.sdp_weights
    for t in range(200):
        if t % 2:
            w = random_feasible(spec, budget, rng)
        else:
            w = near * np.exp(rng.normal(0.0, 0.05, spec.m))
            w = _into_ceiling(spec, w * (budget - spec.fixed_sum) / w.sum() * rng.uniform(0.98, 1.0))
        assert np.linalg.eigvalsh(spec.laplacian(w))[-1] <= spec.ceiling
        assert bound.value <= _sigma(spec, w).max()
