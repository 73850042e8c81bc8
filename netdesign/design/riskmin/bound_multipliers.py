r"""Pair weights ``p`` for the aggregate row of the risk lower bound: the KKT multipliers of the worst pair.

At a local optimum ``w`` of ``min_w max_j sigma_j^2(w)`` over the box and budget, the multipliers
``p`` (on the simplex, supported on the active pairs) satisfy ``sum_j p_j grad sigma_j^2 + nu 1 = 0``
on the free edges (strictly inside their bounds). Any ``p`` gives a valid bound; these make it tight.

Only the near-active pairs (``sigma_j^2 >= (1 - ACTIVE_RTOL) max``) enter the fit (on banded
candidates the optimum equalises nearly every pair, so all of them may be near-active), each
with its own gradient: with ``L = Q diag(lam) Q^T``, ``Gamma`` the first
divided differences of ``F`` and ``u_e = Q^T b_e``,
``d sigma_j^2 / d w_e = c1 u_e^T diag(P_j) Gamma diag(P_j) u_e``. ``Gamma`` (a Loewner matrix of the
smooth ``F``) has a tiny numerical rank ``r``: ``Gamma = G diag(s) G^T`` truncated at ``1e-14 |s|_max``
(``r`` is 3-6 on band, geometric and ring candidates: ``F ~ A / lam^2 + B / lam + ...``) makes each
pair ``O(m n r)`` instead of ``O(m n^2)``; measured against the exact Daleckii-Krein gradient to
1e-11 relative (the truncation only perturbs the multipliers, never the bound's validity). The fit is a non-negative least-squares problem with
``|free edges|`` rows and ``|active| + 2`` columns; above ``LSQ_FROM`` near-active pairs (band:1000:5 has 999)
the equality-constrained least-squares solution of the same system is taken when it is non-negative
(``O(k^2 m)`` by the normal equations; NNLS took 56 s there on a loaded machine).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.optimize

import risk_core as rc
from netdesign.design.spec import DesignSpec
from risk_core.sensitivity import pair_spectrum

__all__ = ["ACTIVE_RTOL", "CEILING_RTOL", "FLOOR", "check_pair_weights", "kkt_pair_weights", "with_floor"]

#: Pairs with ``sigma_j^2 >= (1 - ACTIVE_RTOL) max_j sigma_j^2`` count as near-active.
ACTIVE_RTOL = 0.05
#: Share of the pair weights spread evenly over all pairs (keeps ``P`` positive definite on ``1``-perp).
FLOOR = 0.02


def check_pair_weights(pair_weights: object, n: int) -> np.ndarray:
    """Validate ``pair_weights``: shape ``(n-1,)``, finite, ``>= 0``, positive sum; returned on the simplex."""
    try:
        p = np.asarray(pair_weights, dtype=float)
    except (TypeError, ValueError):
        raise rc.InvalidParameterError(f"pair_weights must be numeric, got {pair_weights!r}") from None
    if p.shape != (n - 1,):
        raise rc.InvalidParameterError(f"pair_weights must have shape ({n - 1},) (one per adjacent pair), got {p.shape}")
    if not np.all(np.isfinite(p)) or np.any(p < 0) or p.sum() <= 0:
        raise rc.InvalidParameterError("pair_weights must be finite and >= 0 with a positive sum")
    return p / p.sum()


def with_floor(p: np.ndarray, floor: float = FLOOR) -> np.ndarray:
    """``(1 - floor) p + floor / (n-1)``: every pair gets some weight (``P`` definite on ``1``-perp)."""
    return (1.0 - floor) * p / p.sum() + floor / p.size


def _pair_gradients(spec: DesignSpec, ps, pairs: np.ndarray) -> np.ndarray:
    """``d sigma_j^2 / d w_e`` for ``j`` in ``pairs`` and every free edge, shape (len(pairs), m)."""
    s, g = np.linalg.eigh(ps.divided)
    keep = np.abs(s) > 1e-14 * np.abs(s).max()
    s, g = s[keep], g[:, keep]
    q = ps.eigenvectors[:, 1:]
    u = q[spec.edges[:, 0]] - q[spec.edges[:, 1]]  # (m, modes): u_e^T
    out = np.empty((pairs.size, spec.m))
    for t, j in enumerate(pairs):
        wj = u @ (ps.pair_coordinates[j][:, None] * g)  # (m, r)
        out[t] = ps.c1 * (wj * wj) @ s
    return out


#: Above this many near-active pairs the fit is the equality-constrained least-squares solution (normal
#: equations, ``O(k^2 m)``) when it is non-negative up to rounding; NNLS below (or when it is not).
LSQ_FROM = 200


def _least_squares(grad: np.ndarray, k: int, near: np.ndarray) -> np.ndarray | None:
    """``argmin |grad^T p + nu 1|`` over ``sum p = 1`` (free ``nu``) by the normal equations; None if ``p`` has
    a clearly negative entry (below ``-1e-3 max p``), else its positive part, zero off ``near``."""
    a = np.hstack([grad.T, np.ones((grad.shape[1], 1))])  # (free, active + 1)
    kk = near.size
    gram = a.T @ a
    kkt = np.zeros((kk + 2, kk + 2))
    kkt[:kk + 1, :kk + 1] = gram
    kkt[kk + 1, :kk] = kkt[:kk, kk + 1] = 1.0
    rhs = np.zeros(kk + 2)
    rhs[kk + 1] = 1.0
    try:
        sol = scipy.linalg.solve(kkt, rhs, assume_a="sym")
    except (np.linalg.LinAlgError, ValueError):
        return None
    pa = sol[:kk]
    if not np.all(np.isfinite(pa)) or pa.max() <= 0 or pa.min() < -1e-3 * pa.max():
        return None
    p = np.zeros(k)
    p[near] = np.maximum(pa, 0.0)
    return p


#: Eigenvalues ``lambda_k >= (1 - CEILING_RTOL) ceiling`` count as on the ceiling (their multipliers enter the fit).
CEILING_RTOL = 1e-4


def _ceiling_columns(spec: DesignSpec, ps) -> np.ndarray:
    """``(b_e^T q_k)^2`` (shape ``(m, t)``, scaled to a largest entry of 1) for the eigenvalues on the ceiling.

    Where the ceiling binds, stationarity reads ``sum_j p_j grad sigma_j^2 + nu 1 + <Y, L_e> = 0`` on the free
    edges with ``Y >= 0`` on the top eigenspace; ``Y`` diagonal in the eigenvectors gives these columns
    (their coefficients ``>= 0``; a multiple top eigenvalue would need the full ``Y``: the fit only weakens).
    """
    lam = ps.eigenvalues
    top = np.flatnonzero(lam >= (1.0 - CEILING_RTOL) * spec.ceiling)
    if top.size == 0 or not np.isfinite(spec.ceiling):
        return np.zeros((spec.m, 0))
    q = ps.eigenvectors[:, top]
    cols = (q[spec.edges[:, 0]] - q[spec.edges[:, 1]]) ** 2
    return cols / (float(cols.max()) or 1.0)


def kkt_pair_weights(spec: DesignSpec, w: np.ndarray, budget: float) -> np.ndarray:
    """Multipliers ``p`` (simplex, with the ``FLOOR``) of the worst-pair problem at ``w`` (module notes).

    Falls back to weights concentrated on the largest ``sigma_j`` when ``w`` is far from KKT.
    """
    p_par = spec.params
    ps = pair_spectrum(spec.n, spec.edges, w, tau=p_par.tau, beta=p_par.beta, g=p_par.g,
                       extra_laplacian=spec.laplacian(np.zeros(spec.m)))
    k = spec.n - 1
    if not ps.finite:
        return np.full(k, 1.0 / k)
    sig2 = ps.variance
    near = np.flatnonzero(sig2 >= (1.0 - ACTIVE_RTOL) * sig2.max())
    hi = spec.implied_upper(budget)
    free = (w > spec.lower + 1e-9 * max(1.0, w.max())) & (w < hi * (1 - 1e-9))
    if free.sum() >= 1 and spec.m:
        grad = _pair_gradients(spec, ps, near)[:, free]  # (active, free)
        scale = float(np.abs(grad).max()) or 1.0
        nf = int(free.sum())
        top = _ceiling_columns(spec, ps)[free]  # (free, top modes): the ceiling's multipliers, >= 0
        if near.size > LSQ_FROM and top.shape[1] == 0:
            p = _least_squares(grad / scale, k, near)
            if p is not None:
                return with_floor(p)
        amat = np.hstack([grad.T / scale, np.ones((nf, 1)), -np.ones((nf, 1)), top])
        amat = np.vstack([amat, np.r_[np.ones(near.size), np.zeros(2 + top.shape[1])] * 10.0])
        rhs = np.r_[np.zeros(nf), 10.0]
        sol, resid = scipy.optimize.nnls(amat, rhs)
        if sol[:near.size].sum() > 0 and resid < 1e-2 * np.sqrt(nf):
            p = np.zeros(k)
            p[near] = sol[:near.size]
            return with_floor(p)
    p = (sig2 / sig2.max()) ** 20
    return with_floor(p)
