"""Rightmost characteristic roots of the closed-loop modes of the delayed platoon.

The decay rate of each mode sets the burn-in of the Monte Carlo simulator; the roots are
the modes' counterpart of the stability region in :mod:`risk_core.stability`.
"""

from __future__ import annotations

import numpy as np
from scipy.special import lambertw

import risk_core as rc
from risk_core._validation import check_array, check_positive

__all__ = ["rightmost_roots"]


def rightmost_roots(eigenvalues: np.ndarray, *, tau: float, beta: float) -> np.ndarray:
    r"""Rightmost root of the characteristic equation of each closed-loop mode.

    Parameters
    ----------
    eigenvalues : array_like, shape (m,)
        Positive Laplacian eigenvalues ``lambda_k``.
    tau, beta : float
        Delay and position gain.

    Returns
    -------
    ndarray of complex, shape (m,)
        For each ``lambda``, the root ``s`` of
        ``s**2 + lambda s exp(-s tau) + beta lambda exp(-s tau) = 0`` with the
        largest real part (``Im s >= 0``). Its real part is the decay rate of the
        mode's impulse response; ``-1 / Re s`` is the mode's time constant.

    Notes
    -----
    In delay units ``u = s tau``, ``s1 = lambda tau``, ``s2 = beta tau`` the
    equation is ``F(u) = u**2 + s1 (u + s2) exp(-u) = 0``. Dropping the small
    term ``s1 s2 exp(-u)`` leaves ``u (u exp(u) + s1) = 0``: the roots are close
    to ``u = 0`` (which moves to about ``-s2``, the slow position mode) and to the
    Lambert-W branches ``u = W_k(-s1)``, whose real parts decrease with ``|k|``.
    Newton's method on ``F`` is started from ``-s2``, the two delay-free roots
    ``u**2 + s1 u + s1 s2 = 0`` and ``W_k(-s1)`` for ``k = -2..2`` (iterating on
    ``s = u / tau``, which stays well scaled as ``tau -> 0``); the root with the largest
    real part among those with a relative residual below 1e-9 is returned. The tests check
    it against the spectral radius of the time-stepping matrix for a fine grid.

    Examples
    --------
    >>> import numpy as np
    >>> s = rightmost_roots(np.array([2.0]), tau=1e-6, beta=1/3)
    >>> round(float(s[0].real), 3)  # delay-free root (-2 + sqrt(4 - 8/3)) / 2
    -0.423
    """
    tau = check_positive("tau", tau)
    beta = check_positive("beta", beta)
    lam = check_array("eigenvalues", eigenvalues, ndim=1)
    if np.any(lam <= 0):
        raise rc.InvalidParameterError("eigenvalues must be positive (drop the zero mode of a connected graph)")
    s1 = lam * tau
    s2 = beta * tau
    disc = np.sqrt((s1 * s1 - 4 * s1 * s2).astype(complex))
    starts = [np.full(s1.shape, -s2, dtype=complex), (-s1 + disc) / 2, (-s1 - disc) / 2]
    starts += [lambertw(-s1, k) for k in (0, -1, 1, -2, 2)]
    # Newton in physical units s = u / tau, where the equation stays well scaled as tau -> 0.
    best = np.full(s1.shape, -np.inf + 0j)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        best = _newton_best(starts, lam, tau, beta, best)
    return best.real + 1j * np.abs(best.imag)


def _newton_best(starts: list[np.ndarray], lam: np.ndarray, tau: float, beta: float, best: np.ndarray) -> np.ndarray:
    """Newton from every start; keep, per eigenvalue, the converged root with the largest real part."""
    for u in starts:
        s = np.asarray(u, dtype=complex) / tau
        for _ in range(80):
            ex = np.exp(-s * tau)
            g_s = s * s + lam * (s + beta) * ex
            dg = 2 * s + lam * ex - tau * lam * (s + beta) * ex
            step = g_s / dg
            s = s - step
            if np.all(np.abs(step) <= 1e-14 * np.maximum(np.abs(s), 1e-300)):
                break
        ex = np.exp(-s * tau)
        scale = np.abs(s) ** 2 + lam * np.abs(s + beta) * np.abs(ex)
        resid = np.abs(s * s + lam * (s + beta) * ex)
        ok = np.isfinite(s) & (resid <= 1e-9 * scale)
        better = ok & (s.real > best.real + 1e-12 * np.abs(s))
        best = np.where(better, s, best)
    return best

