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
``|free edges|`` rows and ``|active| + 2`` columns.
"""

from __future__ import annotations

import numpy as np
import scipy.optimize

import risk_core as rc
from netdesign.design.spec import DesignSpec
from risk_core.sensitivity import pair_spectrum

__all__ = ["ACTIVE_RTOL", "FLOOR", "check_pair_weights", "kkt_pair_weights", "with_floor"]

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
        amat = np.hstack([grad.T / scale, np.ones((nf, 1)), -np.ones((nf, 1))])
        amat = np.vstack([amat, np.r_[np.ones(near.size), 0.0, 0.0] * 10.0])
        rhs = np.r_[np.zeros(nf), 10.0]
        sol, resid = scipy.optimize.nnls(amat, rhs)
        if sol[:near.size].sum() > 0 and resid < 1e-2 * np.sqrt(nf):
            p = np.zeros(k)
            p[near] = sol[:near.size]
            return with_floor(p)
    p = (sig2 / sig2.max()) ** 20
    return with_floor(p)
