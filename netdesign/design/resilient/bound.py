r"""Certified lower bound on the resilient objective ``min_w R(w)``, ``R(w) = max_s max_j sigma_j(w; s)``.

Derivation: ``docs/theory/resilient_bound.rst``. Two constructions, both valid for every feasible
``w`` of the spec (bounds, fixed edges, budget, nominal ceiling), the larger is reported:

* **Per failure** (``trivial``, off by default): ``R(w) >= max_j sigma_j(w with w_e = 0)`` and ``w``
  with ``w_e = 0`` is a feasible design of the candidates without ``e`` (``L_s <= L <= C I``), so
  ``min R >= risk_lower_bound(candidates without e)`` for every ``e``; evaluated, when asked for
  (``trivial_edges >= 1``), for the most critical failures at the reference design. It is capped by
  the reduced problems' optima (band:20:3, budget 60: 0.2815-0.2995, against 0.374 for the scenario
  bound), and there the risk bound of the reduced candidates fails with any reference tried (the
  resilient design, its own uniform weights, none): 7-20 s per failure for nothing. Its status says
  which (``trivial_status``).
* **Scenario tangent** (the main one): for rows ``r = (s, p_r)`` (a scenario and pair weights on the
  simplex, shaped by the smooth engine's soft-max or fitted KKT multipliers) and row weights ``q_r``
  on the simplex, ``R^2 / c1 >= sum_r q_r tr(F(L_s) P_r) >= sum_r q_r h_r(w)`` with ``h_r`` the aggregate
  row of the risk lower bound (:mod:`.rows`, :mod:`netdesign.design.riskmin.bound_rows`): a proven
  ``0 <= psi <= sqrt(F)`` on ``[ell, C]`` and ``h_r = 2 tr(psi(L_s) Z_r) - tr(X_r P_r X_r^T)``, convex
  in ``w`` because ``L_s`` is affine in ``w``. The tangent of each ``h_r`` at the reference ``w0``
  (:func:`netdesign.design.riskmin.bound_certificate._tangent` on the scenario's reduced spec) is
  affine in ``w`` with coefficient 0 on the failed edge; ``q`` is the dual of the LP
  ``min_w max_r T_r(w)`` over box and budget; the ``q``-combination, minus a ceiling
  multiplier ``<Y, C I - L(w)>`` (``Y = gamma Q_t Q_t^T`` on the top eigenspace of ``L(w0)``, ``gamma``
  by a 1-D search), is minimised exactly over the box and budget. Designs where some scenario has
  ``lambda_2(L_s) < ell`` are covered by the closed form ``R^2 >= c1 F(ell) 2 (1 - cos(pi/n)) / (n-1)``
  (``F`` decreasing below the monotone ceiling); the bound is the smaller of the two.

Every number is recomputed in numpy from the rows; no solver's optimum is trusted.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.optimize

import risk_core as rc
from netdesign.design.resilient.best_rows import BEST_ROW_MAX_N, BEST_ROW_ROUNDS, best_row_rounds
from netdesign.design.resilient.descent import minimise_rows, row_tangents
from netdesign.design.resilient.rows import (
    BEST_X_MAX_N,
    BEST_X_PASSES,
    BEST_X_ROWS,
    improved_rows,
    row_tangent,
    scenario_rows,
)
from netdesign.design.resilient.scenarios import (
    Scenario,
    ScenarioSpectra,
    reduced_spec,
    reduced_weights,
    scenario_spectra,
)
from netdesign.design.riskmin.bound_certificate import VALUE_RTOL, best_ceiling, certified_sigma
from netdesign.design.riskmin.lower_bound import implied_ceiling, risk_lower_bound
from netdesign.design.spec import DesignSpec
from risk_core._validation import check_nonnegative
from risk_core.minorants import minorant_grid

__all__ = ["BEST_ROW_SECONDS", "DESCENT_SECONDS", "VALUE_RTOL", "ResilientLowerBound", "resilient_lower_bound"]

#: Default soft wall-time limit of the second-order certificate (band:20:3: 4 s; band:50:4: about 100 s untimed).
DESCENT_SECONDS = 60.0
#: Soft wall-time limit of the best-row stage (:mod:`.best_rows`; band:20:3: two rounds, 20-30 s at load 4).
BEST_ROW_SECONDS = 60.0
#: Scenario-pairs with ``v_sj >= (1 - ACTIVE_RTOL) max v`` enter the KKT fit of the multipliers.
ACTIVE_RTOL = 0.05


@dataclass(frozen=True)
class ResilientLowerBound:
    """A certified lower bound on ``min_w max_s max_j sigma_j(w; s)`` over all feasible weights.

    Attributes
    ----------
    value : float
        The larger of ``scenario_value`` and ``trivial_value`` (sigma units); 0.0 when ``failed``.
    status : {"certified", "failed"}
    scenario_value : float
        The scenario-tangent bound (0.0 when no row could be built).
    trivial_value : float or None
        ``max_e risk_lower_bound(candidates without e)`` over the certified ones of ``trivial_edges``
        (None: not run, or no per-failure bound certified; ``trivial_status`` says which).
    trivial_edges : tuple of (int, int)
        The failures whose reduced problem was bounded (the most critical at the reference).
    multipliers : str
        Which scenario-pair multipliers shaped the rows of ``scenario_value``: ``kkt`` (fitted at the
        reference) or ``soft-max`` (the engine's).
    rows : int
        Scenario rows (aggregate minorants at the reference) of the scenario bound.
    lambda2_split : float
        ``ell``: the rows cover designs whose every scenario has ``lambda_2 >= ell``.
    reference_value : float
        ``R(w0)`` of the reference design (exact), the upper end of the gap.
    seconds : float
    message : str
    trivial_status : {"not run", "certified", "failed"}
        The per-failure route: not asked for (``trivial_edges=0``, the default), at least one
        reduced problem certified, or every one of them failed (then it adds nothing).
    """

    value: float
    status: str
    scenario_value: float
    trivial_value: float | None
    trivial_edges: tuple[tuple[int, int], ...]
    multipliers: str
    rows: int
    lambda2_split: float
    reference_value: float
    seconds: float
    message: str = ""
    trivial_status: str = "not run"

    def gap(self, upper: float) -> float:
        """``1 - value / upper`` against an attained ``R``."""
        return max(1.0 - self.value / upper, 0.0) if upper > 0 else math.inf

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return rc.json_ready({**self.__dict__, "trivial_edges": [list(e) for e in self.trivial_edges]})


def _split_variance(spec: DesignSpec, ell: float) -> float:
    """``F(ell) 2 (1 - cos(pi/n)) / (n-1)``: ``R^2 / c1`` is at least this where some ``lambda_2(L_s) < ell``."""
    p = spec.params
    f_ell = float(rc.delay_integral(ell * p.tau, p.beta * p.tau))
    return f_ell * 2.0 * (1.0 - math.cos(math.pi / spec.n)) / (spec.n - 1)


def _choose_ell(spec: DesignSpec, ss: ScenarioSpectra, used: np.ndarray, grid, target: float) -> float:
    """The split ``ell``: below every used scenario's ``lambda_2`` at ``w0``, its closed form above ``4 target``."""
    lam2 = float(ss.eigenvalues[used, 1].min())
    ell = min(0.25 * lam2, rc.monotone_ceiling(spec.params.beta, spec.params.tau))
    while ell > grid.lam[0] * 2 and _split_variance(spec, ell) < 4.0 * target:
        ell *= 0.5
    return max(ell, float(grid.lam[1]))


def kkt_multipliers(spec: DesignSpec, ss: ScenarioSpectra, w: np.ndarray, budget: float) -> np.ndarray | None:
    """Scenario-pair multipliers ``pi`` (shape (S, n-1), sum 1) fitted to the stationarity of ``max v_sj`` at ``w``.

    A non-negative least-squares fit of ``sum pi_sj grad v_sj + nu 1 = 0`` on the edges strictly inside
    their bounds, over the near-active scenario-pairs; None when the fit is poor.
    """
    v = ss.variance
    near = np.argwhere(v >= (1.0 - ACTIVE_RTOL) * v.max())
    hi = spec.implied_upper(budget)
    free = (w > spec.lower + 1e-9 * max(1.0, float(w.max()))) & (w < hi * (1 - 1e-9))
    if free.sum() < 1 or near.shape[0] == 0:
        return None
    cols = []
    for s, j in near:
        unit = np.zeros(spec.n - 1)
        unit[j] = 1.0
        g = ss.pair_spectrum(int(s)).weighted_gradient(spec.edges, unit)
        if ss.scenarios[s].kind == "free":
            g[ss.scenarios[s].index] = 0.0
        cols.append(g[free])
    grad = np.array(cols).T  # (free, near)
    scale = float(np.abs(grad).max()) or 1.0
    nf = int(free.sum())
    amat = np.vstack([np.hstack([grad / scale, np.ones((nf, 1)), -np.ones((nf, 1))]),
                      np.r_[np.ones(near.shape[0]), 0.0, 0.0] * 10.0])
    sol, resid = scipy.optimize.nnls(amat, np.r_[np.zeros(nf), 10.0], maxiter=50 * amat.shape[1])
    if sol[:near.shape[0]].sum() <= 0 or resid > 1e-2 * math.sqrt(nf):
        return None
    pi = np.zeros_like(v)
    pi[near[:, 0], near[:, 1]] = sol[:near.shape[0]]
    return pi / pi.sum()


def _lp_weights(spec: DesignSpec, budget: float, cuts: list[tuple[float, np.ndarray]]
                ) -> tuple[np.ndarray, np.ndarray] | None:
    """``min_w max_r (const_r + coef_r @ w)`` over box and budget (an LP, ceiling ignored): row weights and minimiser.

    Only proposes the weights ``q``: the certificate is recomputed from them (:func:`_minimum_with_ceiling`).
    """
    m, k = spec.m, len(cuts)
    const = np.array([c for c, _ in cuts])
    coef = np.array([g for _, g in cuts])
    scale = float(np.abs(const).max()) or 1.0
    a_ub = np.vstack([np.hstack([coef / scale, -np.ones((k, 1))]), np.r_[np.ones(m), 0.0][None]])
    b_ub = np.r_[-const / scale, budget - spec.fixed_sum]
    bounds = list(zip(spec.lower, spec.implied_upper(budget))) + [(None, None)]
    res = scipy.optimize.linprog(np.r_[np.zeros(m), 1.0], A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
    if res.status != 0:
        return None
    q = np.maximum(-np.asarray(res.ineqlin.marginals[:k]), 0.0)
    return (q / q.sum(), np.asarray(res.x[:m])) if q.sum() > 0 else None


def _combine(spec: DesignSpec, budget: float, w0: np.ndarray, cuts: list[tuple[float, np.ndarray]], mu: float
             ) -> tuple[float, np.ndarray, np.ndarray] | None:
    """The certified value of the LP's row weights (recomputed in numpy), the weights and the LP's minimiser."""
    lp = _lp_weights(spec, budget, cuts) if cuts else None
    if lp is None:
        return None
    q, w_lp = lp
    const = float(q @ np.array([c for c, _ in cuts]))
    coef = q @ np.array([g for _, g in cuts])
    return _minimum_with_ceiling(spec, budget, w0, const, coef, mu), q, w_lp


def _scenario_bound(spec: DesignSpec, budget: float, w0: np.ndarray, ss: ScenarioSpectra, pi: np.ndarray | None,
                    grid, ell: float, mu: float, rounds: int, descent: float,
                    best_rounds: int = 0) -> tuple[float, int]:
    """The scenario-tangent bound on ``R^2 / c1`` (before the split) and the number of rows used.

    Rows with the segment ``X`` first; the rows the LP weights get the ``X`` of :func:`.rows.best_x` as
    further rows (small ``n``); then cutting-plane rounds (the rows' tangents at the LP's minimiser) and,
    with ``descent > 0`` (seconds), the tangents at the minimiser of the rows' maximum (:mod:`.descent`); with
    ``best_rounds > 0`` (after the descent, ``n <= BEST_ROW_MAX_N``) the tangents of every scenario's best rows (:mod:`.best_rows`).
    """
    rows = scenario_rows(spec, w0, ss, pi, grid, ell)
    owners, cuts = [], []

    def add(indices, at: np.ndarray) -> None:
        for i in indices:
            t = row_tangent(rows[i], at, mu)
            if t is not None:
                owners.append(i)
                cuts.append(t)

    add(range(len(rows)), w0)
    got = _combine(spec, budget, w0, cuts, mu)
    if got is None:
        return -math.inf, len(rows)
    best, q, w_lp = got
    done: set[int] = set()
    # the best rows (below) supersede the SDP X of the most weighted rows where both would run
    stage = best_rounds > 0 and descent > 0 and spec.n <= BEST_ROW_MAX_N
    improve = spec.n <= BEST_X_MAX_N and not stage
    for _ in range(BEST_X_PASSES if improve else 0):
        weight = np.zeros(len(rows))
        np.add.at(weight, owners, q)
        weight[list(done)] = 0.0
        used = [int(i) for i in np.argsort(-weight)[:BEST_X_ROWS] if weight[i] > 1e-3 * weight.max()]
        done.update(used)
        start = len(rows)
        rows.extend(improved_rows(rows, np.array(used, dtype=int), w0))
        done.update(range(start, len(rows)))
        add(range(start, len(rows)), w0)
        got = _combine(spec, budget, w0, cuts, mu)
        if got is None or start == len(rows):
            break
        best, q = max(best, got[0]), got[1]
    for _ in range(rounds + 1):
        got = _combine(spec, budget, w0, cuts, mu)
        if got is None:
            break
        best = max(best, got[0])
        add(sorted(set(owners)), got[2])
    if descent > 0:
        best = max(best, _descent_bound(spec, budget, w0, rows, cuts, mu, time.perf_counter() + descent))
    if stage:
        value, extra = _best_row_bound(spec, budget, w0, ss, grid, ell, mu, cuts, best_rounds,
                                       time.perf_counter() + BEST_ROW_SECONDS)
        best = max(best, value)
        return best, len(rows) + extra
    return best, len(rows)


def _best_row_bound(spec: DesignSpec, budget: float, w0: np.ndarray, ss: ScenarioSpectra, grid, ell: float,
                    mu: float, cuts: list, rounds: int, deadline: float) -> tuple[float, int]:
    """The certificate with the best rows' tangents at the reference and every point of :func:`.best_rows.best_row_rounds`
    added to ``cuts`` (recomputed in numpy), and the number of best rows."""
    rows, points = best_row_rounds(spec, budget, w0, ss, grid, ell, mu, rounds=rounds, deadline=deadline)
    if not rows:
        return -math.inf, 0
    own = []
    for at in points:
        const, coef, ok = row_tangents(rows, at, mu)
        own.extend((float(c), g) for c, g, keep in zip(const, coef, ok) if keep)
    cuts.extend(own)
    # the LP's weights ignore the ceiling, so more cuts need not certify more: the best rows' cuts alone as well
    # (cycle:12 / 24: 0.617 of R with every cut, 0.796 with the best rows' alone)
    values = [got[0] for got in (_combine(spec, budget, w0, cuts, mu), _combine(spec, budget, w0, own, mu))
              if got is not None]
    return max(values, default=-math.inf), len(rows)


def _descent_bound(spec: DesignSpec, budget: float, w0: np.ndarray, rows: list, cuts: list, mu: float,
                   deadline: float) -> float:
    """The certificate with the rows' tangents at the minimiser of ``max_r h_r`` (:mod:`.descent`) added to ``cuts``."""
    w_min = minimise_rows(spec, budget, rows, mu, w0, deadline=deadline)
    const, coef, ok = row_tangents(rows, w_min, mu)
    cuts.extend((float(c), g) for c, g, keep in zip(const, coef, ok) if keep)
    got = _combine(spec, budget, w0, cuts, mu)
    return -math.inf if got is None else got[0]


def _minimum_with_ceiling(spec: DesignSpec, budget: float, w0: np.ndarray, const: float, coef: np.ndarray,
                          mu: float) -> float:
    """Exact minimum of ``const + coef @ w - <Y, C I - L(w)>`` over box and budget, ``Y`` on the top modes of ``L(w0)``
    (:func:`.bound_certificate.best_ceiling`)."""
    n = spec.n
    lam, q = np.linalg.eigh(spec.laplacian(w0))
    return best_ceiling(spec, budget, (const, np.zeros((n, n)), coef), lam, q, mu)


def _trivial(spec: DesignSpec, budget: float, w0: np.ndarray, ss: ScenarioSpectra, count: int,
             time_limit: float) -> tuple[float | None, tuple[tuple[int, int], ...], str]:
    """``max_e risk_lower_bound(candidates without e)`` over the ``count`` most critical failures at ``w0``,
    the failures tried and the route's status (None and ``failed`` when no reduced problem is certified)."""
    if count <= 0:
        return None, (), "not run"
    worst = ss.variance.max(axis=1)
    order = [s for s in np.argsort(-worst) if ss.scenarios[s].kind != "none"][:count]
    best, edges = None, []
    for s in order:
        sc = ss.scenarios[s]
        b = risk_lower_bound(reduced_spec(spec, sc), budget, reference_weights=reduced_weights(w0, sc),
                             time_limit=time_limit)
        edges.append(sc.edge)
        if b.status == "certified":
            best = max(best or 0.0, float(b.value))
    return best, tuple(edges), "failed" if best is None else "certified"


def resilient_lower_bound(spec: DesignSpec, budget: float, scenarios: tuple[Scenario, ...],
                          reference_weights: np.ndarray, *, multipliers: np.ndarray | None = None,
                          trivial_edges: int = 0, rounds: int = 2, descent: float = DESCENT_SECONDS,
                          best_rows: int = BEST_ROW_ROUNDS, time_limit: float = 5.0) -> ResilientLowerBound:
    """Certified lower bound on the resilient objective over all feasible weights (module notes).

    Parameters
    ----------
    spec : DesignSpec
    budget : float
    scenarios : tuple of Scenario
        :func:`~netdesign.design.resilient.scenarios.failure_scenarios` of ``spec``.
    reference_weights : ndarray of shape (m,)
        A feasible design (e.g. the resilient local optimum): the rows are fitted and tangent there.
    multipliers : ndarray of shape (S, n-1), optional
        Scenario-pair weights (the engine's soft-max) that shape each scenario's pair weights;
        default: fitted KKT multipliers at the reference. Any non-negative weights give a valid
        bound (the scenario weights themselves come from a small LP over the rows' tangents).
    rounds : int, default 2
        Cutting-plane rounds (the rows' tangents at the LP's minimiser added).
    descent : float, default :data:`DESCENT_SECONDS`
        Soft wall-time limit (seconds) of the second-order certificate: the rows' tangents at the
        minimiser of their maximum (SLSQP over the box, budget and ceiling,
        :mod:`netdesign.design.resilient.descent`; stopped at the limit with its last iterate, still
        valid); 0 skips it. The certificate is recomputed from the rows' tangents.
    best_rows : int, default :data:`~netdesign.design.resilient.best_rows.BEST_ROW_ROUNDS`
        Rounds of the best-row stage (up to ``BEST_ROW_MAX_N`` vehicles; soft limit ``BEST_ROW_SECONDS``): each
        scenario's best row at a design (one small SDP each, rebuilt in numpy), then the minimiser of their
        maximum as the next design (:mod:`netdesign.design.resilient.best_rows`); it follows the second-order
        certificate and runs only with it (``descent > 0``); 0 skips it. Where it runs, the SDP ``X`` of the
        most weighted segment rows is not computed (the best rows supersede it). The certificate is recomputed
        from the rows' tangents.
    trivial_edges : int, default 0
        How many of the most critical failures get the per-failure bound (each one
        :func:`netdesign.risk_lower_bound`; off by default, see the module notes).
    time_limit : float, default 5
        Soft limit of each per-failure bound.

    Returns
    -------
    ResilientLowerBound

    Examples
    --------
    >>> from netdesign import make_spec
    >>> from netdesign.design.resilient.scenarios import failure_scenarios
    >>> from netdesign.design.riskmin.uniform import uniform_weights
    >>> spec = make_spec("cycle:4")
    >>> sc = failure_scenarios(spec)
    >>> w = uniform_weights(spec, 8.0)
    >>> b = resilient_lower_bound(spec, 8.0, sc, w, trivial_edges=0, rounds=0)
    >>> b.status, bool(0 < b.value <= b.reference_value)  # equal weights are optimal on a ring by symmetry
    ('certified', True)
    """
    start = time.perf_counter()
    descent = check_nonnegative("descent", descent)
    if isinstance(best_rows, bool) or not isinstance(best_rows, (int, np.integer)) or best_rows < 0:
        raise rc.InvalidParameterError(f"best_rows must be an integer >= 0 (rounds of the best-row stage), "
                                       f"got {best_rows!r}")
    if isinstance(trivial_edges, bool) or not isinstance(trivial_edges, (int, np.integer)) or trivial_edges < 0:
        raise rc.InvalidParameterError(f"trivial_edges must be an integer >= 0 (failures given the per-failure "
                                       f"bound), got {trivial_edges!r}")
    spec = implied_ceiling(spec, budget)  # the same feasible set; minorants on [ell, min(ceiling, 2 budget)]
    w0 = np.asarray(reference_weights, dtype=float)
    ss = scenario_spectra(spec, w0, scenarios)
    if not ss.finite:
        return ResilientLowerBound(0.0, "failed", 0.0, None, (), "none", 0, 0.0, math.inf,
                                   time.perf_counter() - start, "the reference design is disconnected in a scenario")
    p = spec.params
    grid = minorant_grid(p.tau, p.beta, spec.ceiling)
    c1 = ss.c1
    target = ss.worst / c1
    mu = min(max(2.0 * budget / (spec.n - 1), 1e-12), spec.ceiling)
    pi = None if multipliers is None else np.maximum(np.asarray(multipliers, dtype=float), 0.0)
    kkt = kkt_multipliers(spec, ss, w0, budget)
    ell = _choose_ell(spec, ss, np.arange(len(scenarios)), grid, target)
    g = -math.inf
    rows_used, which = 0, "none"
    for name, weights in (("soft-max", pi),) if pi is not None else (("kkt", kkt),):
        val, used = _scenario_bound(spec, budget, w0, ss, weights, grid, ell, mu, rounds, descent, int(best_rows))
        if val > g:
            g, rows_used, which = val, used, name
    g = min(g, _split_variance(spec, ell))
    best = certified_sigma(c1, g)
    used_best, ell_best = rows_used, ell
    triv, edges, triv_status = _trivial(spec, budget, w0, ss, trivial_edges, time_limit)
    value = max(best, triv or 0.0)
    status = "certified" if value > 0 else "failed"
    message = "certified lower bound" if status == "certified" else "no positive certified bound"
    if triv_status == "failed":
        message += f"; the per-failure bound failed for all {len(edges)} failure(s) tried (it adds nothing)"
    elif triv_status == "certified":
        message += f"; {'per-failure' if triv >= best else 'scenario'} bound is the larger"
    return ResilientLowerBound(value, status, best, triv, edges, which, used_best, ell_best, math.sqrt(ss.worst),
                               time.perf_counter() - start, message, triv_status)
