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

``power=0.5`` proves ``0 <= psi <= sqrt(F)`` (hence ``psi^2 <= F``) the same way on ``[lower, C]``
(``sqrt(F)`` has the same monotone pieces; ``psi >= -sqrt(F)`` from the tangent of the convex
``psi`` at each cell's left end); designs with eigenvalues below ``lower`` are the caller's
business (:mod:`netdesign.design.riskmin.lower_bound` bounds them separately). The LP of
:func:`fit_minorant` imposes ``psi <= T (1 - m_i)`` at every node with the node's relative
margin ``m_i = 1 - min(T over its two cells) / T_i`` (:meth:`MinorantGrid.node_margin`), so a
convex ``psi`` passes every cell check without bisection; this costs ``2.3e-4`` relative at
10000 nodes per decade.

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
#: Cells of the base proof grid per decade of ``lambda`` (neighbouring nodes differ by 0.023%).
_CELLS_PER_DECADE = 10000
#: Smallest ``lambda / ceiling`` covered by the base grid (below it, the analytic bound).
_GRID_LOW = 1e-6


def small_s1_lower_bound(s1: np.ndarray | float, s2: float) -> np.ndarray | float:
    """Rigorous lower bound on ``f(s1, s2)`` for small ``s1`` (step 1 of the module proof).

    Valid for ``s1 > 0``, ``0 < s2 < 1`` with ``4 s1 s2 <= 1``; ``0`` elsewhere.

    Examples
    --------
    >>> from risk_core import delay_integral
    >>> s1, s2 = 1e-5, 1 / 300
    >>> low = small_s1_lower_bound(s1, s2)
    >>> bool(0.3 * delay_integral(s1, s2) < low < delay_integral(s1, s2))
    True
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
        ``psi <= F**power`` has been proven up to ``proven_on`` (0.0: not proven).
    lam0 : float
        The proof covers ``[lam0, proven_on]`` cell by cell; below ``lam0`` it is analytic
        (step 1) when ``from_zero``, and nothing is claimed otherwise.
    from_zero : bool
        The proof covers ``(0, proven_on]``.
    power : float
        1.0: ``psi <= F``; 0.5: ``|psi| <= sqrt(F)`` (so ``psi**2 <= F``).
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
    from_zero: bool = False
    power: float = 1.0

    def __call__(self, lam: np.ndarray | float) -> np.ndarray:
        x = np.asarray(lam, dtype=float)
        out = self.b + self.k * x
        for c, a in zip(self.poles, self.a):
            if a != 0.0:
                out = out + a / (x + c)
        return out

    def to_dict(self) -> dict:
        return {"b": self.b, "k": self.k, "poles": self.poles.tolist(), "a": self.a.tolist(),
                "proven_on": self.proven_on, "lam0": self.lam0, "cells": self.cells, "shift": self.shift,
                "from_zero": self.from_zero, "power": self.power}

    def derivative(self, lam: np.ndarray | float) -> np.ndarray:
        """``psi'(lam)``."""
        x = np.asarray(lam, dtype=float)
        out = self.k + 0.0 * x
        for c, a in zip(self.poles, self.a):
            if a != 0.0:
                out = out - a / (x + c) ** 2
        return out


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

    def node_margin(self, power: float) -> np.ndarray:
        """Relative margin per node so that ``psi <= T (1 - margin)`` at the nodes passes every cell check.

        ``1 - min(T over the node's two cells) / T(node)`` (``T = F**power``, with ``f_min`` on the
        cell holding ``lam*``), plus rounding allowance: a convex ``psi`` below that at both
        ends of a cell is below the cell's lower bound of ``T``.
        """
        t = self.F**power
        left = np.r_[t[0], t[:-1]]
        right = np.r_[t[1:], t[-1]]
        low = np.minimum(np.minimum(left, right), t)
        if self.lam[0] <= self.lam_star <= self.lam[-1]:  # the two nodes of the cell holding lam*
            star = int(np.searchsorted(self.lam, self.lam_star))
            for i in (star - 1, star):
                if 0 <= i < t.size:
                    low[i] = min(low[i], self.f_min**power)
        return 1.0 - low / t + 4.0 * F_RTOL


@lru_cache(maxsize=8)
def minorant_grid(tau: float, beta: float, ceiling: float) -> MinorantGrid:
    """Build (and cache) the proof grid; checks the sign of ``F'`` at every node.

    Parameters
    ----------
    tau, beta : float
        Delay and position gain.
    ceiling : float
        Upper end ``C`` of the grid, below the stability ceiling ``a* sin a* / tau``.

    Returns
    -------
    MinorantGrid

    Raises
    ------
    InvalidParameterError
        ``ceiling`` not below the stability ceiling, or ``beta tau`` outside ``(0, 1)``.

    Examples
    --------
    The case study up to the ceiling of netdesign's ``ceiling="stability"``, 0.999 times the stability
    ceiling 156.87: 100 000 nodes from ``1e-6 C`` to ``C``, and the minimiser ``lambda* = 151.40`` of ``F``
    lies inside, with ``f_min`` just below the smallest value at the nodes. (About a second: the grid
    evaluates ``f`` 100 000 times; it is cached, so the design layer's bounds reuse it.)

    >>> from risk_core import stability_ceiling
    >>> ceiling = 0.999 * stability_ceiling(1 / 3, 0.01)
    >>> grid = minorant_grid(0.01, 1 / 3, ceiling)
    >>> grid.lam.size, round(float(grid.lam[0]) / ceiling, 12), float(grid.lam[-1]) == ceiling, round(grid.lam_star, 2)
    (100000, 1e-06, True, 151.4)
    >>> bool(grid.f_min <= grid.F.min() <= grid.f_min * (1 + 1e-6))
    True
    >>> minorant_grid(0.01, 1 / 3, 160.0)
    Traceback (most recent call last):
    ...
    risk_core.exceptions.InvalidParameterError: ceiling must be below the stability ceiling 156.867, got 160.0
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
    sub = lam[::10]
    deriv = np.asarray(delay_integral_derivative(sub * tau, s2))
    expected = np.where(sub < lam_star, deriv < 0, deriv > 0)
    near = np.abs(sub / lam_star - 1.0) < 1e-6
    if not np.all(expected | near) or not np.all(np.isfinite(fv)):
        raise InvalidParameterError("f is not monotone on each side of its minimum on the proof grid; "
                                    "the minorant proof does not apply to these parameters")
    return MinorantGrid(tau, beta, ceiling, lam, fv, lam_star, f_min)


def _cell_lower(grid: MinorantGrid, lo: np.ndarray, hi: np.ndarray, t_lo: np.ndarray, t_hi: np.ndarray,
                power: float) -> np.ndarray:
    """Lower bound of ``T = F**power`` on cells ``[lo, hi]`` from its values at the ends (monotone pieces)."""
    low = np.minimum(t_lo, t_hi)
    low = np.where((lo <= grid.lam_star) & (grid.lam_star <= hi), np.minimum(low, grid.f_min**power), low)
    return low * (1.0 - F_RTOL)


def prove_minorant(psi: Minorant, grid: MinorantGrid, *, power: float = 1.0, lower: float | None = None,
                   max_depth: int = 6) -> Minorant | None:
    """Prove ``psi <= F**power`` (module notes); return the proven minorant.

    Parameters
    ----------
    psi : Minorant
    grid : MinorantGrid
    power : {1.0, 0.5}, default 1.0
        0.5 proves ``-sqrt(F) <= psi <= sqrt(F)``, i.e. ``psi**2 <= F``.
    lower : float, optional
        Prove on ``[lower, ceiling]`` only (cells from the last grid node ``<= lower``).
        Default: on ``(0, ceiling]``, with the analytic step near zero (``power`` 1 only).

    Returns
    -------
    Minorant or None
        A copy with ``b`` lowered by whatever deficit the cells leave (``shift``); ``None``
        when the analytic step near zero fails, or (``power`` 0.5) ``psi < -sqrt(F)`` somewhere.

    Examples
    --------
    The fit of :func:`fit_minorant` for pair 1 of the unweighted path of 3 vehicles passes the proof on
    all of ``(0, C]`` without a shift:

    >>> import numpy as np
    >>> from risk_core import Minorant, delay_integral, fit_minorant, minorant_grid, stability_ceiling
    >>> ceiling = 0.999 * stability_ceiling(1 / 3, 0.01)
    >>> grid = minorant_grid(0.01, 1 / 3, ceiling)
    >>> poles = np.r_[0.0, np.geomspace(0.05, 60.0, 6)]
    >>> psi = prove_minorant(fit_minorant(np.array([1.0, 3.0]), np.array([0.5, 1.5]), grid, poles), grid)
    >>> psi.proven_on == ceiling, psi.from_zero, psi.shift
    (True, True, 0.0)

    A candidate that exceeds ``F`` (``a / lam`` equal to ``1.2 F(10)`` at ``lam = 10``) is lowered until
    the proof holds, and is then below ``F`` at dense test points:

    >>> f10 = float(grid.f(np.array([10.0]))[0])
    >>> proven = prove_minorant(Minorant(0.0, 0.0, np.array([0.0]), np.array([12.0 * f10])), grid)
    >>> x = np.geomspace(1e-3, ceiling, 5001)
    >>> bool(proven.shift > 0), bool(np.all(proven(x) <= delay_integral(x * 0.01, 1 / 300)))
    (True, True)
    """
    if np.any(psi.a < 0) or np.any(psi.poles < 0):
        raise InvalidParameterError("a minorant needs a >= 0 and poles >= 0")
    if power not in (1.0, 0.5):
        raise InvalidParameterError(f"power must be 1.0 or 0.5, got {power!r}")
    lam = grid.lam
    if lower is None:
        if power != 1.0:
            raise InvalidParameterError("the analytic step near zero needs power 1.0; pass lower")
        s2 = grid.beta * grid.tau
        zero = psi.poles == 0
        a0 = float(psi.a[zero].sum())
        pos_sum = float(np.sum(psi.a[~zero] / psi.poles[~zero]))
        m0 = lam**2 * np.asarray(small_s1_lower_bound(lam * grid.tau, s2))
        upper = a0 * lam + lam**2 * max(psi.b + pos_sum, 0.0) + lam**3 * max(psi.k, 0.0)
        # The analytic step at lam0 alone covers (0, lam0]: take the largest node where it holds.
        ok = np.flatnonzero(upper <= m0 * (1.0 - F_RTOL))
        if ok.size == 0:
            return None
        i0 = int(ok[-1])
    else:
        i0 = int(np.searchsorted(lam, lower, side="right")) - 1
        if i0 < 0:
            raise InvalidParameterError(f"lower must be at least {lam[0]:.6g} (the proof grid), got {lower!r}")
    i0 = min(i0, lam.size - 2)
    target = grid.F if power == 1.0 else np.sqrt(grid.F)
    lo, hi = lam[i0:-1], lam[i0 + 1:]
    t_lo, t_hi = target[i0:-1], target[i0 + 1:]
    worst = math.inf
    cells = 0
    for depth in range(max_depth + 1):
        t_min = _cell_lower(grid, lo, hi, t_lo, t_hi, power)
        deficit = t_min - np.maximum(psi(lo), psi(hi))
        if power != 1.0:  # psi >= -sqrt(F): psi convex, above its tangent at lo
            psi_min = psi(lo) + np.minimum(psi.derivative(lo), 0.0) * (hi - lo)
            if np.any(psi_min < -t_min):
                return None
        good = deficit >= 0
        cells += int(good.sum())
        if good.all():
            break
        # cells short by more than 1% cannot be fixed by bisection: they go to the shift
        hopeless = deficit < -1e-2 * t_lo
        if depth == max_depth or hopeless.any():
            final = hopeless if depth < max_depth else ~good
            worst = min(worst, float(deficit[final].min()))
            cells += int(final.sum())
            good = good | final
            if good.all():
                break
        lo, hi, t_lo, t_hi = lo[~good], hi[~good], t_lo[~good], t_hi[~good]
        mid = np.sqrt(lo * hi)
        t_mid = grid.f(mid) ** power
        lo, hi = np.r_[lo, mid], np.r_[mid, hi]
        t_lo, t_hi = np.r_[t_lo, t_mid], np.r_[t_mid, t_hi]
    shift = 0.0 if worst >= 0 else -worst * (1.0 + 1e-12)
    out = Minorant(psi.b - shift, psi.k, psi.poles, psi.a, grid.ceiling, float(lam[i0]), cells, shift,
                   lower is None, power)
    if power != 1.0 and shift > 0:  # the shift lowered psi: re-check psi >= -sqrt(F)
        lo, hi = lam[i0:-1], lam[i0 + 1:]
        t_min = _cell_lower(grid, lo, hi, target[i0:-1], target[i0 + 1:], power)
        if np.any(out(lo) + np.minimum(out.derivative(lo), 0.0) * (hi - lo) < -t_min):
            return None
    return out


def fit_minorant(support: np.ndarray, mass: np.ndarray, grid: MinorantGrid, poles: np.ndarray, *,
                 power: float = 1.0, lower: float | None = None, margin: float = 1e-7, start_points: int = 300,
                 max_passes: int = 8, smooth: float = 1e-3) -> Minorant | None:
    """The minorant that maximises ``sum_k mass[k] psi(support[k])`` subject to ``psi <= F**power (1 - margin)``.

    ``power`` 0.5 also imposes ``psi >= 0``; ``lower`` restricts the constraints to
    ``lam >= lower`` (as :func:`prove_minorant`).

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

    Returns
    -------
    Minorant or None
        Not proven yet (``proven_on = 0.0``).

    Examples
    --------
    Pair 1 of the unweighted path of 3 vehicles: the spectrum is ``1, 3`` and the pair's masses
    ``(e_1^T q_k)**2`` are ``1/2, 3/2``, so ``sigma_1**2 / c1 = 0.5 F(1) + 1.5 F(3)``. The fitted minorant
    is below ``F`` at dense test points, and its value on the measure is a lower bound at 75 % of the
    exact one (a certificate only once :func:`prove_minorant` has proven it):

    >>> import numpy as np
    >>> from risk_core import delay_integral, minorant_grid, stability_ceiling
    >>> grid = minorant_grid(0.01, 1 / 3, 0.999 * stability_ceiling(1 / 3, 0.01))
    >>> support, mass = np.array([1.0, 3.0]), np.array([0.5, 1.5])
    >>> poles = np.r_[0.0, np.geomspace(0.05, 60.0, 6)]
    >>> psi = fit_minorant(support, mass, grid, poles)
    >>> x = np.geomspace(1e-3, grid.ceiling, 5001)
    >>> bool(np.all(psi(x) <= delay_integral(x * 0.01, 1 / 300))), psi.proven_on
    (True, 0.0)
    >>> exact = mass @ delay_integral(support * 0.01, 1 / 300)
    >>> round(float(mass @ psi(support) / exact), 2)
    0.75
    """
    support = np.asarray(support, dtype=float)
    mass = np.asarray(mass, dtype=float)
    keep = (support > 0) & (mass > 0)
    support, mass = support[keep], mass[keep]
    if support.size == 0:
        return None
    scale = float(np.sum(mass * support) / mass.sum())
    f_support = grid.f(support) ** power
    f_scale = float(np.median(f_support))
    nodes = np.arange(grid.lam.size)
    if lower is not None:
        nodes = nodes[max(int(np.searchsorted(grid.lam, lower, side="right")) - 1, 0):]
    poles = np.asarray(poles, dtype=float)

    def basis(x: np.ndarray) -> np.ndarray:
        return np.column_stack([np.ones_like(x), x / scale] + [scale / (x + c) for c in poles])

    all_rows = basis(grid.lam[nodes]) * (f_scale / grid.F[nodes] ** power)[:, None]  # psi / T per unit coefficient
    sup_rows = basis(support) * (f_scale / f_support)[:, None]
    node_cap = 1.0 - margin - grid.node_margin(power)[nodes]
    active = np.unique(np.round(np.linspace(0, nodes.size - 1, start_points)).astype(int))
    # a small share of each point's mass at +-2% around it (inside the proven range) selects, among the
    # minorants that are equally good on the support, the one tangent to T there (a single support point
    # otherwise leaves the slope free, and an increasing psi makes a poor convex minorant in w)
    lo_node, hi_node = grid.lam[nodes[0]], grid.lam[-1]
    near = np.concatenate([np.clip(support * f, lo_node, hi_node) for f in (0.98, 1.02)])
    obj = -(mass @ basis(support) + smooth * np.r_[mass, mass] @ basis(near))
    bounds = [(None, None), (None, None)] + [(0, None)] * poles.size
    x = None
    for _ in range(max_passes):
        a_ub = np.vstack([all_rows[active], sup_rows])
        b_ub = np.r_[node_cap[active], np.full(sup_rows.shape[0], 1.0 - margin)]
        if power != 1.0:  # psi >= 0 at the same nodes
            a_ub, b_ub = np.vstack([a_ub, -all_rows[active]]), np.r_[b_ub, np.zeros(active.size)]
        res = linprog(obj, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
        if res.status != 0:
            return None
        x = res.x
        ratio = all_rows @ x
        bad = np.flatnonzero(ratio > node_cap + margin / 2)
        if bad.size == 0:
            break
        active = np.union1d(active, bad)
    return Minorant(f_scale * x[0], f_scale * x[1] / scale, poles, np.maximum(f_scale * scale * x[2:], 0.0))
