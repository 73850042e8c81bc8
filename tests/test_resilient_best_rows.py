"""The best-row stage of the resilient bound and the upper bound on what its row family can certify."""

import numpy as np
import pytest

import risk_core as rc
from netdesign import make_spec
from netdesign.design.resilient import best_rows as br
from netdesign.design.resilient import minimize_resilient_risk, resilient_lower_bound
from netdesign.design.resilient.scenarios import failure_scenarios, scenario_spectra
from netdesign.design.riskmin.uniform import random_weights, uniform_weights


def _r(spec, w, sc):
    """R(w) by a full recomputation of every scenario's variances."""
    return float(np.sqrt(scenario_spectra(spec, w, sc).worst))


@pytest.fixture(scope="module")
def band6():
    spec = make_spec("band:6:2")
    budget = 12.0
    r = minimize_resilient_risk(spec, budget=budget, lower_bound=False, random_starts=0)
    return spec, budget, failure_scenarios(spec), r.weights


@pytest.mark.slow
def test_best_rows_valid_and_no_weaker(band6):
    """The bound with the best-row stage below R of 200 random feasible designs, never below the bound without it."""
    spec, budget, sc, w = band6
    without = resilient_lower_bound(spec, budget, sc, w, best_rows=0)
    with_rows = resilient_lower_bound(spec, budget, sc, w, best_rows=2)
    assert without.status == with_rows.status == "certified"
    assert with_rows.scenario_value >= without.scenario_value * (1 - 1e-12)
    assert with_rows.value <= _r(spec, w, sc)
    rng = np.random.default_rng(5)
    for _ in range(200):
        assert _r(spec, random_weights(spec, budget, rng), sc) >= with_rows.value


@pytest.mark.slow
def test_master_proposals_are_rebuilt_not_trusted(band6, monkeypatch):
    """A master that proposes nonsense rows (G scaled up, random pair weights) and claims a huge value: the stage
    must certify only what the numpy rebuild of its rows proves, so the bound stays below every design's R."""
    spec, budget, sc, w = band6
    real = br._master
    rng = np.random.default_rng(0)

    def corrupt(coords, mats, floor, center, rho):
        got = real(coords, mats, floor, center, rho)
        p = rng.uniform(0.1, 1.0, coords.shape[1])
        return 1e6, 7.0 * got[1], p / p.sum()

    monkeypatch.setattr(br, "_master", corrupt)
    b = resilient_lower_bound(spec, budget, sc, w, best_rows=2)
    assert b.rows > resilient_lower_bound(spec, budget, sc, w, best_rows=0).rows  # the corrupt rows were used
    assert b.value <= _r(spec, w, sc)
    rng2 = np.random.default_rng(6)
    for _ in range(200):
        assert _r(spec, random_weights(spec, budget, rng2), sc) >= b.value


@pytest.mark.slow
def test_family_upper_brackets_every_certificate(band6):
    """The family's upper bound at the design and at random feasible designs is above the certified bound (any
    design gives a valid upper bound on the family) and at most each scenario's worst sigma (D = 0)."""
    spec, budget, sc, w = band6
    b = resilient_lower_bound(spec, budget, sc, w, best_rows=2)
    rng = np.random.default_rng(1)
    for x in [w, uniform_weights(spec, budget)] + [random_weights(spec, budget, rng) for _ in range(3)]:
        up = br.family_upper(spec, budget, sc, x)
        assert up.feasible
        assert up.value >= b.value * (1 - 1e-9)
        worst = np.sqrt(scenario_spectra(spec, x, sc).variance.max(axis=1))
        assert np.all(np.array(up.scenario_values) <= worst * (1 + 1e-12))
        assert up.design_value == pytest.approx(_r(spec, x, sc), rel=1e-12)
    assert set(br.family_upper(spec, budget, sc, w).to_dict()) >= {"value", "scenario_values", "worst_scenario"}


def test_family_upper_below_the_variance_where_modes_spread():
    """On a ring every failure leaves a path whose end pairs spread over modes: the limit is below the variance
    (a row cannot keep all of it), checked against the Cauchy-Schwarz value of one pair (E sqrt F)^2 / E F < 1."""
    spec = make_spec("cycle:8")
    sc = failure_scenarios(spec)
    w = uniform_weights(spec, 16.0)
    up = br.family_upper(spec, 16.0, sc, w)
    assert up.value < up.design_value * (1 - 1e-3)
    ss = scenario_spectra(spec, w, sc)
    s = 1  # a failure: the path; its worst pair
    coords = ss.eigenvectors[s][1:, 1:] - ss.eigenvectors[s][:-1, 1:]
    j = int(np.argmax(ss.variance[s]))
    mass = coords[j] ** 2
    cauchy = float(mass @ np.sqrt(ss.values[s])) ** 2 / float(mass.sum())  # (E_nu sqrt F)^2 |e|^2, /c1 units
    # a single pair's limit is (e^T F^1/2 e)^2 / |e|^2; the scenario's U_s is at least it (max over pairs)
    assert up.scenario_values[s] ** 2 / ss.c1 >= cauchy * (1 - 1e-6)


def test_bad_best_rows_is_one_line():
    spec = make_spec("cycle:4")
    sc = failure_scenarios(spec)
    w = uniform_weights(spec, 8.0)
    for bad in (-1, 1.5, True):
        with pytest.raises(rc.InvalidParameterError, match="best_rows must be an integer >= 0"):
            resilient_lower_bound(spec, 8.0, sc, w, best_rows=bad)
