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

The tangent-optimal ``X`` keeps only 0.83 of the objective at ``w0`` on ``geometric:30:6:1``: rows
that keep more are not minimised at ``w0``, so their tangent there is poor. With the second-order
certificate (:mod:`.bound_descent`: the row minimised over the polytope) the SDP instead maximises
the tangent certificate plus ``VALUE_WEIGHT`` times the value at ``w0`` (:func:`xsdp_candidates`).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from netdesign.design.riskmin.bound_rows import _Aggregate
from netdesign.design.solvers import solve_clarabel_quietly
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
              value_weight: float = 0.0) -> np.ndarray | None:
    """The ``X_r`` (eigenbasis of ``L(w0)``) that maximises the tangent certificate at ``w0``; None if the SDP fails.

    ``scale``: the order of magnitude of the objective ``/ c1`` (the SDP is solved in units of it).
    ``value_weight``: maximise the tangent certificate plus this multiple of the row's value at ``w0``
    instead (rows for the second-order certificate, :func:`xsdp_candidates`).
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
    goal = (1.0 + value_weight) * value - grad @ w0 - nu * room + lo @ xv + (hi - lo) @ cp.minimum(xv, 0)
    prob = cp.Problem(cp.Maximize(goal), [(z + z.T) / 2 >> 0])
    if not solve_clarabel_quietly(prob):
        return None
    if y.value is None:
        return None
    return np.asarray(y.value, dtype=float) @ np.linalg.inv(half) * root


#: Weight of the row's value at ``w0`` against its tangent certificate in the SDP of :func:`xsdp_candidates`
#: (0: the tangent-optimal ``X``). The second-order certificate (:mod:`.bound_descent`) does not need the
#: row to be minimised at ``w0``: on ``geometric:30:6:1`` (budget 180) the weights 0 / 10 / 60 / 300
#: keep 0.829 / 0.857 / 0.878 / 0.883 of the objective at ``w0`` and certify 0.828 / 0.853 / 0.863 / 0.859
#: of it; one SDP with weight 60 matches a pinned-value row between the tangent-optimal and the
#: value-optimal ``X`` (two more SDPs).
VALUE_WEIGHT = 60.0


def xsdp_candidates(spec: DesignSpec, budget: float, w0: np.ndarray, agg: _Aggregate, scale: float
                    ) -> list[np.ndarray]:
    """The ``X_r`` of the rows for the second-order certificate (:mod:`.bound_descent`); may be empty.

    One SDP: the tangent certificate at ``w0`` plus ``VALUE_WEIGHT`` times the row's value at ``w0``
    (:func:`tangent_x`). A row that keeps more of the objective at ``w0`` but is not minimised
    there, whose minimum over the polytope is higher than the tangent-optimal row's.
    """
    x = tangent_x(spec, budget, w0, agg, scale, value_weight=VALUE_WEIGHT)
    return [] if x is None else [x]
