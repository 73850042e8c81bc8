r"""A certified expansion of ``F(lambda) = f(lambda tau, beta tau)`` on a spectrum interval.

``F`` has a double pole at ``lambda = 0`` (PAPER-NOTES item 9: ``f ~ pi / (s1^2 s2 (1 - s2))``) and is
analytic on ``[0, lambda_bar)``. In ``s = lambda tau`` the function ``h(s) = s^2 f(s, s2)`` is smooth on
``[0, S]`` for every ``S`` below the stability limit, so it is interpolated by a Chebyshev polynomial
``P(s) = a0 + a1 s + s^2 Q(s)``, and

.. math:: F(\lambda) \approx r(\lambda) = \frac{a_0}{(\lambda\tau)^2} + \frac{a_1}{\lambda\tau} + Q(\lambda\tau).

Since ``r / F - 1 = P / h - 1``, a relative bound on ``P`` against ``h`` is the same relative bound on
``r`` against ``F``. With ``r``, the pair variances of a large sparse network need only ``L^+``, ``L^{+2}``
and a polynomial of ``L`` (:mod:`risk_core.sparse_statistics`).

Proof of ``|P - h| <= eta h`` on ``[s_lo, S]`` (:func:`certified_expansion`)
----------------------------------------------------------------------------
On a grid of cells ``[l, u]`` (width ``w``), with ``h`` and ``h'`` computed at the nodes
(:func:`risk_core.delay_integral_and_derivative`):

* ``h`` is **convex** on ``(0, limit)`` (the one property of ``f`` taken from the model rather than proven
  here, like the monotone pieces of :mod:`risk_core.minorants`; it is checked at every node: ``h'`` must not
  decrease from node to node). Then on a cell ``h`` lies below its chord ``c(x)`` and above
  ``c(x) - g``, ``g = w (h'(u) - h'(l)) / 4`` (the largest gap between the chord and the two end tangents).
* ``P`` lies within ``w^2 / 8 max |P''|`` of its own chord; ``max |P''|`` on the cell is bounded by
  ``|P''|`` at the centre plus ``w / 2`` times ``sum |c'''_k|`` (Chebyshev coefficients of ``P'''``;
  ``|T_k| <= 1``).
* Hence ``|P - h| <= max(|P - h| at the ends) + w^2 / 8 max |P''| + g`` and ``h >= min(h(l), h(u)) - g``
  on the cell. The node values of ``h`` carry a relative allowance ``H_RTOL`` (:func:`delay_integral` is
  accurate to about ``1e-13`` inside S; ``1e-10`` is allowed at points within ``1e-5`` of the boundary,
  where it computes in long double) and ``h'`` an allowance ``DH_RTOL`` plus ``H_RTOL`` of each of the two
  terms of ``2 s f + s^2 f'`` (they cancel near 0; see :func:`_node_values`).

Cells whose bound exceeds the target are bisected; the returned ``eta`` is the largest cell bound. The
degree of ``P`` doubles (from 8 up to ``MAX_DEGREE``) until the bound meets the target; near the
stability limit ``h`` has a pole just beyond ``S`` and no degree may suffice (then ``None``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.polynomial import chebyshev as cheb

from risk_core.delay_integral import (
    delay_integral,
    delay_integral_and_derivative,
    small_s1_h_slope,
    small_s1_threshold,
)
from risk_core.stability import stability_limit_s1

__all__ = ["DH_RTOL", "H_RTOL", "MAX_DEGREE", "CertifiedExpansion", "certified_expansion"]

#: Relative allowance on computed node values of ``h = s^2 f`` (inside S, away from the boundary).
H_RTOL = 1e-12
#: The same near the boundary (``(1 - s1/limit)(1 - s2) < 1e-5``, the long-double points of delay_integral).
H_RTOL_NEAR_BOUNDARY = 1e-10
#: Relative allowance on computed ``h'`` (complex step).
DH_RTOL = 1e-9
#: Largest Chebyshev degree tried.
MAX_DEGREE = 128
_TARGET = 1e-10
_START_CELLS = 256
_MAX_BISECTIONS = 8
_MAX_CELLS = 400_000


@dataclass(frozen=True, eq=False)
class CertifiedExpansion:
    """``r(lambda) = a0 / (lambda tau)^2 + a1 / (lambda tau) + Q(lambda tau)`` with ``|r - F| <= eta F``.

    Attributes
    ----------
    tau, beta : float
    s_low, s_high : float
        The proof covers ``s = lambda tau`` in ``[s_low, s_high]``.
    a0, a1 : float
        Coefficients of the double and the simple pole at 0.
    q_coef : ndarray
        Chebyshev coefficients of ``Q`` in ``x = 2 s / s_high - 1``.
    p_coef : ndarray
        Chebyshev coefficients of ``P(s) = a0 + a1 s + s^2 Q(s)`` (what the proof checks).
    eta : float
        Proven relative error bound of ``r`` against ``F`` on the interval.
    degree : int
        Degree of ``P``.
    cells : int
        Cells of the proof after bisection.
    """

    tau: float
    beta: float
    s_low: float
    s_high: float
    a0: float
    a1: float
    q_coef: np.ndarray
    p_coef: np.ndarray
    eta: float
    degree: int
    cells: int

    def __call__(self, lam: np.ndarray | float) -> np.ndarray:
        """``r(lambda)`` (for checks; the sparse method applies the pieces to the Laplacian)."""
        s = np.asarray(lam, dtype=float) * self.tau
        x = 2.0 * s / self.s_high - 1.0
        return self.a0 / (s * s) + self.a1 / s + cheb.chebval(x, self.q_coef)

    def to_dict(self) -> dict:
        """JSON-ready summary (no coefficient arrays)."""
        return {"eta": self.eta, "degree": self.degree, "cells": self.cells, "lambda_low": self.s_low / self.tau,
                "lambda_high": self.s_high / self.tau}


def _interpolant(s_high: float, s2: float, degree: int) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Chebyshev interpolant of ``h`` on ``[0, s_high]``, split as ``a0 + a1 s + s^2 Q(s)``."""
    x = np.cos(np.pi * (np.arange(degree + 1) + 0.5) / (degree + 1))
    s = 0.5 * (x + 1.0) * s_high
    coef = cheb.chebfit(x, s * s * delay_integral(s, s2), degree)
    a0 = float(cheb.chebval(-1.0, coef))
    a1 = float(cheb.chebval(-1.0, cheb.chebder(coef)) * 2.0 / s_high)
    rest = cheb.chebsub(coef, [a0 + a1 * s_high / 2.0, a1 * s_high / 2.0])  # P - a0 - a1 s, s = S (x + 1) / 2
    quotient, _ = cheb.chebdiv(rest, [1.0, 1.0])
    quotient, _ = cheb.chebdiv(quotient, [1.0, 1.0])
    q_coef = quotient * 4.0 / (s_high * s_high)
    p_coef = cheb.chebadd([a0 + a1 * s_high / 2.0, a1 * s_high / 2.0],
                          cheb.chebmul(cheb.chebmul([1.0, 1.0], [1.0, 1.0]), q_coef * s_high * s_high / 4.0))
    return a0, a1, q_coef, p_coef


def _node_values(s: np.ndarray, s2: float, limit: float) -> tuple[np.ndarray, ...]:
    """``h``, ``h'``, the relative allowance on ``h`` and the absolute allowance on ``h'`` at the nodes.

    ``h' = 2 s f + s^2 f'`` cancels two terms of size ``2 a0 / s``: its allowance carries ``H_RTOL`` of each
    term besides ``DH_RTOL`` of ``h'``. Where :func:`delay_integral` uses its small-``s1`` form, ``h'`` is that
    form's derivative, computed without the cancellation (at ``s = 2.5e-10`` the cancelling sum was off by
    3e-3 of 1.58 and the convexity check failed or passed by chance), with an allowance for the second-order
    term the form leaves out.
    """
    f, df = delay_integral_and_derivative(s, s2)
    h = s * s * f
    dh = 2.0 * s * f + s * s * df
    dh_err = DH_RTOL * np.abs(dh) + H_RTOL * (2.0 * s * np.abs(f) + s * s * np.abs(df))
    small = s < small_s1_threshold(s2)
    if small.any():
        dh[small] = small_s1_h_slope(s2)
        dh_err[small] = DH_RTOL * np.abs(dh[small]) + 0.25 * h[small] * s[small] / (1.0 - s2) ** 2
    near = (1.0 - s / limit) * (1.0 - s2) < 1e-5
    return h, dh, np.where(near, H_RTOL_NEAR_BOUNDARY, H_RTOL), dh_err


def _bounds_from_nodes(lo: np.ndarray, hi: np.ndarray, node_lo: tuple, node_hi: tuple, p_coef: np.ndarray,
                       s_high: float) -> np.ndarray | None:
    """Proven relative bound of ``|P - h| / h`` on each cell ``[lo, hi]`` from the node values; None if ``h``
    is not convex (``h'`` decreases over a cell beyond its allowance)."""
    (h_l, dh_l, r_l, e_l), (h_u, dh_u, r_u, e_u) = node_lo, node_hi
    width = hi - lo
    slack = e_l + e_u
    if np.any(dh_u < dh_l - slack):
        return None
    gap = width * (np.maximum(dh_u - dh_l, 0.0) + slack) / 4.0
    to_x = 2.0 / s_high
    p_l = cheb.chebval(to_x * lo - 1.0, p_coef)
    p_u = cheb.chebval(to_x * hi - 1.0, p_coef)
    m3 = float(np.abs(cheb.chebder(p_coef, 3)).sum()) * to_x**3
    m2 = np.abs(cheb.chebval(to_x * 0.5 * (lo + hi) - 1.0, cheb.chebder(p_coef, 2))) * to_x**2 + 0.5 * width * m3
    ends = np.maximum(np.abs(p_l - h_l) + r_l * h_l, np.abs(p_u - h_u) + r_u * h_u)
    numerator = ends + width * width / 8.0 * m2 + gap
    denominator = np.minimum(h_l * (1 - r_l), h_u * (1 - r_u)) - gap
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(denominator > 0, numerator / denominator, np.inf)


def _grid_bounds(edges: np.ndarray, p_coef: np.ndarray, s_high: float, s2: float,
                 limit: float) -> tuple[np.ndarray | None, np.ndarray, np.ndarray]:
    """Cell bounds on a contiguous grid (each node evaluated once), with ``h`` and ``h'`` at the nodes."""
    nodes = _node_values(edges, s2, limit)
    bound = _bounds_from_nodes(edges[:-1], edges[1:], tuple(v[:-1] for v in nodes), tuple(v[1:] for v in nodes),
                               p_coef, s_high)
    return bound, nodes[0], nodes[1]


def _refined_edges(edges: np.ndarray, h: np.ndarray, dh: np.ndarray, target: float) -> np.ndarray:
    """Split each cell so that its second-order terms (about ``3/8 w^2 h''``) fall below ``target h / 2``."""
    width = np.diff(edges)
    curvature = np.maximum(np.diff(dh), 0.0) / width  # about h'' on the cell (h' increases)
    needed = np.sqrt(3.0 * curvature * width * width / (4.0 * target * np.minimum(h[:-1], h[1:])))
    parts = np.maximum(1, np.ceil(1.2 * needed)).astype(int)
    starts = np.repeat(edges[:-1], parts)
    step = np.repeat(width / parts, parts)
    offset = np.arange(parts.sum()) - np.repeat(np.cumsum(parts) - parts, parts)
    return np.append(starts + offset * step, edges[-1])


def _prove(p_coef: np.ndarray, s_low: float, s_high: float, s2: float, target: float) -> tuple[float, int] | None:
    """``(eta, cells)``: a coarse pass sizes the cells, a fine pass proves them, stragglers are bisected."""
    limit = stability_limit_s1(s2)
    coarse = np.linspace(s_low, s_high, _START_CELLS + 1)
    bound, h, dh = _grid_bounds(coarse, p_coef, s_high, s2, limit)
    if bound is None:
        return None
    edges = _refined_edges(coarse, h, dh, target)
    if edges.size > _MAX_CELLS:
        return None
    bound, _, _ = _grid_bounds(edges, p_coef, s_high, s2, limit)
    if bound is None:
        return None
    eta, cells = 0.0, 0
    lo, hi = edges[:-1], edges[1:]
    for _ in range(_MAX_BISECTIONS):
        ok = bound <= target
        if ok.any():
            eta, cells = max(eta, float(bound[ok].max())), cells + int(ok.sum())
        if ok.all():
            return eta, cells
        lo, hi = lo[~ok], hi[~ok]
        mid = 0.5 * (lo + hi)
        lo, hi = np.concatenate([lo, mid]), np.concatenate([mid, hi])
        if lo.size > _MAX_CELLS:
            return None
        nodes = _node_values(np.concatenate([lo, hi]), s2, limit)
        k = lo.size
        bound = _bounds_from_nodes(lo, hi, tuple(v[:k] for v in nodes), tuple(v[k:] for v in nodes), p_coef, s_high)
        if bound is None:
            return None
    return None


#: Smallest relative width ``1 - s_low / s_high`` of the interval the expansion is proven on.
_MIN_RELATIVE_WIDTH = 1e-9


def certified_expansion(lam_low: float, lam_high: float, *, tau: float, beta: float,
                        target: float = _TARGET) -> CertifiedExpansion | None:
    """The expansion of ``F`` on ``[lam_low, lam_high]`` with a proven relative bound ``eta <= target``.

    Parameters
    ----------
    lam_low, lam_high : float
        A certified enclosure of the non-zero spectrum (``0 < lam_low <= lambda_2``,
        ``lambda_n <= lam_high < stability ceiling``).
    tau, beta : float
        Delay and position gain.
    target : float, default 1e-10
        Relative error bound to reach.

    Returns
    -------
    CertifiedExpansion or None
        None when no degree up to ``MAX_DEGREE`` reaches the target (``lam_high`` too close to the
        stability ceiling) or a convexity check fails.

    Examples
    --------
    >>> e = certified_expansion(1e-4, 4.0, tau=0.01, beta=1/3)
    >>> e.eta <= 1e-10
    True
    >>> from risk_core import delay_integral
    >>> bool(abs(e(2.0) / delay_integral(0.02, 0.01 / 3) - 1) <= e.eta)
    True
    """
    s2 = beta * tau
    s_low, s_high = lam_low * tau, lam_high * tau
    if not (0 < s_low < s_high < stability_limit_s1(s2)):
        return None
    # An interval a few ulps wide (a complete graph: lambda_2 = lambda_n) left proof cells of zero width and
    # NaN curvatures (an internal error); the proof on a slightly wider interval holds on this one as well.
    s_low = min(s_low, s_high * (1 - _MIN_RELATIVE_WIDTH))
    degree = 8
    while degree <= MAX_DEGREE:
        a0, a1, q_coef, p_coef = _interpolant(s_high, s2, degree)
        if np.abs(p_coef[-2:]).max() > 1e-3 * target * abs(p_coef[0]):  # not converged: no proof attempt
            degree *= 2
            continue
        proof = _prove(p_coef, s_low, s_high, s2, target)
        if proof is not None:
            return CertifiedExpansion(tau, beta, s_low, s_high, a0, a1, q_coef, p_coef, proof[0], degree, proof[1])
        degree *= 2
    return None
