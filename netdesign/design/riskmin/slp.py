"""The exact local method: sequential linear programming with a trust region, and an SQP polish.

Every step linearises the pair variances with their exact Jacobian
(:func:`risk_core.variance_gradient`, ``O(n^3 m)`` per step), so this method is for small
problems: it refines the scalable engine's point (:mod:`netdesign.design.riskmin.smooth`) when
the Jacobian is cheap, and it is the whole method of ``minimize_risk(method="slp")`` (the
method of netdesign up to issue 14, kept as the benchmark baseline).

An LP per step (HiGHS): the budget and the bounds are exact linear constraints; the ceiling
is imposed through cuts ``v^T L(w) v <= C`` at the top eigenvectors ``v`` of every point
visited (valid for every feasible ``w`` because ``lambda_n`` is the maximum of ``v^T L v``),
and every accepted point is checked exactly by an eigendecomposition (a step that leaves the
set is cut again, then pulled back along the segment, which stays feasible by convexity of
``lambda_n``). Once ``lambda_n`` is within 10 % of the ceiling the subproblem takes the exact
LMI ``C I - L(w + d) >= 0`` instead (cvxpy/Clarabel, compiled once): the cuts zig-zag on the
face of a multiple top eigenvalue. Steps are accepted on the exact objective and the region
grows or shrinks with the ratio of actual to predicted decrease. Where the ceiling is
inactive a quasi-Newton SQP (SLSQP) polishes the SLP point (the SLP alone converges linearly
when fewer pairs are active than weights are free).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.optimize import linprog

from netdesign.design.riskmin import ceiling_sqp, smooth
from netdesign.design.riskmin.result import ACTIVE_RTOL as _ACTIVE_RTOL
from netdesign.design.riskmin.result import RiskObjective
from netdesign.design.riskmin.uniform import lambda_max as _lam_max
from netdesign.design.solvers import CLARABEL_OPTIONS
from netdesign.design.spec import DesignSpec
from netdesign.exceptions import SolverFailedError
from risk_core.sensitivity import VarianceGradient, variance_gradient

__all__ = ["SLP_WARMUP", "ExactModel", "LocalPoint", "finish", "local_search", "run_starts"]

_MAX_ITER = 400
#: The SLP stops when the predicted relative decrease of the objective (in variance) is below this.
_STOP_RTOL = 1e-9
#: SLP steps before the SQP polish.
SLP_WARMUP = 15
#: The subproblem uses the exact ceiling LMI once lambda_n >= _LMI_FROM * ceiling.
_LMI_FROM = 0.9
#: Rounds of (SQP polish, SLP) after the warm-up.
_ROUNDS = 4


class ExactModel:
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
class LocalPoint:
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

    def __init__(self, model: ExactModel) -> None:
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

    def solve(self, model: ExactModel, vg: VarianceGradient, w: np.ndarray, lo: np.ndarray, hi: np.ndarray,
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


def _solve_lp(model: ExactModel, vg: VarianceGradient, w: np.ndarray, budget: float, radius: float,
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


def _sqp_polish(model: ExactModel, local: LocalPoint, budget: float) -> LocalPoint:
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
    return LocalPoint(w, vg, value, local.iterations + int(res.nit), "SQP polish")


def _ceiling_polish(model: ExactModel, local: LocalPoint, budget: float, deadline: float) -> LocalPoint:
    """The SQP in the weights with the ceiling's cluster as cuts (:mod:`.ceiling_sqp`) from an SLP point near the
    ceiling (worst pair only), kept only if exactly better: the SLP with the exact LMI converges linearly there
    (geometric:16:5:3 at budget 400: 135 SLP steps to the iteration limit, KKT 4.7e-3; the SQP: 25 steps, lower).
    The SLP then goes on from the default trust region: started from the small one of the SLSQP polish it stopped at
    its floor short of the SLP's own optimum (band:12:4 at ceiling 1.5: 8e-7 relative above it)."""
    if model.objective != "worst":
        return local
    sm = smooth.SmoothModel(model.spec, "worst", budget)
    pt = ceiling_sqp.polish(sm, local.w, deadline)
    if not pt.value < local.value:
        return local
    vg = model.evaluate(pt.w)
    value = model.value(vg)
    if not value < local.value:
        return local
    return LocalPoint(pt.w, vg, value, local.iterations + sm.evaluations, "SQP in the weights")


def finish(model: ExactModel, local: LocalPoint, budget: float, deadline: float, *,
           ceiling_polish: bool = True) -> LocalPoint:
    """Rounds of an SQP polish and SLP steps after the warm-up, until the SLP finds no decrease.

    Near the ceiling the polish is the SQP in the weights (:func:`_ceiling_polish`; ``ceiling_polish=False``: none
    there, the method before it, which :func:`run_starts` keeps as the benchmark baseline)."""
    iterations = local.iterations
    for _ in range(_ROUNDS):
        if local.message.startswith("converged") or time.perf_counter() > deadline:
            break
        radius = None
        near = local.vg.eigenvalues[-1] >= _LMI_FROM * model.spec.ceiling
        if near:
            polished = _ceiling_polish(model, local, budget, deadline) if ceiling_polish else local
        else:
            polished = _sqp_polish(model, local, budget)
        if polished is not local and not near:  # near a KKT point: confirm with small steps first
            radius = 1e-4 * max(budget - model.spec.fixed_sum, 1e-12) / max(model.spec.m, 1)
        local = polished
        local = local_search(model, local.w, budget, deadline, max_iter=SLP_WARMUP * 2, radius=radius)
        iterations += local.iterations
    return LocalPoint(local.w, local.vg, local.value, iterations, local.message)


def _pull_back(spec: DesignSpec, w: np.ndarray, cand: np.ndarray, top_w: float, top_cand: float) -> float:
    """The largest ``a`` in [0, 1] found with ``lambda_n(w + a (cand - w)) <= C``, for ``lambda_n(w) <= C``.

    ``lambda_n`` is convex along the segment, so ``a = (C - top_w) / (top_cand - top_w)`` is feasible in exact
    arithmetic (one evaluation, where the exact-LMI step overshoots the ceiling by the solver's tolerance);
    it is checked, and bisection (50 halvings) takes over where rounding breaks it.
    """
    if top_cand > top_w:
        a = (spec.ceiling - top_w) / (top_cand - top_w) * (1.0 - 1e-12)
        if 0.0 <= a <= 1.0 and _lam_max(spec, w + a * (cand - w)) <= spec.ceiling:
            return a
    a_lo, a_hi = 0.0, 1.0
    for _ in range(50):
        mid = 0.5 * (a_lo + a_hi)
        a_lo, a_hi = (mid, a_hi) if _lam_max(spec, w + mid * (cand - w)) <= spec.ceiling else (a_lo, mid)
    return a_lo


def local_search(model: ExactModel, w0: np.ndarray, budget: float, deadline: float, max_iter: int = _MAX_ITER,
                  radius: float | None = None) -> LocalPoint:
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
        exact_lmi = vg.eigenvalues[-1] >= _LMI_FROM * spec.ceiling  # the subproblem had the exact ceiling LMI
        for _ in range(0 if exact_lmi else 4):  # the ceiling: cut the candidate off and re-solve while outside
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
        top = _lam_max(spec, cand)
        if top > spec.ceiling:  # pull back along the segment (lambda_n is convex)
            a_lo = _pull_back(spec, w, cand, float(vg.eigenvalues[-1]), top)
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
    return LocalPoint(w, vg, value, it, message)



#: After the warm-up only the _FINISH_BEST best starts are descended to convergence (_FINISH_BEST_LARGE above
#: _LARGE_EDGES free edges, where one SQP polish costs seconds).
_FINISH_BEST = 3
_FINISH_BEST_LARGE = 2
_LARGE_EDGES = 150


def run_starts(spec: DesignSpec, objective: RiskObjective, budget: float, points: list,
               deadline: float) -> tuple[list, LocalPoint | None]:
    """The former method: an SLP warm-up from every start, the full descent from the best few.

    Returns the :class:`~netdesign.design.riskmin.result.RiskStart` records and the best point.
    """
    from netdesign.design.riskmin.result import RiskStart

    model = ExactModel(spec, objective)
    starts: list[RiskStart] = []
    warm: list[tuple[int, LocalPoint, float]] = []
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
        local = local_search(model, w0, budget, deadline, max_iter=SLP_WARMUP)
        starts.append(RiskStart(name, None, None, s0, 0, time.perf_counter() - t0))
        warm.append((len(starts) - 1, local, s0))
    keep = _FINISH_BEST if spec.m <= _LARGE_EDGES else _FINISH_BEST_LARGE
    best: LocalPoint | None = None
    for rank, (i, local, s0) in enumerate(sorted(warm, key=lambda item: item[1].value)):
        t0 = time.perf_counter()
        if rank < keep:
            local = finish(model, local, budget, deadline, ceiling_polish=False)
            note = local.message
        else:
            note = f"warm-up only ({keep} starts were better after {SLP_WARMUP} steps)"
        value = math.sqrt(local.value) if objective == "worst" else local.value
        starts[i] = RiskStart(starts[i].name, value, float(np.sqrt(local.vg.variance.max())), s0, local.iterations,
                              starts[i].seconds + time.perf_counter() - t0, note)
        if best is None or local.value < best.value:
            best = local
    return starts, best
