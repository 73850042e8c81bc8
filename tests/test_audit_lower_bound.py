"""Audit: the certified lower bound on the optimal sigma_max (``design``: 'certified lower bound on the optimal
sigma_max over all feasible weights') and the design's local optimality, against a second optimiser (scipy's SLSQP
on the epigraph form) from several starts.

The bound's own tests compare it with random feasible designs (whose sigma_max is typically 20 % or more above the
optimum, so only a grossly wrong bound fails) and with a budget/12 grid (whose best point is above the optimum by
the grid's resolution); SLSQP lands on the optimum to about 1e-9, so a bound above the optimum by more than the
design's gap fails here.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import slsqp_min_sigma_max

from netdesign import minimize_risk


@pytest.mark.parametrize("candidates, budget", [
    ("cycle:5", 4.0),
    pytest.param("band:7:3", 10.0, marks=pytest.mark.slow),
    pytest.param("band:6:2", 8.0, marks=pytest.mark.slow),
])
def test_certified_lower_bound_below_the_optimum_of_a_second_optimiser(candidates, budget):
    r = minimize_risk(candidates, budget=budget, random_starts=0)
    assert r.status == "certified" and r.sigma_lower_bound is not None
    n, edges = r.graph.n, [tuple(map(int, e)) for e in r.graph.edges]
    w = np.asarray(r.graph.weights, dtype=float)
    assert len(edges) == len(w) and np.all(w > 0)  # every candidate edge is used here, so the spaces agree
    rng = np.random.default_rng(7)
    starts = [w, np.full(len(w), budget / len(w)), rng.dirichlet(np.ones(len(w))) * budget]
    found = [slsqp_min_sigma_max(n, edges, budget, s) for s in starts]
    assert found[0] >= r.sigma_max * (1 - 1e-6)  # from the design: no descent (a local optimum)
    assert r.sigma_lower_bound <= min(found)  # the bound is below every feasible value SLSQP reaches
    assert r.sigma_max <= min(found) * (1 + 1e-4)  # and the design is as good as the best SLSQP optimum
