r"""The scalable local method: a smoothed maximum, an augmented Lagrangian and L-BFGS-B.

Every step costs one dense eigendecomposition of ``L(w)`` and one gradient of a weighted
sum of pair variances (:meth:`risk_core.PairSpectrum.weighted_gradient`, ``O(n^3)``), never
the ``O(n^3 m)`` Jacobian: the worst-pair objective ``max_j v_j`` (``v_j = sigma_j^2 / v_0``)
is replaced by its log-sum-exp smoothing

.. math:: \phi_t(w) = \max_j v_j + \frac1t \log \sum_j e^{t (v_j - \max_i v_i)},
          \qquad \nabla \phi_t = \sum_j p_j \nabla v_j,\quad p = \mathrm{softmax}(t v),

which overstates the maximum by at most ``log(n - 1) / t`` and whose gradient is the weighted
gradient with the soft-max weights ``p`` (the active pairs weighted by their multipliers). The
temperature rises (``t = 1e2 .. 1e4`` in units of the current maximum), each stage warm-started
at the last. The box bounds are L-BFGS-B's own; the budget and the ceiling enter an
augmented Lagrangian (the budget as one constraint, the ceiling as one constraint per top
eigenvalue ``lambda_k(L(w)) <= C`` with gradient ``(q_ku - q_kv)^2``), with the usual
multiplier updates between L-BFGS-B runs. The last point is made exactly feasible by
:func:`netdesign.design.riskmin.uniform.into_ceiling` (a scaling of the weights above their
lower bounds into budget and ceiling). The objective ``mean`` (``sum_j v_j``) needs no
smoothing. The soft-max weights of the last point are the design's pair multipliers (on the
simplex; passed to the lower bound and to the KKT residual).

The smoothing only steers the search: every reported sigma is re-evaluated exactly.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from netdesign.design.riskmin.kkt import kkt_residual_weighted
from netdesign.design.riskmin.result import RiskObjective
from netdesign.design.riskmin.uniform import into_ceiling
from netdesign.design.spec import DesignSpec
from risk_core.sensitivity import PairSpectrum, pair_spectrum, scaled_pair_spectrum

__all__ = ["INNER_ITER", "TEMPERATURES", "SmoothModel", "SmoothPoint", "descend", "minimize_weighted"]

#: Temperatures of the log-sum-exp stages, relative to the maximum variance at the stage's start.
TEMPERATURES = (1e1, 1e2, 1e3, 1e4)
#: Augmented-Lagrangian rounds per temperature and L-BFGS-B iterations per round.
_AL_ROUNDS = 4
INNER_ITER = 20
#: The first L-BFGS-B step of a run moves a weight by about this fraction of the mean weight.
_FIRST_STEP = 0.1
#: L-BFGS-B memory (pairs of steps kept).
_MAXCOR = 20
#: Weight of the quadratic continuation above the ceiling.
_RHO_CEILING = 10.0
#: Relative violation of budget or ceiling below which an AL round ends the stage.
_FEAS_TOL = 1e-7


@dataclass
class SmoothPoint:
    """A point of the smooth descent: weights, its exact spectrum, value (variance units), multipliers."""

    w: np.ndarray
    ps: PairSpectrum
    value: float
    pair_weights: np.ndarray
    evaluations: int
    message: str


class SmoothModel:
    """Pair spectra of one spec, counted (every evaluation is one dense eigendecomposition)."""

    def __init__(self, spec: DesignSpec, objective: RiskObjective, budget: float) -> None:
        self.spec, self.objective, self.budget = spec, objective, budget
        p = spec.params
        self._kw = {"tau": p.tau, "beta": p.beta, "g": p.g}
        self.fixed_lap = spec.laplacian(np.zeros(spec.m))
        self.evaluations = 0
        self.unit = max(budget - spec.fixed_sum, 1e-12) / max(spec.m, 1)

    def spectrum(self, w: np.ndarray) -> PairSpectrum:
        self.evaluations += 1
        return pair_spectrum(self.spec.n, self.spec.edges, np.maximum(w, 0.0), extra_laplacian=self.fixed_lap,
                             **self._kw)

    def scaled(self, ps: PairSpectrum, w_scaled: np.ndarray, alpha: float) -> PairSpectrum:
        """The spectrum at ``w_scaled = lower + alpha (w - lower)`` from ``ps`` at ``w``: ``L`` scales by ``alpha``
        when nothing is fixed and the lower bounds are 0 (no eigendecomposition), else a fresh one."""
        if self.fixed_lap.any() or bool(np.any(self.spec.lower > 0)) or not ps.finite:
            return self.spectrum(w_scaled)
        return scaled_pair_spectrum(ps, alpha, **self._kw)

    def value(self, ps: PairSpectrum) -> float:
        """The exact objective in variance units: ``max_j sigma_j^2`` or ``sum_j sigma_j^2``."""
        return float(ps.variance.max() if self.objective == "worst" else ps.variance.sum())

    def soft_weights(self, ps: PairSpectrum, v0: float, t: float) -> np.ndarray:
        """The soft-max pair weights at temperature ``t`` (ones for ``mean``)."""
        if self.objective == "mean":
            return np.ones(self.spec.n - 1)
        z = t * (ps.variance - ps.variance.max()) / v0
        e = np.exp(z)
        return e / e.sum()


class _Lagrangian:
    """``phi_t(w(x))`` plus the budget's augmented-Lagrangian term, in the scaled variable ``x``, with gradient.

    ``w(x)`` is ``x W`` (free mode; the budget in the augmented Lagrangian) or
    ``lower + R a / sum(a)`` with ``a = exp(x)`` (scaled mode: the budget exact, no bounds
    left). Above the
    ceiling the function is continued by ``phi_t(w~) + (rho_c / 2) (lambda_n / C - 1)^2`` at
    ``w~ = lower + (C / lambda_n)(w - lower)`` (on the ceiling when ``lower = 0`` and nothing is
    fixed): continuous across the ceiling, larger outside than at the feasible ``w~``, and
    finite where ``w`` itself is unstable, so the line searches never meet an infinite value.
    """

    def __init__(self, model: SmoothModel, v0: float, t: float, nu: float, rho: float, scaled: bool) -> None:
        self.model, self.v0, self.t, self.nu, self.rho, self.scaled = model, v0, t, nu, rho, scaled
        self.room_above = model.budget - model.spec.min_budget
        self.last: tuple[bytes, PairSpectrum, np.ndarray, PairSpectrum] | None = None

    @staticmethod
    def _a(x: np.ndarray) -> np.ndarray:
        return np.exp(np.clip(x - x.max(), -700.0, 0.0))

    def weights(self, x: np.ndarray) -> np.ndarray:
        model, spec = self.model, self.model.spec
        if not self.scaled:
            return x * model.unit
        a = self._a(x)
        return spec.lower + self.room_above * a / float(a.sum())

    def spectra(self, x: np.ndarray) -> tuple[PairSpectrum, np.ndarray, PairSpectrum]:
        """Spectrum at ``w(x)``, the point evaluated (``w`` or the ceiling's ``w~``) and its spectrum."""
        if self.last is None or self.last[0] != x.tobytes():
            spec = self.model.spec
            w = self.weights(x)
            ps_w = self.model.spectrum(w)
            top = float(ps_w.eigenvalues[-1])
            if top > spec.ceiling:
                alpha = spec.ceiling * (1 - 1e-12) / top
                wt = spec.lower + alpha * (w - spec.lower)
                self.last = (x.tobytes(), ps_w, wt, self.model.scaled(ps_w, wt, alpha))
            else:
                self.last = (x.tobytes(), ps_w, w, ps_w)
        return self.last[1:]

    def ps(self, x: np.ndarray) -> PairSpectrum:
        return self.spectra(x)[2]

    def _smooth(self, ps: PairSpectrum) -> tuple[float, np.ndarray]:
        """``phi_t`` and its gradient in ``w`` at a finite spectrum."""
        v = ps.variance / self.v0
        if self.model.objective == "worst":
            top = float(v.max())
            e = np.exp(self.t * (v - top))
            phi, p = top + math.log(e.sum()) / self.t, e / e.sum()
        else:
            phi, p = float(v.sum()), np.ones(v.size)
        return phi, ps.weighted_gradient(self.model.spec.edges, p) / self.v0

    def __call__(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        model, spec = self.model, self.model.spec
        ps_w, wt, ps = self.spectra(x)
        if not ps.finite:
            return 1e30, np.zeros_like(x)
        phi, grad = self._smooth(ps)
        top = float(ps_w.eigenvalues[-1])
        if top > spec.ceiling:  # the continuation above the ceiling (class notes)
            phi, grad = ceiling_continuation(spec, self.weights(x), top, ps_w.eigenvectors[:, -1], phi, grad)
        if self.scaled:  # chain rule through w = lower + R a / sum(a), a = exp(T x)
            a = self._a(x)
            total = float(a.sum())
            grad = a * (self.room_above / total) * (grad - float(grad @ a) / total)
        else:
            grad = grad * model.unit
            room = model.budget - spec.fixed_sum
            c_b = (float(x.sum()) * model.unit - room) / room
            s_b = max(0.0, c_b + self.nu / self.rho)
            phi += 0.5 * self.rho * s_b**2
            grad = grad + self.rho * s_b * model.unit / room
        return phi, grad

    def budget_violation(self, x: np.ndarray) -> float:
        if self.scaled:
            return 0.0
        room = self.model.budget - self.model.spec.fixed_sum
        return (float(x.sum()) * self.model.unit - room) / room


def ceiling_continuation(spec: DesignSpec, w: np.ndarray, top: float, vec: np.ndarray, phi: float,
                         grad: np.ndarray) -> tuple[float, np.ndarray]:
    """``phi`` and its gradient in ``w`` continued above the ceiling (``lambda_n(L(w)) = top > C``).

    ``phi`` and ``grad`` are taken at ``w~ = lower + alpha (w - lower)``, ``alpha = C (1 - 1e-12) / top``
    (on the ceiling); the chain rule through ``alpha`` (``d top / d w_e = (vec_u - vec_v)^2``) and the
    penalty ``_RHO_CEILING / 2 (top / C - 1)^2`` are added.
    """
    d2 = (vec[spec.edges[:, 0]] - vec[spec.edges[:, 1]]) ** 2
    alpha = spec.ceiling * (1 - 1e-12) / top
    grad = alpha * grad - float(grad @ (w - spec.lower)) * alpha / top * d2
    excess = top / spec.ceiling - 1.0
    return phi + 0.5 * _RHO_CEILING * excess**2, grad + _RHO_CEILING * excess * d2 / spec.ceiling


def lbfgsb(fun: Callable[[np.ndarray], tuple[float, np.ndarray]], x0: np.ndarray, bounds: list | None, maxiter: int,
           deadline: float, halt: Callable[[np.ndarray], bool] | None = None) -> np.ndarray:
    """L-BFGS-B from ``x0`` on ``fun`` scaled so that its first step moves a weight by ~10 % of the mean weight.

    (L-BFGS-B's first step is ``-gradient`` projected on the box: with the unscaled function it
    jumps to the bounds wherever the variances are steep, e.g. near the stability boundary.)
    """
    f0, g0 = fun(x0)
    scale = max(float(np.abs(g0).max()) / _FIRST_STEP, 1e-300) if math.isfinite(f0) and f0 < 1e30 else 1.0

    def scaled(x: np.ndarray) -> tuple[float, np.ndarray]:
        f, g = fun(x)
        return f / scale, g / scale

    def stop(x: np.ndarray) -> None:
        if time.perf_counter() > deadline or (halt is not None and halt(x)):
            raise StopIteration

    with np.errstate(all="ignore"):
        res = minimize(scaled, x0, jac=True, method="L-BFGS-B", bounds=bounds, callback=stop,
                       options={"maxiter": maxiter, "maxcor": _MAXCOR, "ftol": 1e-15, "gtol": 1e-12})
    return np.asarray(res.x)


def descend(model: SmoothModel, w0: np.ndarray, deadline: float, *, temperatures: tuple[float, ...] = TEMPERATURES,
            inner_iter: int = INNER_ITER, rounds: int = _AL_ROUNDS, tolerance: float | None = None,
            spend: bool = False) -> SmoothPoint:
    """Descend from the feasible ``w0``: log-sum-exp stages, each an augmented Lagrangian of L-BFGS-B runs.

    Without finite upper bounds the budget is kept exact by the parametrisation
    ``w = lower + R a / sum(a)`` (``R`` the budget above the lower bounds); where the budget
    does not bind (spending it all would raise the objective) the weights are free and the
    budget joins the augmented Lagrangian. Returns the best exactly feasible point seen
    (never worse than ``w0``).

    ``spend``: start in the budget-exact parametrisation even where ``w0`` leaves budget unspent
    (:func:`start_variable`; a start scaled down into the ceiling) instead of the augmented Lagrangian
    of the budget. Where spending the budget raises the objective the descent still switches to the
    augmented Lagrangian after the first run. (Not the engine's default: from the ``lambda_2`` start of
    geometric:500:8:10, on the ceiling, the continuation's line searches took 7 evaluations a step.)

    ``tolerance``: stop after the first stage whose best point has a relative KKT residual
    (:func:`netdesign.design.riskmin.kkt.kkt_residual_weighted`, with that stage's soft-max
    weights as the multipliers) at most this; default: run every stage.

    Examples
    --------
    >>> from netdesign import make_spec
    >>> from netdesign.design.riskmin.uniform import uniform_weights
    >>> spec = make_spec("band:6:2")
    >>> model = SmoothModel(spec, "worst", 10.0)
    >>> w0 = uniform_weights(spec, 10.0)
    >>> pt = descend(model, w0, float("inf"))
    >>> bool(pt.value < model.value(model.spectrum(w0))), round(float(pt.pair_weights.sum()), 12)
    (True, 1.0)
    """
    spec, unit = model.spec, model.unit
    scaled, x = start_variable(model, w0, spend=spend)
    ps0 = model.spectrum(w0)
    best = (w0.copy(), ps0, model.value(ps0))
    nu, rho = 0.0, 10.0
    message = "smooth descent: all stages done"
    t_last = temperatures[-1]
    for t in temperatures:
        v0 = best[2]
        for _ in range(rounds):
            if time.perf_counter() > deadline:
                message = "time limit"
                break
            fun = _Lagrangian(model, v0, t, nu, rho, scaled)
            x = lbfgsb(fun, x, _bounds(spec, model, scaled), inner_iter, deadline)
            c_b = fun.budget_violation(x)
            best = _keep_best(model, fun, x, best)
            if scaled and _budget_slack(fun, x):  # spending the whole budget raises the objective
                scaled, x = False, fun.weights(x) / unit
                continue
            nu = max(0.0, nu + rho * c_b)
            if c_b <= _FEAS_TOL:
                break
            rho = min(rho * 10.0, 1e8)
        if message == "time limit":
            break
        if tolerance is not None and best[1].finite:
            p = model.soft_weights(best[1], best[2], t)
            kkt = kkt_residual_weighted(spec, model.objective, best[0], best[1], p, model.budget)
            if kkt <= tolerance:
                message, t_last = f"smooth descent: KKT residual {kkt:.1e} after the stage at temperature {t:g}", t
                break
    p = model.soft_weights(best[1], best[2], t_last)
    return SmoothPoint(best[0], best[1], best[2], p, model.evaluations, message)


def start_variable(model: SmoothModel, w0: np.ndarray, *, spend: bool = False) -> tuple[bool, np.ndarray]:
    """Whether the budget is kept exact by the parametrisation (``scaled``), and the variable ``x`` of ``w0``.

    Scaled (``w = lower + R a / sum(a)``, ``a = exp(x)``) without finite upper bounds when ``w0``
    spends the budget (or always, with ``spend``: ``x`` is then that of ``w0`` scaled above its lower
    bounds to spend it, which the continuation maps back onto the ceiling if it crosses it); else
    ``x = w0 / W`` and the budget enters the augmented Lagrangian.
    """
    spec = model.spec
    room_above = model.budget - spec.min_budget
    spent = spend or float(w0.sum()) + spec.fixed_sum >= model.budget * (1 - 1e-9)
    scaled = bool(np.all(np.isinf(spec.upper))) and room_above > 0 and spent and float((w0 - spec.lower).sum()) > 0
    if not scaled:
        return False, w0 / model.unit
    a0 = w0 - spec.lower
    return True, np.log(np.maximum(a0, 1e-12 * float(a0.max())) / float(a0.max()))


def _bounds(spec: DesignSpec, model: SmoothModel, scaled: bool) -> list | None:
    if scaled:
        return None
    hi = np.minimum(spec.upper, spec.implied_upper(model.budget)) / model.unit
    return list(zip(spec.lower / model.unit, np.where(np.isfinite(hi), hi, None)))


def _budget_slack(fun: _Lagrangian, x: np.ndarray) -> bool:
    """Whether scaling the weights above their lower bounds down would lower the objective (first order)."""
    _, w, ps = fun.spectra(x)
    if not ps.finite:
        return False
    p = fun.model.soft_weights(ps, float(ps.variance.max()), fun.t)
    g = ps.weighted_gradient(fun.model.spec.edges, p)
    return float(g @ (w - fun.model.spec.lower)) > 0.0


def _keep_best(model: SmoothModel, fun: _Lagrangian, x: np.ndarray,
               best: tuple[np.ndarray, PairSpectrum, float]) -> tuple[np.ndarray, PairSpectrum, float]:
    """The exactly feasible version of ``w(x)`` (into budget and ceiling if needed) if it beats ``best``."""
    spec = model.spec
    _, w, ps = fun.spectra(x)
    feasible = (ps.finite and float(w.sum()) + spec.fixed_sum <= model.budget and float(ps.eigenvalues[-1]) <= spec.ceiling
                and bool(np.all(w >= spec.lower)) and bool(np.all(w <= spec.upper)))
    if not feasible:
        w = into_ceiling(spec, np.clip(w, spec.lower, spec.upper), model.budget)
        ps = model.spectrum(w)
    value = model.value(ps) if ps.finite else math.inf
    return (w, ps, value) if value < best[2] else best



#: The largest ``max_j sigma_j^2`` :func:`minimize_weighted` accepts relative to its start's (at poor multipliers
#: the weighted sum moves the budget to a few pairs and leaves the rest loose).
_WEIGHTED_DRIFT = 1.1


class _WeightedSum(_Lagrangian):
    """``sum_j p_j v_j(w(x))`` for fixed pair weights ``p`` (the Lagrangian of the worst-pair problem), with gradient."""

    def __init__(self, model: SmoothModel, v0: float, pair_weights: np.ndarray) -> None:
        super().__init__(model, v0, 1.0, 0.0, 10.0, True)
        self.p = pair_weights

    def _smooth(self, ps: PairSpectrum) -> tuple[float, np.ndarray]:
        return float(self.p @ ps.variance) / self.v0, ps.weighted_gradient(self.model.spec.edges, self.p) / self.v0


def minimize_weighted(model: SmoothModel, w0: np.ndarray, pair_weights: np.ndarray, deadline: float, *,
                      iterations: int = INNER_ITER) -> tuple[np.ndarray, PairSpectrum]:
    r"""A few L-BFGS-B steps on ``sum_j p_j sigma_j^2(w)`` from ``w0`` (budget exact), for fixed ``p``.

    At the multipliers ``p`` of a local minimax point the minimiser of this smooth weighted sum is
    where the certified lower bound is tight (its value is the Lagrangian dual function at ``p``,
    a lower bound on the minimax for convex problems): the bound's tangent certificate loses about
    ``m`` times the relative stationarity residual at its reference, so it is taken here rather than
    at the minimax point itself, whose residual is that of the minimax descent (band:300:5,
    budget 3000: gap 4.2 % at the minimax point, 0.67 % after 40 steps). Only the parametrisation
    with the budget exact is used; where it does not apply (finite upper bounds, budget not spent)
    ``w0`` is returned. The steps stop at the last iterate before ``max_j sigma_j^2`` exceeds 1.1 times
    its value at ``w0`` (at poor multipliers the weighted sum moves the budget to a few pairs: band:1000:5
    with the multipliers of a residual-8e-4 point went from 0.128 to 0.359 in sigma). The returned point is
    exactly feasible.

    Returns
    -------
    w : ndarray, shape (m,)
    ps : PairSpectrum
        Its spectrum.

    Examples
    --------
    >>> from netdesign import make_spec
    >>> from netdesign.design.riskmin.uniform import uniform_weights
    >>> spec = make_spec("band:8:2")
    >>> model = SmoothModel(spec, "worst", 12.0)
    >>> w0 = uniform_weights(spec, 12.0)
    >>> p = np.full(spec.n - 1, 1.0 / (spec.n - 1))
    >>> w, ps = minimize_weighted(model, w0, p, float("inf"), iterations=10)
    >>> bool(p @ ps.variance <= p @ model.spectrum(w0).variance), bool(abs(w.sum() - 12.0) < 1e-9)
    (True, True)
    """
    spec = model.spec
    room_above = model.budget - spec.min_budget
    spent = float(w0.sum()) + spec.fixed_sum >= model.budget * (1 - 1e-9)
    ps0 = model.spectrum(w0)
    if not (np.all(np.isinf(spec.upper)) and room_above > 0 and spent and ps0.finite):
        return w0, ps0
    p = np.asarray(pair_weights, dtype=float)
    p = p / p.sum()
    fun = _WeightedSum(model, float(ps0.variance.max()), p)
    a0 = w0 - spec.lower
    x = np.log(np.maximum(a0, 1e-12 * float(a0.max())) / float(a0.max()))
    limit = _WEIGHTED_DRIFT * float(ps0.variance.max())
    last = [x]

    def drifted(xk: np.ndarray) -> bool:  # L-BFGS-B's iterate was its last evaluation: the spectrum is cached
        ps = fun.ps(xk)
        if ps.finite and float(ps.variance.max()) <= limit:
            last[0] = xk.copy()
            return False
        return True

    lbfgsb(fun, x, None, iterations, deadline, halt=drifted)
    w, ps = fun.spectra(last[0])[1:]
    if not (ps.finite and float(ps.eigenvalues[-1]) <= spec.ceiling and bool(np.all(w >= spec.lower))):
        w = into_ceiling(spec, np.clip(w, spec.lower, spec.upper), model.budget)
        ps = model.spectrum(w)
    if not ps.finite or float(p @ ps.variance) > float(p @ ps0.variance):
        return w0, ps0
    return w, ps
