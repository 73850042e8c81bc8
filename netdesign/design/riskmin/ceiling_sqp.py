r"""The exact finish where the ceiling binds or weights sit at their bounds: SQP in the weights themselves.

:mod:`netdesign.design.riskmin.minimax_sqp` steps in the variable of the budget-exact
parametrisation ``w = lower + R e^x / sum(e^x)``: it needs the budget spent, the ceiling far and
every weight positive (a zero weight is ``x = -inf`` and never revives). The ``lambda_2``-max start
of sparse candidate sets breaks all three (geometric:500:8:1, budget 5000: on the ceiling,
``lambda_n / C = 0.999999``, budget spent, 921 of 1998 weights at zero). This module takes the step in
``w``: one step solves (:func:`netdesign.design.riskmin.bounded_qp.minimax_qp`)

.. math::

   \min_{d,\,t}\; t + \tfrac12 d^T B d \quad\text{s.t.}\quad
   v_j + J_j d \le t,\quad \frac{\lambda_i - C}{C} + \frac{g_i^T d}{C} \le 0\ (\lambda_i \ge (1 - \delta) C),
   \quad \mathbf 1^T (w + d) \le B,\quad \ell \le w + d \le u,

with ``v_j = sigma_j^2 / v_0``, ``J`` their exact low-rank Jacobian in ``w``
(:meth:`risk_core.PairSpectrum.jacobian`), ``g_i = (q_{iu} - q_{iv})^2`` the gradient of the
eigenvalue ``lambda_i`` (every eigenvalue of the cluster near the ceiling is a row) and ``B`` a
Powell-damped limited-memory BFGS matrix of the Lagrangian ``sum_j p_j v_j + sum_i s_i lambda_i / C``.
A trial point above the ceiling (``lambda_n`` is convex, so the linearised rows underestimate it) is
first corrected by a second-order correction (the QP again with the rows' values at the trial
point less their linear part), then scaled into the ceiling, which is exact
(``L(alpha w) = alpha L(w)`` when nothing is fixed and the lower bounds are 0, else
:func:`netdesign.design.riskmin.uniform.into_ceiling`). Steps are accepted on the exact ``max_j v_j``
of the feasible point (Armijo, halving). The QP's pair multipliers are the design's, and the KKT
residual (:func:`netdesign.design.riskmin.kkt.kkt_residual_weighted`) fits the budget's, the
bounds' and the ceiling's multipliers to them.
"""

from __future__ import annotations

import math
import time

import numpy as np

from netdesign.design.riskmin import smooth
from netdesign.design.riskmin.bounded_qp import CompactHessian, QPSolution, minimax_qp
from netdesign.design.riskmin.kkt import kkt_residual_weighted
from netdesign.design.riskmin.uniform import into_ceiling
from risk_core.sensitivity import PairSpectrum

__all__ = ["CEILING_BAND", "SQP_ITER", "applies", "polish"]

#: SQP steps at most.
SQP_ITER = 60
#: Eigenvalues within this fraction below the ceiling are rows of the QP (at most _CEILING_ROWS of them).
CEILING_BAND = 0.02
_CEILING_ROWS = 12
#: Pairs with ``v_j`` below this fraction of the maximum are left out of the QP (the line search checks all).
_PAIR_FLOOR = 0.5
_MEMORY = 20
#: The first step (no curvature yet) moves a weight by about this fraction of the mean weight.
_FIRST_STEP = 0.1
_ARMIJO = 1e-4
_MIN_STEP = 1.0 / 64
_RIVAL_STEPS = 8


def applies(model: smooth.SmoothModel, w: np.ndarray, ps: PairSpectrum) -> bool:
    """Whether this finish runs from ``w``: the worst-pair objective at a finite (stable, connected) point."""
    return model.objective == "worst" and ps.finite


class _Rows:
    """The linearisation at one point: pairs kept, their values and Jacobian, the ceiling's and budget's rows."""

    def __init__(self, model: smooth.SmoothModel, w: np.ndarray, ps: PairSpectrum, v0: float) -> None:
        spec = model.spec
        self.w, self.ps, self.v0 = w, ps, v0
        self.v = ps.variance / v0
        self.pairs = np.flatnonzero(self.v >= _PAIR_FLOOR * float(self.v.max()))
        self.jac = ps.jacobian(spec.edges, self.pairs) / v0
        lam = ps.eigenvalues
        top = np.flatnonzero(lam >= (1.0 - CEILING_BAND) * spec.ceiling)[-_CEILING_ROWS:]
        self.top = top
        q = ps.eigenvectors[:, top]
        self.ceil_rows = ((q[spec.edges[:, 0]] - q[spec.edges[:, 1]]) ** 2).T / spec.ceiling  # (r, m)
        self.ceil_values = (lam[top] - spec.ceiling) / spec.ceiling
        self.unit = model.unit
        self.budget_value = (float(w.sum()) + spec.fixed_sum - model.budget) / model.unit

    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        budget_row = np.full((1, self.w.size), 1.0 / self.unit)
        return np.vstack([self.ceil_rows, budget_row]), np.r_[self.ceil_values, self.budget_value]

    def lagrangian_gradient(self, sol: QPSolution) -> np.ndarray:
        """Gradient in ``w`` of ``sum_j p_j v_j + sum_i s_i lambda_i / C`` at this point (``p``, ``s`` from ``sol``)."""
        r = self.top.size
        return self.jac.T @ sol.pair_weights + self.ceil_rows.T @ sol.row_weights[:r]


def _solve(hess: CompactHessian, rows: _Rows, lower: np.ndarray, upper: np.ndarray,
           pair_shift: np.ndarray | None = None, ceil_shift: np.ndarray | None = None) -> QPSolution:
    other, values = rows.rows()
    pv = rows.v[rows.pairs] if pair_shift is None else rows.v[rows.pairs] + pair_shift
    if ceil_shift is not None:
        values = values.copy()
        values[:rows.top.size] += ceil_shift
    return minimax_qp(hess, rows.jac, pv, other, values, lower - rows.w, upper - rows.w)


def _feasible(model: smooth.SmoothModel, w: np.ndarray, ps: PairSpectrum) -> tuple[np.ndarray, PairSpectrum]:
    """``w`` itself if under the ceiling, else scaled into it (module notes)."""
    spec = model.spec
    top = float(ps.eigenvalues[-1])
    if top <= spec.ceiling:
        return w, ps
    if not model.fixed_lap.any() and not bool(np.any(spec.lower > 0)) and ps.finite:
        alpha = spec.ceiling * (1 - 1e-12) / top
        return alpha * w, model.scaled(ps, alpha * w, alpha)
    w = into_ceiling(spec, np.clip(w, spec.lower, spec.upper), model.budget)
    return w, model.spectrum(w)


def polish(model: smooth.SmoothModel, w0: np.ndarray, deadline: float, *, max_iter: int = SQP_ITER,
           tolerance: float = 5e-5, rival: float = math.inf) -> smooth.SmoothPoint:
    """SQP steps in ``w`` of the worst-pair problem from the feasible ``w0`` (module notes); never worse than ``w0``.

    Stops at the first accepted point whose relative KKT residual (with the step's pair multipliers)
    is at most ``tolerance``, when the line search fails twice in a row, at ``max_iter`` steps, at
    ``deadline``, and after ``_RIVAL_STEPS`` steps still above ``rival`` (variance units).

    Examples
    --------
    >>> from netdesign import make_spec
    >>> from netdesign.design.riskmin.uniform import uniform_weights
    >>> spec = make_spec("band:12:3")
    >>> model = smooth.SmoothModel(spec, "worst", 30.0)
    >>> w0 = uniform_weights(spec, 30.0)
    >>> pt = polish(model, w0, float("inf"))
    >>> bool(pt.value < model.value(model.spectrum(w0))), bool(pt.w.sum() <= 30.0 * (1 + 1e-12))
    (True, True)
    """
    spec = model.spec
    ps = model.spectrum(w0)
    if not applies(model, w0, ps):
        return smooth.SmoothPoint(w0, ps, model.value(ps), model.soft_weights(ps, model.value(ps), 1e4),
                                  model.evaluations, "SQP in the weights not applicable")
    v0 = model.value(ps)
    upper = np.minimum(spec.upper, spec.implied_upper(model.budget))
    rows = _Rows(model, w0, ps, v0)
    hess = CompactHessian(_MEMORY, float(np.abs(rows.jac).max()) / (_FIRST_STEP * model.unit))
    p_full = model.soft_weights(ps, v0, 1e4)
    failures, message = 0, f"SQP in the weights: {max_iter} steps"
    for it in range(max_iter):
        if time.perf_counter() > deadline:
            message = "time limit"
            break
        sol = _solve(hess, rows, spec.lower, upper)
        step = _line_search(model, hess, rows, sol, spec.lower, upper)
        if step is None:
            failures += 1
            hess.reset()
            if failures >= 2:
                message = "SQP in the weights: no descent (line search failed twice)"
                break
            continue
        failures = 0
        w_new, ps_new, sol = step
        new = _Rows(model, w_new, ps_new, v0)
        grad_old = rows.lagrangian_gradient(sol)
        sol_new = _align(sol, rows, new)
        hess.update(w_new - rows.w, new.lagrangian_gradient(sol_new) - grad_old)
        rows = new
        p_full = np.zeros(spec.n - 1)
        p_full[rows.pairs] = sol_new.pair_weights
        if kkt_residual_weighted(spec, "worst", rows.w, rows.ps, p_full, model.budget) <= tolerance:
            message = f"SQP in the weights: KKT residual at most {tolerance:.0e} after {it + 1} steps"
            break
        if it + 1 >= _RIVAL_STEPS and model.value(rows.ps) > rival:
            message = f"SQP in the weights: abandoned after {it + 1} steps above a finished start"
            break
    return smooth.SmoothPoint(rows.w, rows.ps, model.value(rows.ps), p_full, model.evaluations, message)


def _align(sol: QPSolution, old: _Rows, new: _Rows) -> QPSolution:
    """The step's multipliers on the new point's rows (pairs and ceiling rows matched by index; others 0)."""
    p = np.zeros(new.pairs.size)
    where = {int(j): i for i, j in enumerate(new.pairs)}
    for i, j in enumerate(old.pairs):
        if int(j) in where:
            p[where[int(j)]] = sol.pair_weights[i]
    s = np.zeros(new.top.size + 1)
    where_top = {int(j): i for i, j in enumerate(new.top)}
    for i, j in enumerate(old.top):
        if int(j) in where_top:
            s[where_top[int(j)]] = sol.row_weights[i]
    return QPSolution(sol.step, sol.level, p, s, sol.bound_weights, sol.rounds, sol.converged)


def _line_search(model: smooth.SmoothModel, hess: CompactHessian, rows: _Rows, sol: QPSolution,
                 lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, PairSpectrum, QPSolution] | None:
    """Armijo halving on the exact ``max_j v_j`` of the feasible point (after the second-order correction of a
    failed full step); the accepted weights, their spectrum and the QP solution whose step was taken."""
    f0 = float(rows.v.max())
    v_model = rows.v[rows.pairs] + rows.jac @ sol.step
    pred = f0 - max(float(v_model.max()), float(np.delete(rows.v, rows.pairs).max(initial=-np.inf)))

    def trial(d: np.ndarray, alpha: float) -> tuple[np.ndarray, PairSpectrum] | PairSpectrum | None:
        w = np.clip(rows.w + d, lower, upper)
        ps = model.spectrum(w)
        if not ps.finite:
            return None
        wf, psf = _feasible(model, w, ps)
        f = model.value(psf) / rows.v0 if psf.finite else math.inf
        if f <= f0 - _ARMIJO * alpha * max(pred, 0.0) and f < f0:
            return wf, psf
        return ps

    got = trial(sol.step, 1.0)
    if isinstance(got, tuple):
        return got[0], got[1], sol
    if isinstance(got, PairSpectrum):  # the second-order correction from the values at the full step
        v_t = got.variance / rows.v0
        pair_shift = v_t[rows.pairs] - rows.v[rows.pairs] - rows.jac @ sol.step
        lam_t = (got.eigenvalues[rows.top] - model.spec.ceiling) / model.spec.ceiling
        ceil_shift = lam_t - rows.ceil_values - rows.ceil_rows @ sol.step
        soc = _solve(hess, rows, lower, upper, pair_shift, ceil_shift)
        got = trial(soc.step, 1.0)
        if isinstance(got, tuple):
            return got[0], got[1], soc
    alpha = 0.5
    while alpha >= _MIN_STEP:
        got = trial(alpha * sol.step, alpha)
        if isinstance(got, tuple):
            return got[0], got[1], sol
        alpha *= 0.5
    return None
