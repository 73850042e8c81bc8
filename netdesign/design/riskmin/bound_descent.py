r"""Second-order certificate of the risk lower bound: minimise the convex rows over the budget polytope.

A tangent certificate (:func:`.bound_certificate._certified_at` at the reference ``w0``) is only as
good as ``w0`` is a minimiser of the row. On candidates where adjacent vehicles are not linked the
rows that keep most of the objective at ``w0`` (the tangent-optimal ``X`` of :mod:`.bound_xsdp` with
a floor on the row value) are *not* minimised at ``w0``: on ``geometric:30:6:1`` (budget 180) the row
with ``h(w0) = 0.87`` of the objective has a tangent bound at ``w0`` of 0.44 but a minimum of 0.861
over the polytope. Every row

.. math:: h_r(w) = \mathrm{const}_r + g_r^\top w + \sum_i a_{ri}\,\mathrm{tr}(V_{ri}^\top M_i(w)^{-1} V_{ri})

is convex and smooth where ``lambda_2 > 0``, so ``min_w max_r h_r(w)`` over the box and budget is a
smooth convex programme (epigraph form) of ``m + 1`` variables (with the ceiling ``lambda_n(L(w)) <= C`` as a smooth constraint where the top
eigenvalue is simple); SLSQP solves it in numpy from ``w0`` (gradients ``<L_e, K>`` from the tangent of :mod:`.bound_certificate`, one
eigendecomposition per evaluation). The solver's answer is *not* the bound: the certificate is the
weak-duality bound of :func:`.bound_certificate._certified_at` re-computed at the minimiser found,
with row weights ``pi`` from a small LP (``max_pi min_w sum_r pi_r t_r(w)`` over the box and budget,
``t_r`` the tangent of row ``r`` there). It is valid for any point and any ``pi``; an inexact
minimiser only weakens it.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable

import numpy as np
import scipy.optimize

from netdesign.design.certify import _edge_inner, _fixed_inner
from netdesign.design.riskmin.bound_certificate import _certified_at, _tangent
from netdesign.design.riskmin.bound_rows import _Row
from netdesign.design.spec import DesignSpec

__all__ = ["minimise_max"]

#: SLSQP iteration limit of the row minimisation (``geometric:30:6:S`` needs 60-120).
MAX_ITER = 300


def _affine(spec: DesignSpec, rows: list[_Row], poles: np.ndarray, mu: float, w: np.ndarray,
            eig: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Values ``h_r(w)`` and gradients ``d h_r / d w`` (shape ``(R, m)``) of every row at ``w``."""
    vals = np.empty(len(rows))
    grads = np.empty((len(rows), spec.m))
    for t, r in enumerate(rows):
        alpha, kmat, lin = _tangent(spec, [r], poles, mu, np.ones(1), w, eig)
        grads[t] = _edge_inner(spec, kmat) + lin
        vals[t] = alpha + _fixed_inner(spec, kmat) + float(grads[t] @ w)
    return vals, grads


def _into_budget(spec: DesignSpec, budget: float, w: np.ndarray) -> np.ndarray:
    lo, hi = spec.lower, spec.implied_upper(budget)
    w = np.clip(w, lo, hi)
    room = budget - spec.fixed_sum
    if w.sum() > room and (w - lo).sum() > 0:
        w = lo + (w - lo) * max(room - lo.sum(), 0.0) / (w - lo).sum()
    return w


def minimise_max(spec: DesignSpec, budget: float, rows_at: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                 w_start: np.ndarray, *, max_iter: int = MAX_ITER, deadline: float = math.inf) -> np.ndarray:
    """An (approximate) minimiser of ``max_r h_r(w)`` over box, budget and ceiling (SLSQP, epigraph form).

    ``rows_at(w)`` gives the rows' values (``>= 1e30`` where a row is infinite) and gradients
    (shape ``(R, m)``). Only proposes a point (clipped into the box and budget): the bound is certified at it
    by the caller. SLSQP stops at ``deadline`` (``time.perf_counter()``) with its last iterate: a tangent
    point like any other, only a weaker one. Shared by the nominal and the resilient certificates.
    """
    m = spec.m
    lo, hi = spec.lower, spec.implied_upper(budget)
    room = budget - spec.fixed_sum
    scale_w = max(float(np.abs(w_start).max()), 1e-12)
    memo: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def at(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = x[:m].tobytes()
        if key not in memo:
            vals, grads = rows_at(x[:m] * scale_w)
            memo.clear()
            memo[key] = (vals, grads * scale_w)
        return memo[key]

    v0 = at(np.r_[w_start / scale_w, 0.0])[0]
    f0 = float(np.abs(v0[v0 < 1e30]).max(initial=1.0)) or 1.0
    u, v = spec.edges[:, 0], spec.edges[:, 1]

    def top(x: np.ndarray) -> tuple[float, np.ndarray]:
        """``(ceiling - lambda_n) / ceiling`` and its gradient (a simple top eigenvalue assumed: SLSQP only proposes)."""
        lam, q = np.linalg.eigh(spec.laplacian(x[:m] * scale_w))
        d = q[u, -1] - q[v, -1]
        return (spec.ceiling - float(lam[-1])) / spec.ceiling, np.r_[-(d * d) * scale_w / spec.ceiling, 0.0]

    nr = len(v0)
    cons = [
        {"type": "ineq", "fun": lambda x: room / scale_w - x[:m].sum(), "jac": lambda x: np.r_[-np.ones(m), 0.0]},
        {"type": "ineq", "fun": lambda x: top(x)[0], "jac": lambda x: top(x)[1]},
        {"type": "ineq", "fun": lambda x: x[m] - at(x)[0] / f0,
         "jac": lambda x: np.hstack([-at(x)[1] / f0, np.ones((nr, 1))])},
    ]
    bounds = list(zip(lo / scale_w, np.minimum(hi, room) / scale_w)) + [(None, None)]
    start = np.r_[w_start / scale_w, float(v0.max()) / f0]
    last = [start]

    def stop(x: np.ndarray) -> None:
        last[0] = np.array(x, dtype=float)
        if time.perf_counter() > deadline:
            raise StopIteration

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = scipy.optimize.minimize(lambda x: x[m], start, jac=lambda x: np.r_[np.zeros(m), 1.0], method="SLSQP",
                                      bounds=bounds, constraints=cons, callback=stop,
                                      options={"maxiter": max_iter, "ftol": 1e-12})
    x = res.x if res.x is not None and np.all(np.isfinite(res.x)) else last[0]
    return _into_budget(spec, budget, np.asarray(x[:m], dtype=float) * scale_w)


def minimise_rows(spec: DesignSpec, budget: float, rows: list[_Row], poles: np.ndarray, mu: float,
                  w_start: np.ndarray, max_iter: int = MAX_ITER) -> np.ndarray:
    """An (approximate) minimiser of ``max_r h_r(w)`` of the aggregate rows (:func:`minimise_max`).

    Only proposes a point: the bound is certified at it by :func:`certified_minimum`.
    """

    def rows_at(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        eig = np.linalg.eigh(spec.laplacian(w))
        if eig[0][1] <= 1e-9 * max(1.0, float(eig[0][-1])):  # disconnected: the rows are +inf there
            return np.full(len(rows), 1e30), np.zeros((len(rows), spec.m))
        return _affine(spec, rows, poles, mu, w, eig)

    return minimise_max(spec, budget, rows_at, w_start, max_iter=max_iter)


def row_weights(spec: DesignSpec, budget: float, rows: list[_Row], poles: np.ndarray, mu: float,
                w_at: np.ndarray) -> np.ndarray:
    """Row weights ``pi`` (simplex) maximising ``min_w sum_r pi_r t_r(w)`` over the box and budget (an LP).

    ``t_r`` is the tangent of row ``r`` at ``w_at``. Equal weights when the LP fails.
    """
    nr = len(rows)
    if nr == 1 or spec.m == 0:
        return np.ones(nr) / nr
    vals, grads = _affine(spec, rows, poles, mu, w_at, np.linalg.eigh(spec.laplacian(w_at)))
    const = vals - grads @ w_at
    lo, hi = spec.lower, spec.implied_upper(budget)
    room = budget - spec.fixed_sum
    m = spec.m
    # variables [pi (R), nu, s (m)]: max pi@const - nu room + lo@x + (hi - lo)@s, s <= 0, s <= x, x = grads^T pi + nu
    c = -np.r_[const + grads @ lo, -room + lo.sum(), hi - lo]
    a_ub = np.hstack([-grads.T, -np.ones((m, 1)), np.eye(m)])
    a_eq = np.r_[np.ones(nr), 0.0, np.zeros(m)][None, :]
    bounds = [(0, None)] * nr + [(0, None)] + [(None, 0)] * m
    res = scipy.optimize.linprog(c, A_ub=a_ub, b_ub=np.zeros(m), A_eq=a_eq, b_eq=[1.0], bounds=bounds,
                                 method="highs")
    if res.status != 0:
        return np.ones(nr) / nr
    pi = np.clip(res.x[:nr], 0.0, None)
    return pi / pi.sum() if pi.sum() > 0 else np.ones(nr) / nr


def certified_minimum(spec: DesignSpec, budget: float, rows: list[_Row], poles: np.ndarray, mu: float,
                      w_start: np.ndarray) -> tuple[float, np.ndarray]:
    """The certified bound (``/ c1`` units) of ``rows`` at the minimiser of their maximum, and that point.

    The larger of the combined certificate (LP weights) and each row's own, at the minimiser found
    and at ``w_start`` (valid for any point: module notes); ``-inf`` if neither is connected.
    """
    w_min = minimise_rows(spec, budget, rows, poles, mu, w_start)
    best, best_w = -np.inf, w_start
    for w in (w_min, w_start):
        if np.linalg.eigvalsh(spec.laplacian(w))[1] <= 1e-9:
            continue
        value = _certified_at(spec, budget, rows, poles, mu, w, row_weights(spec, budget, rows, poles, mu, w))
        if len(rows) > 1:
            value = max(value, max(_certified_at(spec, budget, [r], poles, mu, w) for r in rows))
        if value > best:
            best, best_w = value, w
    return best, best_w
