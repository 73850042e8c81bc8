"""Spacing certificates: the spacing d, or the level eps, that achieves a risk target.

For ``X ~ N(d, sigma**2)`` every measure has the threshold ``t = d - k(eps) sigma``
(:func:`risk_core.measures.measure_factor`), and ``risk <= delta`` iff
``d (delta + c - 1) >= (delta + c) k sigma``. With ``sigma_max = max_j sigma_j``:

* ``d_min = (delta + c) k sigma_max / (delta + c - 1)`` (0 when ``k <= 0``,
  ``inf`` when ``delta + c = 1`` and ``k > 0`` or ``sigma_max = inf``);
* for a given d, the certified ``eps`` are those with
  ``k(eps) <= K = d (delta + c - 1) / ((delta + c) sigma_max)``; ``k`` decreases
  in eps, so they form ``[eps_min, 1)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from risk_core._roots import brentq
from risk_core._validation import _short, check_c, check_choice, check_eps, check_nonnegative, check_positive
from risk_core.exceptions import InvalidParameterError
from risk_core.measures import MEASURES, measure_factor
from risk_core.serialization import Record

__all__ = ["SpacingCertificate", "minimal_eps", "minimal_spacing"]


@dataclass(frozen=True)
class SpacingCertificate(Record):
    """The smallest spacing with ``max_j risk_j <= target`` at level eps.

    Attributes
    ----------
    d_min : float
        Smallest certified spacing (``inf`` if none, 0 if every spacing works).
    target, eps, c : float
        The risk target delta, level and offset used.
    measure : str
        ``var``, ``cvar`` or ``evar``.
    sigma_max : float
        The largest distance standard deviation.
    """

    d_min: float
    target: float
    eps: float
    c: float
    measure: str
    sigma_max: float


def _check_inputs(sigma, target, c, measure):
    try:
        s = np.atleast_1d(np.asarray(sigma, dtype=float))
    except (TypeError, ValueError, OverflowError):
        raise InvalidParameterError(f"sigma must be numeric, got {_short(sigma)!r}") from None
    if s.size == 0 or np.any(np.isnan(s)) or np.any(s < 0):
        raise InvalidParameterError("sigma must be a non-empty array of standard deviations >= 0 (inf allowed)")
    check_choice("measure", measure, MEASURES)
    return float(s.max()), check_nonnegative("target", target), check_c(c)


def minimal_spacing(sigma: np.ndarray | float, *, target: float, eps: float = 0.1, c: float = 1.21,
                    measure: str = "evar") -> SpacingCertificate:
    """Smallest spacing d such that ``max_j risk_j(d) <= target``.

    Parameters
    ----------
    sigma : array_like
        Per-pair standard deviations (from :func:`risk_core.steady_state`); they do not
        depend on d.
    target : float
        Risk target delta >= 0.
    eps : float, default 0.1
        Level in (0, 1).
    c : float, default 1.21
        Offset, >= 1.
    measure : {"evar", "cvar", "var"}, default "evar"

    Returns
    -------
    SpacingCertificate

    Examples
    --------
    >>> cert = minimal_spacing([0.1, 0.2], target=0.0, eps=0.1, c=1.21)
    >>> round(cert.d_min, 6)  # 1.21 * sqrt(-2 ln 0.1) * 0.2 / 0.21
    2.47297
    """
    s_max, target, c = _check_inputs(sigma, target, c, measure)
    eps = check_eps(eps)
    k = measure_factor(measure, eps)
    if k <= 0 or s_max == 0:
        d_min = 0.0
    elif math.isinf(s_max) or target + c - 1 <= 0:
        d_min = math.inf
    else:  # (delta + c) / (delta + c - 1) first: a huge delta must not overflow (delta + c) k sigma_max
        d_min = k * s_max * (1.0 + 1.0 / (target + c - 1))
        if math.isinf(d_min):
            raise InvalidParameterError(f"d_min = k sigma_max (delta + c) / (delta + c - 1) with k = {k:.4g}, "
                                        f"sigma_max = {s_max:.4g} is beyond floating point")
    return SpacingCertificate(d_min, target, eps, c, measure, s_max)


def minimal_eps(sigma: np.ndarray | float, *, d: float, target: float, c: float = 1.21,
                measure: str = "evar") -> float:
    """Smallest level eps such that ``max_j risk_j <= target`` for every level in ``[eps, 1)``.

    Returns 1.0 when no eps in (0, 1) is certified, and 0.0 when every level is
    (zero variance).

    Examples
    --------
    >>> round(minimal_eps([0.2], d=1.01, target=0.52896, c=1.21), 4)
    0.1
    """
    s_max, target, c = _check_inputs(sigma, target, c, measure)
    d = check_positive("d", d)
    if s_max == 0:
        return 0.0
    if math.isinf(s_max) or target + c - 1 <= 0:
        return 1.0
    from scipy.special import log_ndtr, ndtr  # here: scipy.special costs 0.2 s to import

    big_k = d / (s_max * (1.0 + 1.0 / (target + c - 1)))  # = d (delta + c - 1) / ((delta + c) sigma_max), no overflow
    if measure == "evar":
        return float(math.exp(-0.5 * big_k * big_k)) if big_k > 0 else 1.0
    if measure == "var":
        return float(ndtr(-big_k))
    # cvar: with eps = Phi(-z), k = phi(z) / Phi(-z) (the inverse Mills ratio) increases
    # from 0 (z -> -inf) to inf, with z <= k(z); solve k(z) = K in log space.
    if big_k <= 0:
        return 1.0

    def excess(z: float) -> float:
        return math.exp(-0.5 * z * z - 0.5 * math.log(2 * math.pi) - float(log_ndtr(-z))) - big_k

    z = brentq(excess, -40.0, big_k, xtol=1e-14, rtol=1e-14)
    return float(math.exp(float(log_ndtr(-z))))
