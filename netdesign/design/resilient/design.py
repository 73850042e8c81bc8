"""The resilient (N-1) design: weights that minimise the worst-pair sigma over no failure and every single failure.

:func:`minimize_resilient_risk` is a function of its own rather than a ``resilient=`` keyword of
:func:`netdesign.minimize_risk`: its objective, its certificate and its result differ (the result
carries ``sigma_max_after_failure``, the worst link, the price of resilience and the risk-minimal
design it is compared with), and :func:`netdesign.minimize_risk` keeps its contract.

Method: starts are the risk-minimal design (its worst failure is what resilience fixes), uniform
weights and the ``lambda_2``-max design; each gets the first stage of the smooth minimax engine
(:mod:`.engine`), the best is descended to the end. Every reported number is exact: ``sigma_max``
(no failure) by :func:`risk_core.assess_risk`, ``sigma_max_after_failure`` by
:func:`risk_core.contingency` with ``method="full"`` (one dense eigendecomposition per failure),
independent of the engine; the certified lower bound is :func:`.bound.resilient_lower_bound`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

import risk_core as rc
from netdesign.design.resilient import engine
from netdesign.design.resilient.bound import DESCENT_SECONDS, ResilientLowerBound, resilient_lower_bound
from netdesign.design.resilient.scenarios import check_resilient, failure_scenarios
from netdesign.design.riskmin.minimize import minimize_risk
from netdesign.design.riskmin.result import CERTIFIED_GAP, RiskDesignResult, RiskStart, check_budget
from netdesign.design.riskmin.starts import start_points
from netdesign.design.spec import DesignSpec, make_spec
from risk_core._validation import check_nonnegative, check_positive

__all__ = ["ResilientDesignResult", "estimate_resilient_seconds", "minimize_resilient_risk"]

#: Relative agreement required between the engine's R and the independent recomputation.
AGREE_RTOL = 1e-9


@dataclass(frozen=True, eq=False)
class ResilientDesignResult:
    """A design that survives any single link failure, with exact after-failure risk and a certified bound.

    Attributes
    ----------
    spec : DesignSpec
    budget : float
    graph : PlatoonGraph
        The designed network (positive weights only).
    weights : ndarray, shape (m,)
        Free-edge weights (``spec.edges`` order).
    risk : RiskReport
        The network without failure (exact).
    sigma_max : float
        ``max_j sigma_j`` without failure (exact).
    sigma_max_after_failure : float
        ``max_e max_j sigma_j`` after the worst single link failure (exact, from
        :func:`risk_core.contingency` with ``method="full"``).
    resilient_value : float
        ``R = max(sigma_max, sigma_max_after_failure)``, the objective.
    worst_failure : LinkFailure
        The most critical link of the design.
    contingency : ContingencyReport
        Every failure, ranked.
    lower_bound : ResilientLowerBound or None
        Certified lower bound on ``min R`` over all feasible weights.
    gap : float or None
        ``1 - lower_bound.value / resilient_value``.
    status : {"certified", "local", "unconverged"}
        ``certified``: gap at most 5 %; ``local``: the best point of the local search, a larger or
        unknown gap (not claimed optimal); ``unconverged``: the engine's value disagrees with the
        recomputation.
    riskmin : RiskDesignResult
        The risk-minimal design at the same budget (a local optimum of ``sigma_max``; no bound).
    riskmin_worst_failure : LinkFailure
        Its most critical link (exact).
    price_of_resilience : float
        ``sigma_max / riskmin.sigma_max``: the nominal risk the resilient design pays.
    starts : tuple of RiskStart
    seconds : float
    message : str
    """

    spec: DesignSpec
    budget: float
    graph: rc.PlatoonGraph
    weights: np.ndarray
    risk: rc.RiskReport
    sigma_max: float
    sigma_max_after_failure: float
    resilient_value: float
    worst_failure: rc.LinkFailure
    contingency: rc.ContingencyReport
    lower_bound: ResilientLowerBound | None
    gap: float | None
    status: str
    riskmin: RiskDesignResult
    riskmin_worst_failure: rc.LinkFailure
    price_of_resilience: float
    starts: tuple[RiskStart, ...]
    seconds: float
    message: str = ""

    @property
    def lambda2(self) -> float:
        """``lambda_2`` of the design without failure."""
        return float(self.risk.eigenvalues[1])

    @property
    def lambda_max(self) -> float:
        """``lambda_n`` of the design without failure."""
        return float(self.risk.eigenvalues[-1])

    def edge_list(self) -> list[tuple[int, int, float]]:
        """``[(u, v, w), ...]`` with positive weights only."""
        return self.graph.edge_list()

    def to_dict(self) -> dict:
        """JSON-ready dict with the keys of ``netdesign design --objective risk --resilient 1 --json``."""
        risk = self.risk.to_dict()
        return rc.json_ready({
            "status": self.status, "kind": "resilient", "objective": "risk", "resilient": 1,
            "candidates": self.spec.label, "sigma_max": self.sigma_max,
            "sigma_max_after_failure": self.sigma_max_after_failure, "resilient_value": self.resilient_value,
            "worst_failure": self.worst_failure.to_dict(),
            "lower_bound": None if self.lower_bound is None else self.lower_bound.value,
            "gap": self.gap, "price_of_resilience": self.price_of_resilience,
            "riskmin_sigma_max": self.riskmin.sigma_max,
            "riskmin_worst_failure": self.riskmin_worst_failure.to_dict(),
            "lambda2": self.lambda2, "lambda_max": self.lambda_max, "budget": self.budget,
            "budget_used": float(self.weights.sum()) + self.spec.fixed_sum, "ceiling": self.spec.ceiling,
            "ceiling_mode": self.spec.ceiling_mode, "seconds": self.seconds,
            "edges_used": int(self.graph.edges.shape[0]),
            "weights": [[u, v, w] for u, v, w in self.edge_list()],
            "failures": [f.to_dict() for f in self.contingency.failures],
            "starts": [s.to_dict() for s in self.starts],
            "bound": None if self.lower_bound is None else self.lower_bound.to_dict(),
            "message": self.message, "parameters": risk["parameters"], "pairs": risk["pairs"],
        })


def _spec_of(candidates: object, params, ceiling, min_weight, max_weight, fixed) -> DesignSpec:
    return candidates if isinstance(candidates, DesignSpec) else make_spec(
        candidates, params=params, ceiling=ceiling, min_weight=min_weight, max_weight=max_weight, fixed=fixed)


def _search(spec: DesignSpec, budget: float, points: list, deadline: float,
            scenarios) -> tuple[list[RiskStart], engine.ResilientPoint]:
    """Warm up every start (first stage), descend the best to the end."""
    model = engine.ResilientModel(spec, scenarios, budget)
    starts, warm = [], []
    for name, w0, note in points:
        t0, before = time.perf_counter(), model.evaluations
        if w0 is None:
            starts.append(RiskStart(name, None, None, None, 0, 0.0, note))
            continue
        s0 = math.sqrt(engine.evaluate(model, w0).value)
        pt = engine.descend(model, w0, deadline, temperatures=engine.TEMPERATURES[:1], inner_iter=15)
        starts.append(RiskStart(name, math.sqrt(pt.value), None, s0, model.evaluations - before,
                                time.perf_counter() - t0, "warm-up (R after the first stage)"))
        warm.append((len(starts) - 1, pt))
    i, pt = min(warm, key=lambda item: item[1].value)
    t0, before = time.perf_counter(), model.evaluations
    pt = engine.descend(model, pt.w, deadline, temperatures=engine.TEMPERATURES[1:], inner_iter=40)
    old = starts[i]
    starts[i] = RiskStart(old.name, math.sqrt(pt.value), None, old.start_sigma_max,
                          old.iterations + model.evaluations - before, old.seconds + time.perf_counter() - t0,
                          "descended to the end (R)")
    return starts, pt


#: Evaluation-equivalents of one resilient design beyond its risk-minimal start: the warm-ups and the finish
#: (about 225 L-BFGS-B evaluations) and the bound (its rows and cutting planes), fitted on band:12:3 / 36,
#: band:20:3 / 60 and cycle:12 / 24 (``benchmarks/bench_robust.py``: 170-410 per run).
_EVALUATIONS = 400
#: Seconds of the second-order certificate per scenario and per ``n^3`` (measured: band:20:3 4 s, band:50:4
#: about 100 s before its time limit).
_DESCENT_PER_ROW = 9e-6


def estimate_resilient_seconds(spec: DesignSpec, budget: float, *, random_starts: int = 3) -> float:
    """A rough wall time of :func:`minimize_resilient_risk`, from one *measured* evaluation.

    One evaluation eigendecomposes every scenario (``m + 1`` Laplacians) and forms their gradients;
    its cost is timed at the uniform weights and multiplied by :data:`_EVALUATIONS`, plus the
    estimate of the risk-minimal start (:func:`netdesign.estimate_risk_seconds`).

    Examples
    --------
    >>> from netdesign import make_spec
    >>> estimate_resilient_seconds(make_spec("band:30:3"), 90.0) > estimate_resilient_seconds(make_spec("band:10:3"), 30.0)
    True
    """
    from netdesign.design.lambda2.designer import binding_budget
    from netdesign.design.riskmin.starts import estimate_risk_seconds
    from netdesign.design.riskmin.uniform import uniform_weights

    budget = min(budget, binding_budget(spec))  # the same problem, as the design poses it
    scenarios = failure_scenarios(spec)
    model = engine.ResilientModel(spec, scenarios, budget)
    w = uniform_weights(spec, budget)
    with threadpool_limits(limits=1):
        t0 = time.perf_counter()
        engine._Smoothed(model, engine.evaluate(model, w).value, engine.TEMPERATURES[0])(model.to_x(w))
        per_eval = (time.perf_counter() - t0) / 2  # the evaluation above and the one with the gradient
    sdp = 8.0 if spec.n <= 40 else 0.0  # the bound's X-SDP of the rows (up to 40 vehicles)
    # the second-order certificate: ~100 SLSQP iterations x ~2 rows per scenario x one O(n^3) tangent each
    # (band:20:3: 4 s), at most its soft limit
    descent = min(_DESCENT_PER_ROW * len(scenarios) * spec.n**3, DESCENT_SECONDS)
    return _EVALUATIONS * per_eval + sdp + descent + estimate_risk_seconds(spec, random_starts, lower_bound=False)


def minimize_resilient_risk(candidates: object, *, budget: float, resilient: int = 1,
                            params: rc.PlatoonParameters | None = None, ceiling: str | float = "stability",
                            min_weight: float | np.ndarray = 0.0, max_weight: float | np.ndarray | None = None,
                            fixed: object = (), solver: str | None = None, seed: int = 0, lower_bound: bool = True,
                            time_limit: float | None = None, blas_threads: int | None = 1, random_starts: int = 3,
                            riskmin: RiskDesignResult | None = None) -> ResilientDesignResult:
    """Edge weights minimising the worst-pair sigma over no failure and every single link failure.

    Minimises ``R(w) = max_s max_j sigma_j(w; s)`` over the scenarios ``s`` = no failure and each
    single candidate or fixed link failing (its weight set to 0), under the budget, the bounds, the
    fixed edges and the ceiling on the nominal Laplacian (a failure only lowers eigenvalues, so every
    scenario stays under it).

    Parameters
    ----------
    candidates : str or graph-like or DesignSpec
        As for :func:`netdesign.minimize_risk`.
    budget : float
        ``sum(w) <= budget``, fixed edges included.
    resilient : {1}, default 1
        Failures survived: 1 (every single link). 0 is refused here (use :func:`netdesign.minimize_risk`).
    params, ceiling, min_weight, max_weight, fixed, solver
        As for :func:`netdesign.minimize_risk`.
    seed : int, default 0
        Seed of the risk-minimal start's random starts.
    lower_bound : bool, default True
        Compute the certified lower bound and the gap.
    time_limit : float, optional
        Wall-time limit (seconds) of the local search.
    blas_threads : int or None, default 1
    random_starts : int, default 3
        Random starts of the risk-minimal design (:func:`netdesign.minimize_risk`).
    riskmin : RiskDesignResult, optional
        The risk-minimal design at the same spec and budget, if already computed (else computed
        here, without its own bound).

    Returns
    -------
    ResilientDesignResult
        Never worse on ``R`` than the risk-minimal, uniform and ``lambda_2`` designs (they are starts).

    Raises
    ------
    InvalidParameterError
        Bad input (``resilient`` not 1, budget <= 0, ...).
    InfeasibleDesignError
        A candidate link is a bridge (its failure disconnects the platoon whatever the weights), or
        conflicting constraints.

    Examples
    --------
    >>> r = minimize_resilient_risk("cycle:4", budget=8.0, lower_bound=False, random_starts=0)
    >>> bool(r.sigma_max_after_failure >= r.sigma_max), r.worst_failure.note == ""
    (True, True)
    """
    start = time.perf_counter()
    _check_options(resilient, seed, time_limit)
    spec = _spec_of(candidates, params, ceiling, min_weight, max_weight, fixed)
    budget = check_budget(spec, budget)
    if spec.m == 0:
        raise rc.InvalidParameterError("every candidate edge is fixed: there is no free weight to optimise")
    scenarios = failure_scenarios(spec)
    from netdesign.design.lambda2.designer import binding_budget

    given, budget = budget, min(budget, binding_budget(spec))
    deadline = start + (time_limit if time_limit is not None else math.inf)
    with threadpool_limits(limits=blas_threads):
        if riskmin is None:
            riskmin = minimize_risk(spec, budget=given, solver=solver, seed=int(seed), random_starts=random_starts,
                                    lower_bound=False, progress=False, blas_threads=blas_threads)
        points = start_points(spec, budget, solver=solver, progress=False, seed=int(seed), random_starts=0,
                              initial_weights=[riskmin.weights])
        points = [("risk-minimal" if name == "given-0" else name, w, note) for name, w, note in points]
        starts, pt = _search(spec, budget, points, deadline, scenarios)
        bound = None
        if lower_bound:
            bound = resilient_lower_bound(spec, budget, scenarios, pt.w, multipliers=pt.multipliers)
        return _package(spec, given, pt, bound, riskmin, tuple(starts), time.perf_counter() - start)


def _check_options(resilient: object, seed: object, time_limit: object) -> None:
    if check_resilient(resilient) != 1:
        raise rc.InvalidParameterError("resilient must be 1 for minimize_resilient_risk (every single-link failure), "
                                       "got 0; use netdesign.minimize_risk for the design without failures")
    check_nonnegative("seed", seed)
    if time_limit is not None:
        check_positive("time_limit", time_limit)


def _package(spec: DesignSpec, budget: float, pt: engine.ResilientPoint, bound: ResilientLowerBound | None,
             riskmin: RiskDesignResult, starts: tuple[RiskStart, ...], seconds: float) -> ResilientDesignResult:
    """Recompute every number independently (assess_risk, contingency full) and package the result."""
    p = spec.params
    graph = spec.graph(pt.w)
    report = rc.assess_risk(graph, p)
    sigma_max = float(np.max(report.sigma))
    cont = rc.contingency(graph, p, method="full")
    after = float(cont.worst.sigma_max)
    value = max(sigma_max, after)
    rm_worst = rc.contingency(riskmin.graph, p, method="full").worst
    gap = None if bound is None or bound.status != "certified" else bound.gap(value)
    agree = math.isclose(math.sqrt(pt.value), value, rel_tol=AGREE_RTOL)
    if not agree:
        status = "unconverged"
    else:
        status = "certified" if gap is not None and gap <= CERTIFIED_GAP else "local"
    message = "" if agree else (f"the engine's R {math.sqrt(pt.value):.12g} disagrees with the recomputation "
                                f"{value:.12g}")
    return ResilientDesignResult(spec, float(budget), graph, pt.w, report, sigma_max, after, value, cont.worst, cont,
                                 bound, gap, status, riskmin, rm_worst, sigma_max / riskmin.sigma_max, starts,
                                 seconds, message)
