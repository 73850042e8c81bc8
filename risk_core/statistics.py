"""Exact steady-state statistics of the inter-vehicle distances.

With ``L = Q diag(lambda) Q^T`` and ``c1 = g**2 tau**3 / (2 pi)`` the distances
``d_j = x_j - x_{j-1}`` (pair j = 1..n-1) are jointly Gaussian with mean ``d``
and covariance ``Sigma = c1 E diag(f_k) E^T``, ``E[j, k] = q_k[j] - q_k[j-1]``,
``f_k = f(lambda_k tau, beta tau)``, summed over the non-zero modes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from risk_core._validation import check_platoon
from risk_core.delay_integral import delay_integral
from risk_core.graphs import PlatoonGraph, as_graph
from risk_core.stability import StabilityReport, check_spectrum

__all__ = ["SteadyState", "distance_covariance", "steady_state", "variance_constant"]


def variance_constant(*, tau: float, g: float) -> float:
    """``c1 = g**2 tau**3 / (2 pi)`` of eq. (steady_state_var)."""
    return g * g * tau**3 / (2.0 * np.pi)


@dataclass(frozen=True, eq=False)
class SteadyState:
    """Steady-state statistics of a platoon.

    Attributes
    ----------
    eigenvalues : ndarray, shape (n,)
        Laplacian eigenvalues, ascending.
    f_values : ndarray, shape (n,)
        ``f(lambda_k tau, beta tau)``; ``inf`` for zero modes and modes outside S.
    sigma : ndarray, shape (n-1,)
        Standard deviation of each distance; ``inf`` where no stationary law exists.
    stability : StabilityReport
        Result of the spectrum check.
    pair_notes : tuple of str
        For each pair, ``""`` or why its variance is infinite.
    n_components : int
        Number of connected components of the graph.
    """

    eigenvalues: np.ndarray
    f_values: np.ndarray
    sigma: np.ndarray
    stability: StabilityReport
    pair_notes: tuple[str, ...]
    n_components: int
    _modes: np.ndarray  # E[j, k] = q_k[j] - q_k[j-1], shape (n-1, n)
    _c1: float

    @property
    def variance(self) -> np.ndarray:
        """``sigma**2``, shape (n-1,)."""
        return self.sigma**2

    def covariance(self) -> np.ndarray:
        """Full covariance of the n-1 distances, shape (n-1, n-1); ``inf`` rows/columns for infinite pairs."""
        finite = np.isfinite(self.f_values)
        e = self._modes[:, finite]
        cov = self._c1 * (e * self.f_values[finite]) @ e.T
        bad = ~np.isfinite(self.sigma)
        cov[bad, :] = np.inf
        cov[:, bad] = np.inf
        return cov


def steady_state(graph: object, *, tau: float = 0.01, beta: float = 1 / 3, g: float = 1.0) -> SteadyState:
    """Stationary statistics of every inter-vehicle distance (eq. steady_state_var).

    Parameters
    ----------
    graph : graph-like
        Anything :func:`risk_core.as_graph` accepts (Laplacian, adjacency matrix,
        networkx graph, edge list, SPEC string).
    tau : float, default 0.01
        Communication delay.
    beta : float, default 1/3
        Position-feedback gain.
    g : float, default 1.0
        Disturbance intensity.

    Returns
    -------
    SteadyState

    Notes
    -----
    ``sigma_j**2 = c1 sum_{k>=2} (e_j^T q_k)**2 f(lambda_k tau, beta tau)``. When the
    spectrum is unstable every sigma is ``inf``. When the graph is disconnected,
    pairs whose vehicles lie in different components have ``sigma = inf`` (their
    distance drifts like a random walk); pairs inside a component keep their
    finite stationary variance.

    References
    ----------
    Paper, eq. (steady_state_var).

    Examples
    --------
    >>> s = steady_state("complete:2", tau=0.01, beta=1/3, g=1.0)
    >>> from risk_core import delay_integral
    >>> c1 = 0.01**3 / (2 * 3.141592653589793)
    >>> bool(abs(s.sigma[0]**2 - 2 * c1 * delay_integral(2 * 0.01, 0.01 / 3)) < 1e-12)
    True
    """
    tau, beta, g = check_platoon(tau=tau, beta=beta, g=g)
    pg: PlatoonGraph = as_graph(graph)
    lam, q = scipy.linalg.eigh(pg.laplacian(), driver="evr")
    labels = pg.components()
    n_comp = int(labels.max()) + 1
    lam[:n_comp] = 0.0  # exactly as many zero modes as components
    lam = np.maximum(lam, 0.0)
    c1 = variance_constant(tau=tau, g=g)
    modes = q[1:, :] - q[:-1, :]
    f = np.full(pg.n, np.inf)
    f[n_comp:] = delay_integral(lam[n_comp:] * tau, beta * tau)
    if n_comp > 1:
        report = check_spectrum(np.concatenate([[0.0], lam[n_comp:]]), beta=beta, tau=tau)
        detail = report.message if not report.stable else "each component is stable on its own"
        report = StabilityReport(False, report.ceiling, 2, 0.0,
                                 f"the graph has {n_comp} connected components; {detail}")
    else:
        report = check_spectrum(lam, beta=beta, tau=tau)
    notes = [""] * (pg.n - 1)
    unstable_modes = ~np.isfinite(f[n_comp:])
    if unstable_modes.any():
        sigma = np.full(pg.n - 1, np.inf)
        notes = [f"unstable: {report.message}"] * (pg.n - 1)
    else:
        e = modes[:, n_comp:]
        sigma = np.sqrt(c1 * (e * e) @ f[n_comp:])
        for j in range(pg.n - 1):
            if labels[j] != labels[j + 1]:
                sigma[j] = np.inf
                notes[j] = (f"vehicles {j} and {j + 1} are in different connected components: "
                            "their distance has no stationary distribution")
    return SteadyState(lam, f, sigma, report, tuple(notes), n_comp, modes, c1)


def distance_covariance(graph: object, *, tau: float = 0.01, beta: float = 1 / 3, g: float = 1.0) -> np.ndarray:
    """Covariance of the n-1 inter-vehicle distances, shape (n-1, n-1). See :func:`steady_state`."""
    return steady_state(graph, tau=tau, beta=beta, g=g).covariance()
