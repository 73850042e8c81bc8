"""Audit: the numbers ``netdesign design`` prints, re-derived from its printed weights with references that share no
code with the design layer: the Laplacian assembled by the test, sigma_j by eq. (steady_state_var) with the
independent quadrature, the measures by scipy's normal law, the delay margin and ceilings from PAPER-NOTES, and a
second optimiser (scipy's SLSQP on the epigraph form of min max_j sigma_j) for the optimality claims."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import (
    gauss_factor,
    naive_delay_margin,
    naive_laplacian,
    naive_risk,
    naive_sigma,
    naive_stability_ceiling,
    run_cli,
    slsqp_min_max,
    slsqp_min_sigma_max,
    steady_sigma,
    strict_json,
)

CASE = dict(tau=0.01, beta=1 / 3, g=1.0, d=1.01, c=1.21, eps=0.1)


def _weights(data) -> tuple[int, list[tuple[int, int]], np.ndarray]:
    rows = data["weights"]
    n = int(data["candidates"].split(":")[1])  # complete:N in these tests
    return n, [(int(u), int(v)) for u, v, _ in rows], np.array([w for _, _, w in rows], dtype=float)


def test_risk_design_json_re_evaluated_from_its_weights(capsys):
    """complete:4, budget 6: eigenvalues, budget used, edges used, sigma_j, VaR/CVaR/EVaR, d_min, delay margin,
    ceiling and gap from the weights; SLSQP from the design and from equal weights cannot go below the design
    (a local optimum) nor below the certified lower bound; random feasible designs stay above the bound."""
    budget, target = 6.0, 2.0
    code, out, err = run_cli(capsys, "design", "--candidates", "complete:4", "--budget", budget, "--random-starts", 0,
                             "--spacing-target", target, "--json")
    assert code == 0, err
    data = strict_json(out)
    n, edges, w = _weights(data)
    lam = np.linalg.eigvalsh(naive_laplacian(n, edges, w))
    np.testing.assert_allclose(data["eigenvalues"], lam, rtol=0, atol=1e-12)
    assert data["lambda2"] == pytest.approx(lam[1], rel=1e-12)
    assert data["lambda_max"] == pytest.approx(lam[-1], rel=1e-12)
    assert data["budget_used"] == pytest.approx(w.sum(), rel=1e-12) and w.sum() <= budget * (1 + 1e-12)
    assert data["edges_used"] == int(np.count_nonzero(w > 0)) == len(edges)
    ceiling = naive_stability_ceiling(CASE["beta"], CASE["tau"])
    assert data["stability_ceiling"] == pytest.approx(ceiling, rel=1e-12)
    assert data["ceiling"] == pytest.approx(0.999 * ceiling, rel=1e-12)  # 'the stability ceiling minus 0.1 %'
    sigma = naive_sigma(n, edges, w, tau=CASE["tau"], beta=CASE["beta"])
    np.testing.assert_allclose([p["sigma"] for p in data["pairs"]], sigma, rtol=1e-9, atol=0)
    assert data["sigma_max"] == pytest.approx(sigma.max(), rel=1e-9)
    for m in ("var", "cvar", "evar"):
        want = naive_risk(m, sigma, d=CASE["d"], c=CASE["c"], eps=CASE["eps"])
        got = np.array([math.inf if p[m] == "inf" else p[m] for p in data["pairs"]])
        np.testing.assert_allclose(got, want, rtol=1e-8, atol=0)
    k = gauss_factor("evar", CASE["eps"])
    assert data["d_min"] == pytest.approx(k * sigma.max() * (target + CASE["c"]) / (target + CASE["c"] - 1), rel=1e-9)
    assert data["delay_margin"]["tau_max"] == pytest.approx(naive_delay_margin(lam[-1], CASE["beta"])[0], rel=1e-12)
    # the starts table: the uniform and lambda_2 starts are both equal weights B / m on complete:4 (the lambda_2
    # optimum by the trace bound), so their start sigma_max is the closed form sqrt(2 c1 f(4 B / 6 tau, beta tau))
    equal = naive_sigma(n, edges, np.full(len(edges), budget / len(edges)), tau=CASE["tau"], beta=CASE["beta"])
    starts = {s["name"]: s for s in data["starts"]}
    for name in ("uniform", "lambda2"):
        assert starts[name]["start_sigma_max"] == pytest.approx(equal.max(), rel=1e-7)
        assert starts[name]["sigma_max"] >= data["sigma_max"] * (1 - 1e-12)  # the design is the best start's end
    lower = data["sigma_lower_bound"]
    assert data["gap"] == pytest.approx(1 - lower / data["sigma_max"], rel=1e-9)
    # a second optimiser: from the design it finds nothing better (a local optimum), from elsewhere nothing below
    # the certified lower bound
    polished = slsqp_min_sigma_max(n, edges, budget, w)
    assert polished >= data["sigma_max"] * (1 - 1e-6)
    assert slsqp_min_sigma_max(n, edges, budget, np.full(len(w), budget / len(w))) >= lower
    rng = np.random.default_rng(0)
    samples = rng.dirichlet(np.full(len(w), 0.7), 100) * budget
    assert min(steady_sigma(n, edges, s).max() for s in samples) >= lower


def test_lambda2_design_against_the_trace_bound(capsys):
    """``--objective lambda2`` on complete:5 with budget B: sum_k lambda_k = trace L = 2B over n - 1 nonzero
    eigenvalues, so lambda_2 <= 2B / (n - 1), attained by equal weights. The certified upper bound must not be
    below that optimum (it bounds the optimum from above) and the printed sigma_j are those of equal weights."""
    n, budget = 5, 6.0
    code, out, err = run_cli(capsys, "design", "--objective", "lambda2", "--candidates", f"complete:{n}", "--budget",
                             budget, "--json")
    assert code == 0, err
    data = strict_json(out)
    best = 2 * budget / (n - 1)
    assert data["lambda2"] == pytest.approx(best, rel=1e-8)
    assert best * (1 - 1e-12) <= data["lambda2_upper_bound"] <= best * (1 + 1e-6)
    assert data["gap"] == pytest.approx((data["lambda2_upper_bound"] - data["lambda2"]) / data["lambda2"], rel=1e-6,
                                        abs=1e-14)
    _, edges, w = _weights(data)
    np.testing.assert_allclose(w, budget / len(edges), rtol=1e-8)
    sigma = naive_sigma(n, edges, np.full(len(edges), budget / len(edges)), tau=CASE["tau"], beta=CASE["beta"])
    np.testing.assert_allclose([p["sigma"] for p in data["pairs"]], sigma, rtol=1e-8, atol=0)
    assert data["delay_margin"]["tau_max"] == pytest.approx(naive_delay_margin(best, CASE["beta"])[0], rel=1e-8)


@pytest.mark.parametrize("option, value", [("--min-delay-margin", 0.2),
                                           pytest.param("--weight-error", 0.5, marks=pytest.mark.slow)])
def test_ceiling_options_hold_on_the_designed_weights(option, value, capsys):
    """A budget that would push lambda_n far above the option's ceiling: the ceiling is the stability ceiling at
    the delay T (``a* sin a* / T``), or the stability ceiling / (1 + rho); the designed weights keep it, so the
    design's delay margin is >= T, or every weight error |delta_e| <= rho keeps it stable (lambda_n scales by at
    most 1 + rho)."""
    budget = 100.0
    code, out, err = run_cli(capsys, "design", "--candidates", "complete:4", "--budget", budget, "--random-starts", 0,
                             option, value, "--json")
    assert code == 0, err
    data = strict_json(out)
    n, edges, w = _weights(data)
    lam = np.linalg.eigvalsh(naive_laplacian(n, edges, w))
    base = 0.999 * naive_stability_ceiling(CASE["beta"], CASE["tau"])
    if option == "--min-delay-margin":
        want = naive_stability_ceiling(CASE["beta"], value)
        assert data["ceiling_constraints"]["delay_margin_ceiling"] == pytest.approx(want, rel=1e-12)
        assert naive_delay_margin(lam[-1], CASE["beta"])[0] >= value * (1 - 1e-9)
    else:
        want = base / (1 + value)
        assert (1 + value) * lam[-1] <= naive_stability_ceiling(CASE["beta"], CASE["tau"])
    assert data["ceiling"] == pytest.approx(min(want, base), rel=1e-12)
    assert lam[-1] <= data["ceiling"] * (1 + 1e-9)
    assert lam[-1] >= 0.5 * data["ceiling"]  # the ceiling is what limits this budget (else the test proves nothing)


@pytest.mark.slow
def test_target_risk_bracket_against_a_second_optimiser(capsys):
    """``--target-risk 3`` on complete:3: sigma_target from the EVaR closed form; the design meets the target
    (naive formula); at the proven-insufficient lower end SLSQP from three starts stays above sigma_target."""
    target = 3.0
    code, out, err = run_cli(capsys, "design", "--candidates", "complete:3", "--target-risk", target, "--json")
    assert code == 0, err
    data = strict_json(out)
    s = data["budget_search"]
    c, d, eps = CASE["c"], CASE["d"], CASE["eps"]
    sigma_target = (d - d / (target + c)) / gauss_factor("evar", eps)
    assert s["sigma_target"] == pytest.approx(sigma_target, rel=1e-12)
    n, edges, w = _weights(data)
    sigma = naive_sigma(n, edges, w, tau=CASE["tau"], beta=CASE["beta"])
    assert naive_risk("evar", sigma.max(), d=d, c=c, eps=eps) <= target
    assert w.sum() <= s["budget"] * (1 + 1e-12)
    low = s["budget_lower_bound"]
    assert low < s["budget"]
    rng = np.random.default_rng(2)
    for start in (w * low / w.sum(), np.full(len(w), low / len(w)), rng.dirichlet(np.ones(len(w))) * low):
        assert slsqp_min_sigma_max(n, edges, low, start) > sigma_target


def _scenario_sigmas(n, edges, w) -> np.ndarray:
    """sigma_j of the network and of every network with one link removed (complete:4 has no bridge)."""
    out = [steady_sigma(n, edges, w)]
    for i in range(len(edges)):
        keep = [k for k in range(len(edges)) if k != i]
        out.append(steady_sigma(n, [edges[k] for k in keep], w[keep]))
    return np.concatenate(out)


def slsqp_min_resilient(n, edges, budget, start) -> float:
    """min_w max over (no failure, each single failure) and pairs of sigma_j, by SLSQP on the epigraph form."""
    return slsqp_min_max(lambda w: _scenario_sigmas(n, edges, w), budget, start, ftol=1e-12, maxiter=200,
                         floor=1e-12)


@pytest.mark.slow
def test_resilient_design_json_against_recomputation_and_a_second_optimiser(capsys):
    """``--resilient 1`` on complete:4, budget 5: sigma_max and sigma_max_after_failure recomputed from the printed
    weights (the naive formula on each network with a link removed), the worst failure's link and pair, the gap and
    the price of resilience from their definitions; SLSQP on the resilient objective from the design and from equal
    weights finds nothing below the certified lower bound (and improves the design by less than 1e-4)."""
    budget = 5.0
    code, out, err = run_cli(capsys, "design", "--candidates", "complete:4", "--budget", budget, "--resilient", 1,
                             "--json")
    assert code == 0, err
    data = strict_json(out)
    n, edges, w = _weights(data)
    p = dict(tau=CASE["tau"], beta=CASE["beta"])
    assert data["sigma_max"] == pytest.approx(naive_sigma(n, edges, w, **p).max(), rel=1e-9)
    after = {}
    for i, e in enumerate(edges):
        keep = [k for k in range(len(edges)) if k != i]
        after[e] = naive_sigma(n, [edges[k] for k in keep], w[keep], **p)
    worst = max(after, key=lambda e: after[e].max())
    assert data["sigma_max_after_failure"] == pytest.approx(after[worst].max(), rel=1e-9)
    assert tuple(data["worst_failure"]["edge"]) == worst
    assert data["worst_failure"]["worst_pair"] == int(np.argmax(after[worst])) + 1
    assert data["gap"] == pytest.approx(1 - data["lower_bound"] / data["sigma_max_after_failure"], rel=1e-9)
    assert data["price_of_resilience"] == pytest.approx(data["sigma_max"] / data["riskmin_sigma_max"], rel=1e-12)
    # the risk-minimal design of the same budget, by SLSQP: the printed riskmin sigma_max is that optimum
    assert data["riskmin_sigma_max"] == pytest.approx(slsqp_min_sigma_max(n, edges, budget, np.full(6, budget / 6)),
                                                      rel=1e-6)
    # SLSQP from the design improves it slightly (0.998911 against 0.998928: 1.7e-5 relative; the resilient design
    # claims no local optimality, only its certified gap, 0.38 %); neither start goes below the certified bound
    polished = slsqp_min_resilient(n, edges, budget, w)
    assert data["lower_bound"] <= polished <= data["sigma_max_after_failure"] * (1 + 1e-12)
    assert polished >= data["sigma_max_after_failure"] * (1 - 1e-4)
    assert slsqp_min_resilient(n, edges, budget, np.full(6, budget / 6)) >= data["lower_bound"]
