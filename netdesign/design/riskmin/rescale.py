r"""Tiny budgets solved exactly in rescaled time units.

The model is invariant under a change of time unit. With ``kappa > 0``, the platoon with delay
``tau / kappa``, gain ``beta kappa``, noise intensity ``g sqrt(kappa)`` and weights ``kappa w`` has the
same ``s1 = lambda_k tau`` and ``s2 = beta tau`` for every mode, hence the same ``f(s1, s2)`` and the
same eigenvectors, and ``c1 = g^2 tau^3 / (2 pi)`` becomes ``c1 / kappa^2``:

.. math:: \sigma_j(\kappa w;\ \tau/\kappa,\ \beta\kappa,\ g\sqrt\kappa) = \sigma_j(w;\ \tau, \beta, g) / \kappa .

The stability and monotone ceilings (``a* sin a* / tau``, ``s1*(beta tau) / tau``) scale by ``kappa``
as the eigenvalues do, and so do the budget, the per-edge bounds and the fixed weights. The design
problem at budget ``B`` is therefore *exactly* the problem at budget ``kappa B`` in the new units: the
minimiser maps by ``w = w' / kappa``, every ``sigma`` and the certified lower bound by
``sigma = kappa sigma'`` (``sum sigma^2`` by ``kappa^2``), and the relative gap and KKT residual are
unchanged. Near zero budget ``sigma`` grows like ``1 / B`` (``f ~ pi / (s1^2 s2 (1 - s2))``,
``PAPER-NOTES`` item 9), so a budget of 1e-12 on band:20:3 means weights of about 2e-14 and
``sigma`` about 1.7e13; the design engine's tolerances are set for weights of order one (on path:4 at
budget 1e-9 it spent 87 times the budget; on band:20:3 at 1e-12, 6 % over), so
:func:`netdesign.minimize_risk` solves such problems with ``kappa`` = 1 / (mean free weight) and
re-evaluates the weights exactly in the original units. What the rescaling cannot change is ``s1``
itself: with the spectrum five decades below the stability ceiling (band:20:3 from budget 1e-2 down)
the lower bound found no minorant on ``[ell, ceiling]``. Where the ceiling is more than 100 times
``2 budget`` it now proves them on ``[ell, 2 budget]`` (every design within the budget has
``lambda_n <= 2 sum(w)``, :func:`.lower_bound.implied_ceiling`), and such designs are certified as at
ordinary budgets.

The rescaling itself stops where the rescaled delay ``tau / kappa`` would fall below :data:`TAU_FLOOR`
(``c1`` needs ``tau^3`` in floating point): :func:`time_scale` refuses smaller budgets, naming the
smallest it takes. Where ``f`` itself leaves floating point (``f`` beyond 1e300 at every design) the
command line refuses the budget first (:mod:`netdesign.cli.limits`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

import risk_core as rc
from netdesign.design.riskmin.result import risk_design_at
from netdesign.design.spec import DesignSpec

__all__ = ["RESCALE_BELOW", "TAU_FLOOR", "minimize_rescaled", "rescaled_bound", "rescaled_spec", "time_scale"]

#: Mean free weight ``(budget - fixed) / m`` below which the design is solved in rescaled time units.
RESCALE_BELOW = 1e-2
#: Smallest rescaled delay: ``c1 = g^2 tau^3 / (2 pi)`` needs ``tau^3`` in floating point.
TAU_FLOOR = 1e-100


def time_scale(spec: DesignSpec, budget: float) -> float:
    """``kappa`` = 1 / mean free weight when that weight is below :data:`RESCALE_BELOW`, else 1.0.

    Raises
    ------
    InvalidParameterError
        When ``kappa`` would take the delay below :data:`TAU_FLOOR` (a mean weight below about
        ``tau 1e-100 ... 1e-98``): the budget is out of the design's reach (it names the binding budget).

    Examples
    --------
    >>> from netdesign import make_spec
    >>> spec = make_spec("band:6:2")  # 9 candidate edges
    >>> time_scale(spec, 18.0), time_scale(spec, 9e-6)
    (1.0, 1000000.0)
    """
    unit = (budget - spec.fixed_sum) / max(spec.m, 1)
    if not 0 < unit < RESCALE_BELOW:
        return 1.0
    kappa = 1.0 / unit
    if spec.params.tau / kappa < TAU_FLOOR:
        low = smallest_budget(spec)
        raise rc.InvalidParameterError(
            f"budget must be >= {low:.3g} for the risk-minimal design of these {spec.m} candidate edges, got a binding "
            f"budget of {budget:g} (the budget, or what the ceiling and the weight bounds allow): it is solved in time "
            f"units tau / k with k = 1 / mean weight, and tau / k below {TAU_FLOOR:g} leaves floating point")
    return kappa


def smallest_budget(spec: DesignSpec) -> float:
    """The smallest budget :func:`time_scale` accepts: a mean free weight of ``TAU_FLOOR / tau``."""
    return spec.fixed_sum + spec.m * TAU_FLOOR / spec.params.tau


def rescaled_spec(spec: DesignSpec, kappa: float) -> DesignSpec:
    """The same design problem with time measured in units ``1 / kappa`` of the original (module notes).

    Examples
    --------
    >>> import numpy as np, risk_core as rc
    >>> from netdesign import make_spec
    >>> spec = make_spec("band:6:2")
    >>> w = np.full(spec.m, 1e-5)
    >>> s = rescaled_spec(spec, 1e5)
    >>> a = rc.assess_risk(spec.graph(w), spec.params).sigma
    >>> b = rc.assess_risk(s.graph(1e5 * w), s.params).sigma
    >>> bool(np.allclose(a, 1e5 * b, rtol=1e-9, atol=0))
    True
    """
    p = spec.params
    params = replace(p, tau=p.tau / kappa, beta=p.beta * kappa, g=p.g * math.sqrt(kappa))
    return replace(spec, lower=spec.lower * kappa, upper=spec.upper * kappa, fixed_weights=spec.fixed_weights * kappa,
                   ceiling=spec.ceiling * kappa, params=params)


def rescaled_bound(bound: dict | None, kappa: float, objective: str) -> dict | None:
    """The lower bound's dict of the rescaled problem in the original units (``sigma`` times ``kappa``,
    ``sum sigma^2`` times ``kappa^2``, eigenvalues and weights divided by ``kappa``)."""
    if bound is None:
        return None
    value = kappa if objective == "worst" else kappa**2
    out = dict(bound)
    for key in ("value", "reference_sigma_max"):
        if out.get(key) is not None:
            out[key] = float(out[key]) * value
    for key in ("round_values", "solver_values"):
        out[key] = [float(v) * value for v in out.get(key) or []]
    out["poles"] = [float(c) / kappa for c in out.get("poles") or []]
    out["lambda2_split"] = float(out.get("lambda2_split") or 0.0) / kappa
    if out.get("sdp_weights") is not None:
        out["sdp_weights"] = (np.asarray(out["sdp_weights"], dtype=float) / kappa).tolist()
    out["time_scale"] = kappa
    return out


def minimize_rescaled(solve: Callable, spec: DesignSpec, given: float, kappa: float, *, objective: str,
                      initial_weights: object = None, **options: object):
    """``solve`` (:func:`netdesign.minimize_risk`) of ``spec`` at budget ``given``, in time units ``1 / kappa``.

    The weights found are mapped back and re-evaluated exactly in the original units; the status is
    the rescaled run's, kept only if its ``sigma`` (times ``kappa``) agrees with that re-evaluation
    to 1e-9 relative.
    """
    start = time.perf_counter()
    given_w = None if initial_weights is None else [np.asarray(w, dtype=float) * kappa for w in initial_weights]
    inner = solve(rescaled_spec(spec, kappa), budget=given * kappa, objective=objective,
                          initial_weights=given_w, **options)
    w = np.asarray(inner.weights, dtype=float) / kappa
    value = kappa if objective == "worst" else kappa**2
    starts = tuple(replace(s, **{k: None if getattr(s, k) is None else getattr(s, k) * (value if k == "objective_value"
                                                                                          else kappa)
                                 for k in ("objective_value", "sigma_max", "start_sigma_max")})
                   for s in inner.starts)
    result = risk_design_at(spec, w, given, objective=objective, starts=starts, kkt_residual=inner.kkt_residual,
                            bound=rescaled_bound(inner.bound, kappa, objective), kind=inner.kind)
    agree = bool(np.allclose(kappa * np.asarray(inner.sigma), result.sigma, rtol=1e-9, atol=0.0))
    note = (f"solved in time units 1/{kappa:.3g} (tau/{kappa:.3g}, beta*{kappa:.3g}, weights*{kappa:.3g}: the same "
            "problem exactly), re-evaluated in the original units")
    if not agree:
        note += "; the rescaled sigma disagrees with the re-evaluation"
    return replace(result, status=inner.status if agree else "unconverged", seconds=time.perf_counter() - start,
                   message="; ".join(m for m in (inner.message, note) if m), pair_weights=inner.pair_weights)
