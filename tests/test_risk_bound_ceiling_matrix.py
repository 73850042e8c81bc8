"""The ceiling multiplier of the risk lower bound where the ceiling binds with a cluster of eigenvalues.

``Y = U S U^T`` with ``S >= 0`` from one SDP (:func:`bound_certificate.best_ceiling`): checked for
validity against random feasible designs (``risk_core.steady_state``), for optimality of ``S`` by
perturbation (the exact minimum is concave in ``S``), against the scalar multiplier it extends, and for
tightness on a design whose top eigenvalue has multiplicity four (13.5 % gap with the scalar multiplier).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import random_feasible

import netdesign as nd
import risk_core as rc
from netdesign.design.riskmin import bound_certificate as bc
from netdesign.design.riskmin import lower_bound as rb
from netdesign.design.spec import make_spec
from risk_core.minorants import minorant_grid

PARAMS = rc.PlatoonParameters()


def _at_ceiling(spec, budget, rng):
    """A random feasible design scaled so that ``lambda_n`` is exactly the ceiling (budget permitting)."""
    w = random_feasible(spec, budget, rng)
    return w * spec.ceiling / np.linalg.eigvalsh(spec.laplacian(w))[-1]


@pytest.fixture(scope="module")
def tangent_case():
    spec = make_spec("band:10:4", ceiling=1.5)
    budget = 30.0
    rng = np.random.default_rng(4)
    w_at = _at_ceiling(spec, budget, rng)
    lam, q = np.linalg.eigh(spec.laplacian(w_at))
    grid = minorant_grid(PARAMS.tau, PARAMS.beta, spec.ceiling)
    poles = rb._pole_family(lam, spec.ceiling, 6)
    rows = [rb._aggregate_row(spec, w_at, rng.dirichlet(np.ones(spec.n - 1)), grid, poles, 0.25 * lam[1])]
    tangent = bc._tangent(spec, rows, poles, 1.0, np.ones(1), w_at, (lam, q))
    return spec, budget, w_at, rows, poles, tangent, lam, q


def test_matrix_multiplier_is_optimal_and_beats_the_scalar_one(tangent_case):
    spec, budget, _, _, _, tangent, lam, q = tangent_case
    u = q[:, max(1, lam.size - bc.CEILING_MODES):]
    s = bc._ceiling_matrix(spec, budget, tangent, u)
    assert s is not None and np.linalg.eigvalsh(s).min() >= -1e-12 * np.abs(s).max()
    value = bc._min_affine(spec, budget, tangent, u @ s @ u.T, None, 0.0, 1.0)
    # no PSD perturbation of S does better (the exact minimum is concave in S: local = global)
    rng = np.random.default_rng(0)
    for _ in range(30):
        d = rng.normal(size=s.shape)
        d = d @ d.T if rng.uniform() < 0.5 else d + d.T
        trial = s + 1e-3 * np.abs(s).max() * d
        ev, vec = np.linalg.eigh(trial)
        trial = (vec * np.clip(ev, 0, None)) @ vec.T
        assert bc._min_affine(spec, budget, tangent, u @ trial @ u.T, None, 0.0, 1.0) <= value + 1e-7 * abs(value)
    top = q[:, lam >= spec.ceiling * (1 - bc._AT_CEILING_RTOL)]
    scale = float(np.abs(bc._edge_inner(spec, tangent[1]) + tangent[2]).max())
    scalar = bc.best_over_gamma(spec, budget, tangent, top @ top.T, scale, 1.0)
    assert bc.best_ceiling(spec, budget, tangent, lam, q, 1.0) >= max(value, scalar)
    assert value > scalar  # here the cluster needs the matrix


def test_certificate_with_matrix_multiplier_below_random_feasible_designs(tangent_case):
    spec, budget, w_at, rows, poles, _, _, _ = tangent_case
    c1 = rc.variance_constant(tau=PARAMS.tau, g=PARAMS.g)
    g = bc._certified_at(spec, budget, rows, poles, 1.0, w_at)
    rng = np.random.default_rng(7)
    for _ in range(200):
        w = random_feasible(spec, budget, rng) if rng.uniform() < 0.5 else _at_ceiling(spec, budget, rng)
        sigma = rc.steady_state(spec.graph(w), tau=PARAMS.tau, beta=PARAMS.beta, g=PARAMS.g).sigma
        assert g <= sigma.max() ** 2 / c1


@pytest.mark.slow
def test_ceiling_binding_design_certified():
    """band:10:4, budget 30, ceiling 1.5: four eigenvalues at the ceiling; certified within 1 % (was 13.5 %)."""
    r = nd.minimize_risk("band:10:4", budget=30.0, ceiling=1.5, random_starts=0)
    lam = np.linalg.eigvalsh(r.spec.laplacian(r.weights))
    assert np.sum(lam >= 1.5 * (1 - 1e-5)) >= 2
    assert r.status == "certified" and r.gap <= 0.01
    rng = np.random.default_rng(3)
    for _ in range(50):
        w = random_feasible(r.spec, 30.0, rng)
        assert r.sigma_lower_bound <= rc.steady_state(r.spec.graph(w), tau=PARAMS.tau, beta=PARAMS.beta,
                                                      g=PARAMS.g).sigma.max()
