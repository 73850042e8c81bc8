r"""Risk targets as eigenvalue targets: Theorem 2's worst-case EVaR bound, inverted.

Theorem 2 (corrected, PAPER-NOTES items 2-4) bounds the EVaR of every pair by
Theorem 1 evaluated at ``sigma = sqrt(2 c1 f(lambda_2 tau, beta tau))``, valid when
``lambda_n <= lambda*`` (the monotone ceiling). EVaR's threshold is
``d - sigma sqrt(-2 ln eps)``, so

.. math::  E \le \delta \iff \sigma \le \sigma_\delta =
           \frac{d\,(\delta + c - 1)}{(\delta + c)\sqrt{-2\ln\varepsilon}}
           \iff f(\lambda_2\tau, \beta\tau) \le f_\delta = \frac{\sigma_\delta^2}{2 c_1}.

``f(., beta tau)`` decreases on ``(0, lambda* tau]``, so the bound is at most delta iff
``lambda_2 >= lambda_delta``, the root of ``f(lambda tau, beta tau) = f_delta``
(found by Brent's method); no ``lambda_2 <= lambda*`` works when ``f_delta`` is below
the minimum ``f(lambda* tau, beta tau)``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

import risk_core as rc
from netdesign.exceptions import InfeasibleDesignError
from risk_core._validation import check_nonnegative

__all__ = ["required_lambda2", "worst_case_evar_bound"]


def worst_case_evar_bound(lambda2: float | np.ndarray,
                          params: rc.PlatoonParameters | None = None) -> float | np.ndarray:
    """Theorem 2's worst-case EVaR bound as a function of ``lambda_2`` alone.

    Valid for a network with this ``lambda_2`` and ``lambda_n <= lambda*``.

    Parameters
    ----------
    lambda2 : float or array_like
        Algebraic connectivity, > 0.
    params : PlatoonParameters, optional
        Default: the paper's case study.

    Returns
    -------
    float or ndarray
        ``E_eps`` of Theorem 1 at ``sigma = sqrt(2 c1 f(lambda_2 tau, beta tau))``
        (``inf`` outside the stability region).

    Examples
    --------
    >>> round(float(worst_case_evar_bound(11.0)), 6)  # the unit complete graph on 11 vehicles
    0.294096
    """
    p = params or rc.PlatoonParameters()
    try:
        lam = np.asarray(lambda2, dtype=float)
    except (TypeError, ValueError, OverflowError):
        lam = np.array(np.nan)
    if np.any(~np.isfinite(lam)) or np.any(lam <= 0):
        raise rc.InvalidParameterError(f"lambda2 must be positive and finite, got {rc._validation._plain(lambda2)!r}")
    f = np.asarray(rc.delay_integral(lam * p.tau, p.beta * p.tau))
    sigma = np.sqrt(2.0 * rc.variance_constant(tau=p.tau, g=p.g) * f)
    out = np.asarray(rc.evar(sigma, d=p.d, c=p.c, eps=p.eps))
    return float(out) if out.ndim == 0 else out


def required_lambda2(target_risk: float, params: rc.PlatoonParameters | None = None) -> float:
    """The smallest ``lambda_2`` whose certified worst-case EVaR bound is ``<= target_risk``.

    Parameters
    ----------
    target_risk : float
        The risk target delta >= 0 (dimensionless, as EVaR).
    params : PlatoonParameters, optional
        Supplies tau, beta, g, the spacing d, the offset c and the level eps.

    Returns
    -------
    float
        ``lambda_delta`` in ``(0, lambda*]``; any network with ``lambda_2 >= lambda_delta``
        and ``lambda_n <= lambda*`` has ``max_j EVaR_j <= target_risk``.

    Raises
    ------
    InvalidParameterError
        ``target_risk`` negative or not finite.
    InfeasibleDesignError
        Even ``lambda_2 = lambda*`` does not certify the target (the delay and noise
        are too large for this spacing), or ``beta tau >= 1``.

    Notes
    -----
    See the module docstring; the root is found to ``1e-13`` relative.

    Examples
    --------
    >>> lam = required_lambda2(0.1)
    >>> bool(abs(worst_case_evar_bound(lam) - 0.1) < 1e-9)
    True
    """
    p = params or rc.PlatoonParameters()
    delta = check_nonnegative("target_risk", target_risk)
    s2 = p.beta * p.tau
    lam_star = rc.monotone_ceiling(p.beta, p.tau)
    if lam_star <= 0:
        raise InfeasibleDesignError(f"beta*tau = {s2:g} >= 1: no Laplacian eigenvalue is stable")
    k = math.sqrt(-2.0 * math.log(p.eps))
    sigma_target = p.d * (delta + p.c - 1.0) / ((delta + p.c) * k)
    c1 = rc.variance_constant(tau=p.tau, g=p.g)
    f_target = sigma_target**2 / (2.0 * c1) if sigma_target > 0 else 0.0
    f_min = float(rc.delay_integral(lam_star * p.tau, s2))
    if not f_target >= f_min:
        best = worst_case_evar_bound(lam_star, p)
        raise InfeasibleDesignError(
            f"target_risk = {delta:g} cannot be certified: Theorem 2's worst-case EVaR bound is smallest at "
            f"lambda_2 = lambda* = {lam_star:.6g} (the monotone ceiling, above which the bound is not valid), "
            f"where it is {best:.6g}; raise the spacing d (now {p.d:g}) or the risk target, or reduce tau or g")
    if f_target == f_min:
        return lam_star

    def excess(lam: float) -> float:
        return math.log(float(rc.delay_integral(lam * p.tau, s2))) - math.log(f_target)

    lo = lam_star / 2.0
    while excess(lo) <= 0:  # f -> inf as lambda -> 0, so this stops
        lo /= 2.0
    return float(brentq(excess, lo, lam_star, xtol=1e-14 * lam_star, rtol=1e-13, maxiter=200))
