"""One notion of "uniform weights", and the other feasible points the design starts from.

:func:`uniform_weights` spreads the budget equally over the free candidates, water-filled
against their bounds, then scaled into the ceiling; it is the uniform baseline design
(:func:`uniform_design`), a start of :func:`netdesign.minimize_risk` and the reference point of
:func:`netdesign.risk_lower_bound` when it is given none.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg

import risk_core as rc
from netdesign.design.riskmin.result import RiskDesignResult, check_budget, check_objective, risk_design_at
from netdesign.design.spec import DesignSpec, make_spec

__all__ = ["into_ceiling", "lambda_max", "random_weights", "uniform_design", "uniform_weights"]


def lambda_max(spec: DesignSpec, w: np.ndarray) -> float:
    """``lambda_n(L(w))``, fixed edges included (one partial dense eigendecomposition)."""
    return float(scipy.linalg.eigh(spec.laplacian(w), eigvals_only=True, subset_by_index=[spec.n - 1, spec.n - 1])[0])


def into_ceiling(spec: DesignSpec, w: np.ndarray, budget: float) -> np.ndarray:
    """Clip to the bounds and scale the part above the lower bounds into budget and ceiling."""
    from netdesign.design.lambda2.designer import _restore_max

    return _restore_max(spec, np.clip(np.asarray(w, dtype=float), spec.lower, spec.upper), budget)


#: The budget is spread up to this multiple of ``m * ceiling`` (under the ceiling no edge weighs more than
#: ceiling / 2, so the shares do not change beyond it; a budget of 1e300 overflowed the scaling into the ceiling).
_SPENDABLE = 1e12


def _room(spec: DesignSpec, budget: float) -> float:
    """The budget above the fixed edges, capped where a larger one cannot change the weights' shares."""
    return min(budget - spec.fixed_sum, _SPENDABLE * max(spec.m, 1) * spec.ceiling)


def _water_filled(spec: DesignSpec, budget: float) -> np.ndarray:
    room = _room(spec, budget)
    if spec.m == 0:
        return np.zeros(0)
    if float(np.minimum(spec.upper, 1e300).sum()) <= room:
        return spec.upper.copy()
    lo, hi = 0.0, room
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if np.clip(mid, spec.lower, spec.upper).sum() <= room else (lo, mid)
    return np.clip(lo, spec.lower, spec.upper)


def uniform_weights(spec: DesignSpec, budget: float) -> np.ndarray:
    """Equal free weights spending the budget, water-filled against the bounds, scaled into the ceiling.

    Parameters
    ----------
    spec : DesignSpec
    budget : float
        ``sum(w) <= budget``, fixed edges included.

    Returns
    -------
    ndarray, shape (m,)
        The common level ``t`` with ``sum(clip(t, lower, upper)) = budget - fixed`` (or every
        upper bound when they do not use the budget), then, if ``lambda_n`` exceeds the
        ceiling, the part above the lower bounds scaled down until ``lambda_n <= ceiling``.

    Examples
    --------
    >>> from netdesign import make_spec
    >>> w = uniform_weights(make_spec("complete:4", ceiling=100.0), 12.0)
    >>> [round(float(x), 9) for x in w]
    [2.0, 2.0, 2.0, 2.0, 2.0, 2.0]
    """
    return into_ceiling(spec, _water_filled(spec, budget), budget)


def random_weights(spec: DesignSpec, budget: float, rng: np.random.Generator) -> np.ndarray:
    """A random feasible point: the room above the lower bounds split uniformly on the simplex."""
    x = rng.exponential(size=spec.m)
    room = _room(spec, budget) + spec.fixed_sum - spec.min_budget
    return into_ceiling(spec, spec.lower + room * x / x.sum(), budget)


def uniform_design(spec_or_candidates: DesignSpec | object, budget: float, *,
                   params: rc.PlatoonParameters | None = None, ceiling: str | float = "stability",
                   objective: str = "worst", min_weight: float | np.ndarray = 0.0,
                   max_weight: float | np.ndarray | None = None, fixed: object = ()) -> RiskDesignResult:
    """Equal weights on the free candidate edges, the baseline every design is compared with.

    The whole budget (minus the fixed weights) is spread equally over the free candidates,
    water-filled against ``min_weight``/``max_weight``, then scaled down towards the lower
    bounds until ``lambda_n <= ceiling``.

    Parameters
    ----------
    spec_or_candidates : DesignSpec or str or graph-like
        A validated spec (then ``params``, ``ceiling``, bounds and ``fixed`` are ignored) or
        candidate edges as for :func:`netdesign.make_spec`.
    budget : float
        ``sum(w) <= budget``, fixed edges included.
    objective : {"worst", "mean"}, default "worst"
        Only decides which value ``objective_value`` reports.

    Returns
    -------
    RiskDesignResult
        Status ``baseline``; exact sigma and risk per pair from :func:`risk_core.assess_risk`.

    Examples
    --------
    >>> r = uniform_design("complete:11", 55.0, ceiling=5.0)
    >>> round(float(r.weights[0]), 6), round(r.lambda_max, 6)  # 5/11 each: every eigenvalue 5
    (0.454545, 5.0)
    """
    start = time.perf_counter()
    objective = check_objective(objective)
    spec = spec_or_candidates if isinstance(spec_or_candidates, DesignSpec) else make_spec(
        spec_or_candidates, params=params, ceiling=ceiling, min_weight=min_weight, max_weight=max_weight, fixed=fixed)
    budget = check_budget(spec, budget)
    w = uniform_weights(spec, budget)
    return risk_design_at(spec, w, budget, objective=objective, seconds=time.perf_counter() - start,
                          message="uniform weights on the free candidates (scaled into the ceiling if needed)",
                          kind="uniform")

