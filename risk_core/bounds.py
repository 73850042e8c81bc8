"""Spectral bounds on the EVaR of every pair (Theorem 2, corrected).

Because ``sum_{k>=2} (e_j^T q_k)**2 = 2`` for every pair j, each variance
``sigma_j**2 = c1 sum_k (e_j^T q_k)**2 f_k`` lies between ``2 c1 min_k f_k`` and
``2 c1 max_k f_k`` (k = 2..n). These *spectrum* bounds always hold. Theorem 2
replaces ``max_k f_k`` by ``f(lambda_2 tau, beta tau)`` and ``min_k f_k`` by
``f(lambda_n tau, beta tau)``, which is valid only while ``f`` decreases over the
spectrum, i.e. when ``lambda_n <= lambda*`` (the monotone ceiling). See
PAPER-NOTES items 2-4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from risk_core._validation import check_array, check_c, check_eps, check_platoon, check_positive
from risk_core.delay_integral import delay_integral, monotone_ceiling
from risk_core.exceptions import InvalidParameterError
from risk_core.measures import Measure, _gaussian_risk
from risk_core.serialization import Record
from risk_core.statistics import variance_constant

__all__ = ["SpectralBounds", "spectral_bounds"]


@dataclass(frozen=True)
class SpectralBounds(Record):
    """Bounds on the per-pair risk from the Laplacian spectrum.

    Attributes
    ----------
    upper, lower : float
        Theorem 2's worst-case bound (from ``lambda_2``) and inherent-risk bound
        (from ``lambda_n``), with all three branches of Theorem 1.
    theorem_valid : bool
        True when ``lambda_n <= lambda*`` and the spectrum is stable: then
        ``lower <= risk_j <= upper`` for every pair.
    spectrum_upper, spectrum_lower : float
        Bounds from ``max_k f_k`` and ``min_k f_k``; valid on all of S.
    kappa_upper, kappa_lower : float
        ``kappa* = d_eps / (2 sqrt(c1 f))`` at ``lambda_2`` and ``lambda_n``.
    monotone_ceiling : float
        ``lambda*``.
    measure : str
        The risk measure bounded (``evar`` unless asked otherwise).
    """

    upper: float
    lower: float
    theorem_valid: bool
    spectrum_upper: float
    spectrum_lower: float
    kappa_upper: float
    kappa_lower: float
    monotone_ceiling: float
    measure: str


def spectral_bounds(eigenvalues: np.ndarray, *, tau: float = 0.01, beta: float = 1 / 3, g: float = 1.0,
                    d: float = 1.01, c: float = 1.21, eps: float = 0.1, measure: Measure = "evar") -> SpectralBounds:
    """Theorem 2's bounds (corrected) and the always-valid spectrum bounds.

    Parameters
    ----------
    eigenvalues : array_like, shape (n,)
        Laplacian eigenvalues (``lambda_1 = 0`` first after sorting).
    tau, beta, g, d, c, eps : float
        Platoon parameters, as everywhere.
    measure : {"evar", "cvar", "var"}, default "evar"
        The same argument bounds VaR and CVaR, which are increasing in sigma too.

    Returns
    -------
    SpectralBounds

    References
    ----------
    Paper, Theorem 2, with ``E* = `` Theorem 1 at ``kappa*`` (the paper's formula
    drops ``- c``) and the monotonicity hypothesis made explicit.

    Examples
    --------
    The 8-cycle on 11 vehicles (case-study parameters): ``lambda_n`` is below the monotone ceiling, so
    Theorem 2 holds, and its bounds bracket the exact EVaR of every pair (:func:`risk_core.assess_risk`):

    >>> from risk_core import assess_risk
    >>> report = assess_risk("pcycle:11:8")
    >>> b = spectral_bounds(report.eigenvalues)
    >>> b.theorem_valid, round(b.lower, 4), round(b.upper, 4)
    (True, 0.317, 0.876)
    >>> exact = [pair.evar for pair in report.pairs]
    >>> bool(b.lower <= min(exact) <= max(exact) <= b.upper), round(max(exact), 4)
    (True, 0.5066)

    On the complete graph with unit weights every ``lambda_k`` is ``n``: both bounds are exact.

    >>> b = spectral_bounds(assess_risk("complete:11").eigenvalues)
    >>> round(b.lower, 6) == round(b.upper, 6) == round(assess_risk("complete:11").worst("evar"), 6)
    True
    """
    tau, beta, g = check_platoon(tau=tau, beta=beta, g=g)
    d, c, eps = check_positive("d", d), check_c(c), check_eps(eps)
    lam = np.sort(check_array("eigenvalues", eigenvalues, ndim=1))
    if lam.size < 2:
        raise InvalidParameterError(f"eigenvalues must hold the n >= 2 Laplacian eigenvalues of a platoon, got "
                                    f"{lam.size}")
    c1 = variance_constant(tau=tau, g=g)
    f = delay_integral(lam[1:] * tau, beta * tau) if lam[1] > 0 else np.full(lam.size - 1, np.inf)
    f = np.atleast_1d(f)
    lam_star = monotone_ceiling(beta, tau)
    d_eps = d / np.sqrt(-np.log(eps))

    def risk(fk: float) -> float:
        return float(_gaussian_risk(measure, np.sqrt(2 * c1 * fk), d, c, eps))

    def kappa(fk: float) -> float:
        return float(d_eps / (2 * np.sqrt(c1 * fk))) if np.isfinite(fk) else 0.0

    stable = bool(np.all(np.isfinite(f)))
    return SpectralBounds(
        upper=risk(f[0]), lower=risk(f[-1]),
        theorem_valid=stable and bool(lam[-1] <= lam_star),
        spectrum_upper=risk(f.max()), spectrum_lower=risk(f.min()),
        kappa_upper=kappa(f[0]), kappa_lower=kappa(f[-1]),
        monotone_ceiling=lam_star, measure=measure,
    )
