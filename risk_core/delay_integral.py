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

import numpy as np
from scipy.optimize import brentq

from risk_core._validation import check_array, check_positive
from risk_core.stability import stability_limit_s1, stability_limit_s1_array

__all__ = ["delay_integral", "delay_integral_derivative", "monotone_ceiling", "monotone_ceiling_s1"]

_I2 = np.eye(2)


def _expm(m: np.ndarray, degree: int = 16, target: float = 0.5) -> np.ndarray:
    """Batched matrix exponential: Taylor polynomial with scaling and squaring.

    Our matrices have 1-norm below 5 (``s1 < pi/2``, ``s2 < 1``), so after
    scaling to norm <= 1/2 a degree-16 Taylor polynomial is accurate to rounding
    (truncation < 0.5**17 / 17! ~ 5e-20). Three times faster than
    ``scipy.linalg.expm`` on stacks of 8x8 matrices, and analytic (complex step).
    """
    norm = float(np.abs(m).sum(axis=-2).max()) if m.size else 0.0
    squarings = max(0, int(np.ceil(np.log2(norm / target)))) if norm > 0 else 0
    a = m / 2.0**squarings
    eye = np.eye(m.shape[-1], dtype=m.dtype)
    result = eye + a / degree
    for k in range(degree - 1, 0, -1):
        result = eye + (a @ result) / k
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
    dtype = np.result_type(s1.dtype, float)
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
    eye4 = np.eye(4)
    system = np.zeros((n, 8, 8), dtype=dtype)
    system[:, :4, :4] = eye4 - phi[:, 4:, :4]
    system[:, :4, 4:] = -phi[:, 4:, 4:]
    lyap = left(a0t) + right(a0)
    tail = left(a1t)
    system[:, 4:, :4] = lyap + tail @ phi[:, :4, :4]
    system[:, 4:, 4:] = right(a1) + tail @ phi[:, :4, 4:]
    rhs = np.zeros((n, 8, 1), dtype=dtype)
    rhs[:, 4 + 3, 0] = -1.0  # -vec(W), W = e2 e2^T -> entry (1, 1)
    sol = np.linalg.solve(system, rhs)
    return sol[:, 0, 0]  # Y(0)[0, 0] = Var z


def _stable_mask(s1: np.ndarray, s2: np.ndarray) -> np.ndarray:
    return (s1 > 0) & (s1 < stability_limit_s1_array(s2))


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
    Lyapunov matrix (one 8x8 matrix exponential per point). Relative error is at
    the level of ``1e-13`` in the interior of S and stays below ``1e-9`` within
    ``1e-5`` (relative) of the boundary.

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
    a1 = check_array("s1", s1)
    a2 = check_array("s2", s2)
    b1, b2 = np.broadcast_arrays(a1, a2)
    flat1, flat2 = b1.ravel(), b2.ravel()
    out = np.full(flat1.shape, np.inf)
    ok = _stable_mask(flat1, flat2)
    if ok.any():
        out[ok] = 2.0 * np.pi * _lyapunov_variance(flat1[ok], flat2[ok])
    out = out.reshape(b1.shape)
    return float(out) if out.ndim == 0 else out


def delay_integral_derivative(s1: np.ndarray | float, s2: np.ndarray | float) -> np.ndarray | float:
    """Partial derivative ``df/ds1`` inside S, by complex-step differentiation.

    The Lyapunov construction is analytic in ``s1``, so ``Im f(s1 + ih) / h`` with
    ``h = 1e-20`` is exact to rounding. ``nan`` outside S.
    """
    b1, b2 = np.broadcast_arrays(check_array("s1", s1), check_array("s2", s2))
    flat1, flat2 = b1.ravel(), b2.ravel()
    out = np.full(flat1.shape, np.nan)
    ok = _stable_mask(flat1, flat2)
    if ok.any():
        h = 1e-20
        out[ok] = 2.0 * np.pi * _lyapunov_variance(flat1[ok] + 1j * h, flat2[ok]).imag / h
    out = out.reshape(b1.shape)
    return float(out) if out.ndim == 0 else out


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
