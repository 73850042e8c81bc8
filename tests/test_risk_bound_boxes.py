"""The Loewner-sandwich bound of the worst-pair sigma over a weight box (issue 14, research stage).

Checked against the exact sigma of the risk core: 200 random feasible designs inside boxes of a geometric
and a two-community candidate set, a dense grid over a box of a 5-vehicle ring, the design at the centre
of a shrinking box (the bound must come within 1 %: not vacuous), and bad input.
"""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

import risk_core as rc
from netdesign.design.riskmin.bound_boxes import BoxBound, box_bound
from netdesign.design.spec import make_spec

PARAMS = rc.PlatoonParameters()


def _sigma(spec, w) -> float:
    return float(rc.steady_state(spec.graph(w), tau=PARAMS.tau, beta=PARAMS.beta, g=PARAMS.g).sigma.max())


def _feasible(spec, budget, w) -> bool:
    lam = np.linalg.eigvalsh(spec.laplacian(w))
    return bool(w.sum() + spec.fixed_sum <= budget and lam[-1] <= spec.ceiling and lam[1] > 1e-12)


@pytest.mark.parametrize(("candidates", "budget"), [("geometric:12:5:2", 60.0), ("communities:12:2:1", 60.0)])
def test_below_200_random_feasible_designs_inside_their_boxes(candidates, budget):
    """Four boxes around a random design (relative half-widths 2-20 %), 50 feasible designs drawn in each.

    The bound must hold at every design and, on the narrow boxes, come within 20 % of the least sigma drawn.
    """
    spec = make_spec(candidates)
    rng = np.random.default_rng(23)
    w0 = rng.dirichlet(np.full(spec.m, 2.0)) * budget * 0.9
    checked = 0
    for half in (0.02, 0.05, 0.1, 0.2):
        lo, hi = w0 * (1 - half), np.minimum(w0 * (1 + half), spec.implied_upper(budget))
        b = box_bound(spec, budget, lo, hi)
        sigmas = []
        for _ in range(50):
            w = lo + (hi - lo) * rng.uniform(size=spec.m) ** rng.choice([0.3, 1.0, 3.0])
            if not _feasible(spec, budget, w):
                continue
            sigmas.append(_sigma(spec, w))
            assert b.value <= sigmas[-1], (half, b, sigmas[-1])
        checked += len(sigmas)
        if half <= 0.05:
            assert b.value >= 0.8 * min(sigmas)
    assert checked >= 150


@pytest.mark.slow
def test_dense_grid_over_a_box_of_a_five_vehicle_ring():
    """Every grid design (4^5 points, budget cut) of a wide box is at or above the bound, which is positive."""
    spec = make_spec("pcycle:5:2")
    budget = 10.0
    lo, hi = np.array([1.0, 1.2, 0.8, 1.5, 1.0]), np.array([2.5, 2.6, 2.4, 3.0, 2.2])
    b = box_bound(spec, budget, lo, hi)
    assert 0 < b.value < np.inf
    least = np.inf
    for point in itertools.product(*(np.linspace(a, c, 4) for a, c in zip(lo, hi))):
        w = np.array(point)
        if _feasible(spec, budget, w):
            least = min(least, _sigma(spec, w))
    assert b.value <= least
    assert b.value >= 0.3 * least  # a wide box: the sandwich loses much, but not everything


def test_tends_to_the_objective_as_the_box_shrinks():
    """At half-width 0.1 % around a design the bound keeps 99 % of sigma; wider boxes keep less (monotone)."""
    spec = make_spec("communities:12:2:1")
    w = np.random.default_rng(5).dirichlet(np.full(spec.m, 2.0)) * 50.0
    sigma = _sigma(spec, w)
    values = [box_bound(spec, 60.0, w * (1 - h), w * (1 + h)).value for h in (1e-3, 1e-2, 1e-1)]
    assert 0.99 * sigma <= values[0] <= sigma
    assert values[0] >= values[1] >= values[2]


def test_a_spread_candidate_set_keeps_most_of_sigma_on_a_narrow_box():
    """geometric:30:6:1 (budget 180), a spread design: a +-1 % box keeps at least 90 % of its sigma."""
    spec = make_spec("geometric:30:6:1")
    w = np.random.default_rng(1).dirichlet(np.full(spec.m, 3.0)) * 180.0
    sigma = _sigma(spec, w)
    b = box_bound(spec, 180.0, 0.99 * w, np.minimum(1.01 * w + 0.02, spec.implied_upper(180.0)))
    assert 0.9 * sigma <= b.value <= sigma


def test_boxes_without_feasible_designs_and_json():
    spec = make_spec("path:4")
    over = box_bound(spec, 3.0, np.full(3, 2.0), np.full(3, 3.0))  # the lower corner alone spends 6 > 3
    assert over.value == np.inf
    b = box_bound(spec, 6.0, np.full(3, 1.0), np.full(3, 2.0))
    assert isinstance(b, BoxBound) and 0 < b.value < np.inf
    d = b.to_dict()
    assert json.loads(json.dumps(d)) == d and d["value"] == b.value


@pytest.mark.parametrize(("lower", "upper", "word"), [
    (np.ones(2), np.ones(3), "shape"),
    (np.full(3, -1.0), np.ones(3), ">= 0"),
    (np.full(3, 2.0), np.ones(3), "lower must be <= upper"),
    (np.full(3, np.nan), np.ones(3), "finite"),
    ("a", np.ones(3), "numeric"),
])
def test_bad_boxes_get_a_one_line_error(lower, upper, word):
    with pytest.raises(rc.InvalidParameterError, match=word):
        box_bound(make_spec("path:4"), 6.0, lower, upper)


@pytest.mark.parametrize(("candidates", "budget"), [("geometric:12:5:2", 60.0), ("communities:12:2:1", 60.0)])
def test_tangent_box_bound_below_200_random_designs_of_its_orthant(candidates, budget):
    """The orthant ``w >= 0.4 w0`` (upper: the implied bounds) of a random design ``w0``: 200 feasible designs in it.

    Half are drawn near ``w0`` (log-normal factors, clipped into the orthant and the budget). The bound must
    beat the budget-blind :func:`box_bound` of the same box, and on the box ``w0 (1 +- 10 %)`` come within
    15 % of ``sigma(w0)`` (not vacuous).
    """
    from netdesign.design.riskmin.bound_boxes import tangent_box_bound

    spec = make_spec(candidates)
    rng = np.random.default_rng(29)
    w0 = rng.dirichlet(np.full(spec.m, 2.0)) * (budget - spec.fixed_sum)
    lo, hi = 0.4 * w0, spec.implied_upper(budget)
    b = tangent_box_bound(spec, budget, lo, hi, reference=w0)
    assert b.value > box_bound(spec, budget, lo, hi).value
    sigmas = []
    for t in range(200):
        if t % 2:
            w = np.maximum(w0 * np.exp(0.2 * rng.normal(size=spec.m)), lo)
        else:
            w = lo + rng.dirichlet(np.full(spec.m, 0.5)) * (budget - spec.fixed_sum - lo.sum()) * rng.uniform(0.5, 1)
        if w.sum() > budget - spec.fixed_sum:
            w = lo + (w - lo) * (budget - spec.fixed_sum - lo.sum()) / (w - lo).sum()
        if not _feasible(spec, budget * (1 + 1e-12), w):
            continue
        sigmas.append(_sigma(spec, w))
        assert b.value <= sigmas[-1], (b, sigmas[-1])
    assert len(sigmas) >= 150
    narrow = tangent_box_bound(spec, budget, 0.9 * w0, 1.1 * w0, reference=w0)  # the optimum of the box is near w0
    assert 0.85 * _sigma(spec, w0) <= narrow.value <= _sigma(spec, 0.9 * w0)
    assert narrow.value >= box_bound(spec, budget, 0.9 * w0, 1.1 * w0).value


@pytest.mark.slow
def test_tangent_box_bound_on_a_tiny_instance_against_a_dense_grid():
    """band:5:2 (7 edges), budget 14, orthant ``w >= 0.5 w*`` of the local optimum ``w*`` of ``minimize_risk``.

    Every design of a dense grid on the orthant's budget face (step 1/6 of what is left to spend) is at or
    above the bound, ``w*`` itself too, and the bound keeps 99 % of ``sigma*`` (``sigma*`` is the least
    value found: the bound is then tight, and any error in its construction shows).
    """
    from netdesign.design.riskmin.bound_boxes import tangent_box_bound
    from netdesign.design.riskmin.minimize import minimize_risk

    spec = make_spec("band:5:2")
    budget = 14.0
    w_star = np.asarray(minimize_risk(spec, budget=budget, lower_bound=False, random_starts=0).weights, dtype=float)
    sigma_star = _sigma(spec, w_star)
    lo = 0.5 * w_star
    b = tangent_box_bound(spec, budget, lo, spec.implied_upper(budget), reference=w_star)
    room = budget - lo.sum()
    least, steps = np.inf, 6
    for split in itertools.product(range(steps + 1), repeat=spec.m):
        if sum(split) != steps:
            continue
        w = lo + room * np.array(split) / steps
        if _feasible(spec, budget * (1 + 1e-12), w):
            least = min(least, _sigma(spec, w))
    assert b.value <= least and b.value <= sigma_star
    assert b.value >= 0.99 * sigma_star


@pytest.mark.slow
def test_cover_bound_on_a_tiny_instance_against_brute_force():
    """band:5:2, budget 14: the orthant-and-slabs bound lies below a dense grid of the budget face and ``sigma*``.

    Grid: every split of the budget in steps of 1/8 (3003 designs); the bound must keep 95 % of ``sigma*``.
    """
    from netdesign.design.riskmin.bound_cover import cover_bound, heavy_spanning_edges
    from netdesign.design.riskmin.minimize import minimize_risk

    spec = make_spec("band:5:2")
    budget = 14.0
    w_star = np.asarray(minimize_risk(spec, budget=budget, lower_bound=False, random_starts=0).weights, dtype=float)
    sigma_star = _sigma(spec, w_star)
    heavy = heavy_spanning_edges(spec, w_star, 3)
    out = cover_bound(spec, budget, w_star, theta=0.3, heavy=heavy, slab_time=10.0)
    assert out.complete and len(out.slabs) == heavy.size
    least, steps = np.inf, 8
    for split in itertools.product(range(steps + 1), repeat=spec.m):
        if sum(split) != steps:
            continue
        w = budget * np.array(split) / steps
        if _feasible(spec, budget * (1 + 1e-12), w):
            least = min(least, _sigma(spec, w))
    assert out.value <= min(least, sigma_star)
    assert out.value >= 0.95 * sigma_star
    assert all(b <= s * (1 + 1e-9) for _, b, s in out.slabs)  # each slab's bound below its own design
    d = out.to_dict()
    assert json.loads(json.dumps(d)) == d


def test_cover_bound_refuses_bad_theta_and_disconnected_heavy_edges():
    from netdesign.design.riskmin.bound_cover import cover_bound

    spec = make_spec("band:5:2")
    with pytest.raises(rc.InvalidParameterError, match="theta"):
        cover_bound(spec, 14.0, np.full(spec.m, 2.0), theta=1.5)
    with pytest.raises(rc.InvalidParameterError, match="connect"):
        cover_bound(spec, 14.0, np.full(spec.m, 2.0), heavy=np.array([0]))


def test_tangent_box_bound_refuses_a_bad_reference():
    from netdesign.design.riskmin.bound_boxes import tangent_box_bound

    spec = make_spec("path:4")
    with pytest.raises(rc.InvalidParameterError, match="reference must be finite"):
        tangent_box_bound(spec, 6.0, np.full(3, 1.0), np.full(3, 2.0), reference=np.ones(2))
    with pytest.raises(rc.InvalidParameterError, match="connected"):
        tangent_box_bound(spec, 6.0, np.full(3, 1.0), np.full(3, 2.0), reference=np.array([1.0, 0.0, 1.0]))
