r"""A certified bound on the pair variances over the weight-error box through the inverse square of ``L``.

The numerics behind :func:`risk_core.worst_case_sigma`'s second certificate. The LP majorant of
:mod:`risk_core.weight_errors` needs operator-monotone pieces, and ``F``'s leading term ``a0 / (lambda
tau)^2`` is not operator monotone: its best majorants lose a lot where a pair's spectral measure sits
near ``lambda_2``. Here ``F`` is replaced by its certified expansion (:mod:`risk_core.expansion`,
``F <= r / (1 - eta)`` on the interval ``[(1 - rho) lambda_2, (1 + rho) lambda_n]``)

.. math:: r(\lambda) = \frac{a_0}{(\lambda\tau)^2} + \frac{a_1}{\lambda\tau} + Q(\lambda\tau),

and each piece is bounded over every ``X = L(w o (1 + delta))`` with ``A = (1 - rho) L <= X <= (1 + rho) L``:

* ``e^T X^{-2} e`` (the inverse on the complement of the constant vector): with ``u = A^{-1/2} e`` and
  ``T = A^{1/2} X^{-1} A^{1/2}``, ``(1 - rho) / (1 + rho) <= T <= I``, so ``S = I - T`` satisfies
  ``0 <= S <= s I``, ``s = 2 rho / (1 + rho)``, hence ``S^2 <= s S`` and ``y = S u`` lies in the ball
  ``|y - (s/2) u| <= (s/2) |u|``. Then ``e^T X^{-2} e = x^T A^{-1} x`` with ``x = u - y`` in the ball of
  centre ``c = (1 - s/2) u`` and radius ``R = (s/2) |u|``, and for every ``mu > max 1/a_k`` (Lagrange
  duality of this trust-region problem)

  .. math:: x^T A^{-1} x \le \mu R^2 - \mu |c|^2 + \mu^2 c^T (\mu I - A^{-1})^{-1} c ,

  minimised over ``mu`` by a bisection on its derivative (any ``mu`` gives a valid bound);
* ``a1 e^T X^{-1} e <= a1 e^T A^{-1} e`` (``a1 >= 0``; ``a1 e^T B^{-1} e`` with ``B = (1 + rho) L`` when
  ``a1 < 0``): ``X^{-1}`` is operator monotone decreasing;
* ``e^T Q(tau X) e <= |e|^2 max Q`` over the interval (a grid maximum plus half a cell times a bound on
  ``|Q'|`` from its Chebyshev coefficients).

All eigenvalues involved are those of ``L`` (the bound needs one eigendecomposition).
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import chebyshev as cheb

from risk_core.expansion import certified_expansion

__all__ = ["inverse_square_bound"]

_BISECTIONS = 200
_GRID = 4096


def inverse_square_bound(lam_nz: np.ndarray, coords: np.ndarray, rho: float, *, tau: float, beta: float,
                         c1: float) -> np.ndarray | None:
    """Per pair ``j``: a certified upper bound on ``max_{|delta| <= rho} sigma_j(delta)^2``.

    Parameters
    ----------
    lam_nz : ndarray, shape (N,)
        Non-zero Laplacian eigenvalues of the nominal network (ascending, positive).
    coords : ndarray, shape (pairs, N)
        Pair coordinates ``E^T Q`` on those modes.
    rho : float
        Relative weight error, in ``[0, 1)``; ``(1 + rho) lambda_n`` must be below the stability ceiling.
    tau, beta, c1 : float
        Delay, position gain and ``g^2 tau^3 / (2 pi)``.

    Returns
    -------
    ndarray, shape (pairs,), or None
        None when no certified expansion covers ``[(1 - rho) lambda_2, (1 + rho) lambda_n]`` (too close to
        the stability ceiling).
    """
    lo, hi = (1 - rho) * float(lam_nz[0]), (1 + rho) * float(lam_nz[-1])
    expansion = certified_expansion(lo, hi if hi > lo else lo * (1 + 1e-9), tau=tau, beta=beta)
    if expansion is None or expansion.a0 < 0:
        return None
    a = (1 - rho) * lam_nz
    b = (1 + rho) * lam_nz
    sq = coords * coords
    term2 = sq @ (1.0 / a) if expansion.a1 >= 0 else sq @ (1.0 / b)
    q_max = _polynomial_max(expansion.q_coef, expansion.s_low, expansion.s_high)
    pair_norm = sq.sum(axis=1)  # |e_j|^2 on the non-zero modes (2 for adjacent pairs)
    total = (expansion.a0 / tau**2 * _trust_region(a, coords, rho) + expansion.a1 / tau * term2
             + q_max * pair_norm)
    return c1 * total / (1.0 - expansion.eta) * (1.0 + 1e-10)


def _polynomial_max(q_coef: np.ndarray, s_low: float, s_high: float) -> float:
    """Certified ``max Q`` on ``[s_low, s_high]`` (``Q`` in ``x = 2 s / s_high - 1``)."""
    x = np.linspace(2.0 * s_low / s_high - 1.0, 1.0, _GRID + 1)
    slope = float(np.abs(cheb.chebder(q_coef)).sum()) if q_coef.size > 1 else 0.0  # |Q'(x)| <= sum |c'_k|
    half_cell = 0.5 * (x[1] - x[0])
    return float(cheb.chebval(x, q_coef).max()) + half_cell * slope + 1e-14 * float(np.abs(q_coef).sum())


def _trust_region(a: np.ndarray, coords: np.ndarray, rho: float) -> np.ndarray:
    """Per pair: the dual bound on ``max x^T A^{-1} x`` over the ball (see the module notes)."""
    s = 2.0 * rho / (1.0 + rho)
    w = 1.0 / a  # eigenvalues of A^{-1}
    u = coords / np.sqrt(a)[None, :]
    c = (1.0 - 0.5 * s) * u
    radius2 = (0.5 * s) ** 2 * np.einsum("jk,jk->j", u, u)
    c2 = c * c
    wmax = float(w.max())

    def derivative(mu):  # d U / d mu = R^2 - sum c_k^2 w_k^2 / (mu - w_k)^2, increasing in mu
        return radius2 - (c2 * (w[None, :] / (mu[:, None] - w[None, :])) ** 2).sum(axis=1)

    def dual(mu):
        return mu * radius2 - mu * c2.sum(axis=1) + mu * mu * (c2 / (mu[:, None] - w[None, :])).sum(axis=1)

    if rho == 0.0:
        return (c2 * w[None, :]).sum(axis=1)
    lo = np.full(coords.shape[0], np.log(1e-14))  # mu = wmax (1 + exp(t))
    hi = np.full(coords.shape[0], np.log(1e12))
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            neg = derivative(wmax * (1.0 + np.exp(mid))) < 0
            lo, hi = np.where(neg, mid, lo), np.where(neg, hi, mid)
        best = np.minimum(dual(wmax * (1.0 + np.exp(hi))), dual(wmax * (1.0 + np.exp(lo))))
    return np.where(np.isfinite(best), best, np.inf)
