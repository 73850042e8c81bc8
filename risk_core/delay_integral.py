"""The delay integral ``f(s1, s2)`` of the stationary variance, computed exactly.

``f(s1, s2) / (2 pi)`` is the stationary variance of ``z`` in the unit-delay
scalar system ``z'' = -s1 z'(t-1) - s1 s2 z(t-1) + w`` driven by unit white
noise. We obtain it from the delay Lyapunov matrix of the equivalent
first-order delay system ``x' = A0 x + A1 x(t-1) + b w`` rather than from the
integral: the delay Lyapunov matrix solves a linear boundary-value problem on
``[0, 1]`` whose solution takes one 8x8 matrix exponential and one 8x8 linear
solve per point, vectorised over arrays. This is exact up to rounding and does
not suffer from the tall narrow peak of the integrand near the boundary of S.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from risk_core._validation import check_array, check_positive
from risk_core.stability import stability_limit_s1, stability_limit_s1_array

__all__ = [
    "delay_integral",
    "delay_integral_and_derivative",
    "delay_integral_derivative",
    "monotone_ceiling",
    "monotone_ceiling_s1",
]

_I2 = np.eye(2)


def _expm(m: np.ndarray, target: float = 0.5) -> np.ndarray:
    """Batched matrix exponential: degree-16 Taylor polynomial with scaling and squaring.

    Our matrices have 1-norm below 5 (``s1 < pi/2``, ``s2 < 1``); after scaling to
    norm <= 1/2 the degree-16 Taylor truncation is below ``0.5**17 / 17! ~ 2e-19``.
    The polynomial is evaluated by Paterson-Stockmeyer (powers up to ``A**4``, then
    Horner in ``A**4``): 6 products instead of 16. Works for any float dtype
    (``longdouble`` near the stability boundary) and for complex input (complex step).
    """
    norm = float(np.abs(m).sum(axis=-2).max()) if m.size else 0.0
    squarings = max(0, int(np.ceil(np.log2(norm / target)))) if norm > 0 else 0
    a1 = m / m.dtype.type(2.0**squarings)
    a2 = a1 @ a1
    a3 = a2 @ a1
    a4 = a2 @ a2
    eye = np.eye(m.shape[-1], dtype=m.dtype)
    coef = [1.0 / math.factorial(k) for k in range(17)]

    def block(j: int) -> np.ndarray:  # sum_{i=0..3} coef[4j + i] A^i
        return coef[4 * j] * eye + coef[4 * j + 1] * a1 + coef[4 * j + 2] * a2 + coef[4 * j + 3] * a3

    result = block(3) + coef[16] * a4
    for j in (2, 1, 0):
        result = block(j) + a4 @ result
    for _ in range(squarings):
        result = result @ result
    return result


def _lyapunov_variance(s1: np.ndarray, s2: np.ndarray) -> np.ndarray:
    """Stationary variance ``Var z`` for stable points (real or complex ``s1``), vectorised.

    Kharitonov's delay Lyapunov matrix ``U(theta) = int_0^inf K(t)^T W K(t + theta) dt``
    of the *transposed* system (fundamental matrix ``K^T``) gives the covariance
    ``P = U(0) = int_0^inf K(t) b b^T K(t)^T dt``. With ``Y(theta) = U(theta)`` and
    ``Z(theta) = U(theta - 1)`` on ``[0, 1]``::

        Y' = Y A0 + Z A1,   Z' = -A1^T Y - A0^T Z,
        Y(0) = Z(1),        Y(0) A0 + A0^T Y(0) + Z(0) A1 + A1^T Y(1) = -W,

    where here ``A0, A1`` are the transposed system matrices and ``W = b b^T``.
    """
    n = s1.shape[0]
    dtype = np.result_type(s1.dtype, s2.dtype)
    # Transposed system matrices (row-major vec: vec(Y A) = (I kron A^T) vec Y).
    a0 = np.zeros((n, 2, 2), dtype=dtype)
    a0[:, 1, 0] = 1.0
    a1 = np.zeros((n, 2, 2), dtype=dtype)
    a1[:, 0, 1] = -s1 * s2
    a1[:, 1, 1] = -s1

    def right(a: np.ndarray) -> np.ndarray:  # vec(Y a) = right(a) vec(Y)
        return np.einsum("ij,nlk->nikjl", _I2, a).reshape(n, 4, 4)

    def left(a: np.ndarray) -> np.ndarray:  # vec(a Y) = left(a) vec(Y)
        return np.einsum("nik,jl->nijkl", a, _I2).reshape(n, 4, 4)

    a0t = np.swapaxes(a0, 1, 2)
    a1t = np.swapaxes(a1, 1, 2)
    m = np.zeros((n, 8, 8), dtype=dtype)
    m[:, :4, :4] = right(a0)
    m[:, :4, 4:] = right(a1)
    m[:, 4:, :4] = -left(a1t)
    m[:, 4:, 4:] = -left(a0t)
    phi = _expm(m)
    eye4 = np.eye(4, dtype=dtype)
    system = np.zeros((n, 8, 8), dtype=dtype)
    system[:, :4, :4] = eye4 - phi[:, 4:, :4]
    system[:, :4, 4:] = -phi[:, 4:, 4:]
    lyap = left(a0t) + right(a0)
    tail = left(a1t)
    system[:, 4:, :4] = lyap + tail @ phi[:, :4, :4]
    system[:, 4:, 4:] = right(a1) + tail @ phi[:, :4, 4:]
    rhs = np.zeros((n, 8, 1), dtype=dtype)
    rhs[:, 4 + 3, 0] = -1.0  # -vec(W), W = e2 e2^T -> entry (1, 1)
    sol = np.linalg.solve(system, rhs) if dtype in (np.float64, np.complex128) else _gauss_solve(system, rhs)
    return sol[:, 0, 0]  # Y(0)[0, 0] = Var z


def _gauss_solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Batched Gaussian elimination with partial pivoting, for dtypes LAPACK lacks (long double)."""
    a, b = a.copy(), b.copy()
    n = a.shape[-1]
    rows = np.arange(a.shape[0])
    for k in range(n):
        p = k + np.argmax(np.abs(a[:, k:, k]), axis=1)
        a[rows, k], a[rows, p] = a[rows, p], a[rows, k].copy()
        b[rows, k], b[rows, p] = b[rows, p], b[rows, k].copy()
        factor = a[:, k + 1:, k] / a[:, k, k][:, None]
        a[:, k + 1:, k:] -= factor[:, :, None] * a[:, None, k, k:]
        b[:, k + 1:] -= factor[:, :, None] * b[:, None, k]
    x = np.zeros_like(b)
    for k in range(n - 1, -1, -1):
        x[:, k] = (b[:, k] - np.einsum("ij,ijk->ik", a[:, k, k + 1:], x[:, k + 1:])) / a[:, k, k][:, None]
    return x


def _variance(s1: np.ndarray, s2: np.ndarray, precise: np.ndarray) -> np.ndarray:
    """:func:`_lyapunov_variance` in float64, and in 80-bit long double where ``precise``.

    Near the boundary, and more so as ``s2 -> 1``, the boundary-value problem is
    ill-conditioned: float64 rounding of ``s1 s2``, of the exponential and of the
    solve is amplified by about ``1 / ((1 - s1/limit) (1 - s2))``. Those points are
    computed entirely in long double (11 more bits on x86-64).
    """
    out = _lyapunov_variance(s1, s2)
    if precise.any():
        wide = np.clongdouble if np.iscomplexobj(s1) else np.longdouble
        out[precise] = _lyapunov_variance(s1[precise].astype(wide), s2[precise].astype(np.longdouble)).astype(out.dtype)
    return out


# Points with (1 - s1 / limit) * (1 - s2) below this get an extended-precision exponential:
# the float64 error of the solve grows like 5e-16 / ((1 - s1/limit) (1 - s2)) (measured), so
# this keeps float64 points below ~5e-11 and long-double points below ~1e-11 (s2 <= 0.999).
_PRECISE_BELOW = 1e-5


def _prepare(s1: object, s2: object) -> tuple[np.ndarray, np.ndarray, tuple[int, ...], np.ndarray, np.ndarray]:
    """Validated flat inputs, the output shape, the mask of points in S and the precision mask."""
    b1, b2 = np.broadcast_arrays(check_array("s1", s1), check_array("s2", s2))
    flat1, flat2 = b1.ravel(), b2.ravel()
    limit = stability_limit_s1_array(flat2)
    ok = (flat1 > 0) & (flat1 < limit)
    with np.errstate(divide="ignore", invalid="ignore"):
        closeness = (1.0 - flat1 / np.where(ok, limit, 1.0)) * (1.0 - flat2)
    return flat1, flat2, b1.shape, ok, ok & (closeness < _PRECISE_BELOW)


def delay_integral(s1: np.ndarray | float, s2: np.ndarray | float) -> np.ndarray | float:
    r"""The delay integral ``f(s1, s2)`` of the stationary variance.

    .. math:: f(s_1, s_2) = \int_{\mathbb R}
       \frac{dr}{(s_1 s_2 - r^2\cos r)^2 + r^2 (s_1 - r\sin r)^2}

    Parameters
    ----------
    s1, s2 : array_like
        ``lambda * tau`` and ``beta * tau``; broadcast against each other.

    Returns
    -------
    ndarray or float
        ``f`` at each point; ``+inf`` outside the open stability region S
        (including its boundary), where the stationary variance does not exist.

    Notes
    -----
    Computed as ``2 pi Var z`` of the unit-delay system, through the delay
    Lyapunov matrix (one 8x8 matrix exponential per point; in 80-bit long double
    for the few points very close to the boundary, where the solve amplifies
    rounding). Relative error is about ``1e-13`` in the interior of S and stays
    below ``1e-10`` within ``1e-5`` (relative) of the boundary for ``s2 <= 0.999``.

    References
    ----------
    Paper, eq. (f) and eq. (steady_state_var). V. L. Kharitonov, *Time-Delay
    Systems: Lyapunov Functionals and Matrices*, Birkhaeuser 2013, ch. 2.

    Examples
    --------
    >>> import numpy as np
    >>> s1, s2 = 1e-4, 1e-3  # slow mode: f ~ pi / (s1**2 s2 (1 - s2))
    >>> bool(np.isclose(delay_integral(s1, s2), np.pi / (s1**2 * s2 * (1 - s2)), rtol=1e-3))
    True
    """
    flat1, flat2, shape, ok, precise = _prepare(s1, s2)
    out = np.full(flat1.shape, np.inf)
    if ok.any():
        out[ok] = 2.0 * np.pi * _variance(flat1[ok], flat2[ok], precise[ok])
    out = out.reshape(shape)
    return float(out) if out.ndim == 0 else out


def delay_integral_derivative(s1: np.ndarray | float, s2: np.ndarray | float) -> np.ndarray | float:
    """Partial derivative ``df/ds1`` inside S, by complex-step differentiation.

    The Lyapunov construction is analytic in ``s1``, so ``Im f(s1 + ih) / h`` with
    ``h = 1e-20`` is exact to rounding. ``nan`` outside S.
    """
    flat1, flat2, shape, ok, precise = _prepare(s1, s2)
    out = np.full(flat1.shape, np.nan)
    if ok.any():
        h = 1e-20
        out[ok] = 2.0 * np.pi * _variance(flat1[ok] + 1j * h, flat2[ok], precise[ok]).imag / h
    out = out.reshape(shape)
    return float(out) if out.ndim == 0 else out


def delay_integral_and_derivative(s1: np.ndarray, s2: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """``f`` and ``df/ds1`` together from one complex-step evaluation (arrays only).

    The real part of ``f(s1 + ih)`` is ``f(s1) + O(h**2)`` with ``h = 1e-20``: exact to
    rounding. ``(inf, nan)`` outside S.
    """
    flat1, flat2, shape, ok, precise = _prepare(s1, s2)
    val = np.full(flat1.shape, np.inf)
    der = np.full(flat1.shape, np.nan)
    if ok.any():
        h = 1e-20
        z = 2.0 * np.pi * _variance(flat1[ok] + 1j * h, flat2[ok], precise[ok])
        val[ok] = z.real
        der[ok] = z.imag / h
    return val.reshape(shape), der.reshape(shape)


def monotone_ceiling_s1(s2: float) -> tuple[float, float]:
    """The minimiser ``s1*(s2)`` of ``f(., s2)`` on S and the minimum ``f_min``.

    ``f(., s2)`` decreases on ``(0, s1*)`` and increases on ``(s1*, a* sin a*)``.

    Parameters
    ----------
    s2 : float
        ``beta * tau`` in ``(0, 1)``.

    Returns
    -------
    (s1_star, f_min) : tuple of float
        ``(0.0, inf)`` when ``s2`` is outside ``(0, 1)``.
    """
    limit = stability_limit_s1(float(s2))
    if limit == 0.0:
        return 0.0, float("inf")
    lo, hi = 1e-6 * limit, limit * (1 - 1e-9)
    # df/ds1 < 0 near 0 (f ~ pi / (s1^2 s2)) and > 0 near the boundary (f -> inf).
    s1_star = brentq(lambda x: delay_integral_derivative(x, s2), lo, hi, xtol=1e-14, rtol=1e-14)
    return float(s1_star), float(delay_integral(s1_star, s2))


def monotone_ceiling(beta: float, tau: float) -> float:
    """The monotone ceiling ``lambda* = s1*(beta tau) / tau``.

    The largest eigenvalue up to which ``f(lambda tau, beta tau)`` decreases in
    ``lambda``; Theorem 2's bounds from ``lambda_2`` and ``lambda_n`` are valid
    only when ``lambda_n <= lambda*``. 0.0 when ``beta * tau >= 1``.

    Examples
    --------
    >>> round(monotone_ceiling(1/3, 0.01), 2)
    151.4
    """
    beta = check_positive("beta", beta)
    tau = check_positive("tau", tau)
    return monotone_ceiling_s1(beta * tau)[0] / tau
