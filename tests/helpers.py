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
