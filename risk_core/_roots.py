"""Brent's root finder on a bracket, in plain Python.

``scipy.optimize`` costs about 0.4 s to import (it loads the whole package), more than a command
line call of the toolkit should take; the risk core needs only a bracketing root finder.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from risk_core.exceptions import InvalidParameterError

__all__ = ["brentq"]


def brentq(f: Callable[[float], float], a: float, b: float, *, xtol: float = 2e-12, rtol: float = 8.9e-16,
           maxiter: int = 200) -> float:
    """A root of ``f`` in ``[a, b]`` where ``f(a)`` and ``f(b)`` differ in sign (Brent 1973, ch. 4).

    Inverse quadratic interpolation and secant steps, safeguarded by bisection; stops when the
    bracket is below ``xtol + rtol * |x|`` (the convention of :func:`scipy.optimize.brentq`).

    Raises
    ------
    InvalidParameterError
        When ``f(a)`` and ``f(b)`` have the same sign (no bracketed root).
    """
    fa, fb = float(f(a)), float(f(b))
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    if math.isnan(fa) or math.isnan(fb) or (fa > 0) == (fb > 0):
        raise InvalidParameterError(f"no sign change of the function on [{a:.6g}, {b:.6g}]: f = {fa:.3g}, {fb:.3g}")
    c, fc = a, fa
    d = e = b - a
    for _ in range(maxiter):
        if (fb > 0) == (fc > 0):
            c, fc = a, fa
            d = e = b - a
        if abs(fc) < abs(fb):
            a, b, c = b, c, b
            fa, fb, fc = fb, fc, fb
        tol = 2.0 * rtol * abs(b) + 0.5 * xtol
        m = 0.5 * (c - b)
        if abs(m) <= tol or fb == 0.0:
            return b
        if abs(e) >= tol and abs(fa) > abs(fb):
            s = fb / fa
            if a == c:  # secant
                p, q = 2.0 * m * s, 1.0 - s
            else:  # inverse quadratic interpolation
                q, r = fa / fc, fb / fc
                p = s * (2.0 * m * q * (q - r) - (b - a) * (r - 1.0))
                q = (q - 1.0) * (r - 1.0) * (s - 1.0)
            if p > 0:
                q = -q
            p = abs(p)
            if 2.0 * p < min(3.0 * m * q - abs(tol * q), abs(e * q)):
                e, d = d, p / q
            else:
                d = e = m
        else:
            d = e = m
        a, fa = b, fb
        b += d if abs(d) > tol else math.copysign(tol, m)
        fb = float(f(b))
    return b
