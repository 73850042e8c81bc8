"""Helpers shared by several test modules (``tests/`` is on ``sys.path``, see ``conftest.py``)."""

from __future__ import annotations

import json

import numpy as np

import risk_core as rc
from netdesign.cli import main

#: Monte Carlo intervals are 95 %; checking several pairs at once widens them to 99.9 %.
WIDEN = 3.29 / 1.96


def half_width(pair) -> float:
    """Half the width of a Monte Carlo pair's 95 % interval on sigma."""
    return 0.5 * (pair.sigma_ci[1] - pair.sigma_ci[0])


def run_cli(capsys, *argv: object) -> tuple[int, str, str]:
    """``netdesign ARGV`` in-process (each argument through ``str``, so paths are fine): exit code, stdout, stderr.

    An argparse error (a bad option value) exits with status 2 after one line on stderr; that status is
    returned like any other, as the console script would exit with it.
    """
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = int(exc.code)
    out = capsys.readouterr()
    return code, out.out, out.err


def strict_json(text: str):
    """``json.loads`` that refuses NaN and Infinity (the CLI promises strict JSON)."""
    def reject(token):
        raise ValueError(f"non-strict JSON token {token}")
    return json.loads(text, parse_constant=reject)


def random_feasible(spec, budget: float, rng: np.random.Generator) -> np.ndarray:
    """Random free weights: Dirichlet share of a random fraction of the budget, scaled into the ceiling."""
    w = rng.dirichlet(np.full(spec.m, 0.5)) * (budget - spec.fixed_sum) * rng.uniform(0.3, 1.0)
    top = np.linalg.eigvalsh(spec.laplacian(w))[-1]
    if top > spec.ceiling:
        w *= spec.ceiling / top * (1 - 1e-9)
    return w


def path_plus_chords(n: int, m: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A connected weighted graph: the path plus ``m - n + 1`` random chords, weights in [0.5, 2]."""
    edges = {(i, i + 1) for i in range(n - 1)}
    while len(edges) < m:
        u, v = sorted(rng.choice(n, 2, replace=False))
        edges.add((int(u), int(v)))
    e = np.array(sorted(edges))
    return e, rng.uniform(0.5, 2.0, e.shape[0])


def symmetric_complete_row(n: int, budget: float):
    """A row ``h(w) = sum_i a_i sum_k 1 / (lambda_k + c_i)`` on complete:n: convex and symmetric under the graph's
    automorphisms, so its minimum over the budget simplex is at uniform weights, ``lambda_k = 2B / (n - 1)``.

    Returns ``(spec, row, poles, exact)``, ``exact`` that minimum in closed form.
    """
    from netdesign.design.riskmin.bound_rows import _Row
    from netdesign.design.spec import make_spec

    spec = make_spec(f"complete:{n}")
    q = np.linalg.eigh(spec.laplacian(np.ones(spec.m)))[1][:, 1:]
    poles = np.array([0.0, 0.5, 3.0])
    a = np.array([1.0, 2.0, 0.5])
    lam = 2.0 * budget / (n - 1)
    assert lam < spec.ceiling
    return spec, _Row(-1, 0.0, np.zeros(spec.m), a, q), poles, float(np.sum(a * (n - 1) / (lam + poles)))


def naive_resilient_r(spec, w) -> float:
    """R(w) from the definition: steady_state of the nominal network and of every network with one link removed."""
    p = spec.params
    edges = np.vstack([spec.edges, spec.fixed_edges]).astype(int)
    weights = np.concatenate([w, spec.fixed_weights])
    worst = float(np.max(rc.steady_state(rc.PlatoonGraph(spec.n, edges, weights), tau=p.tau, beta=p.beta,
                                         g=p.g).sigma))
    for i in range(len(weights)):
        keep = np.arange(len(weights)) != i
        ss = rc.steady_state(rc.PlatoonGraph(spec.n, edges[keep], weights[keep]), tau=p.tau, beta=p.beta, g=p.g)
        worst = max(worst, float(np.max(ss.sigma)))
    return worst


def simplex_grid_worst(spec, budget: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Brute force: the connected designs of the grid ``budget / steps`` on the budget simplex and their
    ``max_j sigma_j^2 / c1`` by dense eigendecompositions (a reference for bounds on tiny instances)."""
    import itertools

    p = spec.params
    grid = np.array([np.diff(np.r_[-1, c, steps + spec.m - 1]) - 1
                     for c in itertools.combinations(range(steps + spec.m - 1), spec.m - 1)]) * budget / steps
    lam, q = np.linalg.eigh(np.array([spec.laplacian(w) for w in grid]))
    ok = lam[:, 1] > 1e-9
    f = rc.delay_integral(lam[ok, 1:] * p.tau, p.beta * p.tau)
    mass = (q[ok, 1:, 1:] - q[ok, :-1, 1:]) ** 2
    return grid[ok], np.einsum("dpk,dk->dp", mass, f).max(axis=1)


def designs_around(spec, budget: float, w0: np.ndarray, rng: np.random.Generator):
    """100 random feasible designs (Dirichlet) and 100 around ``w0`` (log-normal factors, into the budget)."""
    for _ in range(100):
        yield random_feasible(spec, budget, rng)
    for _ in range(100):
        w = w0 * np.exp(0.3 * rng.normal(size=w0.size))
        yield w * min(1.0, (budget - spec.fixed_sum) / w.sum())


# --- naive references written from PAPER-NOTES, sharing no code with risk_core (the audit's tests) ---------------

def naive_laplacian(n: int, edges, weights) -> np.ndarray:
    """The weighted Laplacian ``sum_e w_e (e_u - e_v)(e_u - e_v)^T``, assembled entry by entry."""
    lap = np.zeros((n, n))
    for (u, v), w in zip(edges, weights):
        lap[u, u] += w
        lap[v, v] += w
        lap[u, v] -= w
        lap[v, u] -= w
    return lap


def naive_sigma(n: int, edges, weights, *, tau: float, beta: float, g: float = 1.0) -> np.ndarray:
    """sigma_j of every adjacent pair from eq. (steady_state_var): ``c1 sum_{k>=2} (e~_j^T q_k)^2 f(lambda_k tau,
    beta tau)``, with f by the independent quadrature of ``reference_quadrature`` (tens of ms a mode)."""
    import math

    from reference_quadrature import reference_f

    lam, q = np.linalg.eigh(naive_laplacian(n, edges, weights))
    c1 = g**2 * tau**3 / (2 * math.pi)
    f = [reference_f(float(lam[k]) * tau, beta * tau) for k in range(1, n)]
    out = []
    for j in range(n - 1):
        e = np.zeros(n)
        e[j + 1], e[j] = 1.0, -1.0
        out.append(c1 * sum((e @ q[:, k]) ** 2 * f[k - 1] for k in range(1, n)))
    return np.sqrt(np.array(out))


def naive_stability_ceiling(beta: float, tau: float) -> float:
    """``a* sin a* / tau`` with ``a* in (0, pi/2)`` the root of ``a / tan a = beta tau`` (PAPER-NOTES, region S)."""
    import math

    from scipy.optimize import brentq

    s2 = beta * tau
    a = brentq(lambda x: x * math.cos(x) - s2 * math.sin(x), 1e-12, math.pi / 2, xtol=1e-15, rtol=1e-15)
    return a * math.sin(a) / tau


def naive_delay_margin(lam: float, beta: float) -> tuple[float, float]:
    """PAPER-NOTES item 11: ``omega^2 = (lam^2 + sqrt(lam^4 + 4 beta^2 lam^2)) / 2``, ``tau* = arctan(omega / beta)
    / omega``. Returns ``(tau*, omega)``."""
    import math

    omega = math.sqrt((lam**2 + math.sqrt(lam**4 + 4 * beta**2 * lam**2)) / 2)
    return math.atan(omega / beta) / omega, omega


def gauss_factor(measure: str, eps: float) -> float:
    """k of the threshold ``t = d - k sigma`` of a Gaussian distance (PAPER-NOTES, risk measures), by scipy."""
    import math

    from scipy.stats import norm

    z = norm.ppf(1 - eps)
    return {"var": z, "cvar": norm.pdf(z) / eps, "evar": math.sqrt(-2 * math.log(eps))}[measure]


def naive_risk(measure: str, sigma, *, d: float, c: float, eps: float) -> np.ndarray:
    """The risk ``d / t - c`` (0 if ``t >= d / c``, inf if ``t <= 0``) at ``t = d - k sigma``."""
    t = d - gauss_factor(measure, eps) * np.asarray(sigma, dtype=float)
    with np.errstate(divide="ignore"):
        return np.where(t <= 0, np.inf, np.where(t >= d / c, 0.0, d / np.where(t > 0, t, 1.0) - c))


def write_edges(path, edges, weights):
    """A CSV edge list ``u,v,weight`` (the CLI's file format) at ``path``; returns the path."""
    lines = ["u,v,weight"] + [f"{u},{v},{float(w)!r}" for (u, v), w in zip(edges, weights)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


# --- a second optimiser for the design layer's optimality claims ------------------------------------------------

_CASE = dict(tau=0.01, beta=1 / 3, g=1.0)  # the paper's case study (conftest.CASE)


def steady_sigma(n, edges, w) -> np.ndarray:
    """sigma_j by risk_core's steady_state (checked against the naive formula in test_risk_statistics); the
    optimiser below needs hundreds of evaluations."""
    g = rc.PlatoonGraph(n, np.array(edges), np.maximum(w, 0.0))
    return rc.steady_state(g, tau=_CASE["tau"], beta=_CASE["beta"], g=_CASE["g"]).sigma


def slsqp_min_max(values, budget, start, *, ftol: float = 1e-13, maxiter: int = 300, floor: float = 0.0) -> float:
    """min_w max(values(w)) s.t. sum w <= budget, w >= 0, by SLSQP on the epigraph (w, t): min t, t >= values(w);
    the maximum at the final weights (clipped to ``floor`` and scaled into the budget)."""
    from scipy.optimize import minimize

    m = len(start)
    x0 = np.append(start, values(start).max())
    cons = [{"type": "ineq", "fun": lambda x: x[-1] - values(x[:-1])},
            {"type": "ineq", "fun": lambda x: budget - np.sum(x[:-1])}]
    res = minimize(lambda x: x[-1], x0, jac=lambda x: np.eye(m + 1)[-1], method="SLSQP", constraints=cons,
                   bounds=[(1e-9, None)] * m + [(0, None)], options={"ftol": ftol, "maxiter": maxiter})
    w = np.clip(res.x[:-1], floor, None)
    w *= min(1.0, budget / w.sum())  # feasible to rounding
    return float(values(w).max())


def slsqp_min_sigma_max(n, edges, budget, start) -> float:
    """min_w max_j sigma_j(w) s.t. sum w <= budget, w >= 0, by SLSQP on (w, t): min t, t >= sigma_j(w)."""
    return slsqp_min_max(lambda w: steady_sigma(n, edges, w), budget, start)
