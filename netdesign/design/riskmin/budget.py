"""The smallest budget whose risk-minimal design meets a risk target, with a certified bracket.

A risk target ``delta`` on a measure (VaR, CVaR or EVaR at the spec's ``d``, ``eps``,
``c``) is a threshold on sigma: for ``N(d, sigma**2)`` distances every measure is
``risk <= delta`` iff ``sigma <= sigma_delta = d (delta + c - 1) / ((delta + c) k)`` with
``k = k(measure, eps)`` (:func:`risk_core.measure_factor`; see :mod:`risk_core.spacing`).
The optimal worst-pair sigma is non-increasing in the budget (the feasible set grows), so:

* a budget whose risk-minimal design has exact ``sigma_max <= sigma_delta`` is enough
  (the upper end of the bracket; its design is returned);
* a budget whose *certified lower bound* ``sigma_lower > sigma_delta`` is proven too small,
  and so is every smaller budget (the lower end).

Bisection on the budget (in log scale) narrows the bracket; the designs of smaller budgets
are fed as starts to larger ones so the designs found are monotone in the budget.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

import risk_core as rc
from netdesign.design.riskmin.minimize import RiskDesignResult, minimize_risk
from netdesign.design.riskmin.rescale import smallest_budget
from netdesign.design.spec import make_spec
from netdesign.exceptions import InfeasibleDesignError, SolverFailedError
from risk_core._validation import check_nonnegative, check_positive

__all__ = ["BudgetProbe", "RiskBudgetResult", "minimum_budget_for_risk", "sigma_threshold"]


def sigma_threshold(target_risk: float, params: rc.PlatoonParameters, measure: str = "evar") -> float:
    """The largest sigma whose risk is at most ``target_risk``: ``d (delta + c - 1) / ((delta + c) k)``.

    ``inf`` when ``k(measure, eps) <= 0`` (every sigma meets the target), 0 when
    ``delta + c = 1`` (no positive sigma does).

    Examples
    --------
    >>> import risk_core as rc
    >>> s = sigma_threshold(0.52896, rc.PlatoonParameters())  # EVaR(0.2) = 0.52896
    >>> round(s, 4)
    0.2
    """
    delta = check_nonnegative("target_risk", target_risk)
    k = rc.measure_factor(measure, params.eps) if measure in rc.MEASURES else None
    if k is None:
        raise rc.InvalidParameterError(f"measure must be one of {', '.join(rc.MEASURES)}, got {measure!r}")
    if k <= 0:
        return math.inf
    return params.d * (delta + params.c - 1.0) / ((delta + params.c) * k)


@dataclass(frozen=True)
class BudgetProbe:
    """One budget tried: exact sigma_max of its design (None: bound only), its certified lower bound, the verdict."""

    budget: float
    sigma_max: float | None
    sigma_lower_bound: float | None
    verdict: str  # "enough", "proven insufficient" or "undecided"


@dataclass(frozen=True, eq=False)
class RiskBudgetResult:
    """The minimum budget for a risk target, bracketed.

    Attributes
    ----------
    target_risk : float
    measure : str
    sigma_target : float
        The sigma threshold equivalent to the target.
    budget : float
        Upper end: a budget whose design meets the target (exactly, re-evaluated by risk_core).
    budget_lower_bound : float or None
        Lower end: the largest budget tried that is *proven* insufficient by the certified
        lower bound (None if none was proven). The minimum budget lies in
        ``(budget_lower_bound, budget]``.
    design : RiskDesignResult
        The risk-minimal design at ``budget``.
    probes : tuple of BudgetProbe
    seconds : float
    """

    target_risk: float
    measure: str
    sigma_target: float
    budget: float
    budget_lower_bound: float | None
    design: RiskDesignResult
    probes: tuple[BudgetProbe, ...]
    seconds: float

    @property
    def relative_gap(self) -> float | None:
        """``1 - budget_lower_bound / budget`` (None without a proven lower end)."""
        if self.budget_lower_bound is None:
            return None
        return 1.0 - self.budget_lower_bound / self.budget

    def to_dict(self) -> dict:
        return rc.json_ready({
            "target_risk": self.target_risk, "measure": self.measure, "sigma_target": self.sigma_target,
            "budget": self.budget, "budget_lower_bound": self.budget_lower_bound,
            "budget_gap": self.relative_gap, "seconds": self.seconds,
            "probes": [{"budget": p.budget, "sigma_max": p.sigma_max, "sigma_lower_bound": p.sigma_lower_bound,
                        "verdict": p.verdict} for p in self.probes],
        })


def minimum_budget_for_risk(candidates: object, *, target_risk: float, measure: str = "evar",
                            params: rc.PlatoonParameters | None = None, ceiling: str | float = "stability",
                            min_weight: float | np.ndarray = 0.0, max_weight: float | np.ndarray | None = None,
                            fixed: object = (), solver: str | None = None, seed: int = 0, random_starts: int = 0,
                            lower_bound: bool = True, rtol: float = 1e-3,
                            time_limit: float | None = None) -> RiskBudgetResult:
    """The smallest budget whose risk-minimal design has exact worst-pair risk <= ``target_risk``.

    Parameters
    ----------
    candidates : str or graph-like
        Candidate edges.
    target_risk : float
        delta >= 0 for the measure at the platoon's ``d``, ``eps``, ``c``.
    measure : {"evar", "cvar", "var"}, default "evar"
    rtol : float, default 1e-3
        Stop when the bisection interval is below ``rtol`` of the budget.
    lower_bound : bool, default True
        Certify the lower end with :func:`netdesign.risk_lower_bound`.

    Other parameters are those of :func:`netdesign.minimize_risk`.

    Returns
    -------
    RiskBudgetResult

    Raises
    ------
    InfeasibleDesignError
        The target is proven unreachable whatever the budget (the lower bound at the
        largest useful budget exceeds it), or ``sigma_target = 0``.
    SolverFailedError
        No design found meets the target, but the bound does not rule it out.

    Examples
    --------
    Two vehicles and one link: the minimum budget is the weight ``w*`` at which the exact EVaR of the
    pair equals the target, found here by Brent's method on :func:`risk_core.assess_risk`. The budget
    returned meets the target exactly (re-evaluated) and lies within ``rtol`` above ``w*``. The default
    ``lower_bound=True`` also proves a lower end of the bracket (``budget_lower_bound``); it is left
    out here because building its proof grid takes about a second.

    >>> import risk_core as rc
    >>> from scipy.optimize import brentq
    >>> r = minimum_budget_for_risk("path:2", target_risk=0.5, lower_bound=False)
    >>> w_star = brentq(lambda w: rc.assess_risk([(0, 1, w)]).worst("evar") - 0.5, 1.0, 75.0, xtol=1e-12)
    >>> round(w_star, 4), bool(w_star <= r.budget <= w_star * (1 + 1e-3)), r.budget_lower_bound
    (4.4394, True, None)
    >>> bool(rc.assess_risk(r.design.graph).worst("evar") <= 0.5), round(r.sigma_target, 6)
    (True, 0.195416)
    """
    start = time.perf_counter()
    p = params or rc.PlatoonParameters()
    thr = sigma_threshold(target_risk, p, measure)
    rtol = check_positive("rtol", rtol)
    spec = make_spec(candidates, params=p, ceiling=ceiling, min_weight=min_weight, max_weight=max_weight, fixed=fixed)
    if thr <= 0:
        raise InfeasibleDesignError(f"target_risk = {target_risk:g} with c = {p.c:g} needs sigma = 0, which no "
                                    "network achieves; raise the target or c")
    prober = _Prober(spec, thr, dict(solver=solver, seed=seed, random_starts=random_starts, time_limit=time_limit),
                     lower_bound)
    what = f"target_risk = {target_risk:g} ({measure}) needs sigma_max <= {thr:.6g}"
    found = _bracket(prober, rtol, what)
    if isinstance(found, RiskDesignResult):  # the minimum weights alone are enough
        return RiskBudgetResult(float(target_risk), measure, thr, spec.min_budget, None, found,
                                tuple(prober.probes), time.perf_counter() - start)
    lo, hi, best = _bisect(prober, *found, rtol)
    proven_budgets = [b.budget for b in prober.probes if b.verdict == "proven insufficient"]
    proven = max(proven_budgets) if proven_budgets else None
    if lower_bound and proven is not None:
        proven = _raise_lower_end(spec, proven, lo, thr, best, solver, time_limit, prober.probes)
    return RiskBudgetResult(float(target_risk), measure, thr, hi, proven, best, tuple(prober.probes),
                            time.perf_counter() - start)


class _Prober:
    """The risk-minimal design at one budget, judged against the sigma threshold; every probe recorded."""

    def __init__(self, spec, thr: float, options: dict, lower_bound: bool) -> None:
        self.spec, self.thr, self.options, self.lower_bound = spec, thr, options, lower_bound
        self.probes: list[BudgetProbe] = []
        self.designs: list[RiskDesignResult] = []

    def __call__(self, budget: float) -> tuple[RiskDesignResult, str]:
        prior = [d.weights for d in self.designs if d.budget <= budget]  # warm starts from smaller budgets
        r = minimize_risk(self.spec, budget=budget, lower_bound=False, initial_weights=prior[-2:], progress=False,
                          **self.options)
        verdict = "enough" if r.sigma_max <= self.thr else "undecided"
        if verdict == "undecided" and self.lower_bound:
            from netdesign.design.riskmin.minimize import _lower_bound

            bound = _lower_bound(self.spec, budget, "worst", r.weights, self.options["solver"],
                                 self.options["time_limit"], r.pair_weights)
            if bound is not None and bound.get("status") == "certified":
                r = _with_bound(r, bound)
                if r.sigma_lower_bound > self.thr:
                    verdict = "proven insufficient"
        self.probes.append(BudgetProbe(budget, r.sigma_max, r.sigma_lower_bound, verdict))
        self.designs.append(r)
        self.designs.sort(key=lambda d: d.budget)
        return r, verdict


def _bracket(probe: _Prober, rtol: float, what: str):
    """A bracket ``(b_bad, b_ok, design at b_ok)``, or the design at the minimum budget when that is enough.

    A first guess from sigma ~ 1/B (slow modes, f ~ 1/lambda^2), then growing factors.
    """
    spec, thr = probe.spec, probe.thr
    roomiest = spec.fixed_sum + float(spec.implied_upper(None).sum())  # no design can use more
    lo = spec.min_budget
    if lo > 0:
        r, verdict = probe(lo)
        if verdict == "enough":
            return r
    floor = max(lo * (1 + 1e-6), smallest_budget(spec) * (1 + 1e-9))  # below it the design leaves floating point
    guess = max(lo, 1e-9) * 2 if lo > 0 else float(spec.m)
    r, verdict = probe(min(guess, roomiest))
    if math.isfinite(r.sigma_max) and r.sigma_max > 0:
        r, verdict = probe(min(max(guess * r.sigma_max / thr, floor), roomiest))
    b_ok = b_bad = best = None
    factor = 1.0 + max(5 * rtol, 0.005)  # the guess is good to ~1 %: widen by growing factors
    for _ in range(60):
        b = probe.probes[-1].budget
        if verdict == "enough":
            b_ok, best = b, r
            if b_bad is not None:
                break
            if lo > 0 and b <= lo * (1 + 2e-6):
                b_bad = lo
                break
            if b <= floor * (1 + 1e-6):
                raise rc.InvalidParameterError(
                    f"{what}, which every budget down to {b:.3g} meets: that is the smallest budget the risk-minimal "
                    "design of these candidates can represent (in its time units smaller ones leave floating point), "
                    "so the minimum budget lies below it; lower the spacing d or tighten the target")
            nxt = max(b / factor, floor)
        else:
            b_bad = b
            if b_ok is not None:
                break
            if b >= roomiest:
                _unreachable(r, verdict, roomiest, what)
            nxt = min(b * factor, roomiest)
        factor *= factor
        r, verdict = probe(nxt)
    return b_bad, b_ok, best


def _unreachable(r: RiskDesignResult, verdict: str, roomiest: float, what: str) -> None:
    """Raise: proven out of reach (the bound at the largest useful budget), or not found."""
    if verdict == "proven insufficient":
        raise InfeasibleDesignError(
            f"{what}, but the certified lower bound sigma >= {r.sigma_lower_bound:.6g} at budget {roomiest:.6g} "
            "(beyond it the ceiling binds every weight); no budget reaches it: add candidate edges, raise the "
            "ceiling or the spacing d, or lower the target")
    raise SolverFailedError(
        f"{what}; the best design found at the largest useful budget {roomiest:.6g} has sigma_max = "
        f"{r.sigma_max:.6g} and no certified bound rules the target out; try more random starts")


def _bisect(probe: _Prober, lo: float, hi: float, best: RiskDesignResult,
            rtol: float) -> tuple[float, float, RiskDesignResult]:
    """Shrink ``[lo, hi]`` below ``rtol``: bisection in log budget, the next point by regula falsi on log sigma
    (Illinois), kept inside the middle 80 %."""
    thr = probe.thr
    s_hi = math.log(best.sigma_max / thr)
    s_lo = math.log(max(min(b.sigma_max for b in probe.probes if b.budget == lo and b.sigma_max is not None),
                        1e-300) / thr) if lo > 0 else math.inf
    while hi - lo > rtol * hi:
        a, b = math.log(max(lo, 1e-300)), math.log(hi)
        t = s_lo / (s_lo - s_hi) if math.isfinite(s_lo) and s_lo > s_hi else 0.5
        mid = math.exp(a + min(max(t, 0.1), 0.9) * (b - a))
        r, verdict = probe(mid)
        val = math.log(max(r.sigma_max, 1e-300) / thr) if math.isfinite(r.sigma_max) else math.inf
        if verdict == "enough":
            hi, best, s_hi = mid, r, val
            s_lo = s_lo / 2 if math.isfinite(s_lo) else s_lo  # Illinois: the stale end counts half
        else:
            lo, s_lo = mid, val
            s_hi /= 2
    return lo, hi, best


def _raise_lower_end(spec, proven: float, lo: float, thr: float, best: RiskDesignResult, solver, time_limit,
                     probes: list[BudgetProbe]) -> float:
    """Push the proven lower end up on the certified bound alone (at most ``_LOWER_END_STEPS`` solves).

    The bound at a budget needs no design; the design at the upper end (scaled into the smaller budget)
    tailors its minorants. The next budget is where the bound, interpolated in log-log between the two ends
    (it falls like ``1/B``), meets the threshold, kept within the inner 96 % of the interval: from a first
    probe far below the target (path:2: a proven end of 1 against 4.44) halving in log budget took four
    steps to reach 4.04, a 9 % bracket.
    """
    from netdesign.design.riskmin.minimize import _lower_bound
    from netdesign.design.riskmin.uniform import into_ceiling

    def known(budget: float) -> float | None:
        values = [p.sigma_lower_bound for p in probes if p.budget == budget and p.sigma_lower_bound is not None]
        return max(values) if values else None

    a, b = proven, lo
    v_a, v_b = known(a), known(b)
    for _ in range(_LOWER_END_STEPS):
        if b <= a * (1 + 1e-3):
            break
        t = 0.5
        if v_a is not None and v_b is not None and v_a > thr >= v_b > 0:
            t = math.log(v_a / thr) / math.log(v_a / v_b)
        mid = math.exp(math.log(a) + min(max(t, 0.02), 0.98) * math.log(b / a))
        ref = into_ceiling(spec, best.weights * (mid / best.budget), mid)
        bound = _lower_bound(spec, mid, "worst", ref, solver, time_limit, best.pair_weights)
        value = float(bound["value"]) if bound is not None and bound.get("status") == "certified" else None
        if value is not None and value > thr:
            a, v_a = mid, value
            probes.append(BudgetProbe(mid, None, value, "proven insufficient"))
        else:
            b, v_b = mid, value
            probes.append(BudgetProbe(mid, None, value, "undecided"))
    return a


#: Bound-only bisection steps that raise the proven lower end of the bracket.
_LOWER_END_STEPS = 4


def _with_bound(r: RiskDesignResult, bound: dict) -> RiskDesignResult:
    from dataclasses import replace

    lower = float(bound["value"])
    gap = max(0.0, 1.0 - lower / r.sigma_max) if r.sigma_max > 0 else 0.0
    return replace(r, bound=bound, sigma_lower_bound=lower, objective_lower_bound=lower, gap=gap)
