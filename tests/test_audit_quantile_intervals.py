"""Audit: the '95 % intervals' of the weight-error Monte Carlo (``risk --weight-draws``) are the toolkit's own
order-statistic intervals, checked for coverage on draws whose law is known.

The former check (``test_weight_errors.py::test_quantile_intervals_cover``) recomputes the binomial ranks itself and
never calls the toolkit, so it cannot fail whatever the toolkit prints; here the toolkit's
``weight_error_distribution`` runs with its per-draw variance replaced by a known law: ``sigma = (delta_0 + rho) /
(2 rho) ~ U(0, 1)``, whose q-quantile is q and whose mean is 1/2.
"""

from __future__ import annotations

import numpy as np
import pytest

import risk_core as rc
import risk_core.weight_errors as we

RHO = 0.2


@pytest.fixture
def uniform_sigma(monkeypatch):
    """sigma_max of a draw becomes U(0, 1), driven by the toolkit's own seeded draw of delta."""
    def variance(pg, delta, p):
        return np.array([((delta[0] + RHO) / (2 * RHO)) ** 2])

    monkeypatch.setattr(we, "_variance", variance)


def _coverage(q: float, draws: int, seeds: int) -> float:
    hits = 0
    for seed in range(seeds):
        s = rc.weight_error_distribution("path:3", RHO, draws=draws, seed=seed, quantiles=(q,))
        est, lo, hi = s.quantiles[q]
        assert lo <= est <= hi
        hits += lo <= q <= hi
    return hits / seeds


@pytest.mark.parametrize("q", [0.9])  # the median: test_weight_errors.py::test_quantile_intervals_cover
def test_quantile_intervals_of_the_toolkit_cover_at_95_percent(uniform_sigma, q):
    """60 draws, 300 seeds: coverage >= 92 % (binomial sd of the count 1.3 % at 95 %)."""
    assert _coverage(q, draws=60, seeds=300) >= 0.92


def test_mean_interval_of_the_toolkit_covers(uniform_sigma):
    hits = 0
    for seed in range(300):
        s = rc.weight_error_distribution("path:3", RHO, draws=60, seed=seed)
        hits += s.mean_low <= 0.5 <= s.mean_high
    assert hits >= 0.92 * 300


@pytest.mark.parametrize("q", [0.95, 0.99])
def test_high_quantile_intervals_with_50_draws_cover_at_95_percent(uniform_sigma, q):
    """With 50 draws the upper rank of q95 and q99 lies beyond the sample: the end was clipped to the sample
    maximum (``risk --weight-error 0.2 --weight-draws 50``: 'q99 = 0.4661 [0.4607, 0.4661]', covering about 40 %
    of the time); it is open now (inf)."""
    assert _coverage(q, draws=50, seeds=300) >= 0.92
    s = rc.weight_error_distribution("path:3", RHO, draws=50, seed=0, quantiles=(q,))
    assert s.quantiles[q][2] == np.inf
