r"""Operator-convex minorants of ``F(lambda) = f(lambda tau, beta tau)``, fitted by LP and proven.

A *minorant* is ``psi(lam) = b + k lam + sum_i a_i / (lam + c_i)`` with ``a_i >= 0`` and
``c_i >= 0`` (``b``, ``k`` of any sign). It is operator convex on ``(0, inf)``, so
``L -> e^T psi(L) e`` is convex on Laplacians; if ``psi <= F`` on ``(0, ceiling]`` then
``c1 e_j^T psi(L) e_j <= sigma_j^2`` for every Laplacian of a connected graph with
``lambda_n <= ceiling``. This module fits such minorants to a spectral measure (an LP)
and *proves* ``psi <= F`` on the whole interval.

Proof of ``psi <= F`` on ``(0, C]`` (:func:`prove_minorant`)
-------------------------------------------------------------
1. **Near zero, analytically.** Write ``s1 = lam tau``, ``s2 = beta tau`` and
   ``D(r) = (s1 s2 - r^2 cos r)^2 + r^2 (s1 - r sin r)^2``, so ``f = int dr / D``. Expanding,
   ``D = (s1 s2 - r^2)^2 + s1^2 r^2 + 2 s1 s2 r^2 (1 - cos r) - 2 s1 r^3 sin r + ...``; precisely
   ``D = s1^2 s2^2 + s1^2 r^2 + r^4 - 2 s1 r^2 (s2 cos r + r sin r)``. For ``|r| <= 1``,
   ``cos r >= 1 - r^2/2`` and ``r sin r >= r^2 (1 - r^2/6) >= 0`` give
   ``D <= (s1 s2 - r^2)^2 + s1^2 r^2 + s1 s2 r^4 + s1 r^6 / 3``. On the window
   ``r^2 <= 4 s1 s2`` (inside ``|r| <= 1`` when ``4 s1 s2 <= 1``) the last two terms are at
   most ``(4 s2^2 + 16 s1 s2^2 / 3) s1^2 r^2``, so ``D <= (s1 s2 - r^2)^2 + kappa s1^2 r^2``,
   ``kappa = 1 + 4 s2^2 + 16 s1 s2^2 / 3``. The integrand is positive, so with
   ``r = sqrt(s1 s2) x``, ``(1 - x^2)^2 <= 9 (1 - x)^2`` and ``x^2 <= 4`` on ``[0, 2]``::

       f(s1, s2) >= 2 arctan(1.5 sqrt(s2 / (kappa s1))) / (3 s1^2 s2 sqrt(kappa))  =: f_low(s1, s2)

   (:func:`small_s1_lower_bound`; about 1/3 of the asymptote ``pi / (s1^2 s2 (1 - s2))``).
   ``lam^2 F_low(lam)`` is decreasing in ``lam``, so ``lam^2 F(lam) >= m0 := lam0^2 F_low(lam0)``
   on ``(0, lam0]``. There ``lam^2 psi(lam) <= a_0 lam + lam^2 (b + sum_{c_i > 0} a_i / c_i)^+
   + lam^3 k^+ <= a_0 lam0 + lam0^2 (b + sum a_i / c_i)^+ + lam0^3 k^+``; if this is ``<= m0``,
   ``psi <= F`` on ``(0, lam0]``. (A pole ``c_i = 0`` is the ``a_0 / lam`` term.)
2. **On [lam0, C], cell by cell.** On a fine logarithmic grid, ``psi`` is convex, so on a cell
   ``[l, u]`` it is at most ``max(psi(l), psi(u))``; ``F`` is decreasing on ``(0, lam*]`` and
   increasing on ``[lam*, lambda_bar)`` (``lam*`` the monotone ceiling,
   :func:`risk_core.monotone_ceiling_s1`), so on a cell it is at least ``min(F(l), F(u))``,
   and at least ``F(lam*)`` on the cell that contains ``lam*``. ``F`` values are
   multiplied by ``1 - F_RTOL`` to absorb their rounding. Cells where the difference is
   negative are bisected (up to ``max_depth`` times); whatever deficit remains is removed by
   lowering ``b`` by it, which lowers ``psi`` by the same amount everywhere. The returned
   minorant therefore satisfies ``psi <= F`` on ``(0, C]``.

The monotonicity of ``F`` on each side of ``lam*`` is the one property of ``f`` taken from
:mod:`risk_core` rather than proven here; the proof also checks that ``F'`` has the expected
sign at every grid node (``delay_integral_derivative``) and refuses otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import linprog

from risk_core._validation import check_positive
from risk_core.delay_integral import delay_integral, delay_integral_derivative, monotone_ceiling_s1
from risk_core.exceptions import InvalidParameterError
from risk_core.stability import stability_limit_s1

__all__ = [
    "F_RTOL",
    "Minorant",
    "MinorantGrid",
    "fit_minorant",
    "minorant_grid",
    "prove_minorant",
    "small_s1_lower_bound",
]

#: Relative rounding allowance on computed values of ``f`` in the proof.
F_RTOL = 1e-9
#: Cells of the base proof grid per decade of ``lambda``.
_CELLS_PER_DECADE = 2000
#: Smallest ``lambda / ceiling`` covered by the base grid (below it, the analytic bound).
_GRID_LOW = 1e-7


def small_s1_lower_bound(s1: np.ndarray | float, s2: float) -> np.ndarray | float:
    """Rigorous lower bound on ``f(s1, s2)`` for small ``s1`` (step 1 of the module proof).

    Valid for ``s1 > 0``, ``0 < s2 < 1`` with ``4 s1 s2 <= 1``; ``0`` elsewhere.
    """
    x = np.asarray(s1, dtype=float)
    kappa = 1.0 + 4.0 * s2 * s2 + 16.0 * x * s2 * s2 / 3.0
    with np.errstate(divide="ignore", invalid="ignore"):
        out = 2.0 * np.arctan(1.5 * np.sqrt(s2 / (kappa * x))) / (3.0 * x * x * s2 * np.sqrt(kappa))
    out = np.where((x > 0) & (4.0 * x * s2 <= 1.0), out, 0.0)
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True, eq=False)
class Minorant:
    """``psi(lam) = b + k lam + sum_i a[i] / (lam + poles[i])`` with ``a >= 0``, ``poles >= 0``.

    Attributes
    ----------
    b, k : float
    poles, a : ndarray, shape (p,)
    proven_on : float
        ``psi <= F`` has been proven on ``(0, proven_on]`` (0.0: not proven).
    lam0 : float
        Below ``lam0`` the proof is analytic (step 1), above it cell by cell.
    cells : int
        Cells checked in step 2 (after bisection).
    shift : float
        How much ``b`` was lowered to close the remaining deficit.
    """

    b: float
    k: float
    poles: np.ndarray
    a: np.ndarray
    proven_on: float = 0.0
    lam0: float = 0.0
    cells: int = 0
    shift: float = 0.0

    def __call__(self, lam: np.ndarray | float) -> np.ndarray:
        x = np.asarray(lam, dtype=float)
        out = self.b + self.k * x
        for c, a in zip(self.poles, self.a):
            if a != 0.0:
                out = out + a / (x + c)
        return out

    def to_dict(self) -> dict:
        return {"b": self.b, "k": self.k, "poles": self.poles.tolist(), "a": self.a.tolist(),
                "proven_on": self.proven_on, "lam0": self.lam0, "cells": self.cells, "shift": self.shift}


@dataclass(frozen=True, eq=False)
class MinorantGrid:
    """The base proof grid of ``F(lam) = f(lam tau, beta tau)`` on ``[GRID_LOW C, C]``.

    Attributes
    ----------
    tau, beta, ceiling : float
    lam : ndarray
        Grid nodes, ascending, ``lam[-1] == ceiling``.
    F : ndarray
        ``F`` at the nodes.
    lam_star, f_min : float
        Minimiser of ``F`` on ``(0, lambda_bar)`` and the minimum.
    """

    tau: float
    beta: float
    ceiling: float
    lam: np.ndarray
    F: np.ndarray
    lam_star: float
    f_min: float

    def f(self, lam: np.ndarray) -> np.ndarray:
        return np.asarray(delay_integral(np.asarray(lam, dtype=float) * self.tau, self.beta * self.tau))


@lru_cache(maxsize=8)
def minorant_grid(tau: float, beta: float, ceiling: float) -> MinorantGrid:
    """Build (and cache) the proof grid; checks the sign of ``F'`` at every node.

    Raises
    ------
    InvalidParameterError
        ``ceiling`` not below the stability ceiling, or ``beta tau`` outside ``(0, 1)``.
    """
    tau = check_positive("tau", tau)
    beta = check_positive("beta", beta)
    ceiling = check_positive("ceiling", ceiling)
    s2 = beta * tau
    limit = stability_limit_s1(s2)
    if not 0 < s2 < 1 or ceiling * tau >= limit:
        raise InvalidParameterError(f"ceiling must be below the stability ceiling {limit / tau:.6g}, got {ceiling!r}")
    decades = -math.log10(_GRID_LOW)
    lam = np.geomspace(_GRID_LOW * ceiling, ceiling, int(decades * _CELLS_PER_DECADE) + 1)
    # F blows up at lambda_bar = limit / tau: near the ceiling, also space nodes geometrically in
    # the distance to lambda_bar, so that F changes by a small factor across every cell.
    bar = limit / tau
    lam = np.union1d(lam, bar - np.geomspace(bar - ceiling, 0.5 * bar, 4 * _CELLS_PER_DECADE))
    lam = lam[lam <= ceiling]
    lam[-1] = ceiling
    s1_star, f_min = monotone_ceiling_s1(s2)
    lam_star = s1_star / tau
    fv = np.asarray(delay_integral(lam * tau, s2))
    deriv = np.asarray(delay_integral_derivative(lam * tau, s2))
    expected = np.where(lam < lam_star, deriv < 0, deriv > 0)
    near = np.abs(lam / lam_star - 1.0) < 1e-6
    if not np.all(expected | near) or not np.all(np.isfinite(fv)):
        raise InvalidParameterError("f is not monotone on each side of its minimum on the proof grid; "
                                    "the minorant proof does not apply to these parameters")
    return MinorantGrid(tau, beta, ceiling, lam, fv, lam_star, f_min)


def _cell_lower_f(grid: MinorantGrid, lo: np.ndarray, hi: np.ndarray, f_lo: np.ndarray,
                  f_hi: np.ndarray) -> np.ndarray:
    low = np.minimum(f_lo, f_hi)
    low = np.where((lo <= grid.lam_star) & (grid.lam_star <= hi), np.minimum(low, grid.f_min), low)
    return low * (1.0 - F_RTOL)


def prove_minorant(psi: Minorant, grid: MinorantGrid, *, max_depth: int = 6) -> Minorant | None:
    """Prove ``psi <= F`` on ``(0, ceiling]`` (module notes); return the proven minorant.

    Returns
    -------
    Minorant or None
        A copy with ``b`` lowered by whatever deficit the cells leave (``shift``), and
        ``proven_on = grid.ceiling``; ``None`` when the analytic step near zero fails
        (``a_0`` too large for every grid node).
    """
    if np.any(psi.a < 0) or np.any(psi.poles < 0):
        raise InvalidParameterError("a minorant needs a >= 0 and poles >= 0")
    s2 = grid.beta * grid.tau
    zero = psi.poles == 0
    a0 = float(psi.a[zero].sum())
    pos_sum = float(np.sum(psi.a[~zero] / psi.poles[~zero]))
    lam = grid.lam
    m0 = lam**2 * np.asarray(small_s1_lower_bound(lam * grid.tau, s2))
    upper = a0 * lam + lam**2 * max(psi.b + pos_sum, 0.0) + lam**3 * max(psi.k, 0.0)
    # The analytic step at lam0 alone covers (0, lam0]: take the largest node where it holds.
    ok = np.flatnonzero(upper <= m0 * (1.0 - F_RTOL))
    if ok.size == 0:
        return None
    i0 = min(int(ok[-1]), lam.size - 2)
    lo, hi = lam[i0:-1], lam[i0 + 1:]
    f_lo, f_hi = grid.F[i0:-1], grid.F[i0 + 1:]
    worst = math.inf
    cells = 0
    for depth in range(max_depth + 1):
        deficit = _cell_lower_f(grid, lo, hi, f_lo, f_hi) - np.maximum(psi(lo), psi(hi))
        good = deficit >= 0
        cells += int(good.sum())
        if good.all():
            break
        # cells short by more than 1% of F cannot be fixed by bisection: they go to the shift
        hopeless = deficit < -1e-2 * f_lo
        if depth == max_depth or hopeless.any():
            final = hopeless if depth < max_depth else ~good
            worst = min(worst, float(deficit[final].min()))
            cells += int(final.sum())
            good = good | final
            if good.all():
                break
        lo, hi, f_lo, f_hi = lo[~good], hi[~good], f_lo[~good], f_hi[~good]
        mid = np.sqrt(lo * hi)
        f_mid = grid.f(mid)
        lo, hi = np.r_[lo, mid], np.r_[mid, hi]
        f_lo, f_hi = np.r_[f_lo, f_mid], np.r_[f_mid, f_hi]
    shift = 0.0 if worst >= 0 else -worst * (1.0 + 1e-12)
    return Minorant(psi.b - shift, psi.k, psi.poles, psi.a, grid.ceiling, float(lam[i0]), cells, shift)


def fit_minorant(support: np.ndarray, mass: np.ndarray, grid: MinorantGrid, poles: np.ndarray, *,
                 margin: float = 1e-7, start_points: int = 300, max_passes: int = 8) -> Minorant | None:
    """The minorant that maximises ``sum_k mass[k] psi(support[k])`` subject to ``psi <= F (1 - margin)``.

    An LP in ``(b, k, a)`` with ``a >= 0``, with the constraint imposed at the support and at
    every node of the proof grid (by constraint generation: start from ``start_points``
    logarithmic nodes, add the violated nodes, re-solve). The result is *not yet proven*
    (pass it to :func:`prove_minorant`). ``None`` when the LP fails.

    Parameters
    ----------
    support : ndarray, shape (q,)
        Eigenvalues (positive) carrying the measure.
    mass : ndarray, shape (q,)
        Their weights (``(e_j^T q_k)^2``), nonnegative.
    grid : MinorantGrid
    poles : ndarray, shape (p,)
        The pole family ``c_i >= 0``.
    """
    support = np.asarray(support, dtype=float)
    mass = np.asarray(mass, dtype=float)
    keep = (support > 0) & (mass > 0)
    support, mass = support[keep], mass[keep]
    if support.size == 0:
        return None
    scale = float(np.sum(mass * support) / mass.sum())
    f_support = grid.f(support)
    f_scale = float(np.median(f_support))
    poles = np.asarray(poles, dtype=float)

    def basis(x: np.ndarray) -> np.ndarray:
        return np.column_stack([np.ones_like(x), x / scale] + [scale / (x + c) for c in poles])

    all_rows = basis(grid.lam) * (f_scale / grid.F)[:, None]  # psi(lam) / F(lam), per unit coefficient
    sup_rows = basis(support) * (f_scale / f_support)[:, None]
    active = np.unique(np.round(np.linspace(0, grid.lam.size - 1, start_points)).astype(int))
    obj = -(mass @ basis(support))
    bounds = [(None, None), (None, None)] + [(0, None)] * poles.size
    x = None
    for _ in range(max_passes):
        a_ub = np.vstack([all_rows[active], sup_rows])
        res = linprog(obj, A_ub=a_ub, b_ub=np.full(a_ub.shape[0], 1.0 - margin), bounds=bounds, method="highs")
        if res.status != 0:
            return None
        x = res.x
        ratio = all_rows @ x
        bad = np.flatnonzero(ratio > 1.0 - margin / 2)
        if bad.size == 0:
            break
        active = np.union1d(active, bad)
    return Minorant(f_scale * x[0], f_scale * x[1] / scale, poles, np.maximum(f_scale * scale * x[2:], 0.0))
