r"""The rows of the resilient lower bound: aggregate minorants of one scenario's weighted pair variances.

A row ``r = (s, p)`` is the aggregate row of the risk lower bound
(:mod:`netdesign.design.riskmin.bound_rows`) built on the reduced spec of scenario ``s`` (its failed
link removed) at the reference design: a proven ``0 <= psi <= sqrt(F)`` on ``[ell, C]`` and an ``X``
with ``Z = sym(X P) >= 0``, so that ``sum_j p_j sigma_j^2(w; s) / c1 >= h_r(w)``, convex in ``w``. Its
tangent at any design is affine in the full free weights, with coefficient 0 on the failed edge.

``X``: the segment choice of the risk bound first; for the rows the bound's LP uses, also the ``X``
that maximises ``h_r`` at the reference (:func:`best_x`, a small SDP): in a failure scenario only the
pairs next to the failed link are active and their spectral measure is spread, where the segment
``X`` keeps about half of the scenario's variance (band:20:3) and the best ``X`` up to about 0.7.
Any ``X`` gives a valid row (re-checked by :func:`.bound_rows._row_from_x`); the SDP only proposes it.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from netdesign.design.certify import _edge_inner, _fixed_inner
from netdesign.design.resilient.scenarios import (
    Scenario,
    ScenarioSpectra,
    reduced_spec,
    reduced_weights,
)
from netdesign.design.riskmin.bound_certificate import _tangent
from netdesign.design.riskmin.bound_multipliers import FLOOR, with_floor
from netdesign.design.riskmin.bound_rows import _aggregate_parts, _row_from_x, _segment_x, spec_poles
from netdesign.design.spec import DesignSpec

__all__ = ["BEST_X_MAX_N", "BEST_X_PASSES", "BEST_X_ROWS", "ROW_RTOL", "ScenarioRow", "best_x", "improved_rows",
           "row_tangent", "scenario_rows"]

#: Scenarios whose worst variance is within this relative distance of the largest get rows.
ROW_RTOL = 0.2
#: Largest ``n`` for which the rows get the SDP ``X`` of :func:`best_x` (an ``(n-1) x (n-1)`` PSD block each).
BEST_X_MAX_N = 40
#: Per pass, at most this many rows (those the LP weights most, not improved yet) get it.
BEST_X_ROWS = 40
#: Passes of the improvement (each followed by the LP that weights the rows anew).
BEST_X_PASSES = 3


@dataclass(frozen=True, eq=False)
class ScenarioRow:
    """An aggregate row of one scenario on its reduced spec, with the data to rebuild it with another ``X``."""

    scenario: Scenario
    sub: DesignSpec
    row: object
    poles: np.ndarray
    agg: object
    xr: np.ndarray


def _variance_shape(ss: ScenarioSpectra, s: int) -> np.ndarray:
    """Pair weights ``(v_sj / max_j v_sj)^2`` of scenario ``s``, normalised (no floor)."""
    v = ss.variance[s] / ss.variance[s].max()
    return v**2 / float(np.sum(v**2))


def _pair_weightings(ss: ScenarioSpectra, s: int, pi: np.ndarray | None) -> list[np.ndarray]:
    """Pair weights tried for scenario ``s``: its multipliers, and a mix with ``(v_sj / max_j v_sj)^2``."""
    shape = _variance_shape(ss, s)
    if pi is None or pi[s].sum() <= 0:
        return [with_floor(shape, FLOOR)]
    mult = pi[s] / pi[s].sum()
    return [with_floor(mult, FLOOR), with_floor(0.5 * mult + 0.5 * shape, FLOOR)]


def scenario_rows(spec: DesignSpec, w0: np.ndarray, ss: ScenarioSpectra, pi: np.ndarray | None, grid,
                  ell: float) -> list[ScenarioRow]:
    """Rows with the segment ``X`` at ``w0`` for every scenario near the worst variance (``ROW_RTOL``)."""
    rows = []
    for s in np.flatnonzero(ss.variance.max(axis=1) >= (1.0 - ROW_RTOL) * ss.worst):
        sc: Scenario = ss.scenarios[s]
        sub, ws = reduced_spec(spec, sc), reduced_weights(w0, sc)
        poles = spec_poles(ss.eigenvalues[s], spec)
        for p in _pair_weightings(ss, int(s), pi):
            agg = _aggregate_parts(sub, ws, p, grid, poles, ell)
            if agg is None:
                continue
            xr = _segment_x(agg)
            row = _row_from_x(sub, agg, xr)
            if row is not None:
                rows.append(ScenarioRow(sc, sub, row, poles, agg, xr))
    return rows


def best_x(agg) -> np.ndarray | None:
    """The ``X`` (eigenbasis, need not be symmetric) maximising ``2 tr(psi Z) - tr(X P X^T)``, ``Z = sym(X P) >= 0``.

    One small SDP (Clarabel); None when it fails. Only proposes ``X``: the row is rebuilt and checked.
    """
    import cvxpy as cp

    k = agg.psi_d.size
    x = cp.Variable((k, k))
    half = np.linalg.cholesky(agg.pr + 1e-15 * np.eye(k))
    zs = (x @ agg.pr + (x @ agg.pr).T) / 2
    objective = 2 * cp.sum(cp.multiply(agg.psi_d, cp.diag(zs))) - cp.sum_squares(x @ half)
    problem = cp.Problem(cp.Maximize(objective), [zs >> 0])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            problem.solve(solver="CLARABEL")
    except (cp.error.SolverError, ValueError, ArithmeticError):
        return None
    return None if x.value is None else np.asarray(x.value, dtype=float)


def improved_rows(rows: list[ScenarioRow], which: np.ndarray, w0: np.ndarray) -> list[ScenarioRow]:
    """The rows ``which`` rebuilt with :func:`best_x` where it raises ``h_r(w0)`` (the others left out)."""
    out = []
    for i in which:
        r = rows[int(i)]
        xr = best_x(r.agg)
        if xr is None or r.agg.value(xr) <= r.agg.value(r.xr) * (1 + 1e-6):
            continue
        row = _row_from_x(r.sub, r.agg, xr)
        if row is not None:
            out.append(ScenarioRow(r.scenario, r.sub, row, r.poles, r.agg, xr))
    return out


def row_tangent(r: ScenarioRow, w: np.ndarray, mu: float) -> tuple[float, np.ndarray] | None:
    """``(const, coef)``: ``h_r(w') >= const + coef @ w'`` for every ``w'`` (full free weights; tangent at ``w``)."""
    ws = reduced_weights(w, r.scenario)
    lam = np.linalg.eigvalsh(r.sub.laplacian(ws))
    if lam[1] <= 1e-12 * max(1.0, float(lam[-1])):
        return None  # L_s(w) disconnected: M = L_s + mu 11^T / n is singular there
    alpha, kmat, lin = _tangent(r.sub, [r.row], r.poles, mu, np.ones(1), ws)
    coef = _edge_inner(r.sub, kmat) + lin
    if r.scenario.kind == "free":
        coef = np.insert(coef, r.scenario.index, 0.0)
    return alpha + _fixed_inner(r.sub, kmat), coef
