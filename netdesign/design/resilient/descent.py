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

import numpy as np

from netdesign.design.certify import _edge_inner, _fixed_inner
from netdesign.design.resilient.rows import ScenarioRow
from netdesign.design.resilient.scenarios import reduced_weights
from netdesign.design.riskmin.bound_certificate import _tangent
from netdesign.design.riskmin.bound_descent import minimise_max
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
    """An (approximate) minimiser of ``max_r h_r(w)`` of the scenario rows over box, budget and ceiling.

    :func:`netdesign.design.riskmin.bound_descent.minimise_max` on the rows' tangents: only proposes a
    point; the certificate is computed from the rows' tangents there by the caller.
    """

    def rows_at(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        const, coef, ok = row_tangents(rows, w, mu)
        return np.where(ok, const + coef @ w, 1e30), coef

    return minimise_max(spec, budget, rows_at, w_start, max_iter=max_iter, deadline=deadline)
