"""Weight errors: the network with weights ``w_e (1 + delta_e)``, ``|delta_e| <= rho``.

Every edge Laplacian ``w_e b_e b_e^T`` is positive semidefinite, so for every ``delta`` in the box

    (1 - rho) L  <=  L(w o (1 + delta))  <=  (1 + rho) L        (Loewner order),

and by Courant-Fischer every eigenvalue moves inside ``[(1 - rho) lambda_k, (1 + rho) lambda_k]``; both
ends are attained (``delta = -rho 1`` and ``delta = +rho 1``). Hence the network is **robustly stable**
exactly when ``(1 + rho) lambda_n`` is below the stability ceiling (:func:`robust_stability`).

Worst-case risk (:func:`worst_case_sigma`). With ``F(lambda) = f(lambda tau, beta tau)`` and
``sigma_j**2 = c1 e_j^T F(L) e_j``, a majorant ``F <= G_dec + G_inc`` on the interval
``[(1 - rho) lambda_2, (1 + rho) lambda_n]`` that holds every eigenvalue of every ``L(delta)``, with
``G_dec`` operator-monotone decreasing and ``G_inc`` operator-monotone increasing, gives

    sigma_j(delta)**2 <= c1 e_j^T [G_dec((1 - rho) L) + G_inc((1 + rho) L)] e_j     for every delta,

a certified upper bound. We take ``G_dec = a_0 + sum_i a_i / (lambda + s_i)`` and ``G_inc = b_0 lambda +
sum_j b_j / (c_j - lambda)`` (``a_i, b_j >= 0``, ``s_i >= 0``, ``c_j >= lambda_bar``; each term is operator
monotone on the spectra involved) and choose the coefficients by a linear programme that minimises the
bound itself, subject to the majorant holding on every cell of a grid. Because ``F`` is quasi-convex on
the stability interval (it decreases up to the monotone ceiling and increases after, PAPER-NOTES), on a
cell ``[x_i, x_{i+1}]``: ``F <= max(F(x_i), F(x_{i+1}))`` and ``G >= G_dec(x_{i+1}) + G_inc(x_i)``, so the
cell inequalities imply the majorant on the whole interval. After the solve the constant ``a_0`` is
raised by the largest violation (the LP's tolerance), so the inequalities hold exactly in floating point.

A second certificate (:mod:`risk_core._inverse_square_bound`) follows the leading term of ``F`` instead:
with the certified expansion ``F <= (a0 / (lambda tau)^2 + a1 / (lambda tau) + Q(lambda tau)) / (1 - eta)``,
``e^T X^{-1} e`` is bounded by operator monotonicity, ``e^T Q(tau X) e`` by ``|e|^2 max Q``, and
``e^T X^{-2} e`` (not operator monotone, the reason the majorant is loose when a pair's spectral measure
sits near ``lambda_2``) by the exact supremum over the Loewner sandwich, a trust-region problem solved by
its Lagrange dual; a branch and bound over sub-boxes of the weight box (``refine`` leaves, all pairs in
one heap) tightens it further. Each pair keeps the smaller of its certified bounds (band:20:3 at rho =
0.2: bracket 40 % with the majorant alone, 10.4 % with the whole-box second certificate, 3.7 % after 256
sub-boxes). The worst case actually *found* comes from a projected-gradient ascent over ``delta`` from several
starts (box vertices and the centre): ``found <= max_delta max_j sigma_j <= upper``.

The random case of the paper (:func:`weight_error_distribution`): ``delta ~ U[-rho, rho]`` independently
per edge, exact ``sigma_max`` per draw, quantiles with distribution-free (order-statistic) intervals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits

from risk_core._inverse_square_bound import inverse_square_bound, refine_bounds
from risk_core._validation import _plain, check_count, check_real, check_seed
from risk_core.delay_integral import delay_integral
from risk_core.delay_margins import mode_delay_margin
from risk_core.exceptions import InvalidParameterError
from risk_core.graphs import PlatoonGraph, as_graph
from risk_core.parameters import PlatoonParameters
from risk_core.sensitivity import pair_spectrum
from risk_core.serialization import json_ready
from risk_core.stability import stability_ceiling

__all__ = ["RobustStability", "WeightErrorBound", "WeightErrorSample", "check_rho", "robust_stability",
           "weight_error_distribution", "worst_case_sigma"]

_GRID = 600  # cells of the majorant grid


def check_rho(rho: object, name: str = "rho") -> float:
    """A relative weight error in ``[0, 1)``, or a one-line error naming ``name``."""
    x = check_real(name, rho)
    if not 0.0 <= x < 1.0:
        raise InvalidParameterError(f"{name} must be in [0, 1) (a relative weight error), got {_plain(rho)!r}")
    return x


@dataclass(frozen=True)
class RobustStability:
    """Whether every network with weights ``w_e (1 + delta_e)``, ``|delta_e| <= rho``, is stable (exact).

    Attributes
    ----------
    rho : float
    stable : bool
        ``(1 + rho) lambda_n < ceiling`` and the network is connected.
    lambda_max, worst_lambda_max : float
        ``lambda_n`` and ``(1 + rho) lambda_n`` (attained at ``delta = rho 1``).
    lambda2_min : float
        ``(1 - rho) lambda_2`` (attained at ``delta = -rho 1``).
    ceiling : float
        The stability ceiling at ``beta, tau``.
    rho_max : float
        The largest weight error that keeps the network stable: ``ceiling / lambda_n - 1`` (exact).
    delay_margin : float
        The delay margin guaranteed for every ``delta`` in the box: ``tau*((1 + rho) lambda_n)``.
    message : str
    """

    rho: float
    stable: bool
    lambda_max: float
    worst_lambda_max: float
    lambda2_min: float
    ceiling: float
    rho_max: float
    delay_margin: float
    message: str

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return json_ready(self.__dict__.copy())


def robust_stability(graph: object, rho: float, *, beta: float = 1 / 3, tau: float = 0.01) -> RobustStability:
    """Exact robust stability under relative weight errors ``|delta_e| <= rho``.

    Parameters
    ----------
    graph : graph-like
        The nominal network (weights ``w``); anything :func:`risk_core.as_graph` accepts.
    rho : float
        Relative weight error, in ``[0, 1)``.
    beta, tau : float, default 1/3 and 0.01
        Position gain and delay.

    Returns
    -------
    RobustStability

    Examples
    --------
    >>> rs = robust_stability("complete:11", 0.2)
    >>> rs.stable, round(rs.worst_lambda_max, 6)
    (True, 13.2)
    """
    rho = check_rho(rho)
    pg = as_graph(graph)
    lam = np.linalg.eigvalsh(pg.laplacian())
    ceiling = stability_ceiling(beta, tau)
    lam_n = float(lam[-1])
    connected = pg.n >= 2 and int(pg.components().max()) == 0
    worst = (1 + rho) * lam_n
    rho_max = ceiling / lam_n - 1 if lam_n > 0 else float("inf")
    stable = connected and 0 < worst < ceiling
    margin = float(mode_delay_margin(worst, beta)) if connected and worst > 0 else 0.0
    if not connected:
        msg = "not robustly stable: the graph is disconnected (lambda_2 = 0 for every delta)"
    elif stable:
        msg = (f"robustly stable for every |delta_e| <= {rho:g}: (1 + rho) lambda_n = {worst:.6g} < ceiling "
               f"{ceiling:.6g} (exact; stable up to rho = {rho_max:.6g})")
    else:
        msg = (f"NOT robustly stable at rho = {rho:g}: delta = rho (all weights {1 + rho:g} x) gives lambda_n = "
               f"{worst:.6g} >= ceiling {ceiling:.6g}; stable only for rho < {max(rho_max, 0.0):.6g}")
    return RobustStability(rho, bool(stable), lam_n, worst, (1 - rho) * float(lam[1]) if lam.size > 1 else 0.0,
                           ceiling, rho_max, margin, msg)


@dataclass(frozen=True, eq=False)
class WeightErrorBound:
    """The worst-case ``max_j sigma_j`` over the weight-error box, bracketed.

    Attributes
    ----------
    rho : float
    sigma_nominal : float
        ``max_j sigma_j`` at ``delta = 0`` (exact).
    sigma_upper : float
        Certified upper bound on ``max_delta max_j sigma_j`` (``inf`` when not robustly stable).
    sigma_found : float
        The largest ``max_j sigma_j`` found by the local search (exact at ``delta_found``: a lower bound
        on the true worst case).
    delta_found : ndarray, shape (m,)
        The perturbation that attains ``sigma_found``, one entry per link of ``edges``.
    pair_found : int or None
        1-based pair of ``sigma_found``.
    evaluations : int
        Exact evaluations made by the search.
    edges : ndarray, shape (m, 2)
        The links ``(u, v)`` in the order of ``delta_found`` (the graph's sorted edge order, which need not be
        the order of the user's edge list).
    majorant : dict
        The certificates: poles and coefficients of ``G_dec`` and ``G_inc`` and the interval;
        ``pair_bound_majorant`` and ``pair_bound_inverse_square`` (the two whole-box bounds on sigma, the
        latter None when no expansion can be certified) and ``branch_and_bound_leaves``.
    """

    rho: float
    sigma_nominal: float
    sigma_upper: float
    sigma_found: float
    delta_found: np.ndarray
    pair_found: int | None
    evaluations: int
    majorant: dict = field(repr=False)
    edges: np.ndarray | None = field(default=None, repr=False)

    @property
    def width(self) -> float:
        """Relative width of the bracket, ``upper / found - 1`` (0 when both are infinite: nothing to bracket)."""
        if self.sigma_upper == self.sigma_found:
            return 0.0
        return self.sigma_upper / self.sigma_found - 1.0 if self.sigma_found > 0 else float("inf")

    def to_dict(self) -> dict:
        """JSON-ready: ``worst_case_sigma_upper`` (certified), ``worst_case_sigma_found`` (local search)."""
        return json_ready({"rho": self.rho, "sigma_nominal": self.sigma_nominal,
                           "worst_case_sigma_upper": self.sigma_upper, "worst_case_sigma_found": self.sigma_found,
                           "bracket_relative_width": self.width, "pair_found": self.pair_found,
                           "delta_found": self.delta_found.tolist(),
                           "delta_edges": None if self.edges is None else self.edges.tolist(),
                           "evaluations": self.evaluations,
                           "majorant": self.majorant})


def _majorant(lam_nz: np.ndarray, coords: np.ndarray, rho: float, p: PlatoonParameters,
              c1: float) -> tuple[np.ndarray, dict]:
    """Certified per-pair bounds on sigma_j**2 over the box, and the majorant's data (see the module notes)."""

    bar = stability_ceiling(p.beta, p.tau)
    a, b = (1 - rho) * lam_nz[0], (1 + rho) * lam_nz[-1]
    if a == b:
        b = a * (1 + 1e-12)
    gap = bar - b
    k = _GRID // 2
    grid = np.unique(np.concatenate([np.geomspace(a, b, k + 1), b - (b - a) * np.geomspace(1e-6, 1.0, k)]))
    grid = grid[(grid >= a) & (grid <= b)]
    grid[0], grid[-1] = a, b
    fv = np.asarray(delay_integral(grid * p.tau, p.beta * p.tau), dtype=float)
    step = np.sign(np.diff(fv))
    if np.any(np.diff(step[step != 0]) < 0):  # an increase followed by a decrease: not quasi-convex on the grid
        return np.full(coords.shape[0], np.inf), {"message": "f is not quasi-convex on the grid: the cell argument "
                                                              "does not apply"}
    rhs = np.maximum(fv[:-1], fv[1:]) * (1 + 1e-9)
    # 1 / (x + s): s >= 0, and s in (-a, 0) (a pole left of the interval: still operator monotone on [a, inf))
    shifts = np.concatenate([-a * (1 - np.geomspace(1e-4, 1.0, 24, endpoint=False)), [0.0],
                             a * np.geomspace(0.05, 50.0, 12)])
    poles = bar + gap * np.concatenate([[0.0], np.geomspace(0.05, 50.0, 8)]) if gap > 0 else np.array([bar])
    poles = poles[poles > b]

    def dec(x):  # columns: constant, 1 / (x + s)
        return np.column_stack([np.ones_like(x), 1.0 / (x[:, None] + shifts[None, :])])

    def inc(x):  # columns: x, 1 / (c - x)
        return np.column_stack([x, 1.0 / (poles[None, :] - x[:, None])])

    cells = np.hstack([dec(grid[1:]), inc(grid[:-1])])  # G_dec at the right end, G_inc at the left end
    bound_rows = (coords * coords) @ np.hstack([dec((1 - rho) * lam_nz), inc((1 + rho) * lam_nz)])
    x = _solve_majorant(cells, rhs, bound_rows)
    x[0] += max(0.0, float(np.max(rhs - cells @ x)))  # certify: every cell inequality holds exactly
    bound_sq = c1 * (bound_rows @ x) * (1 + 1e-12)
    data = {"interval": [float(a), float(b)], "cells": int(cells.shape[0]), "constant": float(x[0]),
            "dec_shifts": shifts.tolist(), "dec_coefficients": x[1:1 + shifts.size].tolist(),
            "inc_linear": float(x[1 + shifts.size]), "inc_poles": poles.tolist(),
            "inc_coefficients": x[2 + shifts.size:].tolist()}
    return bound_sq, data


def _solve_majorant(cells: np.ndarray, rhs: np.ndarray, bound_rows: np.ndarray) -> np.ndarray:
    """LP: minimise ``max_j bound_rows_j @ x`` subject to ``cells @ x >= rhs``, ``x[1:] >= 0`` (rescaled)."""
    from scipy.optimize import linprog

    col = np.abs(cells).max(axis=0)
    col[col == 0] = 1.0
    fscale = float(rhs.max())
    c_s, r_s = cells / col, rhs / fscale
    b_s = bound_rows / col
    b_s = b_s / np.abs(b_s).max()
    nv = cells.shape[1]
    a_ub = np.vstack([np.hstack([-c_s, np.zeros((c_s.shape[0], 1))]), np.hstack([b_s, -np.ones((b_s.shape[0], 1))])])
    b_ub = np.concatenate([-r_s, np.zeros(b_s.shape[0])])
    cost = np.zeros(nv + 1)
    cost[-1] = 1.0
    bounds = [(None, None)] + [(0, None)] * (nv - 1) + [(None, None)]
    res = linprog(cost, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
    x = np.zeros(nv)
    if res.status == 0:
        y = res.x[:nv] * fscale / col
        x[1:] = np.maximum(y[1:], 0.0)
        x[0] = y[0]
    else:  # the constant max F is always a majorant (the crude spectrum bound)
        x[0] = float(rhs.max())
    return x


def worst_case_sigma(graph: object, rho: float, params: PlatoonParameters | None = None, *, starts: int = 6,
                     iterations: int = 40, seed: int = 0, refine: int = 256) -> WeightErrorBound:
    """Bracket ``max_{|delta| <= rho} max_j sigma_j``: a certified upper bound and the worst case found.

    Parameters
    ----------
    graph : graph-like
        The nominal network (weights ``w``).
    rho : float
        Relative weight error, in ``[0, 1)``.
    params : PlatoonParameters, optional
        Default: the paper's case study.
    starts : int, default 6
        Starts of the local search: ``delta = 0``, the box vertex along the gradient at 0, ``+-rho 1``,
        then seeded random vertices.
    iterations : int, default 40
        Projected-gradient steps per start.
    seed : int, default 0
    refine : int, default 256
        Largest number of sub-boxes the branch and bound of the inverse-square certificate evaluates
        (0: the whole-box certificates only).

    Returns
    -------
    WeightErrorBound

    Examples
    --------
    >>> r = worst_case_sigma("band:8:2", 0.1, starts=2, iterations=10)
    >>> bool(r.sigma_nominal <= r.sigma_found <= r.sigma_upper)
    True
    """
    rho = check_rho(rho)
    refine = check_count("refine", refine, 0)
    starts, iterations, seed = check_count("starts", starts, 1), check_count("iterations", iterations, 1), check_seed(seed)
    with threadpool_limits(limits=1):  # small dense blocks: BLAS threads only contend
        return _worst_case(as_graph(graph), rho, params or PlatoonParameters(), starts, iterations, seed, refine)


def _worst_case(pg: PlatoonGraph, rho: float, p: PlatoonParameters, starts: int, iterations: int, seed: int,
                refine: int) -> WeightErrorBound:
    rs = robust_stability(pg, rho, beta=p.beta, tau=p.tau)
    base = pair_spectrum(pg.n, pg.edges, pg.weights, tau=p.tau, beta=p.beta, g=p.g)
    nominal = float(np.sqrt(base.variance.max()))
    if not base.finite or not rs.stable:
        worst = np.full(len(pg.weights), rho)
        found = float(np.sqrt(_variance(pg, worst, p).max()))
        return WeightErrorBound(rho, nominal, float("inf"), found, worst, None, 1, {"message": rs.message}, pg.edges)
    lam_nz, coords = base.eigenvalues[1:], base.pair_coordinates
    majorant_sq, data = _majorant(lam_nz, coords, rho, p, base.c1)
    found, delta, pair, evals = _search(pg, rho, p, starts, iterations, np.random.default_rng(seed))
    inverse = inverse_square_bound(lam_nz, coords, rho, tau=p.tau, beta=p.beta, c1=base.c1)
    bound_sq = majorant_sq.copy()
    leaves = 0
    if inverse is not None:
        bound_sq = np.minimum(bound_sq, inverse.bound)  # both certified, pair by pair
        bound_sq, leaves = refine_bounds(pg.edges, pg.weights, rho, inverse, bound_sq,
                                         target=found * found * (1 + 2e-6), budget=refine)  # 1e-6 on sigma
    data = {**data, "pair_bound_majorant": float(np.sqrt(majorant_sq.max())),
            "pair_bound_inverse_square": None if inverse is None else float(np.sqrt(inverse.bound.max())),
            "branch_and_bound_leaves": leaves}
    return WeightErrorBound(rho, nominal, float(np.sqrt(bound_sq.max())), found, delta, pair, evals, data, pg.edges)


def _variance(pg: PlatoonGraph, delta: np.ndarray, p: PlatoonParameters) -> np.ndarray:
    return pair_spectrum(pg.n, pg.edges, pg.weights * (1 + delta), tau=p.tau, beta=p.beta, g=p.g).variance


def _search(pg: PlatoonGraph, rho: float, p: PlatoonParameters, starts: int, iterations: int,
            rng: np.random.Generator) -> tuple[float, np.ndarray, int, int]:
    """Projected-gradient ascent of ``max_j sigma_j**2`` over the box from several starts."""
    m = len(pg.weights)
    evals = 0

    def value_grad(delta):
        nonlocal evals
        evals += 1
        ps = pair_spectrum(pg.n, pg.edges, pg.weights * (1 + delta), tau=p.tau, beta=p.beta, g=p.g)
        j = int(np.argmax(ps.variance))
        onehot = np.zeros(pg.n - 1)
        onehot[j] = 1.0
        return float(ps.variance[j]), j, ps.weighted_gradient(pg.edges, onehot) * pg.weights

    v0, j0, g0 = value_grad(np.zeros(m))
    candidates = [np.zeros(m), rho * np.sign(g0), np.full(m, rho), np.full(m, -rho)]
    candidates += [rho * rng.choice([-1.0, 1.0], size=m) for _ in range(max(0, starts - 4))]
    best = (v0, np.zeros(m), j0)
    for start in candidates[:max(starts, 1)]:
        delta = start.copy()
        v, j, g = value_grad(delta)
        step = 2 * rho
        for _ in range(iterations):
            if step < 1e-6 * max(rho, 1e-12) or not np.all(np.isfinite(g)) or not np.any(g):
                break
            trial = np.clip(delta + step * g / np.abs(g).max(), -rho, rho)
            vt, jt, gt = value_grad(trial)
            if vt > v:
                delta, v, j, g = trial, vt, jt, gt
                step *= 1.5
            else:
                step *= 0.3
        if v > best[0]:
            best = (v, delta, j)
    return float(np.sqrt(best[0])), best[1], best[2] + 1, evals


@dataclass(frozen=True, eq=False)
class WeightErrorSample:
    """Monte Carlo distribution of ``max_j sigma_j`` under ``delta_e ~ U[-rho, rho]`` (independent, seeded).

    Attributes
    ----------
    rho : float
    samples : ndarray, shape (N,)
        Exact ``max_j sigma_j`` of each draw.
    sigma_nominal : float
    quantiles : dict
        ``{q: (estimate, low, high)}``: the sample quantile (an order statistic) and a distribution-free
        95 % interval from order statistics (binomial ranks); an end whose rank lies beyond the sample is
        open (``high = inf``, ``low = 0``): too few draws for that quantile.
    mean, mean_low, mean_high : float
        Sample mean and its 95 % normal interval (all ``inf`` when some draw is unstable or disconnected).
    seed : int
    """

    rho: float
    samples: np.ndarray
    sigma_nominal: float
    quantiles: dict
    mean: float
    mean_low: float
    mean_high: float
    seed: int

    def to_dict(self) -> dict:
        """JSON-ready (without the samples)."""
        return json_ready({"rho": self.rho, "draws": int(self.samples.size), "seed": self.seed,
                           "sigma_nominal": self.sigma_nominal, "mean": self.mean,
                           "mean_interval_95": [self.mean_low, self.mean_high],
                           "quantiles": {f"{q:g}": {"estimate": e, "interval_95": [lo, hi]}
                                         for q, (e, lo, hi) in self.quantiles.items()},
                           "max": float(self.samples.max())})


def weight_error_distribution(graph: object, rho: float, params: PlatoonParameters | None = None, *,
                              draws: int = 1000, seed: int = 0,
                              quantiles: tuple[float, ...] = (0.5, 0.9, 0.95, 0.99)) -> WeightErrorSample:
    """Distribution of ``max_j sigma_j`` when every weight is ``w_e (1 + delta_e)``, ``delta_e ~ U[-rho, rho]``.

    Parameters
    ----------
    graph : graph-like
        The nominal network.
    rho : float
        Half-width of the uniform relative errors, in ``[0, 1)`` (the paper's random case: 0.2 around 1).
    params : PlatoonParameters, optional
        Default: the paper's case study.
    draws : int, default 1000
        Number of independent draws (each an exact ``sigma_max``).
    seed : int, default 0
        Seed of ``np.random.default_rng``.
    quantiles : tuple of float
        Levels reported with their 95 % order-statistic intervals.

    Returns
    -------
    WeightErrorSample

    Examples
    --------
    >>> s = weight_error_distribution("pcycle:11:4", 0.2, draws=50, seed=1)
    >>> lo, hi = s.quantiles[0.5][1:]
    >>> bool(lo <= s.quantiles[0.5][0] <= hi)
    True
    """
    from scipy.stats import binom

    rho = check_rho(rho)
    draws = check_count("draws", draws, 2)
    p = params or PlatoonParameters()
    pg = as_graph(graph)
    rng = np.random.default_rng(check_seed(seed))
    out = np.empty(draws)
    for i in range(draws):
        out[i] = np.sqrt(_variance(pg, rng.uniform(-rho, rho, len(pg.weights)), p).max())
    srt = np.sort(out)
    qs = {}
    for q in quantiles:
        lo_rank = int(binom.ppf(0.025, draws, q))  # P(#below <= lo_rank - 1) <= 2.5 %
        hi_rank = int(binom.ppf(0.975, draws, q)) + 1
        est = float(np.quantile(out, q, method="inverted_cdf"))  # an order statistic: no inf - inf
        # a rank beyond the sample has no order statistic: that end is open (0 below, since sigma >= 0; inf
        # above), where clipping to the sample maximum left q99 of 50 draws covered 40 % of the time, not 95 %
        low = float(srt[lo_rank - 1]) if lo_rank >= 1 else 0.0
        high = float(srt[hi_rank - 1]) if hi_rank <= draws else math.inf
        qs[float(q)] = (est, low, high)
    mean = float(out.mean())
    half = 1.96 * float(out.std(ddof=1)) / np.sqrt(draws) if np.all(np.isfinite(out)) else 0.0
    nominal = float(np.sqrt(_variance(pg, np.zeros(len(pg.weights)), p).max()))
    return WeightErrorSample(rho, out, nominal, qs, mean, mean - half, mean + half, seed)
