"""Exact gradient of every pair variance with respect to the edge weights.

With ``L = Q diag(lambda) Q^T`` and ``F(lambda) = f(lambda tau, beta tau)`` the variance
of pair j is ``sigma_j**2 = c1 e_j^T F(L) e_j`` (``e_j`` the adjacent-pair vector, F
applied on the complement of the constant vector). An edge ``e = (u, v)`` enters L as
``w_e b_e b_e^T`` with ``b_e = e_u - e_v``, so by the Daleckii-Krein formula

    d sigma_j**2 / d w_e = c1 sum_{k,l} P_kj U_ke Gamma_kl P_lj U_le,

with ``P = Q^T E~`` (pair vectors in the eigenbasis), ``U = Q^T B`` (edge vectors) and
``Gamma`` the first divided differences of F: ``Gamma_kl = (F_k - F_l) / (lambda_k -
lambda_l)``, ``Gamma_kk = F'(lambda_k) = tau df/ds1``. The formula is independent of the
basis chosen inside a repeated eigenvalue, so it holds for complete graphs and cycles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from risk_core._validation import check_array, check_platoon
from risk_core.delay_integral import delay_integral_and_derivative
from risk_core.exceptions import InvalidParameterError
from risk_core.statistics import variance_constant

__all__ = ["NEAR_EQUAL_RTOL", "VarianceGradient", "divided_differences", "variance_gradient"]

#: Eigenvalues closer than ``NEAR_EQUAL_RTOL * lambda_n`` use the mean of the two derivatives
#: instead of the divided difference (whose rounding error grows like ``1e-13 F / gap``); the
#: mean is exact to second order in the gap.
NEAR_EQUAL_RTOL = 1e-6


@dataclass(frozen=True, eq=False)
class VarianceGradient:
    """Pair variances of a weighted network and their gradient in the edge weights.

    Attributes
    ----------
    variance : ndarray, shape (n-1,)
        ``sigma_j**2`` (``inf`` for every pair when the network is unstable or disconnected).
    gradient : ndarray, shape (n-1, m)
        ``d sigma_j**2 / d w_e`` (``nan`` when ``variance`` is infinite).
    eigenvalues : ndarray, shape (n,)
        Ascending Laplacian eigenvalues.
    eigenvectors : ndarray, shape (n, n)
        Matching orthonormal eigenvectors (columns).
    """

    variance: np.ndarray
    gradient: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray

    @property
    def sigma(self) -> np.ndarray:
        """``sqrt(variance)``, shape (n-1,)."""
        return np.sqrt(self.variance)


def divided_differences(lam: np.ndarray, values: np.ndarray, derivatives: np.ndarray,
                        *, rtol: float = NEAR_EQUAL_RTOL) -> np.ndarray:
    """The matrix of first divided differences ``Gamma_kl`` of a function known at ``lam``.

    Parameters
    ----------
    lam, values, derivatives : ndarray, shape (p,)
        Points, function values and derivatives there.
    rtol : float
        Points closer than ``rtol * max|lam|`` count as equal: ``Gamma_kl`` is then the mean
        of the two derivatives.

    Returns
    -------
    ndarray, shape (p, p)
        Symmetric; ``derivatives`` on the diagonal.
    """
    diff = lam[:, None] - lam[None, :]
    close = np.abs(diff) <= rtol * max(float(np.abs(lam).max(initial=0.0)), np.finfo(float).tiny)
    with np.errstate(divide="ignore", invalid="ignore"):
        gamma = (values[:, None] - values[None, :]) / np.where(close, 1.0, diff)
    mean = 0.5 * (derivatives[:, None] + derivatives[None, :])
    return np.where(close, mean, gamma)


def variance_gradient(n: int, edges: np.ndarray, weights: np.ndarray, *, tau: float = 0.01, beta: float = 1 / 3,
                      g: float = 1.0, extra_laplacian: np.ndarray | None = None,
                      pairs: np.ndarray | None = None) -> VarianceGradient:
    """Pair variances ``sigma_j**2`` and their exact gradient in the weights of ``edges``.

    Parameters
    ----------
    n : int
        Number of vehicles.
    edges : ndarray of int, shape (m, 2)
        The edges whose weights are differentiated.
    weights : ndarray, shape (m,)
        Their weights (>= 0).
    tau, beta, g : float
        Platoon parameters.
    extra_laplacian : ndarray, shape (n, n), optional
        A constant Laplacian added to ``L(w)`` (fixed edges); not differentiated.
    pairs : ndarray of int, optional
        0-based pair indices ``j - 1`` whose gradient rows are wanted (default: all);
        other rows are 0.

    Returns
    -------
    VarianceGradient

    Notes
    -----
    Cost ``O(n^2 |pairs| m)``: per pair one ``(m x n) @ (n x n)`` product with ``Gamma``.

    Examples
    --------
    >>> import numpy as np
    >>> vg = variance_gradient(3, np.array([[0, 1], [1, 2]]), np.array([1.0, 1.0]))
    >>> vg.gradient.shape, bool(np.all(np.diag(vg.gradient) < 0))  # a pair's own edge lowers its variance
    ((2, 2), True)
    """
    tau, beta, g = check_platoon(tau=tau, beta=beta, g=g)
    edges = np.asarray(edges, dtype=int).reshape(-1, 2)
    w = check_array("weights", weights, ndim=1)
    if w.shape[0] != edges.shape[0]:
        raise InvalidParameterError(f"weights must have one entry per edge ({edges.shape[0]}), got {w.shape[0]}")
    if np.any(w < 0):
        raise InvalidParameterError("weights must be >= 0")
    u, v = edges[:, 0], edges[:, 1]
    lap = np.zeros((n, n)) if extra_laplacian is None else np.array(extra_laplacian, dtype=float)
    np.add.at(lap, (u, v), -w)
    np.add.at(lap, (v, u), -w)
    np.add.at(lap, (u, u), w)
    np.add.at(lap, (v, v), w)
    lam, q = scipy.linalg.eigh(lap, driver="evr")
    m = edges.shape[0]
    rows = np.arange(n - 1) if pairs is None else np.asarray(pairs, dtype=int)
    c1 = variance_constant(tau=tau, g=g)
    # The constant vector is always an eigenvector for 0; a connected graph has only one zero mode.
    scale = max(float(lam[-1]), 1.0)
    if n < 2 or lam[1] <= 1e-12 * scale:
        return VarianceGradient(np.full(n - 1, np.inf), np.full((n - 1, m), np.nan), lam, q)
    lam_nz, q_nz = lam[1:], q[:, 1:]
    f, df = delay_integral_and_derivative(lam_nz * tau, beta * tau)
    if not np.all(np.isfinite(f)):
        return VarianceGradient(np.full(n - 1, np.inf), np.full((n - 1, m), np.nan), lam, q)
    df = tau * df
    p = q_nz[1:, :] - q_nz[:-1, :]  # (n-1 pairs, n-1 modes): P^T
    variance = c1 * (p * p) @ f
    gamma = divided_differences(lam_nz, f, df)
    ub = q_nz[u, :] - q_nz[v, :]  # (m, n-1): U^T
    grad = np.zeros((n - 1, m))
    for j in rows if m else ():
        a = ub * p[j]  # (m, modes): P_kj U_ke
        grad[j] = c1 * np.einsum("ek,ek->e", a @ gamma, a)
    return VarianceGradient(variance, grad, lam, q)
