"""Delay-stability region S of the platoon and the stability ceiling.

The characteristic equation of one Laplacian mode, in delay units, is
``s**2 + s1 * (s + s2) * exp(-s) = 0`` with ``s1 = lambda * tau`` and
``s2 = beta * tau``. A root crosses the imaginary axis at ``s = i a`` exactly
when ``s1 = a sin a`` and ``s2 = a / tan a``, which gives the region ``S``.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

from risk_core._roots import brentq
from risk_core._validation import _plain, _short, check_array, check_positive, check_real
from risk_core.exceptions import InvalidParameterError
from risk_core.serialization import Record

__all__ = [
    "StabilityReport",
    "boundary_frequency",
    "check_spectrum",
    "in_stability_region",
    "stability_ceiling",
    "stability_limit_s1",
    "stability_limit_s1_array",
]


def _no_nan(name: str, value: object) -> np.ndarray:
    """``value`` as a float array; +-inf allowed (outside S), NaN refused."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InvalidParameterError(f"{name} must be numeric, got {_short(value)!r}") from None
    if np.isnan(arr).any():
        raise InvalidParameterError(f"{name} must not contain NaN")
    return arr


def boundary_frequency(s2: float) -> float:
    """Crossing frequency ``a*`` in ``(0, pi/2)`` with ``a / tan a = s2``.

    Parameters
    ----------
    s2 : float
        ``beta * tau``, in ``(0, 1)``.

    Returns
    -------
    float
        The root ``a*``.

    Raises
    ------
    InvalidParameterError
        For ``s2`` outside ``(0, 1)``: there is no root (no eigenvalue is stable; it returned NaN).

    Examples
    --------
    The case study (``beta tau = 1/300``): ``s = i a*`` solves the characteristic equation
    ``s**2 + s1 (s + s2) exp(-s) = 0`` at ``s1 = a* sin a*``, the stability limit.

    >>> import numpy as np
    >>> s2 = 1 / 300
    >>> a = boundary_frequency(s2)
    >>> s, s1 = 1j * a, a * np.sin(a)
    >>> round(a, 6), bool(abs(s**2 + s1 * (s + s2) * np.exp(-s)) < 1e-12), round(float(a / np.tan(a) / s2), 12)
    (1.568671, True, 1.0)
    """
    s2 = check_real("s2", s2)
    if not 0.0 < s2 < 1.0:
        raise InvalidParameterError(f"s2 = beta*tau must be in (0, 1) for a crossing frequency, got {_plain(s2)!r} "
                                    "(at beta*tau >= 1 no eigenvalue is stable)")
    if s2 >= 0.5:
        # a / tan(a) = a cos a / sin a decreases from 1 (a -> 0) to 0 (a = pi/2); here a* < 1.17.
        return brentq(lambda a: a * np.cos(a) - s2 * np.sin(a), 1e-300, np.pi / 2, xtol=1e-16, rtol=1e-15)
    # For small s2 the root approaches pi/2: solve for e = pi/2 - a, (pi/2 - e) sin e = s2 cos e, so that
    # cos a = sin e keeps its relative accuracy (e ~ 2 s2 / pi; cos(pi/2) is not 0 in floating point).
    e = brentq(lambda e: (np.pi / 2 - e) * np.sin(e) - s2 * np.cos(e), 0.0, 1.0, xtol=1e-300, rtol=1e-15)
    return np.pi / 2 - e


def stability_limit_s1(s2: float) -> float:
    """Largest ``s1`` such that ``(s1', s2)`` is in ``S`` for all ``s1' < s1``.

    Returns ``a* sin a*``, or 0.0 when ``s2`` is outside ``(0, 1)`` (no ``s1`` is stable).

    Examples
    --------
    >>> round(stability_limit_s1(1 / 300), 6)  # the case study: ceiling 156.87 = 1.5687 / tau
    1.568668
    """
    s2 = check_real("s2", s2)
    if not 0.0 < s2 < 1.0:
        return 0.0
    a = boundary_frequency(s2)
    return float(a * np.sin(a))


def stability_limit_s1_array(s2: np.ndarray) -> np.ndarray:
    """Vectorised :func:`stability_limit_s1` (bisection then Newton, to rounding).

    Examples
    --------
    It agrees with the scalar root finder (Brent's method) to rounding; ``s2 >= 1`` gives 0 (no ``s1``
    is stable).

    >>> import numpy as np
    >>> from risk_core import stability_limit_s1
    >>> s2 = np.array([1 / 300, 0.5, 1.0])
    >>> limits = stability_limit_s1_array(s2)
    >>> np.round(limits, 6).tolist()
    [1.568668, 1.071162, 0.0]
    >>> bool(np.allclose(limits, [stability_limit_s1(x) for x in s2], rtol=1e-14, atol=0))
    True
    """
    s2 = _no_nan("s2", s2)
    ok = (s2 > 0) & (s2 < 1)
    t = np.where(ok, s2, 0.5)
    lo = np.zeros_like(t)
    hi = np.full_like(t, np.pi / 2)
    for _ in range(30):  # g(a) = a cos a - s2 sin a: positive below the root, negative above
        mid = 0.5 * (lo + hi)
        pos = mid * np.cos(mid) - t * np.sin(mid) > 0
        lo = np.where(pos, mid, lo)
        hi = np.where(pos, hi, mid)
    a = 0.5 * (lo + hi)
    for _ in range(4):  # Newton: g'(a) = (1 - s2) cos a - a sin a < 0 on (0, pi/2)
        a = a - (a * np.cos(a) - t * np.sin(a)) / ((1 - t) * np.cos(a) - a * np.sin(a))
    return np.where(ok, a * np.sin(a), 0.0)


def in_stability_region(s1: np.ndarray | float, s2: np.ndarray | float) -> np.ndarray | bool:
    """Whether ``(s1, s2)`` lies in the open region ``S``.

    Parameters
    ----------
    s1, s2 : array_like
        Points, broadcast against each other.

    Returns
    -------
    ndarray of bool (or bool for scalars)

    Examples
    --------
    >>> bool(in_stability_region(1.0, 1 / 300)), bool(in_stability_region(1.6, 1 / 300))
    (True, False)
    """
    a1, a2 = _no_nan("s1", s1), _no_nan("s2", s2)
    try:
        s1, s2 = np.broadcast_arrays(a1, a2)
    except ValueError:
        raise InvalidParameterError(f"s1 and s2 must broadcast against each other, got shapes {a1.shape} and "
                                    f"{a2.shape}") from None
    out = (s1 > 0) & (s1 < stability_limit_s1_array(s2))
    return bool(out) if out.ndim == 0 else out


def stability_ceiling(beta: float, tau: float) -> float:
    """The stability ceiling ``lambda_bar = a* sin a* / tau``.

    Every Laplacian eigenvalue ``lambda_k``, k >= 2, must lie in ``(0, lambda_bar)``.

    Parameters
    ----------
    beta, tau : float
        Position gain and communication delay, positive.

    Returns
    -------
    float
        The ceiling; 0.0 when ``beta * tau >= 1`` (no eigenvalue is stable).

    Examples
    --------
    >>> round(stability_ceiling(1/3, 0.01), 4)
    156.8668
    """
    beta = check_positive("beta", beta)
    tau = check_positive("tau", tau)
    s2 = beta * tau
    # beta * tau below the smallest subnormal number: a* sin a* = (pi/2)(1 - O(s2)), exact to rounding
    limit = math.pi / 2 if s2 == 0.0 else stability_limit_s1(s2)
    ceiling = limit / tau
    if math.isinf(ceiling):
        raise InvalidParameterError(f"the stability ceiling a* sin a* / tau = {limit:.4g} / {tau:.3g} is beyond "
                                    f"floating point (above {sys.float_info.max:.3g}); tau = {tau:g} is too small")
    return ceiling


@dataclass(frozen=True)
class StabilityReport(Record):
    """Outcome of checking a whole Laplacian spectrum against ``S``.

    Attributes
    ----------
    stable : bool
        True when every ``lambda_k``, k >= 2, lies in ``(0, ceiling)``.
    ceiling : float
        The stability ceiling ``lambda_bar``.
    first_unstable_index : int or None
        1-based index k (ascending order) of the first eigenvalue outside S.
    first_unstable_value : float or None
        That eigenvalue.
    message : str
        A readable statement of the outcome.
    """

    stable: bool
    ceiling: float
    first_unstable_index: int | None
    first_unstable_value: float | None
    message: str


def check_spectrum(eigenvalues: np.ndarray, *, beta: float, tau: float, zero_tol: float = 1e-9) -> StabilityReport:
    """Check ``(lambda_k tau, beta tau) in S`` for k = 2..n.

    Parameters
    ----------
    eigenvalues : array_like, shape (n,)
        Laplacian eigenvalues, any order; the smallest is taken as ``lambda_1 = 0``.
    beta, tau : float
        Position gain and delay.
    zero_tol : float, default 1e-9
        Eigenvalues at or below ``zero_tol * lambda_n`` count as zero (a disconnected graph); the test
        is relative, so a network of tiny weights (a budget of 1e-20) is not mistaken for a disconnected
        one.

    Returns
    -------
    StabilityReport

    Examples
    --------
    The unweighted path of 3 vehicles has the spectrum ``0, 1, 3``, far below the case study's ceiling
    ``a* sin a* / tau = 156.87``; an eigenvalue of 200 is above it.

    >>> import numpy as np
    >>> check_spectrum(np.array([0.0, 1.0, 3.0]), beta=1 / 3, tau=0.01).message
    'stable: all eigenvalues lambda_2..lambda_n lie in (0, 156.867)'
    >>> r = check_spectrum(np.array([0.0, 1.0, 200.0]), beta=1 / 3, tau=0.01)
    >>> r.stable, r.first_unstable_index, r.first_unstable_value
    (False, 3, 200.0)
    """
    beta = check_positive("beta", beta)
    tau = check_positive("tau", tau)
    lam = np.sort(check_array("eigenvalues", eigenvalues, ndim=1))
    if lam.size < 2:
        raise InvalidParameterError(f"eigenvalues must hold the n >= 2 Laplacian eigenvalues of a platoon, got {lam.size}")
    ceiling = stability_ceiling(beta, tau)
    if beta * tau >= 1:
        return StabilityReport(False, 0.0, 2 if lam.size > 1 else None, float(lam[1]) if lam.size > 1 else None,
                               f"beta*tau = {beta * tau:g} >= 1: no eigenvalue is stable for this beta and tau")
    scale = float(lam[-1])
    if scale <= 0:
        return StabilityReport(False, ceiling, 2, float(lam[1]), "every eigenvalue is zero: the graph has no edges")
    for k in range(1, lam.size):
        if lam[k] <= zero_tol * scale:
            return StabilityReport(False, ceiling, k + 1, float(lam[k]),
                                   f"lambda_{k + 1} = {lam[k]:.6g} is zero: the graph is disconnected")
        if lam[k] >= ceiling:
            return StabilityReport(False, ceiling, k + 1, float(lam[k]),
                                   f"lambda_{k + 1} = {lam[k]:.6g} is at or above the stability ceiling {ceiling:.6g}")
    return StabilityReport(True, ceiling, None, None,
                           f"stable: all eigenvalues lambda_2..lambda_n lie in (0, {ceiling:.6g})")
