"""Audit: the numbers ``netdesign risk`` and ``netdesign spacing`` print, against references that share no code with
risk_core (PAPER-NOTES formulas, scipy roots and quantiles, the quadrature of ``reference_quadrature``, the edge
list written by the test itself)."""

from __future__ import annotations

import math
import re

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
    strict_json,
    write_edges,
)
from reference_quadrature import reference_f
from scipy.optimize import brentq

CASE = dict(tau=0.01, beta=1 / 3, g=1.0, d=1.01, c=1.21, eps=0.1)
MEASURES = ("var", "cvar", "evar")


def _ring_with_chords(seed: int) -> tuple[int, list[tuple[int, int]], np.ndarray]:
    n = 7
    edges = sorted([(i, i + 1) for i in range(n - 1)] + [(0, n - 1), (1, 4), (2, 5)])  # the graph's own order
    return n, edges, np.random.default_rng(seed).uniform(0.8, 1.2, len(edges))


def _num(value) -> float:
    return math.inf if value == "inf" else float(value)


def test_risk_json_every_number_against_the_paper_formulas(tmp_path, capsys):
    """eigenvalues, ceilings, sigma_j, VaR/CVaR/EVaR, Theorem 2 bounds and kappa*, delay margin of ``risk --json``."""
    n, edges, w = _ring_with_chords(1)
    d = 3.8  # both Theorem 2 bounds on the middle branch of Theorem 1 for this network (1 < kappa* < c / (c - 1))
    csv = write_edges(tmp_path / "g.csv", edges, w)
    code, out, err = run_cli(capsys, "risk", "--graph", csv, "--d", d, "--json")
    assert code == 0, err
    data = strict_json(out)
    p = dict(CASE, d=d)
    lam = np.linalg.eigvalsh(naive_laplacian(n, edges, w))
    np.testing.assert_allclose(data["eigenvalues"], lam, rtol=0, atol=1e-12)
    ceiling = naive_stability_ceiling(p["beta"], p["tau"])
    assert data["stability_ceiling"] == pytest.approx(ceiling, rel=1e-12)
    sigma = naive_sigma(n, edges, w, tau=p["tau"], beta=p["beta"], g=p["g"])
    got = {m: np.array([_num(row[m]) for row in data["pairs"]]) for m in ("sigma", *MEASURES)}
    np.testing.assert_allclose(got["sigma"], sigma, rtol=1e-9, atol=0)
    for m in MEASURES:
        want = naive_risk(m, sigma, d=d, c=p["c"], eps=p["eps"])
        assert np.all(np.isfinite(want)) and (m != "evar" or np.all(want > 0))  # EVaR: the d / t - c branch
        np.testing.assert_allclose(got[m], want, rtol=1e-8, atol=0)
    # Theorem 2 (PAPER-NOTES items 2-4): kappa* = d_eps / (2 sqrt(c1 f(lambda tau, beta tau))) at lambda_2, lambda_n
    c1 = p["g"] ** 2 * p["tau"] ** 3 / (2 * math.pi)
    d_eps = d / math.sqrt(-math.log(p["eps"]))
    b = data["bounds"]
    for key, lam_k in (("kappa_upper", lam[1]), ("kappa_lower", lam[-1])):
        kappa = d_eps / (2 * math.sqrt(c1 * reference_f(lam_k * p["tau"], p["beta"] * p["tau"])))
        assert b[key] == pytest.approx(kappa, rel=1e-9)
        bound = "evar_upper" if key == "kappa_upper" else "evar_lower"
        assert 1 < kappa < p["c"] / (p["c"] - 1)  # middle branch of Theorem 1
        assert _num(b[bound]) == pytest.approx(1 / (1 - 1 / kappa) - p["c"], rel=1e-8)
    assert _num(b["evar_lower"]) <= got["evar"].min() and got["evar"].max() <= _num(b["evar_upper"])
    # the always-valid bounds from min/max_k f: here lambda_n is below the monotone ceiling, so they coincide
    f = [reference_f(x * p["tau"], p["beta"] * p["tau"]) for x in lam[1:]]
    for key, fk in (("spectrum_upper", max(f)), ("spectrum_lower", min(f))):
        kappa = d_eps / (2 * math.sqrt(c1 * fk))
        assert _num(b[key]) == pytest.approx(1 / (1 - 1 / kappa) - p["c"], rel=1e-8)
    tau_max, omega = naive_delay_margin(lam[-1], p["beta"])
    dm = data["delay_margin"]
    assert dm["tau_max"] == pytest.approx(tau_max, rel=1e-12)
    assert dm["crossing_frequency"] == pytest.approx(omega, rel=1e-12)
    assert dm["ratio"] == pytest.approx(tau_max / p["tau"], rel=1e-12)


def test_risk_text_explains_void_bounds_and_infinite_risk_with_the_right_numbers(capsys):
    """path:6 at the case study: the sentences' sqrt(2 c1 f(lambda_2 tau, beta tau)), kappa* and the spacings that
    make each measure finite (``d > k sigma_max``), against the formulas."""
    n = 6
    code, out, err = run_cli(capsys, "risk", "--graph", f"path:{n}")
    assert code == 0, err
    edges = [(i, i + 1) for i in range(n - 1)]
    sigma = naive_sigma(n, edges, np.ones(n - 1), tau=CASE["tau"], beta=CASE["beta"])
    lam2 = 2 - 2 * math.cos(math.pi / n)  # path graph: lambda_k = 2 - 2 cos(pi (k - 1) / n)
    c1 = CASE["tau"] ** 3 / (2 * math.pi)
    f2 = reference_f(lam2 * CASE["tau"], CASE["beta"] * CASE["tau"])
    bound = float(re.search(r"sqrt\(2 c1 f\(lambda_2 tau, beta tau\)\) = ([0-9.e+-]+)", out).group(1))
    assert bound == pytest.approx(math.sqrt(2 * c1 * f2), rel=5e-4)
    kappa = float(re.search(r"kappa\* = ([0-9.e+-]+)", out).group(1))
    d_eps = CASE["d"] / math.sqrt(-math.log(CASE["eps"]))
    assert kappa == pytest.approx(d_eps / (2 * math.sqrt(c1 * f2)), rel=5e-4)
    finite = re.search(r"finite for a spacing d > ([0-9.]+) \(VaR\), ([0-9.]+) \(CVaR\), ([0-9.]+) \(EVaR\)", out)
    for value, m in zip(finite.groups(), MEASURES):
        assert float(value) == pytest.approx(gauss_factor(m, CASE["eps"]) * sigma.max(), rel=5e-4)
    shown = [float(x) for x in re.findall(r"^ +\d+ +([0-9.]+) +inf +inf +inf$", out, flags=re.M)]
    np.testing.assert_allclose(shown, sigma, rtol=5e-6)  # the table's sigma column, 6 digits


def test_failures_json_against_removing_each_link(tmp_path, capsys):
    """``risk --failures 1``: sigma_max, EVaR and worst pair after each failure, and the nominal values, against
    the network rebuilt without the link (naive formula), ranked critical first."""
    n, edges, w = _ring_with_chords(2)
    d = 2.5
    csv = write_edges(tmp_path / "g.csv", edges, w)
    code, out, err = run_cli(capsys, "risk", "--graph", csv, "--d", d, "--failures", "1", "--json")
    assert code == 0, err
    data = strict_json(out)
    nominal = naive_sigma(n, edges, w, tau=CASE["tau"], beta=CASE["beta"])
    assert data["nominal_sigma_max"] == pytest.approx(nominal.max(), rel=1e-9)
    assert data["nominal_evar_max"] == pytest.approx(float(naive_risk("evar", nominal.max(), d=d, c=CASE["c"],
                                                                      eps=CASE["eps"])), rel=1e-8)
    assert data["bridges"] == 0 and len(data["failures"]) == len(edges)
    for row in data["failures"]:
        i = edges.index(tuple(row["edge"]))
        keep = [k for k in range(len(edges)) if k != i]
        sigma = naive_sigma(n, [edges[k] for k in keep], w[keep], tau=CASE["tau"], beta=CASE["beta"])
        assert row["weight"] == pytest.approx(w[i], rel=1e-15)
        assert row["sigma_max"] == pytest.approx(sigma.max(), rel=1e-9)
        assert row["worst_pair"] == int(np.argmax(sigma)) + 1  # pairs are 1-based
        assert _num(row["evar_max"]) == pytest.approx(
            float(naive_risk("evar", sigma.max(), d=d, c=CASE["c"], eps=CASE["eps"])), rel=1e-8)
        assert row["sigma_max"] >= nominal.max() * (1 - 1e-12)  # removing a link never lowers the worst sigma here
    values = [row["sigma_max"] for row in data["failures"]]
    assert values == sorted(values, reverse=True)


def test_weight_error_json_against_closed_forms_and_every_vertex_of_the_box(tmp_path, capsys):
    """``risk --weight-error``: the eigenvalue band (1 -+ rho) lambda, rho_max = ceiling / lambda_n - 1, the robust
    delay margin tau*((1 + rho) lambda_n); the worst sigma found is exact at its delta, and the certified upper
    bound holds at all 2^m vertices of the box and at random interior points (each by the naive formula)."""
    n = 5
    edges = [(0, 1), (0, 2), (1, 2), (2, 3), (3, 4)]  # sorted: delta_found is in the graph's (sorted) edge order
    w = np.array([1.1, 0.7, 0.9, 1.0, 1.2])
    rho = 0.2
    csv = write_edges(tmp_path / "g.csv", edges, w)
    code, out, err = run_cli(capsys, "risk", "--graph", csv, "--weight-error", rho, "--json")
    assert code == 0, err
    we = strict_json(out)["weight_error"]
    lam = np.linalg.eigvalsh(naive_laplacian(n, edges, w))
    ceiling = naive_stability_ceiling(CASE["beta"], CASE["tau"])
    assert we["worst_lambda_max"] == pytest.approx((1 + rho) * lam[-1], rel=1e-12)
    assert we["lambda2_min"] == pytest.approx((1 - rho) * lam[1], rel=1e-12)
    assert we["rho_max"] == pytest.approx(ceiling / lam[-1] - 1, rel=1e-12)
    assert we["delay_margin"] == pytest.approx(naive_delay_margin((1 + rho) * lam[-1], CASE["beta"])[0], rel=1e-12)
    # the eigenvalue band is attained at delta = +-rho 1 and holds at random delta
    for delta in np.random.default_rng(0).uniform(-rho, rho, (20, len(w))):
        mu = np.linalg.eigvalsh(naive_laplacian(n, edges, w * (1 + delta)))
        assert mu[-1] <= we["worst_lambda_max"] * (1 + 1e-12) and mu[1] >= we["lambda2_min"] * (1 - 1e-12)
    wc = we["worst_case"]
    p = dict(tau=CASE["tau"], beta=CASE["beta"])
    assert wc["sigma_nominal"] == pytest.approx(naive_sigma(n, edges, w, **p).max(), rel=1e-9)
    found = naive_sigma(n, edges, w * (1 + np.array(wc["delta_found"])), **p)
    assert we["worst_case_sigma_found"] == pytest.approx(found.max(), rel=1e-9)
    assert wc["pair_found"] == int(np.argmax(found)) + 1
    assert np.all(np.abs(wc["delta_found"]) <= rho)
    upper = we["worst_case_sigma_upper"]
    assert wc["bracket_relative_width"] == pytest.approx(upper / we["worst_case_sigma_found"] - 1, rel=1e-9)
    vertices = np.array(np.meshgrid(*[[-rho, rho]] * len(w))).reshape(len(w), -1).T
    interior = np.random.default_rng(1).uniform(-rho, rho, (16, len(w)))
    worst = max(_fast_sigma_max(n, edges, w * (1 + delta)) for delta in np.vstack([vertices, interior]))
    assert worst <= upper


def _fast_sigma_max(n, edges, weights) -> float:
    """sigma_max by the naive formula with f from scipy quad on the exact integrand (the vertex sweep needs many
    evaluations; reference_f at 1e-13 would take seconds): eigen-decomposition by numpy, f to ~1e-10."""
    lam, q = np.linalg.eigh(naive_laplacian(n, edges, weights))
    tau, beta = CASE["tau"], CASE["beta"]
    c1 = tau**3 / (2 * math.pi)
    f = np.array([_quick_f(x * tau, beta * tau) for x in lam[1:]])
    diff = q[1:, 1:] - q[:-1, 1:]  # (e_{j+1} - e_j)^T q_k
    return float(np.sqrt(c1 * (diff**2 @ f)).max())


def _quick_f(s1: float, s2: float) -> float:
    from scipy.integrate import quad

    def integrand(r):
        return 1.0 / ((s1 * s2 - r * r * math.cos(r)) ** 2 + r * r * (s1 - r * math.sin(r)) ** 2)

    # far from the boundary (s1 <= 0.06 here) the peak is low and wide and f ~ pi / (s1^2 s2) ~ 1e6: [0, 40] and
    # the r^-4 tail bound 1 / (3 40^3) suffice for the 1e-8 this sweep needs
    total = quad(integrand, 0.0, 40.0, points=list(np.linspace(0.05, 39.0, 60)), epsabs=0, epsrel=1e-11, limit=800)[0]
    return 2 * (total + 1 / (3 * 40.0**3))


@pytest.mark.parametrize("measure", MEASURES)
def test_spacing_json_d_min_and_eps_min_against_closed_forms(measure, capsys):
    """``spacing``: d_min = k sigma (delta + c) / (delta + c - 1) and eps_min, the smallest eps at which the
    target holds for the given d, by scipy's normal law (eps_min: root of k(eps) = (d - d / (delta + c)) / sigma)."""
    target = 2.0
    code, out, err = run_cli(capsys, "spacing", "--graph", "cycle:6", "--target", target, "--measure", measure,
                             "--json")
    assert code == 0, err
    data = strict_json(out)
    sigma = naive_sigma(6, [(i, (i + 1) % 6) for i in range(6)], np.ones(6), tau=CASE["tau"], beta=CASE["beta"])
    assert data["sigma_max"] == pytest.approx(sigma.max(), rel=1e-9)
    c, d, eps = CASE["c"], CASE["d"], CASE["eps"]
    k = gauss_factor(measure, eps)
    assert data["d_min"] == pytest.approx(k * sigma.max() * (target + c) / (target + c - 1), rel=1e-9)
    need = (d - d / (target + c)) / sigma.max()  # the largest factor k(eps) that meets the target at d
    eps_min = brentq(lambda e: gauss_factor(measure, e) - need, 1e-12, 1 - 1e-12, xtol=1e-15, rtol=1e-13)
    assert data["eps_min"] == pytest.approx(eps_min, rel=1e-7)
    # and the claim holds: at eps_min (1 +- 1e-6) the measure is just within / just beyond the target
    assert naive_risk(measure, sigma.max(), d=d, c=c, eps=eps_min * (1 + 1e-6)) <= target
    assert naive_risk(measure, sigma.max(), d=d, c=c, eps=eps_min * (1 - 1e-6)) > target


def test_stability_json_against_the_root_and_the_minimum_of_the_quadrature(capsys):
    """``stability``: the ceiling a* sin a* / tau; the monotone ceiling and min f, against a bounded minimisation of
    the independent quadrature over s1 (another beta, tau than the paper's)."""
    from scipy.optimize import minimize_scalar

    beta, tau = 2.0, 0.05
    code, out, err = run_cli(capsys, "stability", "--beta", beta, "--tau", tau, "--json")
    assert code == 0, err
    data = strict_json(out)
    ceiling = naive_stability_ceiling(beta, tau)
    assert data["ceiling"] == pytest.approx(ceiling, rel=1e-12)
    s2 = beta * tau
    res = minimize_scalar(lambda s1: reference_f(s1, s2), bounds=(0.5 * ceiling * tau, ceiling * tau * (1 - 1e-4)),
                          method="bounded", options={"xatol": 1e-7})
    assert data["monotone_s1"] == pytest.approx(res.x, rel=1e-5)  # a flat minimum: s1 to ~sqrt(rounding)
    assert data["monotone_ceiling"] == pytest.approx(res.x / tau, rel=1e-5)
    assert data["monotone_min_f"] == pytest.approx(res.fun, rel=1e-9)
    assert data["monotone_min_f"] == pytest.approx(reference_f(data["monotone_s1"], s2), rel=1e-9)


def test_sparse_delay_margin_is_not_above_the_true_margin(capsys):
    """``netdesign risk --graph path:2000 --method sparse --json``: the margin came from the Rayleigh-quotient
    lambda_n (a lower estimate, 3.99999698 against 2 + 2 cos(pi/2000) = 3.99999753), so tau_max was 1.3e-7
    relative above the true margin while the report said 'exact'. Now tau_max = tau*(lambda_n_high) and
    tau_max_upper = tau*(lambda_n_low) bracket the closed form's margin, within the enclosure's width."""
    n = 2000
    code, out, err = run_cli(capsys, "risk", "--graph", f"path:{n}", "--method", "sparse", "--json")
    assert code == 0, err
    dm = strict_json(out)["delay_margin"]
    true_margin = naive_delay_margin(2 + 2 * math.cos(math.pi / n), CASE["beta"])[0]
    assert dm["tau_max"] <= true_margin <= dm["tau_max_upper"]
    assert dm["tau_max_upper"] - dm["tau_max"] <= 2e-6 * true_margin  # the enclosure of lambda_n: 1e-6 relative
    code, text, _ = run_cli(capsys, "risk", "--graph", f"path:{n}", "--method", "sparse")
    assert "certified from the enclosure of lambda_n" in text and "exact: stable" not in text


def test_dense_delay_margin_of_a_path_against_the_closed_form(capsys):
    """The same number on the dense path (path:60): within rounding of tau*(2 + 2 cos(pi / n))."""
    n = 60
    code, out, err = run_cli(capsys, "risk", "--graph", f"path:{n}", "--json")
    assert code == 0, err
    dm = strict_json(out)["delay_margin"]
    true_margin, omega = naive_delay_margin(2 + 2 * math.cos(math.pi / n), CASE["beta"])
    assert dm["tau_max"] == pytest.approx(true_margin, rel=1e-13)
    assert dm["crossing_frequency"] == pytest.approx(omega, rel=1e-13)


def test_failures_of_bridges_name_the_vehicles_cut_off(capsys):
    """path:6, every link a bridge: each bridge's note names a side of the cut ('vehicles {...} (k of n)'), the
    smaller one, found here by a breadth-first search of the network without the link."""
    n = 6
    code, out, err = run_cli(capsys, "risk", "--graph", f"path:{n}", "--failures", "1", "--json")
    assert code == 0, err
    data = strict_json(out)
    edges = [(i, i + 1) for i in range(n - 1)]
    assert data["bridges"] == len(edges)
    for row in data["failures"]:
        u, v = row["edge"]
        rest = [e for e in edges if e != (u, v)]
        side, frontier = {0}, [0]
        while frontier:
            x = frontier.pop()
            for a, b in rest:
                for y in ((b,) if a == x else (a,) if b == x else ()):
                    if y not in side:
                        side.add(y)
                        frontier.append(y)
        smaller = min(side, set(range(n)) - side, key=len)
        named = set(map(int, re.search(r"vehicles \{([0-9, ]+)\}", row["note"]).group(1).split(", ")))
        assert len(named) == len(smaller) and f"({len(named)} of {n})" in row["note"]
        assert named in (side, set(range(n)) - side)
        assert row["sigma_max"] == "inf" and row["evar_max"] == "inf"


def test_weight_error_json_names_the_links_of_delta_found(capsys):
    """``delta_found`` is in the graph's sorted edge order, which need not be the user's: ``delta_edges`` names the
    link of each entry, and the exact sigma at the named perturbation, rebuilt from the user's own list in another
    order, is the printed sigma_found."""
    import json as _json

    import risk_core as rc

    edges = [(3, 4, 1.2), (0, 1, 0.9), (2, 3, 1.1), (1, 2, 1.0), (0, 2, 0.5)]  # not sorted
    d = rc.worst_case_sigma(edges, 0.2, starts=2, iterations=20).to_dict()
    _json.dumps(d, allow_nan=False)
    delta = {tuple(e): x for e, x in zip(d["delta_edges"], d["delta_found"])}
    perturbed = [(u, v, w * (1 + delta[(u, v)])) for u, v, w in edges]
    assert max(rc.assess_risk(perturbed).sigma) == pytest.approx(d["worst_case_sigma_found"], rel=1e-12)
