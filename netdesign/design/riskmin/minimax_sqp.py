r"""The scalable exact polish: SQP of the worst-pair problem with the low-rank Jacobian.

After the coolest smoothing stage has moved the whole design, the smoothed stages at higher
temperature converge slowly: the log-sum-exp ties the multipliers to the variances, and the
equalisation of hundreds of active pairs by a penalty is ill-conditioned (band:1000:5: 250
L-BFGS-B evaluations from ``sigma = 0.1298`` to 0.12765, still at a KKT residual of
``1.3e-4``). This module linearises the pairs exactly instead. In the variable ``x`` of the
budget-exact parametrisation ``w = lower + R a / sum(a)``, ``a = e^x``, one step solves

.. math:: \min_{d, t}\; t + \tfrac12 d^T H d \quad\text{s.t.}\quad v_j + J_j d \le t,

with ``v_j = sigma_j^2 / v_0``, ``J`` their exact Jacobian in ``x`` and ``H`` a limited-memory
BFGS approximation of the Hessian of the Lagrangian ``sum_j p_j v_j``. The Jacobian costs
``O(r n^3)`` (:meth:`risk_core.PairSpectrum.jacobian`: ``Gamma`` has numerical rank ``r`` of 2-6),
not ``O(n^3 m)``. The QP is solved in its dual, ``max_{p in simplex} p^T v - 1/2 p^T K p`` with
``K = J H^{-1} J^T`` (``H^{-1}`` applied by the two-loop recursion to the ``k`` rows at once), by an
active set on the equality-constrained system (on banded candidates every pair is active and one
solve suffices); ``d = -H^{-1} J^T p`` and ``p`` are the step and the pair multipliers. Steps are
accepted on the exact ``max_j v_j`` (Armijo, halving). Where the ceiling is within 5 % or the
budget is not spent by the parametrisation (finite upper bounds, budget not binding) the polish
does not run and the smooth stages finish instead.

Every reported sigma is re-evaluated exactly; the polish only moves the point.
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.linalg
import scipy.linalg.blas

from netdesign.design.riskmin import smooth
from netdesign.design.riskmin.kkt import kkt_residual_weighted
from risk_core.sensitivity import PairSpectrum

__all__ = ["SQP_ITER", "SQP_KKT", "InverseHessian", "applies", "dual_step", "polish"]

#: SQP steps at most (each one eigendecomposition and one low-rank Jacobian, plus any halvings).
SQP_ITER = 40
#: The polish stops at this relative KKT residual (with the step's multipliers, at the accepted point).
SQP_KKT = 5e-5
#: L-BFGS memory of the Lagrangian's Hessian.
_MEMORY = 20
#: The first step (no curvature yet) moves ``x`` by about this much (a relative change of the weights).
_FIRST_STEP = 0.1
#: The polish does not run when ``lambda_n`` is above this fraction of the ceiling.
_CEILING_MARGIN = 0.95
_ARMIJO = 1e-4
#: Steps after which a polish still above a finished start's value is abandoned.
_RIVAL_STEPS = 8
#: The dual's first working set: the pairs with ``v_j >= (1 - _WORKING) max v``.
_WORKING = 0.05
_MIN_STEP = 1.0 / 64


def applies(model: smooth.SmoothModel, w: np.ndarray, ps: PairSpectrum) -> bool:
    """Whether the polish runs from ``w``: worst-pair objective, the budget-exact parametrisation, ceiling far."""
    scaled, _ = smooth.start_variable(model, w)
    return (model.objective == "worst" and scaled and ps.finite
            and float(ps.eigenvalues[-1]) <= _CEILING_MARGIN * model.spec.ceiling)


class InverseHessian:
    """Limited-memory BFGS inverse Hessian in compact form (Byrd, Nocedal and Schnabel 1994):

    ``H = g I + [S gY] [[R^-T (D + g Y^T Y) R^-1, -R^-T], [-R^-1, 0]] [S gY]^T`` with ``R`` the upper
    triangle of ``S^T Y``, ``D`` its diagonal and ``g = s^T y / y^T y`` of the newest pair; ``first I``
    before any pair. So ``J H J^T`` needs only ``J J^T``, ``J S`` and ``J Y`` (never an ``m x k`` product).

    Examples
    --------
    >>> h = InverseHessian(memory=5, first=0.5)
    >>> h.apply(np.array([2.0, 4.0])).tolist()
    [1.0, 2.0]
    >>> h.update(np.array([1.0, 0.0]), np.array([2.0, 0.0]))
    >>> h.apply(np.array([2.0, 0.0])).tolist()  # the secant condition H y = s
    [1.0, 0.0]
    """

    def __init__(self, memory: int, first: float) -> None:
        self.memory, self.first = memory, first
        self.s: list[np.ndarray] = []
        self.y: list[np.ndarray] = []

    def update(self, s: np.ndarray, y: np.ndarray) -> None:
        """Add the pair ``(s, y)`` if ``s^T y > 0`` (else the curvature is skipped)."""
        if float(s @ y) > 1e-12 * float(np.linalg.norm(s) * np.linalg.norm(y)):
            self.s, self.y = (self.s + [s])[-self.memory:], (self.y + [y])[-self.memory:]

    def reset(self) -> None:
        self.s, self.y = [], []

    def _parts(self) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        s_mat, y_mat = np.column_stack(self.s), np.column_stack(self.y)
        sy = s_mat.T @ y_mat
        gam = float(self.s[-1] @ self.y[-1]) / float(self.y[-1] @ self.y[-1])
        r_inv = scipy.linalg.solve_triangular(np.triu(sy), np.eye(sy.shape[0]))
        a = r_inv.T @ (np.diag(np.diag(sy)) + gam * (y_mat.T @ y_mat)) @ r_inv
        return gam, s_mat, y_mat, r_inv, a

    def _middle(self, gam: float, r_inv: np.ndarray, a: np.ndarray, sg: np.ndarray, yg: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """Coefficients on ``S`` and on ``Y`` of ``H g - gam g`` from ``S^T g`` and ``Y^T g``."""
        return a @ sg - gam * (r_inv.T @ yg), -gam * (r_inv @ sg)

    def apply(self, g: np.ndarray) -> np.ndarray:
        """``H g`` for a vector ``g``."""
        if not self.s:
            return self.first * g
        gam, s_mat, y_mat, r_inv, a = self._parts()
        cs, cy = self._middle(gam, r_inv, a, s_mat.T @ g, y_mat.T @ g)
        return gam * g + s_mat @ cs + y_mat @ cy

    def k_matrix(self, jac: np.ndarray, jjt: np.ndarray) -> np.ndarray:
        """``J H J^T`` from ``J`` (k, m) and ``J J^T``."""
        if not self.s:
            return self.first * jjt
        gam, s_mat, y_mat, r_inv, a = self._parts()
        js, jy = jac @ s_mat, jac @ y_mat  # (k, l)
        cs, cy = self._middle(gam, r_inv, a, js.T, jy.T)
        k_mat = gam * jjt + js @ cs + jy @ cy
        return 0.5 * (k_mat + k_mat.T)


def dual_step(k_mat: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, float]:
    """Multipliers ``p`` (simplex) and level ``t`` of ``min t + 1/2 d^T H d`` s.t. ``v + J d <= t``.

    ``k_mat = J H^{-1} J^T`` (k, k); the step is ``d = -H^{-1} J^T p``. Active set on
    ``[K 1; 1^T 0] [p; t] = [v; 1]``, starting from the pairs
    within ``_WORKING`` of the maximum: pairs with negative ``p`` leave, pairs whose linearised
    constraint the step violates enter (at most 30 rounds).

    Examples
    --------
    >>> jac = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])
    >>> p, t = dual_step(jac @ jac.T, np.array([1.0, 1.0, 0.0]))
    >>> np.round(p, 12).tolist(), round(t, 12)
    ([0.5, 0.5, 0.0], 0.5)
    """
    work = np.flatnonzero(v >= (1.0 - _WORKING) * float(v.max()))
    p, t = np.zeros(v.size), float(v.max())
    for _ in range(30):
        kk = work.size
        a = np.zeros((kk + 1, kk + 1))
        a[:kk, :kk] = k_mat[np.ix_(work, work)]
        a[:kk, kk] = a[kk, :kk] = 1.0
        try:
            sol = scipy.linalg.solve(a, np.r_[v[work], 1.0], assume_a="sym")
        except (np.linalg.LinAlgError, ValueError):
            sol = scipy.linalg.lstsq(a, np.r_[v[work], 1.0])[0]
        pw, t = sol[:kk], float(sol[kk])
        neg = pw < -1e-12 * max(float(np.abs(pw).max()), 1e-300)
        if neg.any():
            work = work[~neg] if (~neg).any() else work[[int(np.argmax(pw))]]
            continue
        p = np.zeros(v.size)
        p[work] = np.maximum(pw, 0.0)
        model = v - k_mat[:, work] @ p[work]  # v + J d with d = -H^{-1} J^T p
        out = np.setdiff1d(np.flatnonzero(model > t * (1 + 1e-12) + 1e-15), work)
        if out.size == 0:
            break
        work = np.union1d(work, out)
    return p / max(float(p.sum()), 1e-300), t


def _gram(jac: np.ndarray) -> np.ndarray:
    """``J J^T`` by a symmetric rank-k update."""
    half = scipy.linalg.blas.dsyrk(1.0, jac)
    return np.triu(half) + np.triu(half, 1).T


class _Problem:
    """The pairs' scaled variances and Jacobian in ``x`` (``w = lower + R a / sum(a)``, ``a = e^x``)."""

    def __init__(self, model: smooth.SmoothModel, v0: float) -> None:
        self.model, self.v0 = model, v0
        self.room = model.budget - model.spec.min_budget

    def weights(self, x: np.ndarray) -> np.ndarray:
        a = np.exp(np.clip(x - x.max(), -700.0, 0.0))
        return self.model.spec.lower + self.room * a / float(a.sum())

    def jacobian(self, w: np.ndarray, ps: PairSpectrum) -> np.ndarray:
        """``d v_j / d x`` (n-1, m): the chain rule ``dw_e / dx_f = delta_ef a_e - a_e a_f / R`` (``a = w - lower``)."""
        jac = ps.jacobian(self.model.spec.edges)
        jac /= self.v0
        a = w - self.model.spec.lower
        row = jac @ a
        jac *= a
        jac -= np.outer(row, a / self.room)
        return jac


def polish(model: smooth.SmoothModel, w0: np.ndarray, deadline: float, *, max_iter: int = SQP_ITER,
           tolerance: float = SQP_KKT, rival: float = math.inf) -> smooth.SmoothPoint:
    """SQP steps of the worst-pair problem from the feasible ``w0`` (module notes); never worse than ``w0``.

    Stops at the first accepted point whose relative KKT residual
    (:func:`netdesign.design.riskmin.kkt.kkt_residual_weighted` with the step's multipliers) is at
    most ``tolerance``, when a step fails its line search twice, at ``max_iter`` steps or at ``deadline``,
    and after ``_RIVAL_STEPS`` steps whose point is still above ``rival`` (the value, in variance units,
    of a start already finished: the second finisher of band:100:5 took 40 steps to end 0.7 % above it).
    Returns the point with the step's multipliers as its ``pair_weights``.

    Examples
    --------
    >>> from netdesign import make_spec
    >>> from netdesign.design.riskmin.uniform import uniform_weights
    >>> spec = make_spec("band:12:3")
    >>> model = smooth.SmoothModel(spec, "worst", 30.0)
    >>> w0 = uniform_weights(spec, 30.0)
    >>> pt = polish(model, w0, float("inf"))
    >>> bool(pt.value < model.value(model.spectrum(w0))), bool(abs(pt.w.sum() - 30.0) < 1e-9)
    (True, True)
    """
    spec = model.spec
    ps = model.spectrum(w0)
    if not applies(model, w0, ps):
        return smooth.SmoothPoint(w0, ps, model.value(ps), model.soft_weights(ps, model.value(ps), 1e4),
                                  model.evaluations, "SQP polish not applicable")
    prob = _Problem(model, model.value(ps))
    x = np.log(np.maximum(w0 - spec.lower, 1e-300))
    w, jac = w0, prob.jacobian(w0, ps)
    p = model.soft_weights(ps, model.value(ps), 1e4)
    hess = InverseHessian(_MEMORY, _FIRST_STEP / max(float(np.abs(jac).max()), 1e-300))
    failures, message = 0, f"SQP polish: {max_iter} steps"
    for it in range(max_iter):
        if time.perf_counter() > deadline:
            message = "time limit"
            break
        v = ps.variance / prob.v0
        k_mat = hess.k_matrix(jac, _gram(jac))
        p_new, _ = dual_step(k_mat, v)
        d = -hess.apply(jac.T @ p_new)
        pred = float(v.max()) - float(np.max(v + jac @ d))
        step = _line_search(model, prob, x, d, float(v.max()), pred,
                            lambda v_trial, d=d: -hess.apply(jac.T @ dual_step(k_mat, v_trial - jac @ d)[0]))
        if step is None:
            failures += 1
            hess.reset()  # forget the curvature, retry from the first-step scaling
            if failures >= 2:
                message = "SQP polish: no descent (line search failed twice)"
                break
            continue
        s_vec, w_new, ps_new = step
        jac_new = prob.jacobian(w_new, ps_new)
        hess.update(s_vec, jac_new.T @ p_new - jac.T @ p_new)
        x, w, ps, jac, p = x + s_vec, w_new, ps_new, jac_new, p_new
        if kkt_residual_weighted(spec, "worst", w, ps, p, model.budget) <= tolerance:
            message = f"SQP polish: KKT residual at most {tolerance:.0e} after {it + 1} steps"
            break
        if it + 1 >= _RIVAL_STEPS and model.value(ps) > rival:
            message = f"SQP polish: abandoned after {it + 1} steps above a finished start"
            break
    return smooth.SmoothPoint(w, ps, model.value(ps), p, model.evaluations, message)


def _line_search(model: smooth.SmoothModel, prob: _Problem, x: np.ndarray, d: np.ndarray, f0: float, pred: float,
                 correction) -> tuple[np.ndarray, np.ndarray, PairSpectrum] | None:
    """Armijo halving on the exact ``max_j v_j`` (feasible points under the ceiling only); None if no step.

    When the full step fails, the second-order correction is tried first: the QP again with the
    pairs' values at the trial point less their linear part, ``v(x + d) - J d`` (``correction``
    maps those to the corrected step; the curvature of each pair, which the Lagrangian's Hessian
    only holds on average, is what stops the full steps of many active pairs). Returns the step taken
    (``x_new - x``), the new weights and their spectrum.
    """
    def accept(step: np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray, PairSpectrum] | None | np.ndarray:
        w = prob.weights(x + step)
        ps = model.spectrum(w)
        if not (ps.finite and float(ps.eigenvalues[-1]) <= model.spec.ceiling):
            return None
        f = model.value(ps) / prob.v0
        if f <= f0 - _ARMIJO * alpha * max(pred, 0.0) and f < f0:
            return step, w, ps
        return ps.variance / prob.v0

    got = accept(d, 1.0)
    if isinstance(got, tuple):
        return got
    if isinstance(got, np.ndarray):
        soc = accept(correction(got), 1.0)
        if isinstance(soc, tuple):
            return soc
    alpha = 0.5
    while alpha >= _MIN_STEP:
        got = accept(alpha * d, alpha)
        if isinstance(got, tuple):
            return got
        alpha *= 0.5
    return None
