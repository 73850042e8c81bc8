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

Method
------
The objective is not convex. We solve it by sequential linear programming with a trust
region (an LP per step, HiGHS): the variances are linearised with their exact gradient
(:mod:`risk_core.sensitivity`); the budget and the bounds are exact linear constraints;
the ceiling is imposed through cuts ``v^T L(w) v <= C`` at the top eigenvectors ``v`` of
every point visited (valid for every feasible ``w`` because ``lambda_n`` is the maximum of
``v^T L v``), and every accepted point is checked exactly by an eigendecomposition (a step
that leaves the set is cut again, then pulled back along the segment, which stays feasible
by convexity of ``lambda_n``). Once ``lambda_n`` is within 10 % of the ceiling the
subproblem takes the exact LMI ``C I - L(w + d) >= 0`` instead (cvxpy/Clarabel, compiled
once): the cuts zig-zag on the face of a multiple top eigenvalue. Steps are accepted on the
exact objective and the region grows or shrinks with the ratio of actual to predicted
decrease. Where the ceiling is inactive a quasi-Newton SQP (SLSQP) polishes the SLP point
(the SLP alone converges linearly when fewer pairs are active than weights are free).
Starts: the ``lambda_2``-max design (:func:`netdesign.maximize_lambda2`), uniform weights,
and seeded random points, each warmed up by a few SLP steps; the best ``_FINISH_BEST`` are
descended to convergence. Every start only ever decreases, so the result is never worse
than the ``lambda_2`` and uniform designs.

Certificates
------------
* Local: the KKT residual of the returned point (stationarity over the multipliers of the
  active pairs, budget, bounds and the ceiling's active eigenspace, solved as a small
  conic programme; complementary slackness and feasibility), and every ``sigma_j``
  re-evaluated from the returned weights by :func:`risk_core.assess_risk`.
* Global: a certified lower bound over *all* feasible weights from
  :func:`netdesign.design.risk_bound.risk_lower_bound`, and the gap
  ``1 - sigma_lower / sigma_max``. Status ``certified`` needs the gap at most
  ``CERTIFIED_GAP`` and the local certificate; ``local`` is a KKT point whose gap is larger
  or unknown (it is *not* claimed optimal); ``unconverged`` is the best point found when
  the KKT residual is above ``KKT_TOL``.
"""

from __future__ import annotations

import math
import sys
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
import scipy.linalg
from scipy.optimize import linprog

import risk_core as rc
from netdesign.design.riskmin.lower_bound import risk_lower_bound
from netdesign.design.solvers import CLARABEL_OPTIONS
from netdesign.design.spec import DesignSpec, make_spec
from netdesign.exceptions import InfeasibleDesignError, SolverFailedError
from risk_core._validation import check_nonnegative, check_positive, duration_text
from risk_core.sensitivity import VarianceGradient, variance_gradient

__all__ = [
    "CERTIFIED_GAP",
    "KKT_TOL",
    "OBJECTIVES",
    "RiskDesignResult",
    "RiskObjective",
    "RiskStart",
    "estimate_risk_seconds",
    "minimize_risk",
    "risk_design_at",
    "uniform_design",
]

RiskObjective = Literal["worst", "mean"]
OBJECTIVES: tuple[RiskObjective, ...] = ("worst", "mean")

#: Largest relative gap ``1 - lower / value`` for the status ``certified``.
CERTIFIED_GAP = 0.05
#: Largest KKT residual (relative to the objective's gradient) of a local optimum.
KKT_TOL = 1e-3
#: Relative tolerance that makes a pair, a bound, the budget or an eigenvalue "active".
_ACTIVE_RTOL = 1e-3
_MAX_ITER = 400
#: The SLP stops when the predicted relative decrease of the objective (in variance) is below this.
_STOP_RTOL = 1e-9
#: SLP steps before the SQP polish.
_SLP_WARMUP = 15
#: The subproblem uses the exact ceiling LMI once lambda_n >= _LMI_FROM * ceiling.
_LMI_FROM = 0.9
#: Rounds of (SQP polish, SLP) after the warm-up.
_ROUNDS = 4
#: After the warm-up only the _FINISH_BEST best starts are descended to convergence (_FINISH_BEST_LARGE above
#: _LARGE_EDGES free edges, where one SQP polish costs seconds).
_FINISH_BEST = 3
_FINISH_BEST_LARGE = 2
_LARGE_EDGES = 150


@dataclass(frozen=True)
class RiskStart:
    """One start of the local search: its name, the value reached, its sigma_max and time (None: not run)."""

    name: str
    objective_value: float | None
    sigma_max: float | None
    start_sigma_max: float | None
    iterations: int
    seconds: float
    message: str = ""

    def to_dict(self) -> dict:
        return rc.json_ready({"name": self.name, "objective_value": self.objective_value, "sigma_max": self.sigma_max,
                              "start_sigma_max": self.start_sigma_max, "iterations": self.iterations,
                              "seconds": self.seconds, **({"message": self.message} if self.message else {})})


@dataclass(frozen=True, eq=False)
class RiskDesignResult:
    """A risk-minimal (or baseline) design with its local and global certificates.

    Attributes
    ----------
    spec : DesignSpec
    objective : {"worst", "mean"}
    budget : float
    graph : PlatoonGraph
        The designed network (free and fixed edges with positive weight).
    weights : ndarray, shape (m,)
        Free-edge weights (``spec.edges`` order).
    sigma : ndarray, shape (n-1,)
        Exact per-pair standard deviations, re-evaluated by :func:`risk_core.assess_risk`.
    risk : RiskReport
        VaR, CVaR, EVaR per pair (exact, from ``sigma``).
    sigma_max : float
        ``max_j sigma_j`` (exact).
    objective_value : float
        ``sigma_max`` (worst) or ``sum_j sigma_j**2`` (mean), exact.
    sigma_lower_bound : float or None
        Certified lower bound on the optimal ``max_j sigma_j`` over all feasible weights
        (objective ``worst``; None for ``mean`` or without a bound).
    objective_lower_bound : float or None
        Certified lower bound on the optimal objective (``sigma`` for worst,
        ``sum_j sigma_j**2`` for mean); None without a bound.
    gap : float or None
        ``1 - objective_lower_bound / objective_value``.
    kkt_residual : float or None
        Relative KKT residual of the returned point (None for a baseline design).
    starts : tuple of RiskStart
    status : str
        ``certified``, ``local``, ``unconverged`` or ``baseline`` (uniform / given weights).
    seconds : float
    lambda2, lambda_max : float
        Independently computed ``lambda_2`` and ``lambda_n``.
    bound : dict or None
        ``RiskLowerBound.to_dict()`` of the global bound, if one was computed.
    message : str
    """

    spec: DesignSpec
    objective: RiskObjective
    budget: float
    graph: rc.PlatoonGraph
    weights: np.ndarray
    sigma: np.ndarray
    risk: rc.RiskReport
    sigma_max: float
    objective_value: float
    sigma_lower_bound: float | None
    objective_lower_bound: float | None
    gap: float | None
    kkt_residual: float | None
    starts: tuple[RiskStart, ...]
    status: str
    seconds: float
    lambda2: float
    lambda_max: float
    bound: dict | None = None
    message: str = ""
    kind: str = field(default="min_risk")

    @property
    def budget_used(self) -> float:
        """Total weight, fixed edges included."""
        return float(self.weights.sum()) + self.spec.fixed_sum

    def edge_list(self) -> list[tuple[int, int, float]]:
        """``[(u, v, w), ...]`` with positive weights only."""
        return self.graph.edge_list()

    def to_dict(self) -> dict:
        """JSON-ready dict with the keys of ``netdesign design --objective risk --json``."""
        risk = self.risk.to_dict()
        return rc.json_ready({
            "status": self.status,
            "kind": self.kind,
            "objective": "risk",
            "risk_objective": self.objective,
            "candidates": self.spec.label,
            "sigma_max": self.sigma_max,
            "objective_value": self.objective_value,
            "sigma_lower_bound": self.sigma_lower_bound,
            "objective_lower_bound": self.objective_lower_bound,
            "gap": self.gap,
            "kkt_residual": self.kkt_residual,
            "lambda2": self.lambda2,
            "lambda_max": self.lambda_max,
            "budget": self.budget,
            "budget_used": self.budget_used,
            "ceiling": self.spec.ceiling,
            "ceiling_mode": self.spec.ceiling_mode,
            "stability_ceiling": risk["stability_ceiling"],
            "monotone_ceiling": risk["monotone_ceiling"],
            "seconds": self.seconds,
            "edges_used": int(self.graph.edges.shape[0]),
            "weights": [[u, v, w] for u, v, w in self.edge_list()],
            "starts": [s.to_dict() for s in self.starts],
            "lower_bound": self.bound,
            "message": self.message,
            "parameters": risk["parameters"],
            "eigenvalues": risk["eigenvalues"],
            "pairs": risk["pairs"],
            "bounds": risk["bounds"],
        })


# ----------------------------------------------------------------------------------------------------------------------
# Validation and feasible points
# ----------------------------------------------------------------------------------------------------------------------

def _check_objective(objective: object) -> RiskObjective:
    if objective not in OBJECTIVES:
        raise rc.InvalidParameterError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    return objective  # type: ignore[return-value]


def _check_budget(spec: DesignSpec, budget: object) -> float:
    b = check_positive("budget", budget)
    if b < spec.min_budget:
        raise InfeasibleDesignError(
            f"budget {b:g} is smaller than the fixed edge weights ({spec.fixed_sum:g}) plus the minimum "
            f"weights ({spec.min_budget - spec.fixed_sum:g}) = {spec.min_budget:g}; raise the budget or lower them")
    return b


def _lam_max(spec: DesignSpec, w: np.ndarray) -> float:
    return float(scipy.linalg.eigh(spec.laplacian(w), eigvals_only=True, subset_by_index=[spec.n - 1, spec.n - 1])[0])


def _into_ceiling(spec: DesignSpec, w: np.ndarray, budget: float) -> np.ndarray:
    """Clip to the bounds and scale the part above the lower bounds into budget and ceiling."""
    from netdesign.design.lambda2.designer import _restore_max

    return _restore_max(spec, np.clip(np.asarray(w, dtype=float), spec.lower, spec.upper), budget)


def _uniform_weights(spec: DesignSpec, budget: float) -> np.ndarray:
    """Equal weights on the free candidates using the whole budget (water-filled against the bounds)."""
    room = budget - spec.fixed_sum
    if spec.m == 0:
        return np.zeros(0)
    if float(np.minimum(spec.upper, 1e300).sum()) <= room:
        return spec.upper.copy()
    lo, hi = 0.0, room
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if np.clip(mid, spec.lower, spec.upper).sum() <= room else (lo, mid)
    return np.clip(lo, spec.lower, spec.upper)


# ----------------------------------------------------------------------------------------------------------------------
# The local search
# ----------------------------------------------------------------------------------------------------------------------

class _Model:
    """Exact variances, gradients and ceiling cuts of one spec."""

    def __init__(self, spec: DesignSpec, objective: RiskObjective) -> None:
        self.spec = spec
        self.objective = objective
        p = spec.params
        self._kw = {"tau": p.tau, "beta": p.beta, "g": p.g}
        self.fixed_lap = spec.laplacian(np.zeros(spec.m))
        self.cuts_a: list[np.ndarray] = []
        self.cuts_b: list[float] = []
        self.ceiling_step: _CeilingStep | None = None

    def evaluate(self, w: np.ndarray, *, gradient: bool = True) -> VarianceGradient:
        """Exact variances at ``w``, with their gradient (or zero rows when ``gradient`` is False: cheap)."""
        pairs = None if gradient else np.zeros(0, dtype=int)
        return variance_gradient(self.spec.n, self.spec.edges, w, extra_laplacian=self.fixed_lap, pairs=pairs,
                                 **self._kw)

    def value(self, vg: VarianceGradient) -> float:
        """The objective in variance units: max_j sigma_j^2 or sum_j sigma_j^2."""
        return float(vg.variance.max() if self.objective == "worst" else vg.variance.sum())

    def add_cuts(self, lam: np.ndarray, q: np.ndarray, *, above: float) -> None:
        """Cuts ``v^T L(w) v <= C`` at the eigenvectors with eigenvalue >= ``above`` (always the top one)."""
        spec = self.spec
        u, v = spec.edges[:, 0], spec.edges[:, 1]
        idx = np.flatnonzero(lam >= above)
        if idx.size == 0:
            idx = np.array([spec.n - 1])
        for k in idx[-8:]:
            vec = q[:, k]
            self.cuts_a.append((vec[u] - vec[v]) ** 2)
            self.cuts_b.append(spec.ceiling - float(vec @ self.fixed_lap @ vec))


@dataclass
class _Local:
    w: np.ndarray
    vg: VarianceGradient
    value: float
    iterations: int
    message: str


class _CeilingStep:
    """The trust-region subproblem with the ceiling as the exact LMI ``C I - L(w + d) >= 0`` (cvxpy, DPP).

    Used when the ceiling is (nearly) active, where the cut approximation zig-zags on the
    face of a multiple top eigenvalue. Compiled once per model; only parameters change.
    """

    def __init__(self, model: _Model) -> None:
        import cvxpy as cp

        from netdesign.design.solvers import laplacian_operator

        spec = model.spec
        n, m, p = spec.n, spec.m, spec.n - 1
        self.cp = cp
        self.d = cp.Variable(m)
        self.s = cp.Parameter(p)
        self.g = cp.Parameter((p, m))
        self.lk = cp.Parameter((n, n), symmetric=True)
        self.lo = cp.Parameter(m)
        self.hi = cp.Parameter(m)
        self.room = cp.Parameter()
        x = cp.reshape(laplacian_operator(n, spec.edges) @ self.d, (n, n), order="F")
        lmi = spec.ceiling * np.eye(n) - self.lk - 0.5 * (x + x.T)
        cons = [lmi >> 0, self.d >= self.lo, self.d <= self.hi, cp.sum(self.d) <= self.room]
        if model.objective == "worst":
            self.t = cp.Variable()
            cons.append(self.s + self.g @ self.d <= self.t)
            objective = self.t
        else:
            objective = cp.sum(self.s) + cp.sum(self.g @ self.d)
        self.problem = cp.Problem(cp.Minimize(objective), cons)

    def solve(self, model: _Model, vg: VarianceGradient, w: np.ndarray, lo: np.ndarray, hi: np.ndarray,
              room: float, scale: float) -> tuple[np.ndarray, float] | None:
        spec = model.spec
        self.s.value = vg.variance / scale
        self.g.value = vg.gradient / scale
        lk = spec.laplacian(w)
        self.lk.value = 0.5 * (lk + lk.T)
        self.lo.value, self.hi.value, self.room.value = lo, hi, room
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # an inaccurate step is checked exactly like any other
                self.problem.solve(solver="CLARABEL", **CLARABEL_OPTIONS)
        except self.cp.SolverError:
            return None
        if self.problem.status not in ("optimal", "optimal_inaccurate") or self.d.value is None:
            return None
        return np.asarray(self.d.value), float(self.problem.value) * scale


def _solve_lp(model: _Model, vg: VarianceGradient, w: np.ndarray, budget: float, radius: float,
              scale: float) -> tuple[np.ndarray, float] | None:
    """The trust-region subproblem at ``w``: the step and the model's objective (variance units).

    An LP with the ceiling as cuts, or, when ``lambda_n`` is within 10 % of the ceiling,
    the same programme with the exact ceiling LMI (:class:`_CeilingStep`).
    """
    spec = model.spec
    m = spec.m
    s, grad = vg.variance / scale, vg.gradient / scale
    lo = np.maximum(spec.lower - w, -radius)
    hi = np.minimum(spec.upper - w, radius)
    hi = np.maximum(hi, lo)
    if vg.eigenvalues[-1] >= _LMI_FROM * spec.ceiling:
        if model.ceiling_step is None:
            model.ceiling_step = _CeilingStep(model)
        return model.ceiling_step.solve(model, vg, w, lo, hi, budget - spec.fixed_sum - float(w.sum()), scale)
    rows, rhs = [], []
    if model.cuts_a:
        a, b = np.array(model.cuts_a), np.array(model.cuts_b)
        room = b - a @ w
        reach = a @ np.maximum(np.abs(lo), np.abs(hi))  # the most a step in the box can add (a >= 0)
        keep = room <= reach * (1 + 1e-9)  # only cuts that can bind inside the trust region
        a, room = a[keep], room[keep]
        if a.shape[0]:
            rows.append(np.hstack([a, np.zeros((a.shape[0], 1))]) if model.objective == "worst" else a)
            rhs.append(room)
    budget_row = np.ones(m)
    if model.objective == "worst":
        # min t  s.t.  s_j + g_j d <= t
        rows.append(np.hstack([grad, -np.ones((grad.shape[0], 1))]))
        rhs.append(-s)
        rows.append(np.append(budget_row, 0.0)[None, :])
        c = np.zeros(m + 1)
        c[-1] = 1.0
        bounds = list(zip(lo, hi)) + [(None, None)]
    else:
        rows.append(budget_row[None, :])
        c = grad.sum(axis=0)
        bounds = list(zip(lo, hi))
    rhs.append(np.array([budget - spec.fixed_sum - w.sum()]))
    res = linprog(c, A_ub=np.vstack(rows), b_ub=np.concatenate(rhs), bounds=bounds, method="highs-ds")
    if res.status != 0:
        return None
    d = res.x[:m]
    model_value = float(res.fun) if model.objective == "worst" else float(s.sum() + res.fun)
    return d, model_value * scale


def _sqp_polish(model: _Model, local: _Local, budget: float) -> _Local:
    """Quasi-Newton SQP (scipy SLSQP) on the epigraph form, from an SLP point; kept only if exactly better.

    The SLP converges linearly when the optimum is not a vertex of the linearised problem
    (fewer active pairs than free weights); SLSQP's BFGS model of the Lagrangian then takes
    it to the optimum in a few steps. The ceiling enters as the accumulated cuts plus the
    smooth constraint ``lambda_n(L(w)) <= C`` (its gradient ``(v_u - v_v)^2``); the result is
    accepted only after an exact feasibility check and an exact improvement.
    """
    from scipy.optimize import minimize

    spec = model.spec
    m = spec.m
    scale = local.value
    cache: dict[tuple[bytes, bool], VarianceGradient] = {}

    def ev(w: np.ndarray, gradient: bool = False) -> VarianceGradient:
        """Variances (for constraint values) or variances and gradient (for Jacobians), cached at one point."""
        key = (w.tobytes(), gradient)
        if key not in cache:
            if (w.tobytes(), True) in cache:
                return cache[(w.tobytes(), True)]
            cache.clear()
            cache[key] = model.evaluate(np.maximum(w, 0.0), gradient=gradient)
        return cache[key]

    def lam_top(w: np.ndarray) -> tuple[float, np.ndarray]:
        lam, q = scipy.linalg.eigh(spec.laplacian(np.maximum(w, 0.0)), subset_by_index=[spec.n - 1, spec.n - 1])
        v = q[:, 0]
        return float(lam[0]), (v[spec.edges[:, 0]] - v[spec.edges[:, 1]]) ** 2

    cons = [{"type": "ineq", "fun": lambda x: budget - spec.fixed_sum - x[:m].sum(),
             "jac": lambda x: np.concatenate([-np.ones(m), np.zeros(x.size - m)])}]
    extra = 1 if model.objective == "worst" else 0

    def ceil_fun(x):
        return np.array([(spec.ceiling - lam_top(x[:m])[0]) / spec.ceiling])

    def ceil_jac(x):
        return np.concatenate([-lam_top(x[:m])[1], np.zeros(extra)])[None, :] / spec.ceiling

    cons.append({"type": "ineq", "fun": ceil_fun, "jac": ceil_jac})
    if model.cuts_a:
        a, b = np.array(model.cuts_a), np.array(model.cuts_b)
        pad = np.zeros((a.shape[0], extra))
        cons.append({"type": "ineq", "fun": lambda x: (b - a @ x[:m]) / spec.ceiling,
                     "jac": lambda x: -np.hstack([a, pad]) / spec.ceiling})
    bounds = list(zip(spec.lower, np.where(np.isfinite(spec.upper), spec.upper, None)))
    if model.objective == "worst":
        cons.append({"type": "ineq", "fun": lambda x: x[m] - ev(x[:m]).variance / scale,
                     "jac": lambda x: np.hstack([-ev(x[:m], True).gradient / scale, np.ones((spec.n - 1, 1))])})
        x0 = np.append(local.w, 1.0)
        bounds.append((None, None))
        fun, jac = (lambda x: x[m]), (lambda x: np.append(np.zeros(m), 1.0))
    else:
        x0 = local.w.copy()
        fun = lambda x: float(ev(x).variance.sum()) / scale
        jac = lambda x: ev(x, True).gradient.sum(axis=0) / scale
    with np.errstate(all="ignore"):
        try:
            res = minimize(fun, x0, jac=jac, constraints=cons, bounds=bounds, method="SLSQP",
                           options={"maxiter": 100, "ftol": 1e-12})
        except (ValueError, np.linalg.LinAlgError):
            return local
    w = np.clip(res.x[:m], spec.lower, spec.upper)
    if float(w.sum()) + spec.fixed_sum > budget or _lam_max(spec, w) > spec.ceiling:
        return local
    vg = model.evaluate(w)
    value = model.value(vg)
    if not value < local.value:
        return local
    return _Local(w, vg, value, local.iterations + int(res.nit), "SQP polish")


def _finish(model: _Model, local: _Local, budget: float, deadline: float) -> _Local:
    """Rounds of an SQP polish and SLP steps after the warm-up, until the SLP finds no decrease."""
    iterations = local.iterations
    for _ in range(_ROUNDS):
        if local.message.startswith("converged") or time.perf_counter() > deadline:
            break
        radius = None
        if local.vg.eigenvalues[-1] < _LMI_FROM * model.spec.ceiling:
            polished = _sqp_polish(model, local, budget)
            if polished is not local:  # near a KKT point: confirm with small steps first
                radius = 1e-4 * max(budget - model.spec.fixed_sum, 1e-12) / max(model.spec.m, 1)
            local = polished
        local = _local_search(model, local.w, budget, deadline, max_iter=_SLP_WARMUP * 2, radius=radius)
        iterations += local.iterations
    return _Local(local.w, local.vg, local.value, iterations, local.message)


def _local_search(model: _Model, w0: np.ndarray, budget: float, deadline: float, max_iter: int = _MAX_ITER,
                  radius: float | None = None) -> _Local:
    spec = model.spec
    w = w0.copy()
    vg = model.evaluate(w)
    value = model.value(vg)
    if not math.isfinite(value):
        raise SolverFailedError("a start point is unstable or disconnected; cannot start the local search")
    if vg.eigenvalues[-1] >= 0.9 * spec.ceiling:
        model.add_cuts(vg.eigenvalues, vg.eigenvectors, above=spec.ceiling * (1 - _ACTIVE_RTOL))
    unit = max(budget - spec.fixed_sum, 1e-12) / max(spec.m, 1)
    if radius is None:
        radius = 0.5 * max(unit, float(w.max(initial=0.0)))
    floor = 1e-10 * unit
    message = "iteration limit"
    it = 0
    for it in range(1, max_iter + 1):
        if time.perf_counter() > deadline:
            message = "time limit"
            break
        sol = _solve_lp(model, vg, w, budget, radius, value)
        if sol is None:
            message = "LP subproblem failed"
            break
        d, predicted = sol
        pred = value - predicted
        if pred <= _STOP_RTOL * value:
            message = "converged: no predicted decrease"
            break
        cand = np.clip(w + d, spec.lower, spec.upper)
        for _ in range(4):  # the ceiling: cut the candidate off and re-solve while it is outside
            top = _lam_max(spec, cand)
            if top <= spec.ceiling:
                break
            lam, q = np.linalg.eigh(spec.laplacian(cand))
            model.add_cuts(lam, q, above=spec.ceiling)
            sol = _solve_lp(model, vg, w, budget, radius, value)
            if sol is None:
                break
            d, predicted = sol
            pred = value - predicted
            cand = np.clip(w + d, spec.lower, spec.upper)
        if _lam_max(spec, cand) > spec.ceiling:  # pull back along the segment (lambda_n is convex)
            a_lo, a_hi = 0.0, 1.0
            for _ in range(50):
                mid = 0.5 * (a_lo + a_hi)
                a_lo, a_hi = (mid, a_hi) if _lam_max(spec, w + mid * (cand - w)) <= spec.ceiling else (a_lo, mid)
            cand = w + a_lo * (cand - w)
            pred *= a_lo
            if a_lo < 1e-3:  # the step leaves the set at once: the cuts were too loose here
                radius *= 0.25
                if radius < floor:
                    message = "converged: trust region below 1e-10 of the mean weight"
                    break
                continue
        vg_new = model.evaluate(cand, gradient=False)  # the gradient only if the step is accepted
        new = model.value(vg_new)
        rho = (value - new) / pred if math.isfinite(new) else -math.inf
        step = float(np.abs(cand - w).max())
        if rho > 0.1:
            w, vg, value = cand, model.evaluate(cand), new
            if vg.eigenvalues[-1] >= 0.9 * spec.ceiling:
                model.add_cuts(vg.eigenvalues, vg.eigenvectors, above=spec.ceiling * (1 - _ACTIVE_RTOL))
            if rho > 0.75 and step >= 0.99 * radius:
                radius *= 2.0
            elif rho < 0.25:
                radius *= 0.5
        else:
            radius = 0.5 * min(radius, step)
        if radius < floor:
            message = "converged: trust region below 1e-10 of the mean weight"
            break
    return _Local(w, vg, value, it, message)


# ----------------------------------------------------------------------------------------------------------------------
# The local certificate
# ----------------------------------------------------------------------------------------------------------------------

def _kkt_residual(spec: DesignSpec, objective: RiskObjective, w: np.ndarray, vg: VarianceGradient,
                  budget: float) -> float:
    """Relative KKT residual at ``w`` (stationarity, complementary slackness, feasibility).

    Stationarity: ``min || sum_j mu_j grad_j + nu 1 - z_lo + z_hi + diag(U_V S U_V^T) ||_inf``
    over ``mu`` in the simplex of the active pairs (worst; ``mu = 1`` for mean), ``nu >= 0``
    if the budget is active, ``z >= 0`` on active bounds and ``S >= 0`` on the eigenspace of
    the eigenvalues at the ceiling, divided by the largest gradient entry. Complementary
    slackness: the multipliers of pairs below the maximum, weighted by their relative slack.
    Feasibility: relative violation of budget, bounds and ceiling.
    """
    import cvxpy as cp

    var = vg.variance
    grad = vg.gradient
    tol = _ACTIVE_RTOL
    unit = max(budget - spec.fixed_sum, 1e-300) / max(spec.m, 1)
    m = spec.m
    terms = []
    if objective == "worst":
        active = np.flatnonzero(var >= var.max() * (1 - tol))
        mu = cp.Variable(active.size, nonneg=True)
        gsum = grad[active].T @ mu
        cons = [cp.sum(mu) == 1]
        norm = float(np.abs(grad[active]).max())
        slack = (var.max() - var[active]) / var.max()
    else:
        gsum = grad.sum(axis=0)
        cons = []
        norm = float(np.abs(gsum).max())
        slack = None
    terms.append(gsum)
    if float(w.sum()) >= (budget - spec.fixed_sum) - tol * unit:
        nu = cp.Variable(nonneg=True)
        terms.append(nu * np.ones(m))
    low = np.flatnonzero(w <= spec.lower + tol * unit)
    if low.size:
        z = cp.Variable(low.size, nonneg=True)
        sel = np.zeros((m, low.size))
        sel[low, np.arange(low.size)] = 1.0
        terms.append(-(sel @ z))
    up = np.flatnonzero(np.isfinite(spec.upper) & (w >= spec.upper - tol * unit))
    if up.size:
        z2 = cp.Variable(up.size, nonneg=True)
        sel2 = np.zeros((m, up.size))
        sel2[up, np.arange(up.size)] = 1.0
        terms.append(sel2 @ z2)
    lam, q = vg.eigenvalues, vg.eigenvectors
    top = np.flatnonzero(lam >= spec.ceiling * (1 - tol))
    if top.size:
        v = q[:, top]
        ub = v[spec.edges[:, 0]] - v[spec.edges[:, 1]]  # (m, r)
        r = top.size
        s_mat = cp.Variable((r, r), PSD=True)
        # diag(ub S ub^T) is linear in S
        terms.append(cp.hstack([cp.sum(cp.multiply(np.outer(ub[e], ub[e]), s_mat)) for e in range(m)]))
    stat = cp.Problem(cp.Minimize(cp.norm(sum(terms), "inf")), cons)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            stat.solve(solver="CLARABEL", **CLARABEL_OPTIONS)
        stationarity = float(stat.value) / max(norm, 1e-300)
        comp = float(np.abs(mu.value) @ slack) if slack is not None and mu.value is not None else 0.0
    except (cp.SolverError, TypeError):
        return math.inf
    feas = max(0.0, (float(w.sum()) + spec.fixed_sum - budget) / budget,
               float(np.max(spec.lower - w, initial=0.0)) / unit,
               float(np.max(w - spec.upper, initial=0.0)) / unit,
               (float(lam[-1]) - spec.ceiling) / spec.ceiling)
    return max(stationarity, comp, feas)


# ----------------------------------------------------------------------------------------------------------------------
# Results
# ----------------------------------------------------------------------------------------------------------------------

def _lower_bound(spec: DesignSpec, budget: float, objective: RiskObjective, w: np.ndarray, solver: str | None,
                 time_limit: float | None) -> dict | None:
    """The certified global lower bound of :mod:`netdesign.design.riskmin.lower_bound`, as its dict."""
    b = risk_lower_bound(spec, budget, objective=objective, reference_weights=w, solver=solver, time_limit=time_limit)
    return b.to_dict()


def risk_design_at(spec: DesignSpec, weights: np.ndarray, budget: float, *, objective: str = "worst",
                   starts: tuple[RiskStart, ...] = (), kkt_residual: float | None = None,
                   bound: dict | None = None, status: str = "baseline", seconds: float = 0.0,
                   message: str = "", kind: str = "min_risk") -> RiskDesignResult:
    """Assess given free weights exactly and package them as a :class:`RiskDesignResult`.

    Every ``sigma_j`` comes from :func:`risk_core.assess_risk` of the network (not from the
    optimiser); the gap is computed from ``bound`` if given.
    """
    objective = _check_objective(objective)
    w = np.asarray(weights, dtype=float)
    graph = spec.graph(w)
    report = rc.assess_risk(graph, spec.params)
    sigma = np.asarray(report.sigma, dtype=float)
    sigma_max = float(sigma.max())
    value = sigma_max if objective == "worst" else float(np.sum(sigma**2))
    lower = gap = None
    if bound is not None and bound.get("status") == "certified":
        lower = float(bound["value"])
        gap = max(1.0 - lower / value, 0.0) if value > 0 else 0.0
    lam = report.eigenvalues
    return RiskDesignResult(spec, objective, float(budget), graph, w, sigma, report, sigma_max, value,
                            lower if objective == "worst" else None, lower, gap,
                            kkt_residual, tuple(starts), status, seconds, float(lam[1]), float(lam[-1]), bound,
                            message, kind)


def uniform_design(spec_or_candidates: DesignSpec | object, budget: float, *,
                   params: rc.PlatoonParameters | None = None, ceiling: str | float = "stability",
                   objective: str = "worst", min_weight: float | np.ndarray = 0.0,
                   max_weight: float | np.ndarray | None = None, fixed: object = ()) -> RiskDesignResult:
    """Equal weights on the free candidate edges, the baseline every design is compared with.

    The whole budget (minus the fixed weights) is spread equally over the free candidates,
    water-filled against ``min_weight``/``max_weight``, then scaled down towards the lower
    bounds until ``lambda_n <= ceiling``.

    Parameters
    ----------
    spec_or_candidates : DesignSpec or str or graph-like
        A validated spec (then ``params``, ``ceiling``, bounds and ``fixed`` are ignored) or
        candidate edges as for :func:`netdesign.make_spec`.
    budget : float
        ``sum(w) <= budget``, fixed edges included.
    objective : {"worst", "mean"}, default "worst"
        Only decides which value ``objective_value`` reports.

    Returns
    -------
    RiskDesignResult
        Status ``baseline``; exact sigma and risk per pair from :func:`risk_core.assess_risk`.

    Examples
    --------
    >>> r = uniform_design("complete:11", 55.0, ceiling=5.0)
    >>> round(float(r.weights[0]), 6), round(r.lambda_max, 6)  # 5/11 each: every eigenvalue 5
    (0.454545, 5.0)
    """
    start = time.perf_counter()
    objective = _check_objective(objective)
    spec = spec_or_candidates if isinstance(spec_or_candidates, DesignSpec) else make_spec(
        spec_or_candidates, params=params, ceiling=ceiling, min_weight=min_weight, max_weight=max_weight, fixed=fixed)
    budget = _check_budget(spec, budget)
    w = _into_ceiling(spec, _uniform_weights(spec, budget), budget)
    return risk_design_at(spec, w, budget, objective=objective, seconds=time.perf_counter() - start,
                          message="uniform weights on the free candidates (scaled into the ceiling if needed)",
                          kind="uniform")


def _random_start(spec: DesignSpec, budget: float, rng: np.random.Generator) -> np.ndarray:
    x = rng.exponential(size=spec.m)  # uniform on the simplex after normalisation
    room = budget - spec.min_budget
    w = spec.lower + room * x / x.sum()
    return _into_ceiling(spec, w, budget)


def estimate_risk_seconds(spec: DesignSpec, random_starts: int = 3) -> float:
    """A rough wall time of :func:`minimize_risk` (2 shared cores), within about 2x.

    The exact gradients cost ``O(n^3 m)`` per step (``n - 1`` pairs, each an ``(m x n) @ (n x n)``
    product), and they dominate; fitted on ``benchmarks/bench_riskmin.py`` (band:20:3 1-2 s,
    band:50:4 3 s, band:100:5 54 s with 3 random starts).
    """
    return 1.0 + 1.1e-7 * spec.n ** 3 * spec.m * (random_starts + 2) / 5


def _risk_notice(spec: DesignSpec, random_starts: int) -> None:
    from netdesign.design.lambda2.designer import ESTIMATE_NOTICE_SECONDS

    est = estimate_risk_seconds(spec, random_starts)
    if est >= ESTIMATE_NOTICE_SECONDS:
        sys.stderr.write(f"netdesign: risk-minimal design of {spec.n} vehicles, {spec.m} candidate edges: estimated "
                         f"{duration_text(est)} (exact gradients cost ~n^3 m per step); the certified lambda_2 design "
                         "(--objective lambda2, maximize_lambda2) is much faster\n")
        sys.stderr.flush()


def minimize_risk(candidates: object, *, budget: float, params: rc.PlatoonParameters | None = None,
                  ceiling: str | float = "stability", objective: str = "worst", min_weight: float | np.ndarray = 0.0,
                  max_weight: float | np.ndarray | None = None, fixed: object = (), solver: str | None = None,
                  seed: int = 0, random_starts: int = 3, lower_bound: bool = True,
                  time_limit: float | None = None, initial_weights: Sequence[np.ndarray] = (),
                  progress: bool | None = None) -> RiskDesignResult:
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
        Number of random feasible starts besides the ``lambda_2``-max and uniform ones.
    lower_bound : bool, default True
        Compute the certified global lower bound and the gap.
    time_limit : float, optional
        Wall-time budget (seconds) of the local searches; the lower bound gets its own.
    initial_weights : sequence of ndarray of shape (m,), optional
        Further starts (free weights, scaled into the feasible set), named ``given-i``.
    progress : bool, optional
        Print the run-time estimate (:func:`estimate_risk_seconds`) on stderr first when it is
        10 s or more; default: when stderr is a terminal.

    Returns
    -------
    RiskDesignResult
        ``status`` is ``certified`` (gap <= 5 % and a KKT point), ``local`` (a KKT point
        whose gap is larger or unknown: a local optimum, not claimed optimal) or
        ``unconverged``. Never worse than the ``lambda_2``-max and uniform designs.

    Raises
    ------
    InvalidParameterError
        Bad input (budget <= 0, unknown objective, ...).
    InfeasibleDesignError
        Conflicting constraints.

    Examples
    --------
    >>> r = minimize_risk("band:6:2", budget=10.0, random_starts=0, lower_bound=False)
    >>> r.sigma_max <= uniform_design("band:6:2", 10.0).sigma_max
    True
    """
    start = time.perf_counter()
    objective = _check_objective(objective)
    seed = int(check_nonnegative("seed", seed))
    n_random = int(check_nonnegative("random_starts", random_starts))
    if time_limit is not None:
        check_positive("time_limit", time_limit)
    spec = candidates if isinstance(candidates, DesignSpec) else make_spec(
        candidates, params=params, ceiling=ceiling, min_weight=min_weight, max_weight=max_weight, fixed=fixed)
    budget = _check_budget(spec, budget)
    if spec.m == 0:
        raise rc.InvalidParameterError("every candidate edge is fixed: there is no free weight to optimise "
                                       "(use risk_core.assess_risk on the fixed network)")
    from netdesign.design.lambda2.designer import binding_budget

    given, budget = budget, min(budget, binding_budget(spec))  # the same problem; the LPs stay well scaled
    deadline = start + (time_limit if time_limit is not None else math.inf)
    if sys.stderr.isatty() if progress is None else progress:
        _risk_notice(spec, n_random)
    model = _Model(spec, objective)

    points: list[tuple[str, np.ndarray | None, str]] = []
    from netdesign.design.lambda2.designer import Designer

    try:
        lam2 = Designer(spec, solver=solver, progress=progress).maximize(budget)
        points.append(("lambda2", _into_ceiling(spec, lam2.weights, budget), ""))
    except SolverFailedError as exc:
        points.append(("lambda2", None, f"lambda_2 SDP failed: {exc}"))
    points.append(("uniform", _into_ceiling(spec, _uniform_weights(spec, budget), budget), ""))
    rng = np.random.default_rng(seed)
    points += [(f"random-{i}", _random_start(spec, budget, rng), "") for i in range(n_random)]
    for i, w in enumerate(initial_weights):
        w = np.asarray(w, dtype=float)
        if w.shape != (spec.m,) or not np.all(np.isfinite(w)):
            raise rc.InvalidParameterError(f"initial_weights[{i}] must be finite with shape ({spec.m},), "
                                           f"got shape {w.shape}")
        points.append((f"given-{i}", _into_ceiling(spec, w, budget), ""))

    starts: list[RiskStart] = []
    # Phase 1: a short SLP warm-up from every start; phase 2: the full descent from the _FINISH_BEST most
    # promising ones (the others keep their warm-up point; every start only descends).
    warm: list[tuple[int, _Local, float]] = []
    for name, w0, note in points:
        t0 = time.perf_counter()
        if w0 is None:
            starts.append(RiskStart(name, None, None, None, 0, 0.0, note))
            continue
        s0 = float(np.sqrt(model.evaluate(w0, gradient=False).variance.max()))
        if not math.isfinite(s0):
            starts.append(RiskStart(name, None, None, math.inf, 0, time.perf_counter() - t0,
                                    "start point is disconnected or unstable; skipped"))
            continue
        local = _local_search(model, w0, budget, deadline, max_iter=_SLP_WARMUP)
        starts.append(RiskStart(name, None, None, s0, 0, time.perf_counter() - t0))
        warm.append((len(starts) - 1, local, s0))
    keep = _FINISH_BEST if spec.m <= _LARGE_EDGES else _FINISH_BEST_LARGE
    ranked = sorted(warm, key=lambda item: item[1].value)
    best: _Local | None = None
    for rank, (i, local, s0) in enumerate(ranked):
        t0 = time.perf_counter()
        note = ""
        if rank < keep:
            local = _finish(model, local, budget, deadline)
            note = local.message
        else:
            note = f"warm-up only ({keep} starts were better after {_SLP_WARMUP} steps)"
        value = math.sqrt(local.value) if objective == "worst" else local.value
        starts[i] = RiskStart(starts[i].name, value, float(np.sqrt(local.vg.variance.max())), s0, local.iterations,
                              starts[i].seconds + time.perf_counter() - t0, note)
        if best is None or local.value < best.value:
            best = local
    if best is None:
        raise SolverFailedError("no start point could be built; check the constraints")
    kkt = _kkt_residual(spec, objective, best.w, best.vg, budget)
    bound = _lower_bound(spec, budget, objective, best.w, solver, None) if lower_bound else None
    result = risk_design_at(spec, best.w, given, objective=objective, starts=tuple(starts), kkt_residual=kkt,
                            bound=bound)
    # The optimiser's variances must agree with the independent re-evaluation.
    own = np.sqrt(best.vg.variance)
    agree = bool(np.allclose(own, result.sigma, rtol=1e-9, atol=0.0))
    if kkt <= KKT_TOL and agree:
        status = "certified" if result.gap is not None and result.gap <= CERTIFIED_GAP else "local"
    else:
        status = "unconverged"
    message = (f"{best.message}; " if best.message else "") + (
        "" if agree else "the optimiser's sigma disagrees with risk_core's re-evaluation; ")
    return replace(result, status=status, seconds=time.perf_counter() - start, message=message.rstrip("; "))
