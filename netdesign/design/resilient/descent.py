r"""Second-order certificate of the resilient bound: minimise the convex scenario rows over the polytope.

The scenario rows ``h_r`` of :mod:`.rows` are convex in the free weights (where their scenario is
connected), and every one of them bounds ``R(w)^2 / c1`` from below for every feasible ``w`` with
``lambda_2(L_s(w)) >= ell``. So

.. math:: \min_w R(w)^2 / c_1 \;\ge\; \min_{w \in \text{box} \cap \text{budget}} \max_r h_r(w),

a smooth convex programme in epigraph form (``m + 1`` variables). The tangent certificate at the
reference design (:func:`.bound._combine`, cutting planes at the LP's minimisers) approaches its value
slowly: the LP jumps between vertices of the box and budget. Here SLSQP minimises ``max_r h_r`` from the
reference (gradients: the rows' tangents, one eigendecomposition per scenario per evaluation), and the
rows' tangents *at the minimiser found* join the cuts of the certificate. SLSQP only proposes the point:
the certified value is the weak-duality bound recomputed in numpy from the tangents (valid at any point
and for any row weights; an inexact minimiser only weakens it).

On band:20:3 at budget 60 the rows' minimum is 0.873 of ``R(w0)`` (sigma units), against 0.855 for the
tangent certificate at the reference: most of the resilient gap is in the rows themselves
(``docs/theory/resilient_bound.rst``).
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
import scipy.optimize

from netdesign.design.certify import _edge_inner, _fixed_inner
from netdesign.design.resilient.rows import ScenarioRow
from netdesign.design.resilient.scenarios import reduced_weights
from netdesign.design.riskmin.bound_certificate import _tangent
from netdesign.design.spec import DesignSpec

__all__ = ["MAX_ITER", "minimise_rows", "row_tangents"]

#: SLSQP iteration limit of the row minimisation (band:20:3 needs about 80).
MAX_ITER = 200


def row_tangents(rows: list[ScenarioRow], w: np.ndarray, mu: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(const, coef, ok)``: ``h_r(w') >= const[r] + coef[r] @ w'`` for every ``w'`` (tangent at ``w``).

    One eigendecomposition per scenario (the rows of a scenario share it); ``ok[r]`` is False where the
    scenario is disconnected at ``w`` (its row is infinite there and has no tangent).
    """
    m = w.size
    const, coef, ok = np.zeros(len(rows)), np.zeros((len(rows), m)), np.zeros(len(rows), dtype=bool)
    eigs: dict[tuple[str, int], tuple[np.ndarray, np.ndarray] | None] = {}
    for i, r in enumerate(rows):
        key = (r.scenario.kind, r.scenario.index)
        ws = reduced_weights(w, r.scenario)
        if key not in eigs:
            lam, q = np.linalg.eigh(r.sub.laplacian(ws))
            eigs[key] = None if lam[1] <= 1e-12 * max(1.0, float(lam[-1])) else (lam, q)
        if eigs[key] is None:
            continue
        alpha, kmat, lin = _tangent(r.sub, [r.row], r.poles, mu, np.ones(1), ws, eigs[key])
        g = _edge_inner(r.sub, kmat) + lin
        if r.scenario.kind == "free":
            g = np.insert(g, r.scenario.index, 0.0)
        const[i], coef[i], ok[i] = alpha + _fixed_inner(r.sub, kmat), g, True
    return const, coef, ok


def minimise_rows(spec: DesignSpec, budget: float, rows: list[ScenarioRow], mu: float, w_start: np.ndarray,
                  *, max_iter: int = MAX_ITER, deadline: float = math.inf) -> np.ndarray:
    """An (approximate) minimiser of ``max_r h_r(w)`` over box, budget and ceiling (SLSQP, epigraph form).

    Only proposes a point (clipped into the box and budget): the certificate is computed from the rows'
    tangents there by the caller. SLSQP stops at ``deadline`` (``time.perf_counter()``) with its last
    iterate: a tangent point like any other, only a weaker one.
    """
    m = spec.m
    lo, hi = spec.lower, spec.implied_upper(budget)
    room = budget - spec.fixed_sum
    scale_w = max(float(np.abs(w_start).max()), 1e-12)
    memo: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def at(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = x[:m].tobytes()
        if key not in memo:
            const, coef, ok = row_tangents(rows, x[:m] * scale_w, mu)
            vals = np.where(ok, const + coef @ (x[:m] * scale_w), 1e30)
            memo.clear()
            memo[key] = (vals, coef * scale_w)
        return memo[key]

    v0 = at(np.r_[w_start / scale_w, 0.0])[0]
    f0 = float(np.abs(v0[v0 < 1e30]).max(initial=1.0)) or 1.0
    u, v = spec.edges[:, 0], spec.edges[:, 1]

    def top(x: np.ndarray) -> tuple[float, np.ndarray]:
        """``(ceiling - lambda_n) / ceiling`` and its gradient (a simple top eigenvalue assumed: SLSQP only proposes)."""
        lam, q = np.linalg.eigh(spec.laplacian(x[:m] * scale_w))
        d = q[u, -1] - q[v, -1]
        return (spec.ceiling - float(lam[-1])) / spec.ceiling, np.r_[-(d * d) * scale_w / spec.ceiling, 0.0]

    cons = [
        {"type": "ineq", "fun": lambda x: room / scale_w - x[:m].sum(), "jac": lambda x: np.r_[-np.ones(m), 0.0]},
        {"type": "ineq", "fun": lambda x: top(x)[0], "jac": lambda x: top(x)[1]},
        {"type": "ineq", "fun": lambda x: x[m] - at(x)[0] / f0,
         "jac": lambda x: np.hstack([-at(x)[1] / f0, np.ones((len(rows), 1))])},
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
    w = np.clip(np.asarray(x[:m], dtype=float) * scale_w, lo, hi)
    if w.sum() > room and (w - lo).sum() > 0:
        w = lo + (w - lo) * max(room - lo.sum(), 0.0) / (w - lo).sum()
    return w
