r"""The best rows of the resilient bound, and the limit of their family.

The resilient certificate (:mod:`.bound`) combines rows ``h_{s,G,p}`` (scenario ``s``, the aggregate row
``2 tr(psi_s(L_s(w)) sym G) - tr(G P^{-1} G^T)`` of :mod:`netdesign.design.riskmin.bound_saddle`, ``sym G >= 0``,
``p`` on the simplex) with weights ``q`` on the simplex. With ``G'_s = q_s G_s``, ``p'_s = q_s p_s`` the
combination ``sum_s q_s h_{s, G_s, p_s}(w) = sum_s [2 tr(psi_s sym G'_s) - tr(G'_s P'^{-1}_s G'^T_s)]`` is jointly
concave in ``(G', p')`` (a perspective of the matrix-fractional function) and convex in ``w``; the feasible
``w`` are compact, so by Sion

.. math:: \max_{q, G, p} \min_w \sum_s q_s h_s(w) = \min_w \max_s B_s(w), \qquad
          B_s(w) = \max_{G, p} h_{s, G, p}(w):

the family's best certificate is the least, over feasible designs, of the best single row of the worst
scenario *at that design*. Two consequences, both used here:

* **Best rows** (:func:`best_row_rounds`): at a design ``w_k`` each scenario's best row (one small SDP, the
  saddle master of :func:`netdesign.design.riskmin.bound_saddle._master` with the single cut ``w_k``) is
  built and re-checked in numpy; the rows' maximum is minimised (:func:`.descent.minimise_rows`) to
  ``w_{k+1}``, and the rows' tangents at the reference and at every ``w_k`` join the cuts of the certificate.
  The solver only proposes rows and points: the certified value is recomputed in numpy by the caller.
* **The limit** (:func:`family_upper`): ``h_{s,G,p}(w) <= tr((psi_s(L_s) + D)^2 P) <= max_j |(F^{1/2}(L_s(w)) + D)
  e_j|^2`` for every ``D >= 0`` (``Z = sym G >= 0``; ``psi_s <= F^{1/2}``), so at any feasible ``w``,
  ``max_s min_{D >= 0} max_j |(F^{1/2}(L_s(w)) + D) e_j|^2`` bounds from above every certificate any rows of
  this family (any proven ``psi <= sqrt F``, any ``X``, pair and scenario weights, ceiling multiplier) can give.

Derivation and figures: ``docs/theory/resilient_bound.rst`` (section "The family's limit").
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np

import risk_core as rc
from netdesign.design.resilient.descent import minimise_rows
from netdesign.design.resilient.rows import ScenarioRow, _variance_shape
from netdesign.design.resilient.scenarios import (
    Scenario,
    ScenarioSpectra,
    reduced_spec,
    reduced_weights,
    scenario_spectra,
)
from netdesign.design.riskmin.bound_multipliers import FLOOR, with_floor
from netdesign.design.riskmin.bound_rows import _aggregate_parts, spec_poles
from netdesign.design.riskmin.bound_saddle import PAIR_FLOOR, _master, _psi_in_basis, _row_of
from netdesign.design.spec import DesignSpec

__all__ = ["BEST_ROW_MAX_N", "BEST_ROW_ROUNDS", "BEST_ROW_RTOL", "FamilyUpper", "best_row_rounds", "best_rows_at",
           "family_upper", "scenario_parts"]

#: Largest ``n`` for which the best rows are built (one SDP with an ``(n-1) x (n-1)`` PSD block per scenario).
BEST_ROW_MAX_N = 40
#: Rounds of :func:`best_row_rounds` by default. On band:20:3 (budget 60) the certified bound is 0.9094 / 0.9151 /
#: 0.9154 / 0.9157 of ``R*`` after 1 / 2 / 3 / 4 rounds (10-30 s a round at load 4), the family's limit at most 0.9166.
BEST_ROW_ROUNDS = 2
#: At each design, the scenarios whose worst variance is within this relative distance of the largest get a row.
BEST_ROW_RTOL = 0.3


@dataclass(frozen=True, eq=False)
class _Part:
    """What a scenario's best rows share: the reduced spec, the proven ``psi`` at the reference, pair coordinates."""

    scenario: Scenario
    sub: DesignSpec
    poles: np.ndarray
    agg: object
    coords: np.ndarray


def scenario_parts(spec: DesignSpec, w0: np.ndarray, ss: ScenarioSpectra, grid, ell: float,
                   which: np.ndarray | None = None) -> dict[int, _Part]:
    """Per scenario (all, or ``which``), a proven ``0 <= psi <= sqrt F`` on ``[ell, C]`` fitted at ``w0``.

    ``psi`` is fitted to the pair weights ``(v_sj / max_j v_sj)^2`` (floored) as in :func:`.rows.scenario_rows`;
    scenarios where no minorant is proven are left out.
    """
    out = {}
    for s in (range(len(ss.scenarios)) if which is None else which):
        sc = ss.scenarios[int(s)]
        sub, ws = reduced_spec(spec, sc), reduced_weights(w0, sc)
        poles = spec_poles(ss.eigenvalues[s], spec)
        agg = _aggregate_parts(sub, ws, with_floor(_variance_shape(ss, int(s)), FLOOR), grid, poles, ell)
        if agg is not None:
            out[int(s)] = _Part(sc, sub, poles, agg, agg.q_nz[1:, :] - agg.q_nz[:-1, :])
    return out


def best_rows_at(parts: dict[int, _Part], w: np.ndarray, which, scale: float) -> list[ScenarioRow]:
    """The best row ``argmax_{G,p} h_{s,G,p}(w)`` of every scenario in ``which`` (SDP proposal, rebuilt in numpy)."""
    root = math.sqrt(scale)
    out = []
    for s in which:
        part = parts.get(int(s))
        if part is None:
            continue
        mat = _psi_in_basis(part.sub, part.agg, reduced_weights(w, part.scenario)) / root
        got = _master(part.coords, [mat], PAIR_FLOOR, None, 0.0)
        if got is None:
            continue
        row = _row_of(part.sub, part.agg, part.coords, got[1], got[2], root)
        if row is not None:
            out.append(ScenarioRow(part.scenario, part.sub, row, part.poles, part.agg, None))
    return out


def best_row_rounds(spec: DesignSpec, budget: float, w0: np.ndarray, ss0: ScenarioSpectra, grid, ell: float,
                    mu: float, *, rounds: int = BEST_ROW_ROUNDS, deadline: float = math.inf
                    ) -> tuple[list[ScenarioRow], list[np.ndarray]]:
    """Alternate best rows and the minimiser of their maximum (module notes): ``(rows, points)``.

    ``points`` are ``w0`` and every minimiser found; the caller adds every row's tangent at every point to the
    cuts and certifies the combination in numpy. No round starts after ``deadline`` (``time.perf_counter()``).
    """
    scale = ss0.worst / ss0.c1
    scenarios = ss0.scenarios
    parts = scenario_parts(spec, w0, ss0, grid, ell)
    rows: list[ScenarioRow] = []
    points, w, ss = [w0], w0, ss0
    for _ in range(rounds):
        if time.perf_counter() >= deadline:
            break
        near = np.flatnonzero(ss.variance.max(axis=1) >= (1.0 - BEST_ROW_RTOL) * ss.worst)
        new = best_rows_at(parts, w, near, scale)
        if not new:
            break
        rows += new
        w = minimise_rows(spec, budget, rows, mu, w, deadline=max(deadline, time.perf_counter() + 5.0))
        points.append(w)
        ss = scenario_spectra(spec, w, scenarios)
        if not ss.finite:
            break
    return rows, points


@dataclass(frozen=True)
class FamilyUpper:
    """An upper bound on every certificate the resilient row family can give (:func:`family_upper`).

    Attributes
    ----------
    value : float
        ``sqrt(c1 max_s U_s)`` (sigma units): no construction from these rows certifies more.
    scenario_values : tuple of float
        ``sqrt(c1 U_s)`` per scenario (sigma units), ``U_s = max_j |(F^{1/2}(L_s(w)) + D_s) e_j|^2`` with the
        ``D_s >= 0`` proposed by an SDP and checked in numpy (its PSD projection).
    worst_scenario : str
        The label of the scenario attaining ``value``.
    design_value : float
        ``R(w)`` of the design used (sigma units).
    feasible : bool
        Whether the design is feasible (box, budget, nominal ceiling): only then is ``value`` a bound.
    lambda2_min : float
        The least ``lambda_2(L_s(w))`` over the scenarios: ``value`` bounds the rows whose proven ``psi <= sqrt F``
        holds down to it (those of :func:`netdesign.resilient_lower_bound` hold on ``[ell, C]``, its
        ``lambda2_split``).
    """

    value: float
    scenario_values: tuple[float, ...]
    worst_scenario: str
    design_value: float
    feasible: bool
    lambda2_min: float

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return rc.json_ready(dict(self.__dict__))


def _upper_of_scenario(values: np.ndarray, q: np.ndarray) -> float:
    """``min_{D >= 0} max_j |(F^{1/2} + D) c_j|^2`` (``/ c1`` units): an SDP's ``D``, evaluated exactly in numpy."""
    import cvxpy as cp

    coords = q[1:, 1:] - q[:-1, 1:]  # pairs x modes
    a = np.sqrt(values)
    k = a.size
    unit = math.sqrt(float((coords**2 @ values).max()))
    dv = cp.Variable((k, k), PSD=True)
    problem = cp.Problem(cp.Minimize(cp.max(cp.norm((np.diag(a / unit) + dv) @ coords.T, axis=0))))
    dm = np.zeros((k, k))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            problem.solve(solver="CLARABEL")
        if dv.value is not None:
            ev, vec = np.linalg.eigh(0.5 * (dv.value + dv.value.T) * unit)
            dm = (vec * np.clip(ev, 0.0, None)) @ vec.T
    except (cp.error.SolverError, ArithmeticError, ValueError):
        pass  # D = 0: the variance itself, still an upper bound
    return float((((np.diag(a) + dm) @ coords.T) ** 2).sum(axis=0).max())


def family_upper(spec: DesignSpec, budget: float, scenarios: tuple[Scenario, ...], weights: np.ndarray
                 ) -> FamilyUpper:
    """Upper bound, at the design ``weights``, on every certificate of the resilient row family (module notes).

    Parameters
    ----------
    spec : DesignSpec
    budget : float
    scenarios : tuple of Scenario
        All scenarios (:func:`.scenarios.failure_scenarios`): the bound is a maximum over them.
    weights : ndarray of shape (m,)
        Any feasible design; the least value over designs is the family's limit.

    Returns
    -------
    FamilyUpper

    Examples
    --------
    >>> from netdesign import make_spec
    >>> from netdesign.design.resilient.scenarios import failure_scenarios
    >>> from netdesign.design.riskmin.uniform import uniform_weights
    >>> spec = make_spec("cycle:5")
    >>> up = family_upper(spec, 10.0, failure_scenarios(spec), uniform_weights(spec, 10.0))
    >>> up.feasible, bool(0 < up.value <= up.design_value * (1 + 1e-9))
    (True, True)
    """
    w = np.asarray(weights, dtype=float)
    ss = scenario_spectra(spec, w, scenarios)
    if not ss.finite:
        raise rc.InvalidParameterError("weights must keep every scenario connected and stable, got a design "
                                       "that is disconnected or unstable in some scenario")
    lam_top = float(np.linalg.eigvalsh(spec.laplacian(w))[-1])
    tol = 1e-9 * max(1.0, budget)
    feasible = bool(np.all(w >= spec.lower - tol) and np.all(w <= spec.implied_upper(budget) + tol)
                    and w.sum() + spec.fixed_sum <= budget + tol and lam_top <= spec.ceiling * (1 + 1e-12))
    ups = np.array([_upper_of_scenario(ss.values[s], ss.eigenvectors[s]) for s in range(len(scenarios))])
    vals = np.sqrt(ss.c1 * np.minimum(ups, ss.variance.max(axis=1) / ss.c1))
    worst = int(np.argmax(vals))
    return FamilyUpper(float(vals[worst]), tuple(float(x) for x in vals), scenarios[worst].label,
                       math.sqrt(ss.worst), feasible, float(ss.eigenvalues[:, 1].min()))
