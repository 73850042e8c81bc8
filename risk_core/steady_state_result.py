"""The result of :func:`risk_core.steady_state` (shared by its dense and sparse methods).

``SteadyState`` holds the exact stationary statistics of the inter-vehicle distances;
:func:`unstable_state` is the state of a connected network with an eigenvalue at or above the
stability ceiling (every variance infinite), and :func:`variance_constant` the ``c1`` of
``sigma_j**2 = c1 sum_k (e_j^T q_k)^2 f(lambda_k tau, beta tau)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from risk_core._limits import dense_eigh_bytes
from risk_core._validation import check_positive
from risk_core.exceptions import InvalidParameterError
from risk_core.graphs import PlatoonGraph
from risk_core.serialization import Record
from risk_core.stability import StabilityReport, stability_ceiling

if TYPE_CHECKING:
    from risk_core.expansion import CertifiedExpansion
    from risk_core.extreme_eigenvalues import CertifiedSpectrum

__all__ = ["SteadyState", "unstable_state", "variance_constant"]


def variance_constant(*, tau: float, g: float) -> float:
    """``c1 = g**2 tau**3 / (2 pi)`` of eq. (steady_state_var).

    Raises :class:`InvalidParameterError` when ``c1`` leaves the normal floating-point range
    (``tau`` below about 1e-100 or ``g`` above about 1e150), where ``c1 f`` would be ``0 * inf``.

    Examples
    --------
    >>> variance_constant(tau=0.01, g=1.0) == 0.01 ** 3 / (2 * 3.141592653589793)
    True
    """
    tau, g = check_positive("tau", tau), check_positive("g", g)
    try:
        c1 = g * g * tau**3 / (2.0 * np.pi)
    except OverflowError:  # Python floats raise where numpy would give inf
        c1 = float("inf")
    if not 1e-300 < c1 < 1e300:
        raise InvalidParameterError(f"tau = {tau:g} and g = {g:g} make c1 = g^2 tau^3 / (2 pi) = {c1:g}, outside the "
                                    "floating-point range (1e-300, 1e300)")
    return c1


@dataclass(frozen=True, eq=False)
class SteadyState(Record):
    """Steady-state statistics of a platoon.

    Attributes
    ----------
    eigenvalues : ndarray, shape (n,)
        Laplacian eigenvalues, ascending. NaN for the eigenvalues that were not computed: because
        ``lambda_n`` alone proved the platoon unstable before the dense eigendecomposition
        (``lambda_1`` and ``lambda_n`` are then known), or by the sparse method (which knows the zero
        eigenvalues, ``lambda_2`` and ``lambda_n``; their certified enclosures are in ``spectrum``).
    f_values : ndarray, shape (n,)
        ``f(lambda_k tau, beta tau)``; ``inf`` for zero modes and modes outside S; NaN where the
        eigenvalue was not computed.
    sigma : ndarray, shape (n-1,)
        Standard deviation of each distance; ``inf`` where no stationary law exists.
    stability : StabilityReport
        Result of the spectrum check.
    pair_notes : tuple of str
        For each pair, ``""`` or why its variance is infinite.
    n_components : int
        Number of connected components of the graph.
    method : str
        ``"dense"`` (eigendecomposition, exact to rounding) or ``"sparse"`` (pair coordinates with the
        certified expansion of f, :mod:`risk_core.sparse_statistics`).
    error_bound : float
        Proven relative bound on every ``sigma_j**2`` from the method (``0.0`` for the dense method:
        exact to rounding); rounding aside.
    rounding_check : float
        Sparse method: largest relative difference of ``sigma_j**2`` to an independent solve at a few pairs
        (an estimate of the rounding); ``0.0`` for the dense method.
    spectrum : CertifiedSpectrum or None
        Sparse method: the certified enclosure of ``lambda_2`` and ``lambda_n`` (of the component with the
        widest spectrum interval when disconnected).
    expansion : CertifiedExpansion or None
        Sparse method: the expansion of f used (of the last component when disconnected).
    """

    eigenvalues: np.ndarray
    f_values: np.ndarray
    sigma: np.ndarray
    stability: StabilityReport
    pair_notes: tuple[str, ...]
    n_components: int
    _modes: np.ndarray  # E[j, k] = q_k[j] - q_k[j-1], shape (n-1, n)
    _c1: float
    method: str = "dense"
    error_bound: float = 0.0
    rounding_check: float = 0.0
    spectrum: CertifiedSpectrum | None = None
    expansion: CertifiedExpansion | None = None

    @property
    def variance(self) -> np.ndarray:
        """``sigma**2``, shape (n-1,)."""
        return self.sigma**2

    def covariance(self) -> np.ndarray:
        """Full covariance of the n-1 distances, shape (n-1, n-1); ``inf`` rows/columns for infinite pairs.

        Only from the dense method (the sparse method computes the variances, not the n x n covariance).
        """
        if self.method != "dense" and np.isfinite(self.sigma).any():
            n = self.sigma.size + 1
            raise InvalidParameterError(
                f"the covariance of all {n - 1} distances is not available from method='sparse' (it computes "
                f"each pair's variance, not the dense {n - 1} x {n - 1} matrix); use steady_state(..., "
                f"method='dense'), which needs about {dense_eigh_bytes(n) / 1e9:.3g} GB")
        if not np.isfinite(self.sigma).any():
            return np.full((self.sigma.size, self.sigma.size), np.inf)
        finite = np.isfinite(self.f_values)
        e = self._modes[:, finite]
        cov = self._c1 * (e * self.f_values[finite]) @ e.T
        bad = ~np.isfinite(self.sigma)
        cov[bad, :] = np.inf
        cov[:, bad] = np.inf
        return cov


def unstable_state(pg: PlatoonGraph, lam_n: float, *, tau: float, beta: float, g: float,
                    method: str = "dense") -> SteadyState:
    """The steady state of a connected graph whose ``lambda_n`` is at or above the ceiling (or ``beta tau >= 1``)."""
    ceiling = stability_ceiling(beta, tau)
    if ceiling > 0:
        message = f"lambda_{pg.n} = {lam_n:.6g} is at or above the stability ceiling {ceiling:.6g}"
    else:
        message = f"beta*tau = {beta * tau:g} >= 1: no eigenvalue is stable for this beta and tau"
    lam = np.full(pg.n, np.nan)
    lam[0], lam[-1] = 0.0, lam_n
    report = StabilityReport(False, ceiling, pg.n if ceiling > 0 else 2, lam_n if ceiling > 0 else None, message)
    return SteadyState(lam, np.full(pg.n, np.inf), np.full(pg.n - 1, np.inf), report,
                       tuple([f"unstable: {message}"] * (pg.n - 1)), 1, np.zeros((pg.n - 1, 0)),
                       variance_constant(tau=tau, g=g), method)
