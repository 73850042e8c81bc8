r"""The exact finish where the ceiling binds or weights sit at their bounds: SQP in the weights themselves.

:mod:`netdesign.design.riskmin.minimax_sqp` steps in the variable of the budget-exact
parametrisation ``w = lower + R e^x / sum(e^x)``: it needs the budget spent, the ceiling far and
every weight positive (a zero weight is ``x = -inf`` and never revives). The ``lambda_2``-max start
of sparse candidate sets breaks all three (geometric:500:8:10, budget 5000: on the ceiling,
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
from netdesign.design.riskmin.result import KKT_TOL
from netdesign.design.riskmin.starts import LARGE_N
from netdesign.design.riskmin.uniform import into_ceiling
from risk_core.sensitivity import PairSpectrum

__all__ = ["CEILING_BAND", "SQP_ITER", "applies", "polish"]

#: SQP steps at most (geometric:500:8:10 from the ``lambda_2`` warm-up: 1.253226 after 48 steps, 1.25073 after 120,
#: 0.32 s a step on a quiet machine).
SQP_ITER = 120
#: Eigenvalues within this fraction below the ceiling are rows of the QP (at most _CEILING_ROWS of them).
CEILING_BAND = 0.02
_CEILING_ROWS = 12
#: Pairs with ``v_j`` below this fraction of the maximum are left out of the QP (the line search checks all): 0.5
#: up to LARGE_N vehicles, 0.8 above (geometric:500:8:10: the QPs 2x faster, 45 s of 88 s at 0.5; at geometric:20:6:4
#: 0.8 left out a pair that then stalled the steps).
_PAIR_FLOOR = (0.5, 0.8)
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
    """The linearisation at one point: pairs kept, their values and Jacobian, the ceiling's cuts and the budget row.

    The ceiling's rows are cuts of the first-order model of the top eigenvalues: with ``U`` the
    eigenvectors of the eigenvalues ``lambda_c`` within ``CEILING_BAND`` of ``C``, a step ``d`` moves them
    to the eigenvalues of ``diag(lambda_c) + U^T L(d) U`` (``L(d) = sum_e d_e b_e b_e^T``), and the model asks
    ``z^T (diag(lambda_c) + U^T L(d) U) z <= C`` for unit ``z``: linear in ``d`` with gradient
    ``((U z)_u - (U z)_v)^2``. The cuts start at the coordinate vectors (one row per eigenvalue); where the
    QP's step breaks the model, its top eigenvector is added (:func:`_solve`), so the multipliers
    ``sum_z s_z z z^T`` span the subgradient hull of a cluster of near-top eigenvalues.
    """

    def __init__(self, model: smooth.SmoothModel, w: np.ndarray, ps: PairSpectrum, v0: float) -> None:
        spec = model.spec
        self.w, self.ps, self.v0 = w, ps, v0
        self.ceiling = spec.ceiling
        self.v = ps.variance / v0
        floor = _PAIR_FLOOR[0] if spec.n <= LARGE_N else _PAIR_FLOOR[1]
        self.pairs = np.flatnonzero(self.v >= floor * float(self.v.max()))
        self.jac = ps.jacobian(spec.edges, self.pairs) / v0
        lam = ps.eigenvalues
        top = np.flatnonzero(lam >= (1.0 - CEILING_BAND) * spec.ceiling)[-_CEILING_ROWS:]
        self.top, self.lam_top = top, lam[top]
        q = ps.eigenvectors[:, top]
        self.bu = q[spec.edges[:, 0]] - q[spec.edges[:, 1]]  # (m, r): b_e^T U
        self.cuts: list[np.ndarray] = list(np.eye(top.size))
        self.unit = model.unit
        self.budget_value = (float(w.sum()) + spec.fixed_sum - model.budget) / model.unit

    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        """The ceiling's cuts and the budget row, and their values (all scaled: ``<= 0`` is feasible)."""
        z = np.array(self.cuts).reshape(len(self.cuts), self.top.size)
        ceil_rows = ((self.bu @ z.T) ** 2).T / self.ceiling
        ceil_values = ((z**2) @ self.lam_top - self.ceiling) / self.ceiling
        budget_row = np.full((1, self.w.size), 1.0 / self.unit)
        return np.vstack([ceil_rows, budget_row]), np.r_[ceil_values, self.budget_value]

    def model_top(self, d: np.ndarray) -> tuple[float, np.ndarray]:
        """The model's top eigenvalue after the step ``d`` and its eigenvector (in the cluster's basis)."""
        mat = np.diag(self.lam_top) + self.bu.T @ (d[:, None] * self.bu)
        lam, vec = np.linalg.eigh(0.5 * (mat + mat.T))
        return float(lam[-1]), vec[:, -1]

    def lagrangian_gradient(self, pair_weights: np.ndarray, hull: np.ndarray, bu: np.ndarray | None = None
                            ) -> np.ndarray:
        """Gradient in ``w`` of ``sum_j p_j v_j + tr(S U^T L(w) U) / C`` (``bu``: the ceiling's ``b_e^T U``, default
        this point's)."""
        bu = self.bu if bu is None else bu
        grad = self.jac.T @ pair_weights
        if hull.size:
            grad = grad + np.sum((bu @ hull) * bu, axis=1) / self.ceiling
        return grad

    def aligned_basis(self, old: _Rows, edges: np.ndarray) -> np.ndarray:
        """``b_e^T U R`` at this point for ``old``'s eigenvalue indices, ``R`` the rotation closest to ``old``'s ``U``
        (orthogonal Procrustes): the same cluster in the same basis, so the ceiling's Lagrangian term is one
        function at both points."""
        q_new = self.ps.eigenvectors[:, old.top]
        u, _, vt = np.linalg.svd(q_new.T @ old.ps.eigenvectors[:, old.top])
        q_new = q_new @ (u @ vt)
        return q_new[edges[:, 0]] - q_new[edges[:, 1]]


#: Cutting-plane rounds of the ceiling's model per QP.
_CUT_ROUNDS = 6


def _solve(hess: CompactHessian, rows: _Rows, lower: np.ndarray, upper: np.ndarray,
           pair_shift: np.ndarray | None = None, ceil_shift: float = 0.0) -> tuple[QPSolution, np.ndarray]:
    """The QP at ``rows`` (values shifted for a second-order correction), with cuts of the ceiling's model added
    until the step keeps the model's top eigenvalue under ``C`` (at most ``_CUT_ROUNDS`` rounds); the solution
    and the ceiling's multiplier ``S = sum_z s_z z z^T`` in the cluster's basis."""
    pv = rows.v[rows.pairs] if pair_shift is None else rows.v[rows.pairs] + pair_shift
    r_cut = len(rows.cuts)
    kept: tuple[QPSolution, np.ndarray] | None = None
    for _ in range(_CUT_ROUNDS):
        other, values = rows.rows()
        values[:len(rows.cuts)] += ceil_shift
        sol = minimax_qp(hess, rows.jac, pv, other, values, lower - rows.w, upper - rows.w)
        if rows.top.size == 0:
            return sol, np.zeros((0, 0))
        if not sol.converged and kept is not None:  # nearly parallel cuts: keep the last settled solution
            break
        z = np.array(rows.cuts)
        kept = sol, (z.T * sol.row_weights[:z.shape[0]]) @ z
        top, vec = rows.model_top(sol.step)
        if (top - rows.ceiling) / rows.ceiling + ceil_shift <= 1e-10:
            break
        rows.cuts.append(vec)
    del rows.cuts[r_cut:]  # the next QP at this point starts from the same cuts
    return kept


def _feasible(model: smooth.SmoothModel, w: np.ndarray, ps: PairSpectrum) -> tuple[np.ndarray, PairSpectrum]:
    """``w`` itself if under the ceiling and within the budget, else scaled into both (module notes)."""
    spec = model.spec
    top = float(ps.eigenvalues[-1])
    spent = float(w.sum()) + spec.fixed_sum
    if top <= spec.ceiling and spent <= model.budget:
        return w, ps
    if not model.fixed_lap.any() and not bool(np.any(spec.lower > 0)) and ps.finite:
        alpha = min(spec.ceiling * (1 - 1e-12) / top, (model.budget - spec.fixed_sum) / float(w.sum()))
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
    hess = CompactHessian(_MEMORY, max(float(np.abs(rows.jac).max(initial=0.0)), 1e-12) / (_FIRST_STEP * model.unit))
    p_full = model.soft_weights(ps, v0, 1e4)
    failures, message, reach = 0, f"SQP in the weights: {max_iter} steps", math.inf
    progress = _Progress()
    for it in range(max_iter):
        if time.perf_counter() > deadline:
            message = "time limit"
            break
        sol, hull = _solve(hess, rows, spec.lower, upper)
        length = float(np.abs(sol.step).max())
        first = min(1.0, reach / length) if length > 0 else 1.0
        step = _line_search(model, hess, rows, (sol, hull), spec.lower, upper, first)
        if step is None:
            failures += 1
            hess.reset()
            reach = math.inf
            if failures >= 2:
                message = "SQP in the weights: no descent (line search failed twice)"
                break
            continue
        failures = 0
        w_new, ps_new, (sol, hull), alpha = step
        # the line search's first trial next time: twice the length that worked (the full step once it works)
        reach = math.inf if alpha >= 1.0 else 2.0 * alpha * length
        new = _Rows(model, w_new, ps_new, v0)
        p_new = _align(sol.pair_weights, rows, new)
        grad_old = rows.lagrangian_gradient(sol.pair_weights, hull)
        grad_new = new.lagrangian_gradient(p_new, hull, new.aligned_basis(rows, spec.edges) if hull.size else None)
        hess.update(w_new - rows.w, grad_new - grad_old)
        if alpha < _RESET_BELOW:  # the model was far off: forget its curvature
            hess.reset()
        rows = new
        p_full = np.zeros(spec.n - 1)
        p_full[rows.pairs] = p_new
        kkt = kkt_residual_weighted(spec, "worst", rows.w, rows.ps, p_full, model.budget)
        progress.note(rows, p_full, kkt)
        if kkt <= tolerance:
            message = f"SQP in the weights: KKT residual at most {tolerance:.0e} after {it + 1} steps"
            break
        if it + 1 >= _RIVAL_STEPS and model.value(rows.ps) > rival:
            message = f"SQP in the weights: abandoned after {it + 1} steps above a finished start"
            break
        if progress.stalled():
            message = f"SQP in the weights: stalled after {it + 1} steps"
            break
    return progress.result(model, rows, p_full, message)


#: The finish stops when the last _STALL_STEPS steps lowered the objective by less than _STALL_RTOL (relative) in all,
#: once a point with a KKT residual at most KKT_TOL is known.
_STALL_STEPS = 5
_STALL_RTOL = 2e-5
#: Steps accepted at a shorter length than this reset the limited-memory Hessian.
_RESET_BELOW = 0.1


class _Progress:
    """The objective along the accepted points and the best one whose KKT residual is at most KKT_TOL."""

    def __init__(self) -> None:
        self.values: list[float] = []
        self.kkt_point: tuple[_Rows, np.ndarray, float] | None = None

    def note(self, rows: _Rows, pair_weights: np.ndarray, kkt: float) -> None:
        value = float(rows.ps.variance.max())
        self.values.append(value)
        if kkt <= KKT_TOL and (self.kkt_point is None or value < float(self.kkt_point[0].ps.variance.max())):
            self.kkt_point = (rows, pair_weights, kkt)

    def stalled(self) -> bool:
        v = self.values
        return (self.kkt_point is not None and len(v) > _STALL_STEPS
                and v[-1] >= v[-1 - _STALL_STEPS] * (1 - _STALL_RTOL))

    def result(self, model: smooth.SmoothModel, rows: _Rows, pair_weights: np.ndarray, message: str
               ) -> smooth.SmoothPoint:
        """The last point, or the best one with a KKT residual at most KKT_TOL where the last one's is above it (the
        steps after a KKT point can lower the objective a little and leave the multipliers poor: geometric:500:8:10)."""
        if self.kkt_point is not None and self.kkt_point[0] is not rows:
            last = kkt_residual_weighted(model.spec, "worst", rows.w, rows.ps, pair_weights, model.budget)
            if last > KKT_TOL:
                rows, pair_weights, kkt = self.kkt_point
                message += f"; returns the best point with KKT residual {kkt:.1e}"
        return smooth.SmoothPoint(rows.w, rows.ps, model.value(rows.ps), pair_weights, model.evaluations, message)


def _align(pair_weights: np.ndarray, old: _Rows, new: _Rows) -> np.ndarray:
    """The step's pair multipliers on the new point's pairs (matched by pair index; pairs new to the QP get 0)."""
    p = np.zeros(new.pairs.size)
    _, i_old, i_new = np.intersect1d(old.pairs, new.pairs, return_indices=True)
    p[i_new] = pair_weights[i_old]
    return p


def _line_search(model: smooth.SmoothModel, hess: CompactHessian, rows: _Rows, solved: tuple[QPSolution, np.ndarray],
                 lower: np.ndarray, upper: np.ndarray, first: float = 1.0
                 ) -> tuple[np.ndarray, PairSpectrum, tuple[QPSolution, np.ndarray], float] | None:
    """Armijo halving on the exact ``max_j v_j`` of the feasible point (after the second-order correction of a
    failed full step), from the step length ``first`` (below 1 where the last step needed halvings: the QP's
    Hessian underestimates the curvature along the ceiling, and the full steps of a stalled descent grow); the
    accepted weights, their spectrum, the QP solution (with its ceiling multiplier) whose step was taken and
    the step length ``alpha``."""
    sol = solved[0]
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

    if first >= 1.0:
        got = trial(sol.step, 1.0)
        if isinstance(got, tuple):
            return got[0], got[1], solved, 1.0
        if isinstance(got, PairSpectrum):  # the second-order correction from the values at the full step
            v_t = got.variance / rows.v0
            pair_shift = v_t[rows.pairs] - rows.v[rows.pairs] - rows.jac @ sol.step
            top, _ = rows.model_top(sol.step) if rows.top.size else (0.0, None)
            ceil_shift = max(0.0, float(got.eigenvalues[-1]) - top) / model.spec.ceiling if rows.top.size else 0.0
            soc = _solve(hess, rows, lower, upper, pair_shift, ceil_shift)
            got = trial(soc[0].step, 1.0)
            if isinstance(got, tuple):
                return got[0], got[1], soc, 1.0
        first = 0.5
    alpha = first
    while alpha >= _MIN_STEP * min(first, 1.0):
        got = trial(alpha * sol.step, alpha)
        if isinstance(got, tuple):
            return got[0], got[1], solved, alpha
        alpha *= 0.5
    return None
