"""Risk-minimal design: edge weights that minimise the exact worst-pair (or total) variance.

The problem
-----------
Over the free candidate weights ``w`` of a :class:`~netdesign.design.spec.DesignSpec`
(bounds, fixed edges, ceiling ``lambda_n(L(w)) <= C``) with ``sum(w) <= B``, minimise

* ``worst`` (default): ``max_j sigma_j(w)``, the exact stationary standard deviation of
  pair j (:func:`risk_core.steady_state`). VaR, CVaR and EVaR of pair j are all
  non-decreasing functions of ``sigma_j`` alone (threshold ``d - k(eps) sigma_j``), for
  every ``d``, ``eps`` and ``c``: the worst-sigma design minimises the worst-pair value of
  every measure at once;
* ``mean``: ``sum_j sigma_j(w)**2`` (the average pair variance).

Method (issue 14)
-----------------
``method="auto"`` (default): the smooth descent of :mod:`netdesign.design.riskmin.smooth`
(log-sum-exp smoothing of the maximum with rising temperature, L-BFGS-B, the budget exact by
parametrisation or in an augmented Lagrangian with the ceiling), ``O(n^3)`` per step: one
eigendecomposition and one gradient of a weighted sum of pair variances. From every start
(:mod:`netdesign.design.riskmin.starts`) a short warm-up; the best are descended to the end.
On small problems (``n^3 m <= 2e8``) the exact SLP/SQP of :mod:`netdesign.design.riskmin.slp`
then refines the point with the full Jacobian (it only ever descends). On larger ones the
finish is the SQP polish of :mod:`netdesign.design.riskmin.minimax_sqp` (exact linearised pairs
from the ``O(r n^3)`` low-rank Jacobian, a limited-memory Hessian of the Lagrangian) after one cool
smoothed stage, where the budget is exact by the parametrisation and the ceiling is not near;
elsewhere (a start on the ceiling, weights at zero, finite upper bounds, budget not binding) the SQP in
the weights of :mod:`netdesign.design.riskmin.ceiling_sqp` (the ceiling's cluster as cuts, the bounds and
the budget as linear constraints), and the smoothed stages of rising temperature where either stops short
of ``KKT_TOL``. ``method="slp"`` is the
method of netdesign before issue 14 (SLP/SQP with the ``O(n^3 m)`` Jacobian at every step from
every start), kept as the benchmark baseline. Every start only descends, so the result is
never worse than the ``lambda_2`` and uniform designs. The numerics run with one BLAS thread
by default (``blas_threads``): on a shared machine a second thread costs more than it gains.

Certificates
------------
* Local: the KKT residual of the returned point (:mod:`netdesign.design.riskmin.kkt`), and
  every ``sigma_j`` re-evaluated from the returned weights by :func:`risk_core.assess_risk`.
* Global: a certified lower bound over *all* feasible weights from
  :func:`netdesign.risk_lower_bound` (given the optimiser's pair multipliers when it accepts
  them; above 300 vehicles multipliers fitted to the stationarity condition), and the gap
  ``1 - sigma_lower / sigma_max``. Where the exact refinement does not run, the bound is taken
  at the minimiser of the weighted sum at the multipliers
  (:func:`netdesign.design.riskmin.smooth.minimize_weighted`; see ``docs/theory/riskmin_engine.rst``). Status ``certified`` needs the gap at most
  ``CERTIFIED_GAP`` and the local certificate; ``local`` is a KKT point whose gap is larger
  or unknown (it is *not* claimed optimal); ``unconverged`` is the best point found when
  the KKT residual is above ``KKT_TOL``.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Literal

import numpy as np
from threadpoolctl import threadpool_limits

import risk_core as rc
from netdesign.design.riskmin import ceiling_sqp, minimax_sqp, slp, smooth
from netdesign.design.riskmin.bound_multipliers import kkt_pair_weights, with_floor
from netdesign.design.riskmin.kkt import kkt_residual, kkt_residual_weighted
from netdesign.design.riskmin.lower_bound import minimises_rows, risk_lower_bound
from netdesign.design.riskmin.rescale import minimize_rescaled, time_scale
from netdesign.design.riskmin.result import (
    CERTIFIED_GAP,
    KKT_TOL,
    OBJECTIVES,
    RiskDesignResult,
    RiskObjective,
    RiskStart,
    check_budget,
    check_objective,
    risk_design_at,
)
from netdesign.design.riskmin.starts import (
    FINISH_KKT,
    LARGE_N,
    MAX_RANDOM_STARTS,
    estimate_risk_seconds,
    exact_refinement,
    finish_iterations,
    finish_temperatures,
    finish_tolerance,
    finishers,
    risk_notice,
    skip_ratio,
    start_points,
    warmup_iterations,
)
from netdesign.design.riskmin.uniform import into_ceiling, uniform_design
from netdesign.design.spec import DesignSpec, make_spec
from netdesign.exceptions import SolverFailedError
from risk_core._validation import check_nonnegative, check_positive

__all__ = [
    "CERTIFIED_GAP",
    "KKT_TOL",
    "METHODS",
    "OBJECTIVES",
    "RiskDesignResult",
    "RiskObjective",
    "RiskStart",
    "estimate_risk_seconds",
    "minimize_risk",
    "risk_design_at",
    "uniform_design",
]

RiskMethod = Literal["auto", "slp"]
METHODS: tuple[RiskMethod, ...] = ("auto", "slp")

# kept for callers of the former single module
_into_ceiling = into_ceiling
#: L-BFGS-B steps on the weighted sum at the multipliers before the bound (:func:`.smooth.minimize_weighted`).
DUAL_ITERATIONS = 40
#: Without the pair_weights keyword the bound fits its weights on the full Jacobian: skipped above this n^4 m.
_BOUND_JACOBIAN_MAX = 1e13


def _lower_bound(spec: DesignSpec, budget: float, objective: RiskObjective, w: np.ndarray, solver: str | None,
                 time_limit: float | None, pair_weights: np.ndarray | None = None,
                 fitted: np.ndarray | None = None) -> dict | None:
    """The certified global lower bound of :mod:`netdesign.design.riskmin.lower_bound`, as its dict.

    The optimiser's multipliers go in as ``pair_weights`` (``worst`` only; the bound fits its own
    otherwise); above LARGE_N vehicles ``fitted`` (from :func:`_search`: fitted to the stationarity
    condition, or the engine's own where they already meet it) replace them, and are fitted here if not given.
    """
    kwargs = {}
    if pair_weights is not None and objective == "worst":
        p = np.maximum(np.asarray(pair_weights, dtype=float), 0.0)
        if p.sum() > 0:
            p = p / p.sum()
            p_step = with_floor(p)
            # the soft-max weights of a large descent are poor multipliers: fit them (band:300:5, whose rows the bound
            # minimises: gap 0.27 % with the soft-max weights, 0.11 % fitted), unless the engine's meet the KKT test
            if spec.n > LARGE_N or minimises_rows(spec):
                p = p_step = kkt_pair_weights(spec, w, budget) if fitted is None else fitted  # floored once
            kwargs["pair_weights"] = p  # the bound spreads its FLOOR over every pair itself
            # the bound's reference: the minimiser of the weighted sum at p, unless the bound minimises its rows
            if not exact_refinement(spec) and not minimises_rows(spec):
                model = smooth.SmoothModel(spec, objective, budget)
                w, _ = smooth.minimize_weighted(model, w, p_step,
                                                time.perf_counter() + 0.25 * (time_limit or 60.0),
                                                iterations=DUAL_ITERATIONS)
    elif objective == "worst" and float(spec.n) ** 4 * spec.m > _BOUND_JACOBIAN_MAX:
        return {"status": "skipped", "value": None,
                "message": "lower bound skipped: without the design's multipliers the bound fits its pair weights on "
                           f"the full Jacobian (~n^4 m = {float(spec.n) ** 4 * spec.m:.2g} flops)"}
    try:
        b = risk_lower_bound(spec, budget, objective=objective, reference_weights=w, solver=solver,
                             time_limit=time_limit, **kwargs)
    except rc.InvalidParameterError as exc:  # the proof's numerics (spec and budget are validated): no bound
        return {"status": "failed", "value": None, "message": f"lower bound failed: {exc}"}
    return b.to_dict()


def _bound_time_limit(elapsed: float, time_limit: float | None) -> float:
    """The lower bound's wall time: at least 60 s, and as long as the design took (it scales alike)."""
    if time_limit is not None:
        return max(10.0, time_limit - elapsed)
    return max(60.0, elapsed)


def _check_method(method: object) -> RiskMethod:
    if method not in METHODS:
        raise rc.InvalidParameterError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    return method  # type: ignore[return-value]


def _check_random_starts(random_starts: object) -> int:
    k = check_nonnegative("random_starts", random_starts)
    if k != int(k) or k > MAX_RANDOM_STARTS:
        raise rc.InvalidParameterError(f"random_starts must be an integer in [0, {MAX_RANDOM_STARTS}], "
                                       f"got {random_starts!r}")
    return int(k)


def _bar(progress: bool, total: int, n: int):
    """A tqdm bar over the starts (a no-op object when progress is off)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=f"risk design n={n}", unit="start", disable=not progress, file=sys.stderr,
                leave=False)


def _smooth_starts(spec: DesignSpec, objective: RiskObjective, budget: float, points: list, deadline: float,
                   show: bool) -> tuple[list[RiskStart], smooth.SmoothPoint | None]:
    """Warm up every start worth it, descend the best to the end; the starts' records and the best point."""
    model = smooth.SmoothModel(spec, objective, budget)
    starts, warm = _warm_up(model, points, deadline, show)
    best: smooth.SmoothPoint | None = None
    keep = finishers(spec)
    with _bar(show, keep, spec.n) as bar:
        for rank, (i, pt, s0) in enumerate(sorted(warm, key=lambda item: item[1].value)):
            t0, before = time.perf_counter(), model.evaluations
            note = f"warm-up only ({keep} starts were better after the warm-up)"
            if rank < keep:
                pt = _finish(model, pt, deadline, math.inf if best is None else best.value)
                note = pt.message
                bar.update()
            value = math.sqrt(pt.value) if objective == "worst" else pt.value
            old = starts[i]
            starts[i] = RiskStart(old.name, value, float(np.sqrt(pt.ps.variance.max())), s0,
                                  old.iterations + model.evaluations - before,
                                  old.seconds + time.perf_counter() - t0, note)
            if best is None or pt.value < best.value:
                best = pt
    return starts, best


def _finish(model: smooth.SmoothModel, pt: smooth.SmoothPoint, deadline: float, best: float) -> smooth.SmoothPoint:
    """Descend a warmed-up start to the end (large problems: the small ones get the exact SLP after this).

    Where the budget-exact SQP polish applies (:mod:`.minimax_sqp`: budget spent, ceiling far, after a cool stage
    above LARGE_N vehicles) it runs; where it does not (a start on the ceiling, weights at zero, finite upper
    bounds, budget not binding) the SQP in the weights themselves (:mod:`.ceiling_sqp`), without the cool stage
    when the warmed-up start is already outside the polish's domain. Where either stops short of KKT_TOL at a
    point better than ``best`` (the best finished start's value), the smooth stages of rising temperature follow.
    """
    spec = model.spec
    large = not exact_refinement(spec)  # (small problems: the exact SLP follows)
    outside = large and not minimax_sqp.applies(model, pt.w, pt.ps)
    if large and spec.n > LARGE_N and not outside:  # the coolest stage moves the whole design (theory page)
        pt = smooth.descend(model, pt.w, deadline, temperatures=smooth.TEMPERATURES[:1],
                            inner_iter=finish_iterations(spec))
    for finisher in (minimax_sqp, ceiling_sqp) if large else ():
        if not finisher.applies(model, pt.w, pt.ps):
            continue
        polished = finisher.polish(model, pt.w, deadline, rival=best)
        kkt = kkt_residual_weighted(spec, model.objective, polished.w, polished.ps, polished.pair_weights,
                                    model.budget)
        if kkt <= KKT_TOL or polished.value > best or time.perf_counter() > deadline:
            return polished
        pt = polished
        break
    cooled = large and spec.n > LARGE_N and not outside
    temperatures = finish_temperatures(spec)[1:] if cooled else finish_temperatures(spec)
    return smooth.descend(model, pt.w, deadline, temperatures=temperatures, inner_iter=finish_iterations(spec),
                          tolerance=finish_tolerance(spec))


def _warm_up(model: smooth.SmoothModel, points: list, deadline: float, show: bool
             ) -> tuple[list[RiskStart], list[tuple[int, smooth.SmoothPoint, float]]]:
    """Evaluate every start, warm up those within ``skip_ratio`` of the best (all up to LARGE_N vehicles)."""
    spec = model.spec
    starts: list[RiskStart] = []
    evaluated: list[tuple[int, np.ndarray, float, float]] = []
    for name, w0, note in points:
        t0 = time.perf_counter()
        ps0 = None if w0 is None else model.spectrum(w0)
        if ps0 is None or not ps0.finite:
            starts.append(RiskStart(name, None, None, None if ps0 is None else math.inf, 0,
                                    time.perf_counter() - t0, note if ps0 is None else
                                    "start point is disconnected or unstable; skipped"))
            continue
        starts.append(RiskStart(name, None, None, float(np.sqrt(ps0.variance.max())), 1, time.perf_counter() - t0))
        evaluated.append((len(starts) - 1, w0, starts[-1].start_sigma_max, time.perf_counter() - t0))
    best_s0 = min((e[2] for e in evaluated), default=math.inf)
    warm: list[tuple[int, smooth.SmoothPoint, float]] = []
    with _bar(show, len(evaluated), spec.n) as bar:
        for i, w0, s0, seconds in evaluated:
            if s0 > skip_ratio(spec) * best_s0:
                starts[i] = replace(starts[i], message=f"not warmed up: its sigma_max is over {skip_ratio(spec):g}x "
                                                       "that of the best start")
                bar.update()
                continue
            t0, before = time.perf_counter(), model.evaluations
            pt = smooth.descend(model, w0, deadline, temperatures=smooth.TEMPERATURES[:1],
                                inner_iter=warmup_iterations(spec))
            starts[i] = RiskStart(starts[i].name, None, None, s0, 1 + model.evaluations - before,
                                  seconds + time.perf_counter() - t0)
            warm.append((i, pt, s0))
            bar.update()
    return starts, warm


def _refine(spec: DesignSpec, objective: RiskObjective, budget: float, w: np.ndarray,
            deadline: float) -> tuple[np.ndarray, float, np.ndarray, str]:
    """Exact SLP/SQP from ``w`` (small problems): weights, KKT residual, multipliers, message."""
    model = slp.ExactModel(spec, objective)
    local = slp.local_search(model, w, budget, deadline, max_iter=slp.SLP_WARMUP)
    local = slp.finish(model, local, budget, deadline)
    kkt, mu = kkt_residual(spec, objective, local.w, local.vg, budget)
    return local.w, kkt, mu, local.message


def _spec_of(candidates: object, params, ceiling, min_weight, max_weight, fixed) -> DesignSpec:
    return candidates if isinstance(candidates, DesignSpec) else make_spec(
        candidates, params=params, ceiling=ceiling, min_weight=min_weight, max_weight=max_weight, fixed=fixed)


def _search(spec: DesignSpec, objective: RiskObjective, budget: float, points: list, method: RiskMethod,
            deadline: float, show: bool
            ) -> tuple[list[RiskStart], np.ndarray, float, np.ndarray, np.ndarray, str, np.ndarray | None]:
    """Run the method: starts, best weights, KKT residual, pair multipliers, the optimiser's variances, message,
    and the multipliers of the bound above LARGE_N vehicles (:func:`_multipliers`; else None)."""
    if method == "slp":
        starts, best = slp.run_starts(spec, objective, budget, points, deadline)
        if best is None:
            raise SolverFailedError("no start point could be built; check the constraints")
        kkt, mu = kkt_residual(spec, objective, best.w, best.vg, budget)
        return starts, best.w, kkt, mu, best.vg.variance, best.message, None
    starts, pt = _smooth_starts(spec, objective, budget, points, deadline, show)
    if pt is None:
        raise SolverFailedError("no start point could be built; check the constraints")
    if exact_refinement(spec):
        w, kkt, mu, message = _refine(spec, objective, budget, pt.w, deadline)
        model = smooth.SmoothModel(spec, objective, budget)
        return starts, w, kkt, mu, model.spectrum(w).variance, message, None
    kkt, mu, fitted = _multipliers(spec, objective, budget, pt)
    return starts, pt.w, kkt, mu, pt.ps.variance, pt.message, fitted


def _multipliers(spec: DesignSpec, objective: RiskObjective, budget: float, pt: smooth.SmoothPoint
                 ) -> tuple[float, np.ndarray, np.ndarray | None]:
    """KKT residual and pair multipliers of the engine's point, and the multipliers of the bound above LARGE_N.

    The residual is a minimum over multipliers: above LARGE_N vehicles the engine's own are kept
    when their residual is at most FINISH_KKT (the SQP polish's are), else the ones fitted to the
    stationarity condition (:func:`.bound_multipliers.kkt_pair_weights`, ~8 s at band:1000:5) are
    tried too; the bound then takes the floored version of the better (``fitted``).
    """
    kkt = kkt_residual_weighted(spec, objective, pt.w, pt.ps, pt.pair_weights, budget)
    mu, fitted = pt.pair_weights, None
    if objective == "worst" and spec.n > LARGE_N:
        fitted = with_floor(mu)
        if kkt > FINISH_KKT:
            fit = kkt_pair_weights(spec, pt.w, budget)
            kkt_fit = kkt_residual_weighted(spec, objective, pt.w, pt.ps, fit, budget)
            if kkt_fit < kkt:
                kkt, mu, fitted = kkt_fit, fit, fit
    return kkt, mu, fitted


def minimize_risk(candidates: object, *, budget: float, params: rc.PlatoonParameters | None = None,
                  ceiling: str | float = "stability", objective: str = "worst", min_weight: float | np.ndarray = 0.0,
                  max_weight: float | np.ndarray | None = None, fixed: object = (), solver: str | None = None,
                  seed: int = 0, random_starts: int = 3, lower_bound: bool = True,
                  time_limit: float | None = None, initial_weights: Sequence[np.ndarray] = (),
                  progress: bool | None = None, method: str = "auto",
                  blas_threads: int | None = 1) -> RiskDesignResult:
    """Edge weights that minimise the exact worst-pair sigma (or the total variance) under a budget.

    Parameters
    ----------
    candidates : str or graph-like or DesignSpec
        Candidate edges (a SPEC such as ``"band:20:3"``, or a graph), or a validated spec
        (then ``params``, ``ceiling``, the bounds and ``fixed`` are ignored).
    budget : float
        ``sum(w) <= budget``, fixed edges included.
    params : PlatoonParameters, optional
        Default: the paper's case study.
    ceiling : {"stability", "monotone"} or float, default "stability"
        ``lambda_n(L(w)) <= ceiling``; see :func:`netdesign.resolve_ceiling`.
    objective : {"worst", "mean"}, default "worst"
        ``max_j sigma_j`` or ``sum_j sigma_j**2``. Every risk measure (VaR, CVaR, EVaR at any
        ``d``, ``eps``, ``c``) increases with ``sigma_j``, so the ``worst`` design minimises
        the worst-pair value of all of them at once.
    min_weight, max_weight, fixed
        As for :func:`netdesign.maximize_lambda2`.
    solver : {"clarabel", "scs"}, optional
        Conic solver of the ``lambda_2`` start and of the lower bound.
    seed : int, default 0
        Seed of the random starts (``np.random.default_rng``).
    random_starts : int, default 3
        Random feasible starts besides the ``lambda_2``-max and uniform ones (0 to 1000; each
        costs a warm-up of a few eigendecompositions, above 300 vehicles only one unless its
        sigma is within 1.5x of the best start's; see :func:`estimate_risk_seconds`).
    lower_bound : bool, default True
        Compute the certified global lower bound and the gap.
    time_limit : float, optional
        Wall-time budget (seconds) of the local searches; the lower bound gets the rest (at
        least 10 s). Default: no limit, and the bound gets as long as the design took (at least 60 s).
    initial_weights : sequence of ndarray of shape (m,), optional
        Further starts (free weights, scaled into the feasible set), named ``given-i``.
    progress : bool, optional
        Print the run-time estimate (:func:`estimate_risk_seconds`) on stderr first when it is
        10 s or more, and a progress bar over the starts; default: when stderr is a terminal.
    method : {"auto", "slp"}, default "auto"
        ``auto``: the scalable smooth descent (``O(n^3)`` per step), refined by the exact SLP on
        small problems; ``slp``: the former method (``O(n^3 m)`` per step), for comparison.
    blas_threads : int or None, default 1
        BLAS threads of the numerics (threadpoolctl); None keeps the library's setting.

    Returns
    -------
    RiskDesignResult
        ``status`` is ``certified`` (gap <= 5 % and a KKT point), ``local`` (a KKT point
        whose gap is larger or unknown: a local optimum, not claimed optimal) or
        ``unconverged``. Never worse than the ``lambda_2``-max and uniform designs.

    Raises
    ------
    InvalidParameterError
        Bad input (budget <= 0, unknown objective or method, ...).
    InfeasibleDesignError
        Conflicting constraints.

    Examples
    --------
    >>> r = minimize_risk("band:6:2", budget=10.0, random_starts=0, lower_bound=False)
    >>> r.sigma_max <= uniform_design("band:6:2", 10.0).sigma_max
    True
    """
    start = time.perf_counter()
    objective, method, seed, n_random = _check_options(objective, method, seed, random_starts, time_limit,
                                                       blas_threads)
    spec, given, budget = _problem(candidates, budget, params, ceiling, min_weight, max_weight, fixed)
    if (kappa := time_scale(spec, budget)) != 1.0:  # tiny budgets: the same problem in rescaled time units
        return minimize_rescaled(minimize_risk, spec, given, kappa, objective=objective,
                                 initial_weights=initial_weights, solver=solver, seed=seed, random_starts=n_random, lower_bound=lower_bound,
                                 time_limit=time_limit, progress=progress, method=method, blas_threads=blas_threads)
    show = bool(sys.stderr.isatty() if progress is None else progress)
    if show:
        risk_notice(spec, n_random, lower_bound=lower_bound)
    with threadpool_limits(limits=blas_threads):
        points = start_points(spec, budget, solver=solver, progress=progress, seed=seed, random_starts=n_random,
                              initial_weights=initial_weights)
        starts, w, kkt, mu, own_variance, best_message, fitted = _search(
            spec, objective, budget, points, method, start + (math.inf if time_limit is None else time_limit),
            show and estimate_risk_seconds(spec, n_random) >= 10)
        bound = None
        if lower_bound:
            bound = _lower_bound(spec, budget, objective, w, solver,
                                 _bound_time_limit(time.perf_counter() - start, time_limit), mu, fitted)
        result = risk_design_at(spec, w, given, objective=objective, starts=tuple(starts), kkt_residual=kkt,
                                bound=bound)
    return _with_status(result, own_variance, kkt, best_message, mu, start)


def _problem(candidates, budget, params, ceiling, min_weight, max_weight, fixed) -> tuple[DesignSpec, float, float]:
    """The validated spec, the budget given and the budget used (at most the binding budget: the same problem)."""
    spec = _spec_of(candidates, params, ceiling, min_weight, max_weight, fixed)
    budget = check_budget(spec, budget)
    if spec.m == 0:
        raise rc.InvalidParameterError("every candidate edge is fixed: there is no free weight to optimise "
                                       "(use risk_core.assess_risk on the fixed network)")
    from netdesign.design.lambda2.designer import binding_budget

    return spec, budget, min(budget, binding_budget(spec))  # the programmes stay well scaled


def _check_options(objective: object, method: object, seed: object, random_starts: object,
                   time_limit: object, blas_threads: object) -> tuple[RiskObjective, RiskMethod, int, int]:
    """Validate the options of :func:`minimize_risk`: objective, method, seed and number of random starts."""
    objective = check_objective(objective)
    method = _check_method(method)
    seed = int(check_nonnegative("seed", seed))
    n_random = _check_random_starts(random_starts)
    if time_limit is not None:
        check_positive("time_limit", time_limit)
    if blas_threads is not None and (not isinstance(blas_threads, int) or blas_threads < 1):
        raise rc.InvalidParameterError(f"blas_threads must be a positive integer or None, got {blas_threads!r}")
    return objective, method, seed, n_random


def _with_status(result: RiskDesignResult, own_variance: np.ndarray, kkt: float, best_message: str,
                 mu: np.ndarray, start: float) -> RiskDesignResult:
    """The result with its status: the optimiser's variances must agree with the independent re-evaluation."""
    agree = bool(np.allclose(np.sqrt(own_variance), result.sigma, rtol=1e-9, atol=0.0))
    if kkt <= KKT_TOL and agree:
        status = "certified" if result.gap is not None and result.gap <= CERTIFIED_GAP else "local"
    else:
        status = "unconverged"
    message = (f"{best_message}; " if best_message else "") + (
        "" if agree else "the optimiser's sigma disagrees with risk_core's re-evaluation; ")
    return replace(result, status=status, seconds=time.perf_counter() - start, message=message.rstrip("; "),
                   pair_weights=mu)
