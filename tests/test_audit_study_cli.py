"""Audit: the numbers of ``netdesign study``, ``netdesign budgets`` and ``netdesign simulate`` against closed forms and
references that share no code with the toolkit (equal weights on the complete graph, where every nonzero eigenvalue
is ``n w`` and sigma_j^2 = 2 c1 f(n w tau, beta tau); SLSQP; scipy's normal law)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import (
    WIDEN,
    gauss_factor,
    naive_delay_margin,
    naive_risk,
    naive_sigma,
    naive_stability_ceiling,
    run_cli,
    slsqp_min_sigma_max,
    strict_json,
)
from reference_quadrature import reference_f
from scipy.stats import norm

CASE = dict(tau=0.01, beta=1 / 3, g=1.0, d=1.01, c=1.21, eps=0.1)
K4 = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]

STUDY = """
name = "audit"
problem = "paper_case_study"
[design]
ceiling = "stability"
[sweep]
grid = "product"
candidates = ["complete:4"]
budget = [3.0, 6.0]
objective = ["lambda2", "uniform"]
tau = [0.01, 0.03]
[compute]
risk = true
spacing_target = 0.1
"""


def _uniform_complete(n: int, budget: float, tau: float) -> tuple[float, float]:
    """Equal weights B / m on complete:n: lambda = n B / m for every mode and sigma^2 = 2 c1 f(lambda tau, beta tau)
    for every pair (the projections of e_j on the nonzero modes sum to |e_j|^2 = 2). Returns (lambda, sigma)."""
    lam = n * budget / (n * (n - 1) / 2)
    c1 = CASE["g"] ** 2 * tau**3 / (2 * math.pi)
    return lam, math.sqrt(2 * c1 * reference_f(lam * tau, CASE["beta"] * tau))


def test_study_rows_against_the_complete_graph_closed_form(tmp_path, capsys):
    """Every printed column of the lambda2 and uniform rows (both equal weights here): lambda_2, lambda_n, sigma_max,
    worst VaR/CVaR/EVaR, Theorem 2's bounds (equal to the exact EVaR when all modes coincide), d_min, the delay margin,
    the ceiling, the budget used and the certified lambda_2 upper bound."""
    path = tmp_path / "audit.toml"
    path.write_text(STUDY, encoding="utf-8")
    code, out, err = run_cli(capsys, "study", path, "--workers", 1, "--out", tmp_path / "res", "--json")
    assert code == 0, err
    rows = strict_json(out)["rows"]
    assert len(rows) == 8
    delta = 0.1
    for r in rows:
        tau, budget = r["tau"], r["budget"]
        lam, sigma = _uniform_complete(4, budget, tau)
        assert r["lambda2"] == pytest.approx(lam, rel=1e-8) and r["lambda_max"] == pytest.approx(lam, rel=1e-8)
        assert r["sigma_max"] == pytest.approx(sigma, rel=1e-8)
        for m in ("var", "cvar", "evar"):
            want = float(naive_risk(m, sigma, d=CASE["d"], c=CASE["c"], eps=CASE["eps"]))
            got = math.inf if r[f"worst_{m}"] == "inf" else r[f"worst_{m}"]
            assert got == pytest.approx(want, rel=1e-7)
        for key in ("evar_upper", "evar_lower", "spectrum_upper"):
            got = math.inf if r[key] == "inf" else r[key]
            assert got == pytest.approx(float(naive_risk("evar", sigma, d=CASE["d"], c=CASE["c"], eps=CASE["eps"])),
                                        rel=1e-7)
        k = gauss_factor("evar", CASE["eps"])
        assert r["d_min"] == pytest.approx(k * sigma * (delta + CASE["c"]) / (delta + CASE["c"] - 1), rel=1e-8)
        assert r["delay_margin"] == pytest.approx(naive_delay_margin(lam, CASE["beta"])[0], rel=1e-8)
        assert r["ceiling_value"] == pytest.approx(0.999 * naive_stability_ceiling(CASE["beta"], tau), rel=1e-12)
        assert r["budget_used"] <= budget * (1 + 1e-9) and r["budget_used"] == pytest.approx(budget, rel=1e-8)
        if r["objective"] == "lambda2":  # a certified upper bound on the optimum 2B/(n-1) (the trace bound)
            assert lam * (1 - 1e-12) <= r["lambda2_upper_bound"] <= lam * (1 + 1e-6)
            assert r["lambda2_gap"] == pytest.approx((r["lambda2_upper_bound"] - r["lambda2"]) / r["lambda2"], rel=1e-6,
                                                      abs=1e-14)
    # tau = 0.03 is riskier than 0.01 at every budget (more delay, more variance), as the quadrature says
    by = {(r["objective"], r["budget"], r["tau"]): r["sigma_max"] for r in rows}
    assert all(by[(o, b, 0.03)] > by[(o, b, 0.01)] for o in ("lambda2", "uniform") for b in (3.0, 6.0))


def test_budgets_columns_against_closed_forms_and_a_second_optimiser(capsys):
    """``budgets`` on complete:4 at budget 6: the lambda_2 and uniform columns (equal weights: closed form), the risk
    column's gap and d_min from their definitions, and its sigma and certified lower bound against SLSQP."""
    budget, delta = 6.0, 2.0
    code, out, err = run_cli(capsys, "budgets", "--candidates", "complete:4", "--budgets", budget, "--random-starts", 0,
                             "--spacing-target", delta, "--json")
    assert code == 0, err
    row = strict_json(out)["rows"][0]
    lam, sigma = _uniform_complete(4, budget, CASE["tau"])
    k = gauss_factor("evar", CASE["eps"])
    spacing = (delta + CASE["c"]) / (delta + CASE["c"] - 1)
    evar = float(naive_risk("evar", sigma, d=CASE["d"], c=CASE["c"], eps=CASE["eps"]))
    assert row["lambda2"] == pytest.approx(lam, rel=1e-8) and lam * (1 - 1e-12) <= row["lambda2_upper_bound"]
    for prefix in ("", "uniform_"):
        assert row[f"{prefix}sigma_max"] == pytest.approx(sigma, rel=1e-8)
        assert row[f"{prefix}worst_evar"] == pytest.approx(evar, rel=1e-7)
        assert row[f"{prefix}d_min"] == pytest.approx(k * sigma * spacing, rel=1e-8)
    for key in ("evar_upper", "evar_lower"):
        assert row[key] == pytest.approx(evar, rel=1e-7)  # Theorem 2 is exact when every mode is at lambda
    risk = row["risk_sigma_max"]
    assert row["risk_gap"] == pytest.approx(1 - row["risk_sigma_lower"] / risk, rel=1e-9)
    assert row["risk_d_min"] == pytest.approx(k * risk * spacing, rel=1e-9)
    assert row["risk_worst_evar"] == pytest.approx(float(naive_risk("evar", risk, d=CASE["d"], c=CASE["c"],
                                                                    eps=CASE["eps"])), rel=1e-8)
    best = slsqp_min_sigma_max(4, K4, budget, np.full(6, budget / 6))
    assert row["risk_sigma_lower"] <= best <= risk * (1 + 1e-9)
    assert risk <= best * (1 + 1e-6)  # the local optimum is the one an independent optimiser finds


def test_simulate_tail_table_against_the_gaussian_closed_forms(capsys):
    """``simulate --json``: sigma_exact by the naive formula; the tail thresholds d/c and t = d - k sigma; p_gauss
    = Phi((x - d) / sigma) and the Chernoff certificate exp(-(d - x)^2 / (2 sigma^2)); the Monte Carlo values lie in
    their intervals, and those intervals (widened for 2 pairs x 4 thresholds) cover the Gaussian probabilities."""
    code, out, err = run_cli(capsys, "simulate", "--graph", "path:3", "--paths", 200, "--horizon", 20, "--d", 4.0,
                             "--json")
    assert code == 0, err
    data = strict_json(out)
    d = 4.0
    sigma = naive_sigma(3, [(0, 1), (1, 2)], np.ones(2), tau=CASE["tau"], beta=CASE["beta"])
    for p, s in zip(data["pairs"], sigma):
        assert p["sigma_exact"] == pytest.approx(s, rel=1e-9)
        for m in ("var", "cvar", "evar"):
            assert p[f"{m}_exact"] == pytest.approx(float(naive_risk(m, s, d=d, c=CASE["c"], eps=CASE["eps"])),
                                                    rel=1e-8)
        want_x = {"d/c": d / CASE["c"], **{f"t_{m}": d - gauss_factor(m, CASE["eps"]) * s
                                            for m in ("var", "cvar", "evar")}}
        for t in p["tail"]:
            x = want_x[t["label"]]
            assert t["x"] == pytest.approx(x, rel=1e-9)
            assert t["p_gauss"] == pytest.approx(norm.cdf((x - d) / s), rel=1e-9)
            assert t["chernoff"] == pytest.approx(math.exp(-((d - x) ** 2) / (2 * s**2)), rel=1e-9)
            assert t["p_ci"][0] <= t["p_mc"] <= t["p_ci"][1]
            half = 0.5 * (t["p_ci"][1] - t["p_ci"][0])
            assert abs(t["p_mc"] - t["p_gauss"]) <= WIDEN * half + 1e-3  # 95 % -> 99.9 %: 8 intervals at once
        lo, hi = p["sigma_ci"]
        assert lo <= p["sigma_mc"] <= hi and abs(p["sigma_mc"] - s) <= WIDEN * 0.5 * (hi - lo)
