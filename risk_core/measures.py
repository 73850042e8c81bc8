"""Collision-risk measures VaR, CVaR and EVaR of a Gaussian inter-vehicle distance.

Each measure is the smallest ``delta >= 0`` with ``alpha(delta) = d / (delta + c)``
below a threshold ``t`` on the distance: 0 if ``t >= d / c``, ``d / t - c`` if
``0 < t < d / c`` and ``+inf`` if ``t <= 0`` (see PAPER-NOTES, Risk measures).
"""

from __future__ import annotations

from statistics import NormalDist
from typing import Literal

import numpy as np

from risk_core._validation import _short, check_c, check_choice, check_eps, check_positive
from risk_core.exceptions import InvalidParameterError

__all__ = [
    "MEASURES",
    "Measure",
    "chernoff_bound",
    "cvar",
    "evar",
    "measure_factor",
    "risk_from_threshold",
    "threshold",
    "var",
]

Measure = Literal["var", "cvar", "evar"]
MEASURES: tuple[Measure, ...] = ("var", "cvar", "evar")


def risk_from_threshold(t: np.ndarray | float, *, d: float, c: float) -> np.ndarray | float:
    """Dimensionless risk ``inf{delta >= 0 : d / (delta + c) <= t}``.

    Parameters
    ----------
    t : array_like
        Threshold(s) on the distance; ``-inf`` allowed (infinite variance).
    d, c : float
        Desired spacing and the extreme-event offset ``c >= 1``.

    Examples
    --------
    >>> [float(risk_from_threshold(t, d=1.01, c=1.21)) for t in (0.9, 0.5, -0.1)]  # safe, d/t - c, none
    [0.0, 0.81, inf]
    """
    d, c = check_positive("d", d), check_c(c)
    t = _numeric_array("t", t, "thresholds on the distance", " (a threshold is a number, -inf or +inf)")
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(t >= d / c, 0.0, np.where(t > 0, d / np.where(t > 0, t, 1.0) - c, np.inf))
    return float(out) if out.ndim == 0 else out


_STANDARD_NORMAL = NormalDist()


def measure_factor(measure: str, eps: float) -> float:
    """The multiple ``k`` of sigma in the Gaussian threshold ``t = d - k sigma``.

    ``var``: ``z_{1-eps}``; ``cvar``: ``phi(z_{1-eps}) / eps``; ``evar``: ``sqrt(-2 ln eps)``.

    Examples
    --------
    >>> [round(measure_factor(m, 0.1), 6) for m in ("var", "cvar", "evar")]
    [1.281552, 1.754983, 2.145966]
    """
    check_choice("measure", measure, MEASURES)
    eps = check_eps(eps)
    z = -_STANDARD_NORMAL.inv_cdf(eps)  # z_{1-eps}; Wichura's AS241, about 1e-16 relative
    if measure == "var":
        return float(z)
    if measure == "cvar":
        return float(np.exp(-0.5 * z * z) / np.sqrt(2 * np.pi) / eps)
    return float(np.sqrt(-2.0 * np.log(eps)))  # evar


def threshold(measure: str, sigma: np.ndarray | float, *, d: float, eps: float) -> np.ndarray | float:
    """The Gaussian threshold ``t = d - k(eps) sigma`` of ``measure`` (``sigma = inf`` gives ``-inf``).

    Examples
    --------
    >>> round(threshold("evar", 0.2, d=1.01, eps=0.1), 6)  # d - sigma sqrt(-2 ln eps)
    0.580807
    """
    k = measure_factor(measure, eps)
    d = check_positive("d", d)
    sigma = _sigma_array(sigma)
    with np.errstate(invalid="ignore"):
        t = np.where(np.isinf(sigma), -np.inf if k > 0 else np.inf, d - k * np.where(np.isinf(sigma), 0.0, sigma))
    return float(t) if t.ndim == 0 else t


def _numeric_array(name: str, value: object, meaning: str, nan_note: str = "") -> np.ndarray:
    """``value`` as a float array without NaN (``inf`` allowed), else a one-line error naming ``name``."""
    try:
        out = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InvalidParameterError(f"{name} must be numeric ({meaning}), got {_short(value)!r}") from None
    if np.any(np.isnan(out)):
        raise InvalidParameterError(f"{name} must not contain NaN{nan_note}")
    return out


def _sigma_array(sigma: object) -> np.ndarray:
    """Standard deviations as a float array: >= 0, ``inf`` allowed (an unstable pair), no NaN."""
    try:
        sig = np.asarray(sigma, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InvalidParameterError(f"sigma must be numeric (standard deviations >= 0), got {_short(sigma)!r}") from None
    bad = np.isnan(sig) | (sig < 0)
    if np.any(bad):  # the value, and where it is in an array (the message said only 'got NaN or negative')
        first = float(sig[bad][0]) if sig.ndim else float(sig)
        at = f" at index {int(np.flatnonzero(bad.ravel())[0])}" if sig.ndim else ""
        raise InvalidParameterError(f"sigma must be >= 0 (inf allowed for an unstable or disconnected pair), got "
                                    f"{first!r}{at}")
    return sig


def _gaussian_risk(measure: Measure, sigma, d, c, eps):
    d = check_positive("d", d)
    c = check_c(c)
    return risk_from_threshold(threshold(measure, _sigma_array(sigma), d=d, eps=eps), d=d, c=c)


def var(sigma: np.ndarray | float, *, d: float = 1.01, c: float = 1.21, eps: float = 0.1) -> np.ndarray | float:
    """Value-at-Risk of collision for ``N(d, sigma**2)`` distances.

    The threshold is the eps-quantile ``t = d - sigma z_{1-eps}``.

    Parameters
    ----------
    sigma : array_like
        Standard deviations, >= 0 (``inf`` for an unstable pair).
    d : float, default 1.01
        Desired spacing.
    c : float, default 1.21
        Offset of the extreme-event sets, ``c >= 1``.
    eps : float, default 0.1
        Level in (0, 1).

    Returns
    -------
    ndarray or float
        Risk in ``[0, inf]``.

    References
    ----------
    Paper, Definition 1, eq. (var).

    Examples
    --------
    >>> round(var(0.1), 6)  # t = 1.01 - 0.1 * 1.2816 = 0.8818 > d/c
    0.0
    """
    return _gaussian_risk("var", sigma, d, c, eps)


def cvar(sigma: np.ndarray | float, *, d: float = 1.01, c: float = 1.21, eps: float = 0.1) -> np.ndarray | float:
    """Conditional Value-at-Risk: threshold ``E[X | X <= q_eps] = d - sigma phi(z_{1-eps}) / eps``.

    Uses the lower tail (the paper's eq. (cvar) conditions on the safe side; see
    PAPER-NOTES item 1). Parameters as in :func:`var`.

    Examples
    --------
    >>> round(cvar(0.2), 6)  # between VaR (0.130074) and EVaR (0.52896) of the same sigma
    0.322617
    """
    return _gaussian_risk("cvar", sigma, d, c, eps)


def evar(sigma: np.ndarray | float, *, d: float = 1.01, c: float = 1.21, eps: float = 0.1) -> np.ndarray | float:
    r"""Entropic Value-at-Risk (Theorem 1): threshold ``d - sigma sqrt(-2 ln eps)``.

    Equivalently, with ``kappa = d_eps / (sqrt(2) sigma)`` and ``d_eps = d / sqrt(-ln eps)``:
    0 if ``kappa >= c / (c - 1)``, ``1 / (1 - 1/kappa) - c`` if ``1 < kappa < c / (c - 1)``,
    ``inf`` if ``kappa <= 1``. Parameters as in :func:`var`.

    Examples
    --------
    >>> round(evar(0.2), 6)
    0.52896
    """
    return _gaussian_risk("evar", sigma, d, c, eps)


def chernoff_bound(x: np.ndarray | float, sigma: np.ndarray | float, *, d: float = 1.01) -> np.ndarray | float:
    """Chernoff certificate ``P(X <= x) <= exp(-(d - x)**2 / (2 sigma**2))`` for ``X ~ N(d, sigma**2)``.

    Returns 1 for ``x >= d`` (no information) and for infinite ``sigma``.

    Examples
    --------
    >>> round(chernoff_bound(0.5, 0.2), 6)  # P(distance <= 0.5) <= exp(-(1.01 - 0.5)**2 / 0.08)
    0.038726
    """
    d = check_positive("d", d)
    sigma = _sigma_array(sigma)
    x = _numeric_array("x", x, "distances")
    with np.errstate(divide="ignore", invalid="ignore"):
        expo = np.where(np.isinf(sigma), 0.0, -((d - x) ** 2) / (2 * sigma**2))
    out = np.where(x >= d, 1.0, np.exp(np.minimum(expo, 0.0)))
    return float(out) if out.ndim == 0 else out
