r"""The ``X`` of an aggregate row that maximises its tangent certificate at the reference design (a small SDP).

The aggregate row ``h_X(w) = 2 tr(psi(L(w)) Z) - tr(X^2 P)``, ``Z = sym(X P) >= 0``, is tight at ``w0``
with ``X = psi(L0)`` only when ``sym(psi(L0) P)`` is PSD, i.e. when ``psi(L0)`` nearly commutes with
``P = E diag(p) E^T``. When the active pairs' vectors spread over the spectrum (adjacent vehicles not
linked: geometric and clustered candidates), it is far from PSD, and the admissible ``X`` of
:func:`.bound_rows._segment_x` lose up to 60 % of ``h(w0)``: that, not the fit of ``psi``, is why the
bound was loose there.

Everything the tangent certificate needs is affine or concave in ``X`` (in the eigenbasis of
``L0 = Q diag(lam) Q^T``, ``X_r = Q^T X Q``, ``Z_r = sym(X_r P_r)``, ``u_e = Q^T b_e``):

* ``h_X(w0) = 2 sum_k psi(lam_k) (Z_r)_kk - |X_r P_r^{1/2}|_F^2`` (concave),
* ``d h_X / d w_e (w0) = u_e^T (H o Z_r) u_e`` with ``H = 2 k 11^T - 2 sum_i a_i d_i d_i^T``,
  ``d_i = 1 / (lam + c_i)`` (linear in ``X``),
* the ceiling multiplier ``gamma Q_t Q_t^T`` on the top eigenspace adds ``gamma |Q_t^T b_e|^2 (w_e - w0_e)``,
* the minimum of the affine tangent over the box and budget is, by LP duality,
  ``max_{nu >= 0} -nu B' + sum_e [lo_e x_e + (hi_e - lo_e) min(x_e, 0)]``, ``x = grad + nu`` (concave).

So ``max_X`` of the tangent bound subject to ``sym(X_r P_r) >= 0`` is one SDP of size ``n - 1``. Its
solution only proposes ``X``: the row and its certificate are then rebuilt and re-checked in numpy
(:func:`.bound_rows._row_from_x`, :func:`.bound_certificate._certified_at`), valid for any ``X``.
"""

from __future__ import annotations

import warnings

import cvxpy as cp
import numpy as np

from netdesign.design.riskmin.bound_rows import _Aggregate
from netdesign.design.solvers import CLARABEL_OPTIONS
from netdesign.design.spec import DesignSpec

__all__: list[str] = []

#: Largest ``n`` for which the SDP is tried (``(n-1) x (n-1)`` PSD block, ``m (n-1)^2`` gradient data).
XSDP_MAX_N = 72


def _gradient_map(spec: DesignSpec, agg: _Aggregate) -> np.ndarray:
    """``A`` of shape (m, (n-1)^2) with ``d h / d w = A @ vec(Z_r)`` at the row's own point (row-major vec)."""
    psi, lam = agg.psi, agg.lam_nz
    h = np.full((lam.size, lam.size), 2.0 * psi.k)
    for a, c in zip(psi.a, psi.poles):
        if a > 0:
            d = 1.0 / (lam + c)
            h -= 2.0 * a * np.outer(d, d)
    u = agg.q_nz[spec.edges[:, 0]] - agg.q_nz[spec.edges[:, 1]]  # (m, k)
    return np.einsum("kl,ek,el->ekl", h, u, u).reshape(spec.m, -1)


def _transpose_index(k: int) -> np.ndarray:
    """Permutation ``t`` with ``vec(Y^T) = vec(Y)[t]`` (row-major)."""
    return np.arange(k * k).reshape(k, k).T.ravel()


def tangent_x(spec: DesignSpec, budget: float, w0: np.ndarray, agg: _Aggregate, scale: float,
              min_value: float | None = None, tangent: bool = True) -> np.ndarray | None:
    """The ``X_r`` (eigenbasis of ``L(w0)``) that maximises the tangent certificate at ``w0``; None if the SDP fails.

    ``scale``: the order of magnitude of the objective ``/ c1`` (the SDP is solved in units of it).
    """
    if spec.m == 0:
        return None
    k = agg.lam_nz.size
    root = np.sqrt(scale)
    psi_d = agg.psi_d / root
    amat = _gradient_map(spec, agg) / root
    half = (agg.pr_vec * np.sqrt(agg.pr_ev)) @ agg.pr_vec.T
    lo, hi = spec.lower, spec.implied_upper(budget)
    room = budget - spec.fixed_sum
    # Y = X P^{1/2} (X need not be symmetric: (psi - X) P (psi - X)^T >= 0 for every X), so that
    # tr(X P X^T) = |Y|_F^2 is separable and Z = sym(Y P^{1/2})
    y = cp.Variable((k, k))
    z = (y @ half + half @ y.T) / 2
    # d h / d w = A vec(Z) with vec(Z) = S vec(Y), composed in numpy (row-major vecs)
    sym = 0.5 * (np.kron(np.eye(k), half.T) + np.kron(half, np.eye(k))[:, _transpose_index(k)])
    grad = (amat @ sym) @ cp.vec(y, order="C")
    nu = cp.Variable(nonneg=True)
    top = agg.lam_nz >= spec.ceiling * (1 - 1e-5)
    if top.any():
        qt = agg.q_nz[:, top]
        t_e = np.sum((qt[spec.edges[:, 0]] - qt[spec.edges[:, 1]]) ** 2, axis=1)
        gamma = cp.Variable(nonneg=True)
        grad = grad + gamma * t_e
    xv = grad + nu
    value = 2 * cp.sum(cp.multiply(psi_d[:, None] * half, y)) - cp.sum_squares(y)
    goal = value - grad @ w0 - nu * room + lo @ xv + (hi - lo) @ cp.minimum(xv, 0) if tangent else value
    cons = [(z + z.T) / 2 >> 0]
    if min_value is not None:
        cons.append(value >= min_value)
    prob = cp.Problem(cp.Maximize(goal), cons)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prob.solve(solver="CLARABEL", **CLARABEL_OPTIONS)
    except (cp.error.SolverError, ArithmeticError, ValueError):
        return None
    if y.value is None:
        return None
    return np.asarray(y.value, dtype=float) @ np.linalg.inv(half) * root


def tangent_xp(spec: DesignSpec, budget: float, w0: np.ndarray, agg: _Aggregate, scale: float,
               floor: float = 1e-4, tangent: bool = True, min_value: float | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """The ``X_r`` *and* pair weights ``p`` that maximise the tangent certificate at ``w0``; None if the SDP fails.

    Jointly concave in ``G = X_r P_r`` and ``p`` (``tr(X P X^T) = tr(G P^{-1} G^T)`` is matrix
    fractional), so one SDP with a Schur block ``[[T, G], [G^T, P_r]] >= 0``. Every ``p`` on the
    simplex gives a valid row (``max_j s_j >= sum_j p_j s_j``) and ``psi`` of ``agg`` is valid for
    every ``p``; ``floor`` (share of the weights spread evenly) keeps ``P_r`` invertible.
    Returns ``(X_r, p)``.
    """
    if spec.m == 0:
        return None
    k = agg.lam_nz.size
    root = np.sqrt(scale)
    psi_d = agg.psi_d / root
    amat = _gradient_map(spec, agg) / root
    coords = agg.q_nz[1:, :] - agg.q_nz[:-1, :]  # E^T Q
    lo, hi = spec.lower, spec.implied_upper(budget)
    room = budget - spec.fixed_sum
    p = cp.Variable(k, nonneg=True)
    g = cp.Variable((k, k))
    t = cp.Variable((k, k), symmetric=True)
    pr = coords.T @ cp.diag(p) @ coords
    pr = (pr + pr.T) / 2
    z = (g + g.T) / 2
    grad = amat @ cp.vec(z, order="C")
    nu = cp.Variable(nonneg=True)
    top = agg.lam_nz >= spec.ceiling * (1 - 1e-5)
    if top.any():
        qt = agg.q_nz[:, top]
        t_e = np.sum((qt[spec.edges[:, 0]] - qt[spec.edges[:, 1]]) ** 2, axis=1)
        gamma = cp.Variable(nonneg=True)
        grad = grad + gamma * t_e
    xv = grad + nu
    value = 2 * cp.sum(cp.multiply(psi_d, cp.diag(z))) - cp.trace(t)
    goal = value - grad @ w0 - nu * room + lo @ xv + (hi - lo) @ cp.minimum(xv, 0) if tangent else value
    cons = [cp.sum(p) == 1, p >= floor / k, cp.bmat([[t, g], [g.T, pr]]) >> 0, z >> 0]
    if min_value is not None:
        cons.append(value >= min_value)
    prob = cp.Problem(cp.Maximize(goal), cons)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prob.solve(solver="CLARABEL", **CLARABEL_OPTIONS)
    except (cp.error.SolverError, ArithmeticError, ValueError):
        return None
    if g.value is None or p.value is None:
        return None
    pv = np.clip(np.asarray(p.value, dtype=float), floor / k, None)
    pv = pv / pv.sum()
    pr_v = coords.T @ (pv[:, None] * coords)
    return np.asarray(g.value, dtype=float) @ np.linalg.inv(0.5 * (pr_v + pr_v.T)) * root, pv


def tangent_p(spec: DesignSpec, budget: float, w0: np.ndarray, agg: _Aggregate, xr: np.ndarray, scale: float,
              floor: float = 1e-4) -> np.ndarray | None:
    """The pair weights ``p`` that maximise the tangent certificate of the row of ``X_r`` at ``w0``; None on failure.

    With ``X`` fixed everything is linear in ``p`` (``P_r = sum_j p_j c_j c_j^T``, ``c_j = Q^T e_j``): the
    row value is ``sum_j p_j (2 c_j^T psi X c_j - |X c_j|^2)``, ``Z = sum_j p_j sym(X c_j c_j^T)``; one
    SDP in ``n - 1`` scalars with one ``(n-1) x (n-1)`` LMI.
    """
    if spec.m == 0:
        return None
    k = agg.lam_nz.size
    root = np.sqrt(scale)
    x = xr / root
    psi_d = agg.psi_d / root
    coords = agg.q_nz[1:, :] - agg.q_nz[:-1, :]  # row j: c_j^T
    xc = coords @ x.T  # row j: (X c_j)^T
    vals = 2.0 * np.einsum("jk,k,jk->j", coords, psi_d, xc) - np.sum(xc * xc, axis=1)
    sj = 0.5 * (xc[:, :, None] * coords[:, None, :] + coords[:, :, None] * xc[:, None, :])  # (j, k, k)
    amat = _gradient_map(spec, agg) / root
    gp = amat @ sj.reshape(k, -1).T  # (m, pairs)
    lo, hi = spec.lower, spec.implied_upper(budget)
    room = budget - spec.fixed_sum
    p = cp.Variable(k, nonneg=True)
    grad = gp @ p
    nu = cp.Variable(nonneg=True)
    top = agg.lam_nz >= spec.ceiling * (1 - 1e-5)
    if top.any():
        qt = agg.q_nz[:, top]
        t_e = np.sum((qt[spec.edges[:, 0]] - qt[spec.edges[:, 1]]) ** 2, axis=1)
        gamma = cp.Variable(nonneg=True)
        grad = grad + gamma * t_e
    xv = grad + nu
    goal = vals @ p - grad @ w0 - nu * room + lo @ xv + (hi - lo) @ cp.minimum(xv, 0)
    zmat = sum(p[j] * sj[j] for j in range(k))
    prob = cp.Problem(cp.Maximize(goal), [cp.sum(p) == 1, p >= floor / k, (zmat + zmat.T) / 2 >> 0])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prob.solve(solver="CLARABEL", **CLARABEL_OPTIONS)
    except (cp.error.SolverError, ArithmeticError, ValueError):
        return None
    if p.value is None:
        return None
    pv = np.clip(np.asarray(p.value, dtype=float), floor / k, None)
    return pv / pv.sum()


#: Where the second row's value at ``w0`` is pinned: this fraction of the way from the tangent-optimal
#: row's value to the largest value any admissible ``X`` attains (``geometric:30:6:1``: 0.83 -> 0.88).
LEVEL = 0.85


def xsdp_candidates(spec: DesignSpec, budget: float, w0: np.ndarray, agg: _Aggregate, scale: float
                    ) -> list[np.ndarray]:
    """The ``X_r`` of the rows for the second-order certificate (:mod:`.bound_descent`); may be empty.

    The tangent-optimal ``X`` (:func:`tangent_x`), and the tangent-optimal ``X`` among those whose
    row keeps at least ``h0 + LEVEL (h_max - h0)`` at ``w0`` (``h0`` the first row's value, ``h_max``
    the largest over admissible ``X``): a row that is not minimised at ``w0`` but whose minimum over
    the polytope is higher.
    """
    first = tangent_x(spec, budget, w0, agg, scale)
    if first is None:
        return []
    out = [first]
    top = tangent_x(spec, budget, w0, agg, scale, tangent=False)
    if top is not None:
        h0, h_max = agg.value(first) / scale, agg.value(top) / scale
        if h_max > h0 * (1 + 1e-3):
            level = tangent_x(spec, budget, w0, agg, scale, min_value=h0 + LEVEL * (h_max - h0))
            if level is not None:
                out.append(level)
    return out
