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

On the whole box ``B = (A (1 + rho) / (1 - rho))`` and everything is diagonal in the eigenbasis of ``L``.

Branch and bound (:func:`refine_bounds`). On a sub-box ``l_e <= delta_e <= u_e`` the sandwich is
``A = L(w o (1 + l)) <= X <= B = L(w o (1 + u))``; then ``T`` lies in ``[T_lo, I]`` with
``T_lo = A^{1/2} B^{-1} A^{1/2}`` (no longer a multiple of ``I``), ``S = I - T`` in ``[0, S_max]``, and
``S S_max^+ S <= S`` puts ``t = S_max^{+1/2} y`` in the ball ``|t - h/2| <= |h|/2``, ``h = S_max^{1/2} u``.
The objective ``|A^{-1/2}(u - S_max^{1/2} t)|^2`` is a convex quadratic on that ball, bounded by the
same Lagrange dual (``U(mu) = k_0 + mu + b^T (mu I - H)^{-1} b``, any ``mu > lambda_max(H)``). The box is
split, leaf with the largest bound first, along the edge with the largest ``|d e^T L^{-2} e / d delta_e|``
times its interval width; the bound over the box is the largest leaf bound (leaves cover the box).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import chebyshev as cheb

from risk_core.expansion import certified_expansion

__all__ = ["InverseSquareBound", "inverse_square_bound", "refine_bounds"]

_BISECTIONS = 200
_GRID = 4096


@dataclass(frozen=True, eq=False)
class InverseSquareBound:
    """Per-pair certified bounds on ``max_delta sigma_j(delta)^2`` and what refining them needs.

    ``bound_j = scale * (a0t * M_j + a1t * P_j + q_max * |e_j|^2)`` with ``M_j`` the bound on
    ``e_j^T X^{-2} e_j`` and ``P_j`` the one on ``e_j^T X^{-1} e_j``.
    """

    bound: np.ndarray  # (pairs,)
    a0t: float
    a1t: float
    q_max: float
    scale: float


def inverse_square_bound(lam_nz: np.ndarray, coords: np.ndarray, rho: float, *, tau: float, beta: float,
                         c1: float) -> InverseSquareBound | None:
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
    InverseSquareBound or None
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
    a0t, a1t = expansion.a0 / tau**2, expansion.a1 / tau
    scale = c1 / (1.0 - expansion.eta) * (1.0 + 1e-10)
    total = a0t * _trust_region(a, coords, rho) + a1t * term2 + q_max * pair_norm
    return InverseSquareBound(scale * total, a0t, a1t, q_max, scale)


def refine_bounds(edges: np.ndarray, weights: np.ndarray, rho: float, bound: InverseSquareBound,
                  start: np.ndarray, *, target: float, budget: int) -> tuple[np.ndarray, int]:
    """Branch and bound over the box for all pairs at once: ``(per-pair bounds on max sigma_j^2, leaves)``.

    One heap holds the leaves of every pair; the leaf with the largest bound is split (along the edge of
    largest ``|d e_j^T L^{-2} e_j / d delta_e|`` times its interval width), until the largest leaf is at
    most ``target`` or ``budget`` leaves have been evaluated. A pair's bound is the largest of its leaves
    (they cover the box); each leaf's bound is the smaller of its own certificate and ``start[j]`` (a
    bound on the whole box, hence on every sub-box).

    Parameters
    ----------
    edges : ndarray of int, shape (m, 2)
    weights : ndarray, shape (m,)
        Nominal weights ``w``.
    rho : float
    bound : InverseSquareBound
        The whole-box data (coefficients, ``max Q``, scale).
    start : ndarray, shape (pairs,)
        Certified whole-box bounds per pair (the values to improve).
    target : float
        Stop once every leaf is at most this (for example the worst case found: nothing to gain below).
    budget : int
        Largest number of leaf evaluations.
    """
    m, n = weights.size, start.size + 1
    u_e, v_e = edges[:, 0], edges[:, 1]

    def graph_laplacian(w):
        out = np.zeros((n, n))
        np.add.at(out, (u_e, v_e), -w)
        np.add.at(out, (v_e, u_e), -w)
        np.add.at(out, (u_e, u_e), w)
        np.add.at(out, (v_e, v_e), w)
        return out

    pinv = np.linalg.pinv(graph_laplacian(weights))
    importance: dict[int, np.ndarray] = {}

    def pair_vector(j):
        e = np.zeros(n)
        e[j + 1], e[j] = 1.0, -1.0
        return e

    def leaf(j, lo_d, hi_d):
        e = pair_vector(j)
        a_lap, b_lap = graph_laplacian(weights * (1 + lo_d)), graph_laplacian(weights * (1 + hi_d))
        m_bound, inv_bound = _general_trust_region(a_lap, b_lap, e)
        second = inv_bound if bound.a1t >= 0 else float(e @ np.linalg.pinv(b_lap) @ e)
        value = bound.scale * (bound.a0t * m_bound + bound.a1t * second + bound.q_max * float(e @ e))
        return min(value, float(start[j]))

    heap = [(-float(start[j]), j, j, np.full(m, -rho), np.full(m, rho)) for j in range(start.size)
            if start[j] > target]
    heapq.heapify(heap)
    count, evaluations = start.size, 0
    while heap and evaluations + 2 <= budget and -heap[0][0] > target:
        _, _, j, lo_d, hi_d = heapq.heappop(heap)
        if j not in importance:
            x1 = pinv @ pair_vector(j)
            x2 = pinv @ x1
            importance[j] = np.abs(weights * (x1[u_e] - x1[v_e]) * (x2[u_e] - x2[v_e])) + 1e-300
        k = int(np.argmax(importance[j] * (hi_d - lo_d)))
        mid = 0.5 * (lo_d[k] + hi_d[k])
        for new_lo, new_hi in ((lo_d[k], mid), (mid, hi_d[k])):
            lo_c, hi_c = lo_d.copy(), hi_d.copy()
            lo_c[k], hi_c[k] = new_lo, new_hi
            heapq.heappush(heap, (-leaf(j, lo_c, hi_c), count, j, lo_c, hi_c))
            count += 1
            evaluations += 1
    out = np.where(start > target, -np.inf, start)
    for value, _, j, _, _ in heap:
        out[j] = max(out[j], -value)
    return out, evaluations


def _general_trust_region(a_lap: np.ndarray, b_lap: np.ndarray, e: np.ndarray) -> tuple[float, float]:
    """Bounds on ``e^T X^{-2} e`` and ``e^T X^{-1} e`` over ``a_lap <= X <= b_lap`` (module notes)."""
    alpha, vecs = np.linalg.eigh(a_lap)
    alpha, vecs = alpha[1:], vecs[:, 1:]  # the constant vector is the common null vector
    root = np.sqrt(alpha)
    u = (vecs.T @ e) / root
    t_lo = root[:, None] * np.linalg.inv(vecs.T @ b_lap @ vecs) * root[None, :]
    sg, p = np.linalg.eigh(np.eye(alpha.size) - 0.5 * (t_lo + t_lo.T))
    s_half = (p * np.sqrt(np.maximum(sg, 0.0))) @ p.T
    h = s_half @ u
    d = 1.0 / root
    g = d * (u - 0.5 * (s_half @ h))
    k = 0.5 * float(np.linalg.norm(h)) * (d[:, None] * s_half)
    hv, w = np.linalg.eigh(k.T @ k)
    beta = w.T @ (k.T @ g)
    return float(_dual_min(float(g @ g), hv, beta)), float(u @ u)


def _dual_min(k0: float, hv: np.ndarray, beta: np.ndarray) -> float:
    """``min_{mu > max hv} k0 + mu + sum beta^2 / (mu - hv)`` (any mu gives an upper bound)."""
    top = max(float(hv.max()), 0.0)
    scale = max(top, 1e-300)
    lo, hi = np.log(1e-14), np.log(1e14)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            mu = top + scale * np.exp(mid)
            if 1.0 - float(np.sum(beta * beta / (mu - hv) ** 2)) < 0:
                lo = mid
            else:
                hi = mid
        values = [k0 + mu + float(np.sum(beta * beta / (mu - hv))) for mu in (top + scale * np.exp(hi),
                                                                            top + scale * np.exp(lo))]
    finite = [v for v in values if np.isfinite(v)]
    return min(finite) if finite else float("inf")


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
