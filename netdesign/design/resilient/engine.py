r"""The resilient local method: log-sum-exp over scenarios x pairs, L-BFGS-B, exact feasibility at the end.

The objective is ``R(w)^2 = max_s max_j v_sj`` with ``v_sj = sigma_j^2(w; s)`` over the scenarios of
:mod:`.scenarios` (no failure and every single failure). Like the risk-minimal engine
(:mod:`netdesign.design.riskmin.smooth`) it is replaced by the smoothing

.. math:: \phi_t(w) = \max v + \frac1t \log \sum_{s,j} e^{t (v_{sj} - \max v) / v_0},
          \qquad \nabla\phi_t = \sum_{s,j} \pi_{sj} \nabla v_{sj} / v_0,

with ``pi = softmax`` over all scenario-pair variances (overstating the maximum by at most
``log(S (n-1)) / t`` relatively), at rising temperatures ``t``, each stage L-BFGS-B warm-started at
the last. One evaluation costs one batched eigendecomposition of the ``S`` scenario Laplacians (the
nominal one among them gives the ceiling's top eigenpair), ``F`` and ``F'`` at their ``S (n - 1)``
eigenvalues from the certified expansion of :func:`risk_core.link_failures.covering_expansion` (relative
error about ``1e-10``, proven; the exact delay integral was three quarters of an evaluation) and, per
scenario with weight, one :meth:`risk_core.PairSpectrum.weighted_gradient`. Kept points are evaluated with
the exact integral (:func:`evaluate`).

Constraints: without finite upper bounds the budget is exact by ``w = lower + R a / sum(a)``,
``a = exp(x)``; otherwise ``w`` is bounded by L-BFGS-B and the budget is a quadratic penalty. The
nominal ceiling ``lambda_n(L(w)) <= C`` is the continuation of the risk-minimal engine: above it the
function is evaluated at ``w~ = lower + (C / lambda_n)(w - lower)`` plus ``(rho/2)(lambda_n / C - 1)^2``.
Every point kept is made exactly feasible (:func:`netdesign.design.riskmin.uniform.into_ceiling`) and
evaluated exactly; the soft-max weights of the last stage are the scenario-pair multipliers passed to
the lower bound.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from netdesign.design.resilient.scenarios import Scenario, ScenarioSpectra, scenario_spectra, spectra_from_eigen
from netdesign.design.riskmin.smooth import ceiling_continuation, lbfgsb
from netdesign.design.riskmin.uniform import into_ceiling
from netdesign.design.spec import DesignSpec

__all__ = ["TEMPERATURES", "ResilientModel", "ResilientPoint", "descend"]

#: Temperatures of the log-sum-exp stages, relative to the largest variance at the stage's start.
TEMPERATURES = (1e1, 1e2, 1e3, 1e4)
_RHO_BUDGET = 1e3


@dataclass
class ResilientPoint:
    """An exactly feasible point: free weights, its scenario spectra, ``R^2`` and the soft-max multipliers."""

    w: np.ndarray
    spectra: ScenarioSpectra
    value: float
    multipliers: np.ndarray
    evaluations: int


class ResilientModel:
    """Scenario spectra of one spec and budget, counted (one evaluation = ``S`` eigendecompositions)."""

    def __init__(self, spec: DesignSpec, scenarios: tuple[Scenario, ...], budget: float) -> None:
        self.spec, self.scenarios, self.budget = spec, scenarios, budget
        self.evaluations = 0
        self.unit = max(budget - spec.fixed_sum, 1e-12) / max(spec.m, 1)
        self.room = budget - spec.min_budget
        self.scaled = bool(np.all(np.isinf(spec.upper))) and self.room > 0

    def spectra(self, w: np.ndarray, *, expansion: bool = False) -> ScenarioSpectra:
        """The scenario spectra at ``w``; ``expansion``: ``F`` from the certified expansion (steering only)."""
        self.evaluations += 1
        return scenario_spectra(self.spec, w, self.scenarios, expansion=expansion)

    def scaled_spectra(self, ss: ScenarioSpectra, w: np.ndarray, factor: float) -> ScenarioSpectra:
        """The spectra at ``lower + factor (w - lower)``: the eigenvalues scaled when the Laplacians scale
        (no lower bounds, no fixed edges), else recomputed."""
        spec = self.spec
        if spec.fixed_edges.size == 0 and not np.any(spec.lower):
            return spectra_from_eigen(spec, self.scenarios, ss.eigenvalues * factor, ss.eigenvectors, expansion=True)
        return self.spectra(spec.lower + factor * (w - spec.lower), expansion=True)

    @staticmethod
    def soft_weights(ss: ScenarioSpectra, t: float) -> np.ndarray:
        """``softmax(t v / max v)`` over scenarios x pairs, shape (S, n-1), summing to 1."""
        v = ss.variance / ss.worst
        e = np.exp(t * (v - 1.0))
        return e / e.sum()

    def weights(self, x: np.ndarray) -> np.ndarray:
        if not self.scaled:
            return x * self.unit
        a = np.exp(np.clip(x - x.max(), -700.0, 0.0))
        return self.spec.lower + self.room * a / float(a.sum())

    def to_x(self, w: np.ndarray) -> np.ndarray:
        if not self.scaled:
            return w / self.unit
        a = np.maximum(w - self.spec.lower, 1e-12 * max(float((w - self.spec.lower).max()), 1e-300))
        return np.log(a / a.max())

    def bounds(self) -> list | None:
        if self.scaled:
            return None
        hi = np.minimum(self.spec.upper, self.spec.implied_upper(self.budget)) / self.unit
        return list(zip(self.spec.lower / self.unit, hi))

    def feasible(self, w: np.ndarray) -> np.ndarray:
        """``w`` clipped to the bounds and scaled into budget and ceiling (unchanged when feasible)."""
        return into_ceiling(self.spec, np.clip(w, self.spec.lower, self.spec.upper), self.budget)


class _Smoothed:
    """``phi_t(w(x))`` with the ceiling continuation and the budget penalty, and its gradient in ``x``."""

    def __init__(self, model: ResilientModel, v0: float, t: float) -> None:
        self.model, self.v0, self.t = model, v0, t

    def __call__(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        model, spec = self.model, self.model.spec
        w = model.weights(x)
        ss = model.spectra(w, expansion=True)  # scenario 0 is the nominal network: its top eigenpair too
        top, top_vec = float(ss.eigenvalues[0, -1]), ss.eigenvectors[0][:, -1]
        if top > spec.ceiling:
            ss = model.scaled_spectra(ss, w, spec.ceiling * (1 - 1e-12) / top)
        if not ss.finite:
            return 1e30, np.zeros_like(x)
        v = ss.variance / self.v0
        vmax = float(v.max())
        e = np.exp(self.t * (v - vmax))
        phi = vmax + math.log(float(e.sum())) / self.t
        grad = ss.weighted_gradient(spec, e / e.sum()) / self.v0
        if top > spec.ceiling:
            phi, grad = ceiling_continuation(spec, w, top, top_vec, phi, grad)
        if model.scaled:
            a = np.exp(np.clip(x - x.max(), -700.0, 0.0))
            total = float(a.sum())
            return phi, a * (model.room / total) * (grad - float(grad @ a) / total)
        grad = grad * model.unit
        room = model.budget - spec.fixed_sum
        excess_b = max(0.0, (float(w.sum()) - room) / room)
        return phi + 0.5 * _RHO_BUDGET * excess_b**2, grad + _RHO_BUDGET * excess_b * model.unit / room


def evaluate(model: ResilientModel, w: np.ndarray, t: float = TEMPERATURES[-1]) -> ResilientPoint:
    """The exactly feasible version of ``w`` with its spectra, ``R^2`` and soft-max multipliers at ``t``."""
    w = model.feasible(w)
    ss = model.spectra(w)
    value = ss.worst if ss.finite else math.inf
    mult = model.soft_weights(ss, t) if ss.finite else np.zeros_like(ss.variance)
    return ResilientPoint(w, ss, value, mult, model.evaluations)


def descend(model: ResilientModel, w0: np.ndarray, deadline: float, *,
            temperatures: tuple[float, ...] = TEMPERATURES, inner_iter: int = 30) -> ResilientPoint:
    """Log-sum-exp stages from the feasible ``w0``; the best exactly feasible point seen (never worse than ``w0``).

    Examples
    --------
    >>> from netdesign import make_spec
    >>> from netdesign.design.resilient.scenarios import failure_scenarios
    >>> from netdesign.design.riskmin.uniform import uniform_weights
    >>> spec = make_spec("band:5:2")
    >>> model = ResilientModel(spec, failure_scenarios(spec), 8.0)
    >>> w0 = uniform_weights(spec, 8.0)
    >>> pt = descend(model, w0, float("inf"), temperatures=(1e1, 1e3), inner_iter=5)
    >>> bool(pt.value < evaluate(model, w0).value), round(float(pt.multipliers.sum()), 12)
    (True, 1.0)
    """
    best = evaluate(model, w0, temperatures[-1])
    x = model.to_x(best.w)
    for t in temperatures:
        if time.perf_counter() > deadline:
            break
        x = lbfgsb(_Smoothed(model, best.value, t), x, model.bounds(), inner_iter, deadline)
        pt = evaluate(model, model.weights(x), temperatures[-1])
        if pt.value < best.value:
            best = pt
        x = model.to_x(best.w)
    best.evaluations = model.evaluations
    return best
