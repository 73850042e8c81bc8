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
from functools import lru_cache

import numpy as np

from risk_core._roots import brentq
from risk_core._validation import check_array, check_positive, check_real
from risk_core.exceptions import InvalidParameterError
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
    norm <= 1/2 the degree-16 Taylor truncation is below ``0.5**17 / 17! ~ 2e-19``. The scaling is
    chosen per matrix, so each point's value does not depend on the rest of the batch (chunking
    changes nothing).
    The polynomial is evaluated by Paterson-Stockmeyer (powers up to ``A**4``, then
    Horner in ``A**4``): 6 products instead of 16. Works for any float dtype
    (``longdouble`` near the stability boundary) and for complex input (complex step).
    """
    norms = np.abs(m).sum(axis=-2).max(axis=-1)  # per point: the result does not depend on the batch
    with np.errstate(divide="ignore"):
        counts = np.where(norms > 0, np.maximum(0, np.ceil(np.log2(norms / target))), 0).astype(int)
    squarings = int(counts.max()) if counts.size else 0
    a1 = m / (2.0 ** counts.astype(m.real.dtype))[:, None, None]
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
    for k in range(squarings):
        active = counts > k
        result[active] = result[active] @ result[active]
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


#: Points per batch of 8x8 matrices in :func:`_variance` (about 4 KB of temporaries per point): memory stays
#: flat at a few tens of MB whatever the number of points.
CHUNK_SIZE = 8192


def _variance(s1: np.ndarray, s2: np.ndarray, precise: np.ndarray, *, chunk_size: int | None = None) -> np.ndarray:
    """:func:`_variance_batch` over chunks of at most ``chunk_size`` points (default :data:`CHUNK_SIZE`).

    Each point is computed independently of the others (the exponential scales each matrix by its own
    norm), so chunked and unchunked values agree bit for bit.
    """
    size = CHUNK_SIZE if chunk_size is None else int(chunk_size)
    if s1.size <= size:
        return _variance_batch(s1, s2, precise)
    out = np.empty(s1.shape, dtype=np.result_type(s1.dtype, s2.dtype))
    for start in range(0, s1.size, size):
        part = slice(start, start + size)
        out[part] = _variance_batch(s1[part], s2[part], precise[part])
    return out


def _variance_batch(s1: np.ndarray, s2: np.ndarray, precise: np.ndarray) -> np.ndarray:
    """:func:`_lyapunov_variance` in float64, and in 80-bit long double where ``precise``.

    Near the boundary, and more so as ``s2 -> 1``, the boundary-value problem is
    ill-conditioned: float64 rounding of ``s1 s2``, of the exponential and of the
    solve is amplified by about ``1 / ((1 - s1/limit) (1 - s2))``. Those points are
    computed entirely in long double (11 more bits on x86-64).
    """
    small = s1.real < small_s1_threshold(s2)
    out = np.empty(s1.shape, dtype=np.result_type(s1.dtype, s2.dtype))
    if small.any():
        out[small] = _small_s1_variance(s1[small], s2[small])
    if small.all():
        return out
    big = ~small
    out[big] = _lyapunov_variance(s1[big], s2[big])
    precise = precise & big
    if precise.any():
        wide = np.clongdouble if np.iscomplexobj(s1) else np.longdouble
        out[precise] = _lyapunov_variance(s1[precise].astype(wide), s2[precise].astype(np.longdouble)).astype(out.dtype)
    return out


# Below s1 = _SMALL_S1 (1 - s2) the variance comes from its small-s1 expansion (next term ~0.1 (s1/(1-s2))^2,
# below 1e-15): there the Lyapunov solve loses the tiny s1 s2 entries (wrong by orders of magnitude once
# s1 < 1e-18 and s2 < 1e-16).
_SMALL_S1 = 1e-7


def small_s1_threshold(s2: np.ndarray | float) -> np.ndarray | float:
    """The ``s1`` below which :func:`delay_integral` uses its small-``s1`` form (:func:`_small_s1_variance`)."""
    return _SMALL_S1 * (1.0 - s2)


def small_s1_h_slope(s2: float) -> float:
    """``d/ds1 (s1^2 f)`` of the small-``s1`` form: ``pi (1/2 + s2 / (3 (1 - s2))) / (1 - s2)``, a constant.

    ``s1^2 f`` is linear there, so its slope is exact without the cancellation of ``2 s1 f + s1^2 f'``.
    """
    return float(np.pi * (0.5 + s2 / (3.0 * (1.0 - s2))) / (1.0 - s2))


def _small_s1_variance(s1: np.ndarray, s2: np.ndarray) -> np.ndarray:
    """``Var z = f / (2 pi)`` for small s1: ``f = pi (1 + s1 s2 (1/2 + s2 / (3 (1 - s2)))) / (s1^2 s2 (1 - s2))``.

    The leading term is PAPER-NOTES item 9. The first-order coefficient was identified from the exact
    solve: with it the residual is second order, ~0.11 (s1 / (1 - s2))^2, for s1 in [1e-8, 1e-3] and
    s2 in [1e-4, 0.999] (tests/test_risk_limits.py checks the switch between the two methods).
    Analytic in s1, so the complex step of :func:`delay_integral_derivative` works through it.
    """
    return 0.5 * (1.0 + s1 * s2 * (0.5 + s2 / (3.0 * (1.0 - s2)))) / (s1 * s1 * s2 * (1.0 - s2))


# Points with (1 - s1 / limit) * (1 - s2) below this get an extended-precision exponential:
# the float64 error of the solve grows like 5e-16 / ((1 - s1/limit) (1 - s2)) (measured), so
# this keeps float64 points below ~5e-11 and long-double points below ~1e-11 (s2 <= 0.999).
_PRECISE_BELOW = 1e-5


def _prepare(s1: object, s2: object) -> tuple[np.ndarray, np.ndarray, tuple[int, ...], np.ndarray, np.ndarray]:
    """Validated flat inputs, the output shape, the mask of points in S and the precision mask."""
    a1, a2 = check_array("s1", s1), check_array("s2", s2)
    try:
        b1, b2 = np.broadcast_arrays(a1, a2)
    except ValueError:
        raise InvalidParameterError(f"s1 and s2 must broadcast against each other, got shapes {a1.shape} and "
                                    f"{a2.shape}") from None
    flat1, flat2 = b1.ravel(), b2.ravel()
    limit = stability_limit_s1_array(flat2)
    ok = (flat1 > 0) & (flat1 < limit)
    with np.errstate(divide="ignore", invalid="ignore"):
        closeness = (1.0 - flat1 / np.where(ok, limit, 1.0)) * (1.0 - flat2)
    return flat1, flat2, b1.shape, ok, ok & (closeness < _PRECISE_BELOW)


# f ~ pi / (s1^2 s2 (1 - s2)) for small s1 and s2; beyond this the value leaves the float64 range.
F_MAX = 1e300


def _check_representable(s1: np.ndarray | float, s2: np.ndarray | float) -> None:
    """Raise when ``f(s1, s2)`` inside S is too large for floating point (tiny ``s1`` or ``s2``)."""
    a1, a2 = np.broadcast_arrays(np.asarray(s1, dtype=float), np.asarray(s2, dtype=float))
    inside = (a1 > 0) & (a2 > 0) & (a2 < 1)
    if not inside.any():
        return
    log_f = math.log(math.pi) - 2 * np.log(a1[inside]) - np.log(a2[inside]) - np.log1p(-a2[inside])
    worst = int(np.argmax(log_f))
    if log_f[worst] > math.log(F_MAX):
        x1, x2 = float(a1[inside][worst]), float(a2[inside][worst])
        raise InvalidParameterError(
            f"f(s1, s2) at s1 = lambda*tau = {x1:.3g}, s2 = beta*tau = {x2:.3g} is about pi/(s1^2 s2 (1 - s2)) = "
            f"1e{log_f[worst] / math.log(10):.0f}, beyond floating point (limit {F_MAX:.0e}); lambda*tau or beta*tau "
            "is too small for the exact computation")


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
    _check_representable(flat1[ok], flat2[ok])
    out = np.full(flat1.shape, np.inf)
    if ok.any():
        out[ok] = 2.0 * np.pi * _variance(flat1[ok], flat2[ok], precise[ok])
    out = out.reshape(shape)
    return float(out) if out.ndim == 0 else out


def delay_integral_derivative(s1: np.ndarray | float, s2: np.ndarray | float) -> np.ndarray | float:
    """Partial derivative ``df/ds1`` inside S, by complex-step differentiation.

    The Lyapunov construction is analytic in ``s1``, so ``Im f(s1 + ih) / h`` with
    ``h = 1e-20`` is exact to rounding. ``nan`` outside S.

    Examples
    --------
    Against a central difference of :func:`delay_integral` (truncation error ``O(h**2)``):

    >>> from risk_core import delay_integral, monotone_ceiling_s1
    >>> s1, s2, h = 1.0, 1 / 300, 1e-5
    >>> slope = delay_integral_derivative(s1, s2)
    >>> central = (delay_integral(s1 + h, s2) - delay_integral(s1 - h, s2)) / (2 * h)
    >>> round(slope, 3), abs(slope - central) < 1e-8 * abs(slope)
    (-1887.801, True)

    ``f(., s2)`` decreases up to its minimum at ``s1*`` (:func:`monotone_ceiling_s1`), where the slope
    vanishes, then increases; outside S the slope is ``nan``:

    >>> s_star, _ = monotone_ceiling_s1(s2)
    >>> delay_integral_derivative(1.4, s2) < 0 < delay_integral_derivative(1.55, s2)
    True
    >>> abs(delay_integral_derivative(s_star, s2)) < 1e-6
    True
    >>> delay_integral_derivative(1.6, s2)  # beyond a* sin a* = 1.5687
    nan
    """
    flat1, flat2, shape, ok, precise = _prepare(s1, s2)
    _check_representable(flat1[ok], flat2[ok])
    out = np.full(flat1.shape, np.nan)
    if ok.any():
        h = 1e-20
        out[ok] = 2.0 * np.pi * _variance(flat1[ok] + 1j * h, flat2[ok], precise[ok]).imag / h
    out = out.reshape(shape)
    return float(out) if out.ndim == 0 else out


def delay_integral_and_derivative(s1: np.ndarray, s2: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """``f`` and ``df/ds1`` together from one complex-step evaluation (arrays only).

    The real part of ``f(s1 + ih)`` is ``f(s1) + O(h**2)`` with ``h = 1e-20 min(1, s1)``: exact to
    rounding (a step relative to ``s1``, so that ``s1 = 1e-22`` is not swamped by it). ``(inf, nan)``
    outside S.

    Examples
    --------
    The same values as :func:`delay_integral` and :func:`delay_integral_derivative` called apart, and
    ``(inf, nan)`` at a point outside S:

    >>> import numpy as np
    >>> from risk_core import delay_integral, delay_integral_derivative
    >>> s1, s2 = np.array([0.5, 1.0, 1.5]), 1 / 300
    >>> f, df = delay_integral_and_derivative(s1, s2)
    >>> np.round(f, 3).tolist()
    [3787.218, 950.089, 445.082]
    >>> bool(np.allclose(f, delay_integral(s1, s2), rtol=1e-13, atol=0))
    True
    >>> bool(np.allclose(df, delay_integral_derivative(s1, s2), rtol=1e-12, atol=0))
    True
    >>> [x.tolist() for x in delay_integral_and_derivative(np.array([2.0]), s2)]
    [[inf], [nan]]
    """
    flat1, flat2, shape, ok, precise = _prepare(s1, s2)
    _check_representable(flat1[ok], flat2[ok])
    val = np.full(flat1.shape, np.inf)
    der = np.full(flat1.shape, np.nan)
    if ok.any():
        h = 1e-20 * np.minimum(1.0, flat1[ok])
        z = 2.0 * np.pi * _variance(flat1[ok] + 1j * h, flat2[ok], precise[ok])
        val[ok] = z.real
        der[ok] = z.imag / h
    return val.reshape(shape), der.reshape(shape)


# Below this beta*tau the monotone ceiling comes from its small-s2 expansion (relative error ~ s2).
_SMALL_S2 = 1e-10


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

    Examples
    --------
    >>> s1, f_min = monotone_ceiling_s1(1 / 300)  # lambda* = s1 / tau = 151.40 for the case study
    >>> round(s1, 4), round(f_min, 2)
    (1.514, 443.41)
    """
    return _monotone_ceiling_s1(check_real("s2", s2))


@lru_cache(maxsize=64)
def _monotone_ceiling_s1(s2: float) -> tuple[float, float]:
    """:func:`monotone_ceiling_s1`, cached (a report asks for it several times)."""
    limit = stability_limit_s1(float(s2))
    if limit == 0.0:
        return 0.0, float("inf")
    if s2 < _SMALL_S2:
        # As s2 -> 0, f ~ pi / (s1^2 s2) + 16 / (pi^2 (limit - s1)) (the zero-frequency peak plus the peak at the
        # crossing frequency pi/2), whose minimiser is s1* = limit (1 - (2/pi) sqrt(s2)) up to O(s2) relative.
        # The Lyapunov solve loses accuracy this close to the boundary when s2 is tiny, so use the expansion.
        gap = 2.0 / np.pi * math.sqrt(s2)  # 1 - s1*/limit
        s1_star = limit * (1.0 - gap)
        _check_representable(s1_star, s2)
        return float(s1_star), math.pi / (s1_star**2 * s2 * (1.0 - s2)) + 16.0 / (math.pi**2 * limit * gap)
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
    if beta * tau == 0.0:  # underflow: f(., beta tau) ~ pi / (s1^2 beta tau) is far beyond floating point
        raise InvalidParameterError(f"beta*tau = {beta:g} * {tau:g} underflows to 0: f(lambda tau, beta tau) is beyond "
                                    "floating point, so the monotone ceiling cannot be computed; beta*tau is too small")
    return monotone_ceiling_s1(beta * tau)[0] / tau
