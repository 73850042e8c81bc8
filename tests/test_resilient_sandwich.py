"""The tangent sandwich on failure Laplacians (:mod:`netdesign.design.resilient.sandwich`).

Checked against R by full recomputation (the nominal network and every network with one link removed,
:func:`risk_core.steady_state` each): 200 random feasible designs inside an orthant and inside a slab
(a box with one edge capped, failures included), a dense grid over an orthant of a 4-vehicle ring with a
chord, the reference inside the box (the bound must stay below it and, on narrow boxes, come close to it:
not vacuous), the cutting-plane rounds (never weaker), and bad input.
"""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from helpers import naive_resilient_r

import risk_core as rc
from netdesign import make_spec
from netdesign.design.resilient.sandwich import scenario_box_bound
from netdesign.design.resilient.scenarios import failure_scenarios, scenario_spectra


def _draws(spec, budget, ref, lo, hi, rng, count):
    """Feasible designs inside ``lo <= w <= hi``, ``sum(w) <= budget``: half near ``ref``, half spread."""
    room = budget - spec.fixed_sum
    out = []
    for t in range(count):
        if t % 2:
            w = np.clip(ref * np.exp(0.3 * rng.normal(size=spec.m)), lo, hi)
        else:
            w = np.minimum(lo + rng.dirichlet(np.full(spec.m, 0.5)) * (room - lo.sum()) * rng.uniform(0.5, 1.0), hi)
        if w.sum() > room:
            w = lo + (w - lo) * (room - lo.sum()) / (w - lo).sum()
        lam = np.linalg.eigvalsh(spec.laplacian(w))
        if lam[-1] <= spec.ceiling and np.all(w >= lo) and np.all(w <= hi * (1 + 1e-12)):
            out.append(w)
    return out


def _ref(spec, budget, seed):
    """A random design using the whole budget (the tangents and fits are taken there; any design is valid)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(0.5, 1.5, spec.m) * (budget - spec.fixed_sum) / spec.m


@pytest.mark.slow
def test_orthant_bound_below_200_random_designs_with_failures():
    """band:6:2 (9 links, 10 scenarios), budget 12: the orthant ``w >= 0.5 w0`` of a random ``w0``, every scenario."""
    spec = make_spec("band:6:2")
    sc = failure_scenarios(spec)
    budget = 12.0
    w0 = _ref(spec, budget, 1)
    lo, hi = 0.5 * w0, spec.implied_upper(budget)
    b = scenario_box_bound(spec, budget, sc, lo, hi, reference=w0, scenario_rtol=1.0)
    assert b.status == "certified" and 0 < b.value <= b.reference_value
    assert b.reference_value == pytest.approx(naive_resilient_r(spec, w0), rel=1e-10)
    designs = _draws(spec, budget, w0, lo, hi, np.random.default_rng(5), 200)
    assert len(designs) >= 190
    values = [float(np.sqrt(scenario_spectra(spec, w, sc).worst)) for w in designs]
    assert min(values) >= b.value
    assert naive_resilient_r(spec, designs[1]) == pytest.approx(values[1], rel=1e-10)
    assert b.value >= 0.6 * min(values)  # not vacuous
    d = b.to_dict()
    assert json.loads(json.dumps(d)) == d


@pytest.mark.slow
def test_slab_bound_below_200_random_designs_and_the_rounds_never_weaken_it():
    """band:7:3 (15 links, every vehicle of degree >= 3, so a capped edge and a failure leave ``L_s(lower)``
    connected): the slab ``w_e <= 0.3 w0_e`` of the heaviest edge with ``w >= 0.5 w0`` elsewhere; one
    cutting-plane round must not weaken the certificate."""
    spec = make_spec("band:7:3")
    sc = failure_scenarios(spec)
    budget = 21.0
    w0 = _ref(spec, budget, 2)
    e = int(np.argmax(w0))
    lo, hi = 0.5 * w0, spec.implied_upper(budget)
    lo[e], hi[e] = 0.0, 0.3 * w0[e]
    plain = scenario_box_bound(spec, budget, sc, lo, hi, reference=w0, scenario_rtol=1.0)
    more = scenario_box_bound(spec, budget, sc, lo, hi, reference=w0, rounds=1, scenario_rtol=1.0)
    assert plain.status == more.status == "certified"
    assert len(more.history) == 2 and more.history[0] == pytest.approx(plain.value, rel=1e-6)
    assert more.value >= plain.value * (1 - 1e-9)
    designs = _draws(spec, budget, np.minimum(w0, hi), lo, hi, np.random.default_rng(8), 200)
    assert len(designs) >= 190
    least = min(float(np.sqrt(scenario_spectra(spec, w, sc).worst)) for w in designs)
    assert least >= more.value >= 0.6 * least


def _simplex_grid(parts, steps):
    for c in itertools.combinations(range(steps + parts - 1), parts - 1):
        yield (np.diff(np.r_[-1, c, steps + parts - 1]) - 1) / steps


@pytest.mark.slow
def test_orthant_bound_against_a_dense_grid_of_a_ring_with_a_chord():
    """4 vehicles, a ring and one chord (5 links), budget 8, the orthant ``w >= 0.4 w0`` of the equal weights:
    every design of a grid over the orthant and its budget (slack included, 1/8 steps, 1287 designs, and the reference) has R
    (every scenario; the grid's least also by full recomputation) at or above the bound, and the bound keeps
    90 % of the grid's least R."""
    graph = rc.PlatoonGraph(4, np.array([[0, 1], [1, 2], [2, 3], [0, 3], [0, 2]]), np.ones(5))
    spec = make_spec(graph)
    sc = failure_scenarios(spec)
    budget = 8.0
    w0 = np.full(spec.m, budget / spec.m)
    lo = 0.4 * w0
    b = scenario_box_bound(spec, budget, sc, lo, spec.implied_upper(budget), reference=w0, rounds=1,
                           scenario_rtol=1.0)
    room = budget - lo.sum()
    grid = [w0] + [lo + room * x[:-1] for x in _simplex_grid(spec.m + 1, 8)]
    values = [float(np.sqrt(scenario_spectra(spec, w, sc).worst)) for w in grid]
    best = int(np.argmin(values))
    assert naive_resilient_r(spec, grid[best]) == pytest.approx(values[best], rel=1e-10)  # the batched R is the definition
    least = values[best]
    assert b.status == "certified"
    assert b.value <= least <= b.reference_value * (1 + 1e-12)
    assert b.value >= 0.9 * least


def test_narrow_box_comes_close_to_the_reference():
    """A box of +-2 % around the reference (band:6:2): the bound is below R(w0)'s least neighbour and within 5 %."""
    spec = make_spec("band:6:2")
    sc = failure_scenarios(spec)
    budget = 12.0
    w0 = _ref(spec, budget, 3)
    b = scenario_box_bound(spec, budget, sc, 0.98 * w0, 1.02 * w0, reference=w0)
    assert b.status == "certified"
    assert 0.95 * b.reference_value <= b.value <= naive_resilient_r(spec, 0.98 * w0)


def test_empty_box_and_bad_input():
    spec = make_spec("cycle:5")
    sc = failure_scenarios(spec)
    w = np.full(5, 2.0)
    assert scenario_box_bound(spec, 10.0, sc, np.full(5, 2.5), np.full(5, 3.0), reference=w).status == "empty"
    with pytest.raises(rc.InvalidParameterError, match="rounds must be an integer >= 0"):
        scenario_box_bound(spec, 10.0, sc, 0.5 * w, 2 * w, reference=w, rounds=-1)
    with pytest.raises(rc.InvalidParameterError, match="lower must be <= upper"):
        scenario_box_bound(spec, 10.0, sc, 2 * w, w, reference=w)
    with pytest.raises(rc.InvalidParameterError, match="reference") as err:
        scenario_box_bound(spec, 10.0, sc, 0.5 * w, 2 * w, reference=np.ones(3))
    assert "\n" not in str(err.value)
    with pytest.raises(rc.InvalidParameterError, match="scenario_rtol must be in"):
        scenario_box_bound(spec, 10.0, sc, 0.5 * w, 2 * w, reference=w, scenario_rtol=0.0)
    with pytest.raises(rc.InvalidParameterError, match="budget"):
        scenario_box_bound(spec, -1.0, sc, 0.5 * w, 2 * w, reference=w)
    # a lower corner disconnected in a scenario (a ring: one failure and one zero lower bound cut it)
    lo = 0.5 * w
    lo[0] = 0.0
    out = scenario_box_bound(spec, 10.0, sc, lo, 2 * w, reference=w)
    assert out.status == "failed" and out.value == 0.0 and "disconnected" in out.message
