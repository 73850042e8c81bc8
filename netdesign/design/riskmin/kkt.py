r"""The local certificate of a risk-minimal design: its relative KKT residual.

At a local optimum of ``min_w max_j sigma_j^2`` (or ``sum_j sigma_j^2``) under the budget, the
bounds and ``lambda_n(L(w)) <= C`` there are multipliers ``mu`` on the simplex of the active
pairs (``mu = 1`` for ``mean``), ``nu >= 0`` of the budget, ``z >= 0`` of the active bounds and
``S >= 0`` on the eigenspace of the eigenvalues at the ceiling with

.. math:: r = \sum_j \mu_j \nabla\sigma_j^2 + \nu 1 - z_{lo} + z_{hi} + \mathrm{diag}(U S U^T) = 0 .

The residual reported is ``max(stationarity, complementarity, feasibility)``:

* stationarity ``min ||r||_inf / scale`` over the multipliers, with
  ``scale = max(||grad of the active pairs||_inf, value / W)``, ``value`` the objective in
  variance units and ``W = (B - fixed) / m`` the mean free weight: the first-order relative
  decrease of the objective available by moving one weight by ``W``. The second term keeps
  the scale from vanishing at interior optima, where every relevant eigenvalue sits at the
  argmin of ``F`` and every gradient is 0 (then the gradient alone would divide rounding
  noise by rounding noise: ``complete:10`` at budget 2000 had residual 0.16 at its proven
  global optimum);
* complementarity ``sum_j mu_j (max_i sigma_i^2 - sigma_j^2) / max_i sigma_i^2``;
* feasibility: relative violation of budget, bounds and ceiling.

:func:`kkt_residual` fits ``mu`` over the active pairs with their exact Jacobian rows (a small
conic programme; for small problems). :func:`kkt_residual_weighted` takes ``mu`` given (the
engine's multipliers, any number of pairs) and needs only the ``O(n^3)`` gradient of the
weighted sum; ``nu``, ``z`` and a diagonal ``S`` are fitted by an LP, which can only
overstate the residual.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import scipy.sparse
from scipy.optimize import linprog

from netdesign.design.riskmin.result import ACTIVE_RTOL, RiskObjective
from netdesign.design.solvers import CLARABEL_OPTIONS
from netdesign.design.spec import DesignSpec
from risk_core.sensitivity import PairSpectrum, VarianceGradient

__all__ = ["kkt_residual", "kkt_residual_weighted", "stationarity_scale"]


def stationarity_scale(spec: DesignSpec, budget: float, value: float, gradient_norm: float) -> float:
    """``max(gradient_norm, value / W)`` with ``W`` the mean free weight (module notes)."""
    unit = max(budget - spec.fixed_sum, 1e-300) / max(spec.m, 1)
    return max(gradient_norm, value / unit, 1e-300)


def _feasibility(spec: DesignSpec, w: np.ndarray, budget: float, lam_top: float) -> float:
    unit = max(budget - spec.fixed_sum, 1e-300) / max(spec.m, 1)
    return max(0.0, (float(w.sum()) + spec.fixed_sum - budget) / budget,
               float(np.max(spec.lower - w, initial=0.0)) / unit,
               float(np.max(w - spec.upper, initial=0.0)) / unit,
               (lam_top - spec.ceiling) / spec.ceiling)


def _active_sets(spec: DesignSpec, w: np.ndarray, budget: float) -> tuple[bool, np.ndarray, np.ndarray]:
    unit = max(budget - spec.fixed_sum, 1e-300) / max(spec.m, 1)
    budget_active = float(w.sum()) >= (budget - spec.fixed_sum) - ACTIVE_RTOL * unit
    low = np.flatnonzero(w <= spec.lower + ACTIVE_RTOL * unit)
    up = np.flatnonzero(np.isfinite(spec.upper) & (w >= spec.upper - ACTIVE_RTOL * unit))
    return budget_active, low, up


def _ceiling_vectors(spec: DesignSpec, lam: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``U`` (m, r): ``v_u - v_v`` of the eigenvectors with eigenvalue at the ceiling (r may be 0)."""
    top = np.flatnonzero(lam >= spec.ceiling * (1 - ACTIVE_RTOL))
    v = q[:, top]
    return v[spec.edges[:, 0]] - v[spec.edges[:, 1]]


def _cluster_directions(r: int) -> np.ndarray:
    """Unit vectors ``z`` (columns, r x k) whose ``z z^T`` generate the ceiling's ``S`` in the weighted residual.

    The coordinate vectors (a diagonal ``S``) and, for every two eigenvalues at the ceiling,
    ``cos(a) e_i + sin(a) e_j`` at ``a = k pi / 8``: a nonnegative combination of them is PSD, so the fitted
    ``S`` is feasible; at a cluster of two eigenvalues at the ceiling a diagonal ``S`` alone overstated the
    residual 3x (geometric:30:6:3 with a ceiling at 0.7 of its free optimum's ``lambda_n``).
    """
    cols = [np.eye(r)]
    for i in range(r):
        for j in range(i + 1, r):
            for a in np.arange(1, 8) * np.pi / 8:
                z = np.zeros((r, 1))
                z[i], z[j] = math.cos(a), math.sin(a)
                cols.append(z)
    return np.hstack(cols) if r else np.zeros((0, 0))


def kkt_residual(spec: DesignSpec, objective: RiskObjective, w: np.ndarray, vg: VarianceGradient,
                 budget: float) -> tuple[float, np.ndarray]:
    """Relative KKT residual at ``w`` with the multipliers fitted over the active pairs' Jacobian rows.

    Returns
    -------
    residual : float
        See the module notes (``inf`` if the conic programme fails).
    pair_weights : ndarray, shape (n-1,)
        The fitted ``mu`` (zero off the active pairs; ones for ``mean``).
    """
    import cvxpy as cp

    var, grad = vg.variance, vg.gradient
    m = spec.m
    mu_full = np.ones(spec.n - 1)
    if objective == "worst":
        active = np.flatnonzero(var >= var.max() * (1 - ACTIVE_RTOL))
        mu = cp.Variable(active.size, nonneg=True)
        scale = stationarity_scale(spec, budget, float(var.max()), float(np.abs(grad[active]).max()))
        terms, cons = [(grad[active] / scale).T @ mu], [cp.sum(mu) == 1]  # posed in relative units
        slack = (var.max() - var[active]) / var.max()
    else:
        gsum = grad.sum(axis=0)
        scale = stationarity_scale(spec, budget, float(var.sum()), float(np.abs(gsum).max()))
        terms, cons, slack = [gsum / scale], [], None
    budget_active, low, up = _active_sets(spec, w, budget)
    if budget_active:
        terms.append(cp.Variable(nonneg=True) * np.ones(m))
    for idx, sign in ((low, -1.0), (up, 1.0)):
        if idx.size:
            z = cp.Variable(idx.size, nonneg=True)
            sel = scipy.sparse.csr_matrix((np.ones(idx.size), (idx, np.arange(idx.size))), shape=(m, idx.size))
            terms.append(sign * (sel @ z))
    ub = _ceiling_vectors(spec, vg.eigenvalues, vg.eigenvectors)
    if ub.shape[1]:
        s_mat = cp.Variable((ub.shape[1], ub.shape[1]), PSD=True)
        # diag(ub S ub^T) is linear in S
        terms.append(cp.hstack([cp.sum(cp.multiply(np.outer(ub[e], ub[e]), s_mat)) for e in range(m)]))
    stat = cp.Problem(cp.Minimize(cp.norm(sum(terms), "inf")), cons)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            stat.solve(solver="CLARABEL", **CLARABEL_OPTIONS)
        stationarity = float(stat.value)
    except (cp.SolverError, TypeError):
        return math.inf, mu_full
    comp = 0.0
    if objective == "worst":
        mu_val = np.maximum(np.asarray(mu.value if mu.value is not None else np.ones(active.size)), 0.0)
        comp = float(mu_val @ slack)
        mu_full = np.zeros(spec.n - 1)
        mu_full[active] = mu_val / max(mu_val.sum(), 1e-300)
    feas = _feasibility(spec, w, budget, float(vg.eigenvalues[-1]))
    return max(stationarity, comp, feas), mu_full


def kkt_residual_weighted(spec: DesignSpec, objective: RiskObjective, w: np.ndarray, ps: PairSpectrum,
                          pair_weights: np.ndarray, budget: float) -> float:
    """Relative KKT residual at ``w`` for given pair multipliers ``mu`` (``O(n^3)``; module notes).

    ``nu``, the bound multipliers and ``S`` (nonnegative combinations of ``z z^T`` for the directions of
    :func:`_cluster_directions`) are fitted by an LP (HiGHS) minimising the stationarity residual; any
    other PSD ``S`` could only lower it.
    """
    var = ps.variance
    if not ps.finite:
        return math.inf
    mu = np.ones(spec.n - 1) if objective == "mean" else np.asarray(pair_weights, dtype=float)
    if not np.all(np.isfinite(mu)) or np.any(mu < 0) or mu.sum() <= 0:
        return math.inf  # no multipliers on the simplex: no KKT point (zero multipliers would make it look like one)
    if objective == "worst":
        mu = mu / mu.sum()
    g = ps.weighted_gradient(spec.edges, mu)
    value = float(var.max() if objective == "worst" else var.sum())
    comp = float(mu @ ((var.max() - var) / var.max())) if objective == "worst" else 0.0
    scale = stationarity_scale(spec, budget, value, float(np.abs(g).max()))
    budget_active, low, up = _active_sets(spec, w, budget)
    ub = _ceiling_vectors(spec, ps.eigenvalues, ps.eigenvectors)
    m = spec.m
    cols = [np.ones((m, 1)) if budget_active else np.zeros((m, 0)), (ub @ _cluster_directions(ub.shape[1])) ** 2]
    dense = np.hstack(cols)  # nu and the diagonal of S: nonnegative, added to g
    sel_lo = scipy.sparse.csr_matrix((-np.ones(low.size), (low, np.arange(low.size))), shape=(m, low.size))
    sel_hi = scipy.sparse.csr_matrix((np.ones(up.size), (up, np.arange(up.size))), shape=(m, up.size))
    a = scipy.sparse.hstack([scipy.sparse.csr_matrix(dense), sel_lo, sel_hi]).tocsr() / scale
    k = a.shape[1]
    t = scipy.sparse.csr_matrix(-np.ones((m, 1)))
    # -t <= g/scale + A x <= t, x >= 0: minimise t
    a_ub = scipy.sparse.vstack([scipy.sparse.hstack([a, t]), scipy.sparse.hstack([-a, t])]).tocsr()
    b_ub = np.r_[-g / scale, g / scale]
    c = np.r_[np.zeros(k), 1.0]
    res = linprog(c, A_ub=a_ub, b_ub=b_ub, bounds=[(0, None)] * (k + 1), method="highs")
    stationarity = float(res.x[-1]) if res.status == 0 else float(np.abs(g).max()) / scale
    feas = _feasibility(spec, w, budget, float(ps.eigenvalues[-1]))
    parts = (stationarity, comp, feas)
    return max(parts) if all(math.isfinite(x) for x in parts) else math.inf  # max() would skip a NaN
