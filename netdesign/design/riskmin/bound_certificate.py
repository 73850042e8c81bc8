r"""The weak-duality certificate of the risk lower bound (module notes of :mod:`.lower_bound`).

For rows ``h_r(w) = const_r + lin_r @ w + sum_i a_ri tr(V_r^T M_i(w)^{-1} V_r)`` and any ``U``,
``tr(V^T M^{-1} V) >= 2 tr(U^T V) - tr(U^T M U)``; with ``U = M_i(w_at)^{-1} V`` this is the tangent
at ``w_at``. Every ``M_i = L + S_i`` (``S_i = c_i I``, or ``mu 11^T / n`` for the pole at 0) commutes
with ``L``, so in the eigenbasis ``L(w_at) = Q diag(lam) Q^T`` the tangent costs one
eigendecomposition and a few ``O(n^2 r)`` products per row (no inverse):
``2 tr(U^T V) = 2 sum_k d_k (Z_r)_kk``, ``tr(U^T S U) = sum_k s_k d_k^2 (Z_r)_kk`` and
``U U^T = Q (Z_r o d d^T) Q^T`` with ``d_k = 1 / (lam_k + s_k)``, ``Z_r = Q^T V V^T Q``.
The exact minimum of the resulting affine function over the box and budget is the bound.
"""

from __future__ import annotations

import numpy as np
import scipy.optimize

from netdesign.design.certify import _edge_inner, _fixed_inner, _min_over_nu
from netdesign.design.riskmin.bound_rows import _Row
from netdesign.design.spec import DesignSpec

__all__: list[str] = []


def _shifted(n: int, c: float, mu: float) -> np.ndarray:
    """``M_i - L``: ``c I``, or ``mu 11^T / n`` for the pole at 0."""
    return np.full((n, n), mu / n) if c == 0 else c * np.eye(n)


def _shift_diag(lam: np.ndarray, q: np.ndarray, c: float, mu: float) -> np.ndarray:
    """The eigenvalues of ``S_i`` on the eigenvectors ``q`` of ``L``: ``c``, or ``mu`` on the constant mode only."""
    if c != 0:
        return np.full(lam.size, float(c))
    s = np.zeros(lam.size)
    s[int(np.argmax(np.abs(q.sum(axis=0))))] = mu  # the mode along 1 (L 1 = 0)
    return s


def _row_values(spec: DesignSpec, w: np.ndarray, rows: list[_Row], poles: np.ndarray, mu: float) -> np.ndarray:
    """Every row's value at ``w`` (one eigendecomposition of ``L(w)``)."""
    lam, q = np.linalg.eigh(spec.laplacian(w))
    out = []
    for r in rows:
        val = r.const + float(r.lin @ w)
        zdiag = np.sum((q.T @ r.vz) ** 2, axis=1)
        for i in np.flatnonzero(r.a > 0):
            val += r.a[i] * float(np.sum(zdiag / (lam + _shift_diag(lam, q, poles[i], mu))))
        out.append(val)
    return np.array(out)


def _tangent(spec: DesignSpec, rows: list[_Row], poles: np.ndarray, mu: float, pi: np.ndarray,
             w_at: np.ndarray, eig: tuple[np.ndarray, np.ndarray] | None = None
             ) -> tuple[float, np.ndarray, np.ndarray]:
    """``(alpha, K, g)`` with ``sum_r pi_r h_r(w) >= alpha + <L(w), K> + g @ w`` for every ``w`` (tangent at ``w_at``).

    ``<L(w), K>`` includes the fixed edges; ``eig``: the eigendecomposition of ``L(w_at)`` if known.
    """
    lam, q = np.linalg.eigh(spec.laplacian(w_at)) if eig is None else eig
    n = spec.n
    kr = np.zeros((n, n))  # K in the eigenbasis
    lin = np.zeros(spec.m)
    alpha = 0.0
    for r, wt in zip(rows, pi):
        alpha += wt * r.const
        lin += wt * r.lin
        use = np.flatnonzero((r.a > 0) & (wt > 0))
        if use.size == 0:
            continue
        vr = q.T @ r.vz
        zr = vr @ vr.T
        zdiag = np.diag(zr)
        dd = np.zeros((n, n))
        for i in use:
            s = _shift_diag(lam, q, poles[i], mu)
            d = 1.0 / (lam + s)
            coef = wt * r.a[i]
            alpha += coef * (2.0 * float(zdiag @ d) - float(zdiag @ (s * d * d)))
            dd += coef * np.outer(d, d)
        kr -= zr * dd
    return alpha, q @ kr @ q.T, lin


def _min_affine(spec: DesignSpec, budget: float, tangent: tuple[float, np.ndarray, np.ndarray], y: np.ndarray | None,
                zl: np.ndarray | None, ell: float, mu: float) -> float:
    """Exact minimum of the tangent minus ``<Y, ceiling I - L> + <Z_l, L + mu 11^T/n - ell I>`` over box and budget."""
    alpha, kmat, lin = tangent
    g = kmat.copy()
    const = alpha
    if y is not None:
        g += y
        const -= spec.ceiling * float(np.trace(y))
    if zl is not None:
        g -= zl
        const += -mu * float(zl.sum()) / spec.n + ell * float(np.trace(zl))
    const += _fixed_inner(spec, g)
    if spec.m:
        ge = _edge_inner(spec, g) + lin
        const -= _min_over_nu(-ge, spec.lower, spec.implied_upper(budget), budget - spec.fixed_sum)
    return const


def _certified(spec: DesignSpec, budget: float, rows: list[_Row], poles: np.ndarray, mu: float, pi: np.ndarray,
               w_at: np.ndarray, y: np.ndarray | None, zl: np.ndarray | None = None, ell: float = 0.0) -> float:
    """The weak-duality bound of the module notes, for row weights ``pi`` (valid for any ``pi``, ``w_at``, ``Y``)."""
    tangent = _tangent(spec, rows, poles, mu, pi, w_at)
    best = _min_affine(spec, budget, tangent, None, None, ell, mu)
    if y is not None or zl is not None:
        best = max(best, _min_affine(spec, budget, tangent, y, zl, ell, mu))
    return best


def _certified_at(spec: DesignSpec, budget: float, rows: list[_Row], poles: np.ndarray, mu: float,
                  w_at: np.ndarray, pi: np.ndarray | None = None, *, barrier_dual: bool = False) -> float:
    """The bound of the rows tangent at ``w_at`` (weights ``pi``, default equal), with ``Y = gamma Q_t Q_t^T`` on the
    eigenspace of ``L(w_at)`` at the ceiling (``gamma`` by a search: the bound is concave in ``gamma``); no solver.

    ``barrier_dual``: also ``Y = gamma (C I - L(w_at))^{-1}`` on ``1``-perp when ``lambda_n < C`` (the multiplier
    of the log-det barrier, :mod:`.bound_ceiling`), ``gamma`` by the same search; the larger bound is returned.
    """
    lam, q = np.linalg.eigh(spec.laplacian(w_at))
    pi = np.ones(len(rows)) / len(rows) if pi is None else pi
    tangent = _tangent(spec, rows, poles, mu, pi, w_at, (lam, q))
    best = _min_affine(spec, budget, tangent, None, None, 0.0, mu)
    scale = float(np.abs(_edge_inner(spec, tangent[1]) + tangent[2]).max()) or 1.0
    top = q[:, lam >= spec.ceiling * (1 - 1e-5)]
    if top.shape[1]:
        best = max(best, best_over_gamma(spec, budget, tangent, top @ top.T, scale, mu))
    if barrier_dual and spec.m and lam[-1] < spec.ceiling and np.isfinite(spec.ceiling):
        res = (q[:, 1:] / (spec.ceiling - lam[1:])) @ q[:, 1:].T
        res /= float(np.abs(_edge_inner(spec, res)).max()) or 1.0
        best = max(best, best_over_gamma(spec, budget, tangent, res, scale, mu))
    return best


def best_over_gamma(spec: DesignSpec, budget: float, tangent: tuple, proj: np.ndarray, scale: float,
                    mu: float) -> float:
    """``max over gamma >= 0`` of the exact minimum of ``tangent`` with the ceiling multiplier ``gamma proj``.

    The minimum is concave in ``gamma``: a log grid over ``scale * [1e-6, 1e3]``, then a bounded
    refinement around the best node. Every value is a certified bound (any ``gamma >= 0`` is valid).
    """
    def bound(gamma: float) -> float:
        return _min_affine(spec, budget, tangent, gamma * proj, None, 0.0, mu)

    gammas = np.r_[0.0, np.geomspace(1e-6, 1e3, 46)] * scale
    vals = np.array([bound(g) for g in gammas])
    i = int(np.argmax(vals))
    lo, hi = gammas[max(i - 1, 0)], gammas[min(i + 1, gammas.size - 1)]
    res = scipy.optimize.minimize_scalar(lambda g: -bound(g), bounds=(lo, hi), method="bounded",
                                         options={"xatol": 1e-10 * max(hi, 1e-300)})
    return max(float(vals[i]), -float(res.fun))

