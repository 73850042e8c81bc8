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

A minimax method needs the gradient of a *weighted sum* ``sum_j p_j sigma_j**2`` (the active
pairs weighted by their multipliers) far more often than the whole Jacobian. Summed over j the
formula collapses to one congruence: with ``S = P diag(p) P^T`` (modes x modes) and
``N = Q (Gamma o S) Q^T``,

    d (sum_j p_j sigma_j**2) / d w_e = c1 b_e^T N b_e = c1 (N_uu + N_vv - 2 N_uv),

``O(n^3)`` for every edge at once instead of ``O(n^2 m)`` per pair (:meth:`PairSpectrum.weighted_gradient`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.linalg.blas

from risk_core._validation import check_array, check_platoon
from risk_core.delay_integral import delay_integral_and_derivative
from risk_core.exceptions import InvalidParameterError
from risk_core.statistics import variance_constant

__all__ = [
    "LOW_RANK_RTOL",
    "NEAR_EQUAL_RTOL",
    "PairSpectrum",
    "VarianceGradient",
    "divided_differences",
    "pair_spectrum",
    "scaled_pair_spectrum",
    "variance_gradient",
]

#: Eigenvalues closer than ``NEAR_EQUAL_RTOL * lambda_n`` use the mean of the two derivatives
#: instead of the divided difference (whose rounding error grows like ``1e-13 F / gap``); the
#: mean is exact to second order in the gap.
NEAR_EQUAL_RTOL = 1e-6
#: Relative truncation of the spectrum of ``Gamma`` in :meth:`PairSpectrum.jacobian` (the dropped part changes a
#: gradient entry by at most ``c1 rtol max|s| |P_j o u_e|^2``).
LOW_RANK_RTOL = 1e-14
#: Columns of the randomised range finder of :meth:`PairSpectrum.low_rank_divided`.
_SKETCH = 16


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

    Examples
    --------
    For ``F(x) = x**3`` the divided differences are ``x_k**2 + x_k x_l + x_l**2`` exactly; the two points
    ``2`` and ``2 + 1e-9`` count as equal and get the mean of their derivatives, which agrees to second
    order in the gap:

    >>> import numpy as np
    >>> lam = np.array([1.0, 2.0, 2.0 + 1e-9, 5.0])
    >>> gamma = divided_differences(lam, lam**3, 3 * lam**2)
    >>> exact = lam[:, None] ** 2 + lam[:, None] * lam[None, :] + lam[None, :] ** 2
    >>> bool(np.allclose(gamma, exact, rtol=1e-12, atol=0)), float(gamma[0, 3])  # (125 - 1) / (5 - 1)
    (True, 31.0)
    """
    diff = lam[:, None] - lam[None, :]
    close = np.abs(diff) <= rtol * max(float(np.abs(lam).max(initial=0.0)), np.finfo(float).tiny)
    with np.errstate(divide="ignore", invalid="ignore"):
        gamma = (values[:, None] - values[None, :]) / np.where(close, 1.0, diff)
    mean = 0.5 * (derivatives[:, None] + derivatives[None, :])
    return np.where(close, mean, gamma)


@dataclass(frozen=True, eq=False)
class PairSpectrum:
    """One eigendecomposition of ``L(w)`` with what every variance gradient needs.

    Attributes
    ----------
    eigenvalues : ndarray, shape (n,)
        Ascending Laplacian eigenvalues.
    eigenvectors : ndarray, shape (n, n)
        Matching orthonormal eigenvectors (columns).
    variance : ndarray, shape (n-1,)
        ``sigma_j**2`` (``inf`` for every pair when the network is unstable or disconnected).
    finite : bool
        Whether ``variance`` is finite (then the fields below are set).
    pair_coordinates : ndarray, shape (n-1, n-1) or None
        ``P^T``: row j holds the pair vector ``e_j`` in the eigenbasis of the non-zero modes.
    divided : ndarray, shape (n-1, n-1) or None
        ``Gamma``, the first divided differences of ``F`` at the non-zero eigenvalues.
    c1 : float
        The variance constant ``g^2 tau^3 / (2 pi)``.
    """

    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    variance: np.ndarray
    finite: bool
    pair_coordinates: np.ndarray | None
    divided: np.ndarray | None
    c1: float

    def weighted_gradient(self, edges: np.ndarray, pair_weights: np.ndarray) -> np.ndarray:
        """Exact gradient of ``sum_j p_j sigma_j**2`` in the weights of ``edges``, ``O(n^3)``.

        Parameters
        ----------
        edges : ndarray of int, shape (m, 2)
        pair_weights : ndarray, shape (n-1,)
            ``p_j`` (any real numbers; zeros skip their pairs).

        Returns
        -------
        ndarray, shape (m,)
            ``nan`` when the variances are infinite.

        Examples
        --------
        >>> import numpy as np
        >>> edges = np.array([[0, 1], [1, 2], [0, 2]])
        >>> ps = pair_spectrum(3, edges, np.array([1.0, 2.0, 0.5]))
        >>> full = variance_gradient(3, edges, np.array([1.0, 2.0, 0.5])).gradient
        >>> bool(np.allclose(ps.weighted_gradient(edges, np.array([0.3, 0.7])), 0.3 * full[0] + 0.7 * full[1]))
        True
        """
        edges = np.asarray(edges, dtype=int).reshape(-1, 2)
        p = np.asarray(pair_weights, dtype=float)
        if not self.finite:
            return np.full(edges.shape[0], np.nan)
        active = np.flatnonzero(p)
        if active.size == 0:
            return np.zeros(edges.shape[0])  # the gradient of the empty combination (dsyrk refuses 0 rows)
        coords = self.pair_coordinates if active.size == p.size else self.pair_coordinates[active]  # (k, modes)
        if np.all(p[active] > 0):  # P diag(p) P^T by a symmetric rank-k update (half the flops of a gemm)
            half = scipy.linalg.blas.dsyrk(1.0, np.sqrt(p[active])[:, None] * coords, trans=1)
            s = np.triu(half) + np.triu(half, 1).T
        else:
            s = coords.T @ (p[active, None] * coords)  # O(k n^2)
        q = self.eigenvectors[:, 1:]
        a = q @ (self.divided * s)  # N = a q^T
        return self.c1 * _edge_quadratic(a, q, edges)

    def jacobian(self, edges: np.ndarray, pairs: np.ndarray | None = None, *,
                 rtol: float = LOW_RANK_RTOL) -> np.ndarray:
        """Gradient rows ``d sigma_j**2 / d w_e`` of the pairs ``pairs`` (default all), ``O(r n^3)``.

        ``Gamma`` (a Loewner matrix of the smooth ``F``) is numerically of tiny rank ``r``:
        ``Gamma ~ G diag(s) G^T``, its eigenvalues below ``rtol * max|s|`` dropped (:meth:`low_rank_divided`).
        Then ``d sigma_j**2 / d w_e = c1 sum_r s_r (b_e^T M_r e_j)^2`` with
        ``M_r = Q diag(G_r) Q^T``: ``r`` dense products for all pairs and edges at once,
        instead of the ``O(n^2 m)`` per pair of :func:`variance_gradient`.

        Parameters
        ----------
        edges : ndarray of int, shape (m, 2)
        pairs : ndarray of int, optional
            0-based pair indices ``j - 1`` of the rows wanted.
        rtol : float, default LOW_RANK_RTOL
            Relative truncation of ``Gamma``'s spectrum.

        Returns
        -------
        ndarray, shape (len(pairs), m)
            ``nan`` when the variances are infinite.

        Examples
        --------
        >>> import numpy as np
        >>> edges = np.array([[0, 1], [1, 2], [0, 2], [2, 3]])
        >>> w = np.array([1.0, 2.0, 0.5, 1.5])
        >>> full = variance_gradient(4, edges, w).gradient
        >>> bool(np.allclose(pair_spectrum(4, edges, w).jacobian(edges), full, rtol=1e-9, atol=1e-14))
        True
        """
        edges = np.asarray(edges, dtype=int).reshape(-1, 2)
        rows = np.arange(self.variance.size) if pairs is None else np.asarray(pairs, dtype=int)
        if not self.finite:
            return np.full((rows.size, edges.shape[0]), np.nan)
        s, g = self.low_rank_divided(rtol)
        q = self.eigenvectors[:, 1:]
        pt = self.pair_coordinates[rows].T  # (modes, k): Q^T e_j
        u, v = edges[:, 0], edges[:, 1]
        out = np.zeros((edges.shape[0], rows.size))
        for r in range(s.size):
            d = (q * g[:, r]) @ pt  # (n, k): M_r e_j
            a = d[u]
            a -= d[v]  # (m, k): b_e^T M_r e_j
            a *= a
            a *= s[r]
            out += a
        out *= self.c1
        return out.T

    def low_rank_divided(self, rtol: float = LOW_RANK_RTOL) -> tuple[np.ndarray, np.ndarray]:
        """``(s, G)`` with ``Gamma ~ G diag(s) G^T``: the eigenpairs of ``Gamma`` with ``|s| > rtol max|s|``.

        A randomised range finder (``_SKETCH`` seeded Gaussian columns, ``O(n^2)``) whose residual
        ``||Gamma - G diag(s) G^T||_F`` is checked exactly; where it is above ``rtol max|s| sqrt(n)``
        (a rank above the sketch) the dense eigendecomposition of ``Gamma`` is taken instead.

        Returns
        -------
        s : ndarray, shape (r,)
        G : ndarray, shape (n-1, r)
        """
        if not self.finite:
            raise InvalidParameterError("low_rank_divided needs a finite spectrum (stable and connected)")
        gamma = self.divided
        size = gamma.shape[0]
        if size > 4 * _SKETCH:
            basis, _ = np.linalg.qr(gamma @ np.random.default_rng(0).standard_normal((size, _SKETCH)))
            s, u = np.linalg.eigh(basis.T @ gamma @ basis)
            keep = np.abs(s) > rtol * float(np.abs(s).max(initial=0.0))
            s, g = s[keep], basis @ u[:, keep]
            if np.linalg.norm(gamma - (g * s) @ g.T) <= rtol * float(np.abs(s).max(initial=0.0)) * math.sqrt(size):
                return s, g
        s, g = scipy.linalg.eigh(gamma, driver="evr")
        keep = np.abs(s) > rtol * float(np.abs(s).max(initial=0.0))
        return s[keep], g[:, keep]


#: Edges per block of :func:`_edge_quadratic` (two blocks of rows of length n in memory at a time).
_EDGE_BLOCK = 512


def _edge_quadratic(a: np.ndarray, q: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """``b_e^T a q^T b_e = (a_u - a_v) . (q_u - q_v)`` for every edge, in blocks of edges (``O(n m)``, no ``n^3``)."""
    u, v = edges[:, 0], edges[:, 1]
    out = np.empty(u.size)
    for lo in range(0, u.size, _EDGE_BLOCK):
        uu, vv = u[lo:lo + _EDGE_BLOCK], v[lo:lo + _EDGE_BLOCK]
        out[lo:lo + _EDGE_BLOCK] = np.einsum("ek,ek->e", a[uu] - a[vv], q[uu] - q[vv])
    return out


def _laplacian(n: int, edges: np.ndarray, w: np.ndarray, extra_laplacian: np.ndarray | None) -> np.ndarray:
    u, v = edges[:, 0], edges[:, 1]
    lap = np.zeros((n, n)) if extra_laplacian is None else np.array(extra_laplacian, dtype=float)
    np.add.at(lap, (u, v), -w)
    np.add.at(lap, (v, u), -w)
    np.add.at(lap, (u, u), w)
    np.add.at(lap, (v, v), w)
    return lap


def _checked(edges: np.ndarray, weights: np.ndarray, tau: float, beta: float, g: float):
    tau, beta, g = check_platoon(tau=tau, beta=beta, g=g)
    edges = np.asarray(edges, dtype=int).reshape(-1, 2)
    w = check_array("weights", weights, ndim=1)
    if w.shape[0] != edges.shape[0]:
        raise InvalidParameterError(f"weights must have one entry per edge ({edges.shape[0]}), got {w.shape[0]}")
    if np.any(w < 0):
        raise InvalidParameterError("weights must be >= 0")
    return edges, w, tau, beta, g


def pair_spectrum(n: int, edges: np.ndarray, weights: np.ndarray, *, tau: float = 0.01, beta: float = 1 / 3,
                  g: float = 1.0, extra_laplacian: np.ndarray | None = None) -> PairSpectrum:
    """Eigendecompose ``L(w)`` once: pair variances and the data of their gradients.

    Parameters
    ----------
    n : int
        Number of vehicles.
    edges : ndarray of int, shape (m, 2)
    weights : ndarray, shape (m,)
        Their weights (>= 0).
    tau, beta, g : float
        Platoon parameters.
    extra_laplacian : ndarray, shape (n, n), optional
        A constant Laplacian added to ``L(w)`` (fixed edges).

    Returns
    -------
    PairSpectrum

    Examples
    --------
    Two vehicles joined by one edge of weight ``w``: ``lambda_2 = 2 w`` and the pair vector has squared
    norm 2, so ``sigma_1**2 = 2 c1 f(2 w tau, beta tau)`` with ``c1 = g**2 tau**3 / (2 pi)``:

    >>> import numpy as np
    >>> from risk_core import delay_integral
    >>> tau, beta, w = 0.01, 1 / 3, 1.5
    >>> ps = pair_spectrum(2, np.array([[0, 1]]), np.array([w]), tau=tau, beta=beta)
    >>> closed = 2 * tau**3 / (2 * np.pi) * delay_integral(2 * w * tau, beta * tau)
    >>> ps.finite, round(float(ps.variance[0]), 6), bool(np.isclose(ps.variance[0], closed, rtol=1e-13, atol=0))
    (True, 0.334465, True)

    A disconnected network (vehicle 2 has no edge) has infinite variances:

    >>> ps = pair_spectrum(3, np.array([[0, 1]]), np.array([1.0]))
    >>> ps.finite, ps.variance.tolist()
    (False, [inf, inf])
    """
    edges, w, tau, beta, g = _checked(edges, weights, tau, beta, g)
    lam, q = scipy.linalg.eigh(_laplacian(n, edges, w, extra_laplacian), driver="evd")
    return _spectrum_of(lam, q, tau, beta, g)


def scaled_pair_spectrum(ps: PairSpectrum, alpha: float, *, tau: float = 0.01, beta: float = 1 / 3,
                         g: float = 1.0) -> PairSpectrum:
    """The pair spectrum of ``alpha L`` from that of ``L`` (same eigenvectors): no eigendecomposition.

    Examples
    --------
    >>> import numpy as np
    >>> edges, w = np.array([[0, 1], [1, 2], [0, 2]]), np.array([1.0, 2.0, 0.5])
    >>> a, b = scaled_pair_spectrum(pair_spectrum(3, edges, w), 0.5), pair_spectrum(3, edges, 0.5 * w)
    >>> bool(np.allclose(a.variance, b.variance, rtol=1e-12, atol=0))
    True
    """
    if not alpha > 0:
        raise InvalidParameterError(f"alpha must be > 0, got {alpha!r}")
    tau, beta, g = check_platoon(tau=tau, beta=beta, g=g)
    return _spectrum_of(alpha * ps.eigenvalues, ps.eigenvectors, tau, beta, g)


def _spectrum_of(lam: np.ndarray, q: np.ndarray, tau: float, beta: float, g: float) -> PairSpectrum:
    n = lam.size
    c1 = variance_constant(tau=tau, g=g)
    infinite = PairSpectrum(lam, q, np.full(n - 1, np.inf), False, None, None, c1)
    # The constant vector is always an eigenvector for 0; a connected graph has only one zero mode.
    scale = float(lam[-1])  # relative: a budget of 1e-20 gives tiny, not zero, eigenvalues
    if n < 2 or scale <= 0 or lam[1] <= 1e-12 * scale:
        return infinite
    lam_nz, q_nz = lam[1:], q[:, 1:]
    f, df = delay_integral_and_derivative(lam_nz * tau, beta * tau)
    if not np.all(np.isfinite(f)):
        return infinite
    coords = q_nz[1:, :] - q_nz[:-1, :]  # (n-1 pairs, n-1 modes): P^T
    variance = c1 * (coords * coords) @ f
    return PairSpectrum(lam, q, variance, True, coords, divided_differences(lam_nz, f, tau * df), c1)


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
    Cost ``O(n^2 |pairs| m)``: per pair one ``(m x n) @ (n x n)`` product with ``Gamma``. For
    the gradient of a weighted sum of variances use :meth:`PairSpectrum.weighted_gradient` (``O(n^3)``).

    Examples
    --------
    >>> import numpy as np
    >>> vg = variance_gradient(3, np.array([[0, 1], [1, 2]]), np.array([1.0, 1.0]))
    >>> vg.gradient.shape, bool(np.all(np.diag(vg.gradient) < 0))  # a pair's own edge lowers its variance
    ((2, 2), True)
    """
    edges, w, tau, beta, g = _checked(edges, weights, tau, beta, g)
    ps = pair_spectrum(n, edges, w, tau=tau, beta=beta, g=g, extra_laplacian=extra_laplacian)
    m = edges.shape[0]
    lam, q = ps.eigenvalues, ps.eigenvectors
    if not ps.finite:
        return VarianceGradient(ps.variance, np.full((n - 1, m), np.nan), lam, q)
    rows = np.arange(n - 1) if pairs is None else np.asarray(pairs, dtype=int)
    u, v = edges[:, 0], edges[:, 1]
    ub = q[u, 1:] - q[v, 1:]  # (m, n-1): U^T
    grad = np.zeros((n - 1, m))
    for j in rows if m else ():
        a = ub * ps.pair_coordinates[j]  # (m, modes): P_kj U_ke
        grad[j] = ps.c1 * np.einsum("ek,ek->e", a @ ps.divided, a)
    return VarianceGradient(ps.variance, grad, lam, q)
