"""Independent reference for f(s1, s2): careful adaptive quadrature of eq. (f).

Written straight from the integral, with no code shared with ``risk_core``: the
integrand is even, so ``f = 2 int_0^inf``; the tall peak near the crossing
frequency is located by minimising the denominator and bracketed by breakpoints
at geometrically shrinking widths; the oscillating tail is integrated period by
period up to ``R`` and the remainder ``int_R^inf r^-4 dr = 1/(3 R^3)`` added.
Slow (tens of milliseconds a point) but accurate to about 1e-11 relative.
"""

from __future__ import annotations

import math
import warnings

from scipy.integrate import IntegrationWarning, quad
from scipy.optimize import minimize_scalar


def _denominator(r: float, s1: float, s2: float) -> float:
    return (s1 * s2 - r * r * math.cos(r)) ** 2 + r * r * (s1 - r * math.sin(r)) ** 2


def reference_f(s1: float, s2: float, *, r_max: float = 4000.0) -> float:
    """f(s1, s2) by adaptive quadrature with the peak bracketed."""
    def integrand(r: float) -> float:
        return 1.0 / _denominator(r, s1, s2)

    peak = minimize_scalar(lambda r: _denominator(r, s1, s2), bounds=(1e-6, 3.0), method="bounded",
                           options={"xatol": 1e-14}).x
    points = {0.0, peak, 3.2}
    for width in (10.0 ** -k for k in range(1, 9)):
        points.update({max(0.0, peak - width), min(3.2, peak + width)})
    grid = sorted(points)
    with warnings.catch_warnings():  # roundoff warnings at 1e-13 are expected and harmless here
        warnings.simplefilter("ignore", IntegrationWarning)
        return _integrate(integrand, grid, r_max)


def _integrate(integrand, grid: list[float], r_max: float) -> float:
    total = 0.0
    for a, b in zip(grid[:-1], grid[1:]):
        total += quad(integrand, a, b, epsabs=0.0, epsrel=1e-13, limit=400)[0]
    a = 3.2
    step = math.pi
    while a < r_max:
        total += quad(integrand, a, a + step, epsabs=0.0, epsrel=1e-13, limit=100)[0]
        a += step
    total += 1.0 / (3.0 * a**3)
    return 2.0 * total


def reference_f_mp(s1: float, s2: float, *, dps: int = 40) -> float:
    """f(s1, s2) by mpmath quadrature at ``dps`` digits, for ill-conditioned points.

    Near the boundary with ``s2 -> 1`` the value of f is so sensitive to its inputs
    (condition number ~ 1 / ((1 - s1/limit) (1 - s2))) that evaluating the integrand
    in float64 limits :func:`reference_f` to ~1e-8. Here the exact float inputs are
    integrated at 40 digits, with the peak located by Newton's method and bracketed
    at widths 1e-1 .. 1e-11. A few seconds per point.
    """
    import mpmath as mp

    with mp.workdps(dps):
        a1, a2 = mp.mpf(s1), mp.mpf(s2)

        def den(r):
            return (a1 * a2 - r * r * mp.cos(r)) ** 2 + r * r * (a1 - r * mp.sin(r)) ** 2

        crossing = mp.findroot(lambda a: a * mp.cos(a) - a2 * mp.sin(a), mp.mpf(min(1.5, math.sqrt(3 * (1 - s2)))))
        peak = mp.findroot(lambda r: mp.diff(den, r), crossing)
        widths = [mp.mpf(10) ** (-k) for k in range(1, 12)]
        pts = sorted({mp.mpf(0), peak, mp.mpf("3.2"), *[peak - w for w in widths if peak - w > 0], *[peak + w for w in widths]})
        total = mp.quad(lambda r: 1 / den(r), pts, maxdegree=8)
        total += mp.quad(lambda r: 1 / den(r), [mp.mpf("3.2") + k * mp.pi for k in range(60)] + [mp.inf], maxdegree=8)
        return float(2 * total)
