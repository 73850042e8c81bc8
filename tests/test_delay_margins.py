"""Delay margin: closed form against the stability region, the characteristic roots and the beta -> 0 limit."""

import math

import numpy as np
import pytest

import risk_core as rc
from netdesign.design.spec import robust_ceiling
from netdesign.exceptions import InfeasibleDesignError


def _random_pairs(seed, count=20):
    rng = np.random.default_rng(seed)
    beta = 10 ** rng.uniform(-2, 1, count)
    tau = rng.uniform(0.02, 0.98, count) / beta  # beta tau in (0, 1): a non-empty stability region
    return beta, tau


@pytest.mark.parametrize("i", range(20))
def test_tau_star_inverts_the_stability_ceiling(i):
    beta, tau = _random_pairs(1)
    lam = rc.stability_ceiling(beta[i], tau[i])
    assert rc.mode_delay_margin(lam, beta[i]) == pytest.approx(tau[i], rel=1e-12)


@pytest.mark.parametrize("i", range(20))
def test_roots_cross_to_the_right_at_the_margin(i):
    """Rightmost characteristic root: Re < 0 just below tau*, Re > 0 just above (an independent root finder)."""
    rng = np.random.default_rng(100 + i)
    beta = 10 ** rng.uniform(-2, 1)
    lam = 10 ** rng.uniform(-1, 2)
    t = rc.mode_delay_margin(lam, beta)
    below = rc.rightmost_roots(np.array([lam]), tau=t * (1 - 1e-5), beta=beta)[0]
    above = rc.rightmost_roots(np.array([lam]), tau=t * (1 + 1e-5), beta=beta)[0]
    assert below.real < 0 < above.real
    omega = rc.crossing_frequency(lam, beta)  # the crossing frequency is the root's imaginary part there
    assert below.imag == pytest.approx(omega, rel=1e-3)


def test_tau_star_decreases_in_lambda_and_has_the_first_order_limit():
    lam = np.geomspace(1e-3, 1e4, 400)
    for beta in (1e-3, 0.3, 5.0):
        t = rc.mode_delay_margin(lam, beta)
        assert np.all(np.diff(t) < 0)
        assert np.all((t > 0) & (t < 1 / beta))
    # beta -> 0: Olfati-Saber and Murray's pi / (2 lambda) for first-order consensus
    assert rc.mode_delay_margin(2.0, 1e-9) == pytest.approx(math.pi / 4, rel=1e-8)
    # lambda -> 0: tau* -> 1 / beta, where beta tau = 1 closes the stability region
    assert rc.mode_delay_margin(1e-8, 0.5) == pytest.approx(2.0, rel=1e-6)


def test_network_margin_is_where_the_spectrum_check_flips():
    g = rc.with_random_weights(rc.graph_from_spec("band:15:3"), seed=4)
    dm = rc.delay_margin(g, beta=0.5, tau=0.01)
    lam = np.linalg.eigvalsh(g.laplacian())
    assert dm.lambda_max == pytest.approx(lam[-1], rel=1e-12)
    assert rc.check_spectrum(lam, beta=0.5, tau=dm.tau_max * (1 - 1e-9)).stable
    assert not rc.check_spectrum(lam, beta=0.5, tau=dm.tau_max * (1 + 1e-9)).stable
    assert dm.stable_at_tau and dm.ratio == pytest.approx(dm.tau_max / 0.01)
    assert set(dm.to_dict()) >= {"tau_max", "lambda_max", "crossing_frequency", "stable_at_tau", "ratio"}


def test_disconnected_network_has_no_margin():
    g = rc.PlatoonGraph(4, np.array([[0, 1], [2, 3]]), np.ones(2))
    dm = rc.delay_margin(g)
    assert dm.tau_max == 0.0 and not dm.stable_at_tau and "disconnected" in dm.note


def test_margin_of_a_report_with_uncomputed_eigenvalues():
    g = rc.graph_from_spec("complete:80", weight=3.0)  # lambda_n = 240 above the ceiling: early verdict
    report = rc.assess_risk(g)
    assert np.isnan(report.eigenvalues).any()
    dm = rc.report_delay_margin(report)
    assert dm.tau_max == pytest.approx(rc.mode_delay_margin(240.0, 1 / 3), rel=1e-9) and not dm.stable_at_tau


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_bad_eigenvalues_and_margins(bad):
    with pytest.raises(rc.InvalidParameterError, match="lam"):
        rc.mode_delay_margin(np.array([1.0, bad]), 0.3)
    with pytest.raises(rc.InvalidParameterError, match="min_delay_margin"):
        robust_ceiling("stability", rc.PlatoonParameters(), min_delay_margin=bad)


def test_robust_ceiling_binds_and_scales():
    p = rc.PlatoonParameters()
    r = robust_ceiling("stability", p, min_delay_margin=0.05, weight_error=0.25)
    assert r.binding == "delay_margin"
    assert r.value * 1.25 == pytest.approx(rc.stability_ceiling(p.beta, 0.05), rel=1e-12)
    assert rc.mode_delay_margin(r.value * 1.25, p.beta) == pytest.approx(0.05, rel=1e-12)
    r2 = robust_ceiling("monotone", p, min_delay_margin=0.005)
    assert r2.binding == "monotone" and r2.value == pytest.approx(rc.monotone_ceiling(p.beta, p.tau))
    with pytest.raises(InfeasibleDesignError, match="1/beta"):
        robust_ceiling("stability", p, min_delay_margin=3.0)
    with pytest.raises(rc.InvalidParameterError, match="weight_error"):
        robust_ceiling("stability", p, weight_error=1.0)


def test_mode_variance_is_non_decreasing_in_tau():
    """sigma_j^2 = sum_k P_jk^2 v_k(tau) with v(tau) = c1(tau) f(lambda tau, beta tau) >= 0, so sigma_j is
    non-decreasing in tau for every network if every mode's v is. By scaling, v depends on (lambda, beta) only
    through r = beta / lambda (v = lambda^-3 tau'^3 f(tau', r tau') with tau' = lambda tau): a one-parameter family,
    measured here on a grid of r and of tau up to tau*."""
    for r in np.geomspace(1e-3, 1e3, 13):
        t_star = rc.mode_delay_margin(1.0, r)
        tau = t_star * np.concatenate([np.geomspace(1e-5, 0.9, 60), 1 - np.geomspace(0.1, 1e-6, 20)])
        v = tau**3 * rc.delay_integral(tau, r * tau)
        assert np.all(np.diff(v) >= -1e-13 * v[1:]), r


def test_a_tau_study_reports_the_delay_margin(tmp_path):
    """The study's tau axis (netdesign.study) carries the exact delay margin of each evaluated network."""
    from netdesign import run_study
    from netdesign.study.spec import load_study_file

    path = tmp_path / "tau.toml"
    path.write_text('name = "tau"\n[design]\ncandidates = "pcycle:11:4"\nbudget = 22.0\nobjective = "uniform"\n'
                    '[sweep]\ntau = [0.01, 0.1, 0.2]\n', encoding="utf-8")
    df = run_study(load_study_file(path), workers=1)
    for _, row in df.iterrows():
        want = rc.delay_margin(rc.graph_from_spec("pcycle:11:4"), beta=1 / 3).tau_max
        assert row["delay_margin"] == pytest.approx(want, rel=1e-12)
        assert row["sigma_max"] < np.inf  # every tau of the sweep lies below the margin 0.2442
    assert list(df.sort_values("tau")["sigma_max"]) == sorted(df["sigma_max"])  # sigma grows with tau
