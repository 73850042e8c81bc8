"""Eigenpairs of rank-one downdates ``diag(d) - z z^T``, batched (the numerics of :mod:`risk_core.link_failures`).

For ``d`` ascending and distinct over the active entries (``z_i != 0``), the eigenvalues of
``diag(d) - z z^T`` are the roots of the secular equation ``h(x) = 1 - sum_i z_i**2 / (d_i - x)``: one
in each interval ``(d_p, d_k)`` between consecutive active poles (``d_p = d_0 - |z|**2`` for the first),
where ``h`` falls from ``+inf`` to ``-inf``. An inactive entry (``z_i = 0``, deflated) keeps its
eigenvalue ``d_i`` and eigenvector ``e_i``. Each root is stored as ``origin_k + t_k`` with ``origin_k``
the nearer pole, so that the differences ``d_i - x_k = (d_i - origin_k) - t_k`` keep their relative
accuracy (Bunch, Nielsen and Sorensen 1978); the iteration is the two-pole rational interpolation of
Li (1993) inside a bisection bracket. The eigenvectors follow Gu and Eisenstat (1994): ``z`` is
recomputed from the roots by the Loewner formula ``z_hat_i**2 = prod_k (d_i - x_k) / prod_{k != i}
(d_i - d_k)`` (up to sign), and ``v_k ~ z_hat / (d - x_k)`` is then numerically orthogonal.
"""

from __future__ import annotations

import numpy as np

__all__ = ["secular_downdate"]

_MAX_ITERATIONS = 60
_TINY = 4 * np.finfo(float).eps


def secular_downdate(d: np.ndarray, z: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigen-decompose ``diag(d) - z_b z_b^T`` for a batch ``b`` sharing the poles ``d``.

    Parameters
    ----------
    d : ndarray, shape (N,)
        Poles, strictly ascending over the active entries of every row.
    z : ndarray, shape (B, N)
        Update vectors; zero where not active.
    active : ndarray of bool, shape (B, N)
        Entries that take part in the secular equation (the others are deflated).

    Returns
    -------
    (eigenvalues, vectors)
        ``eigenvalues``, shape (B, N), and eigenvectors ``vectors[b, :, k]`` (unit columns), shape
        (B, N, N); a deflated ``k`` has eigenvalue ``d_k`` and eigenvector ``e_k``.
    """
    bsz, n = z.shape
    z2 = np.where(active, z * z, 0.0)
    # The pole left of each active k: the previous active pole, or d_first - |z|^2 for the first one.
    idx = np.where(active, np.arange(n), -1)
    prev = np.maximum.accumulate(np.concatenate([np.full((bsz, 1), -1), idx[:, :-1]], axis=1), axis=1)
    floor = d[np.argmax(active, axis=1)] - z2.sum(axis=1) * (1 + 1e-12) - 1e-300
    lower_pole = np.where(prev >= 0, d[np.maximum(prev, 0)], floor[:, None])
    rows, ks = np.nonzero(active)  # one secular root per active (b, k)
    lp = lower_pole[rows, ks]
    up = d[ks]
    zr = z2[rows]  # (R, N)
    mid = 0.5 * (lp + up)
    h_mid = 1.0 - (zr / (d[None, :] - mid[:, None])).sum(axis=1)
    right_half = (h_mid > 0) | (prev[rows, ks] < 0)  # the first interval: always measure from its pole
    origin = np.where(right_half, up, lp)
    lo = np.where(right_half, np.where(h_mid > 0, mid, lp) - origin, 0.0)
    hi = np.where(right_half, 0.0, mid - origin)
    left, right = lp - origin, up - origin
    t = 0.5 * (lo + hi)
    t = _iterate(d, origin, zr, ks, lo, hi, left, right, t)
    eig = np.broadcast_to(d, (bsz, n)).copy()
    eig[rows, ks] = origin + t
    org = np.zeros((bsz, n))
    tk = np.zeros((bsz, n))
    org[rows, ks], tk[rows, ks] = origin, t
    diff = (d[None, None, :] - org[:, :, None]) - tk[:, :, None]  # (B, k, i): d_i - x_k, accurate
    return eig, _vectors(d, z, diff, active)


_BLOCK = 1024  # roots iterated together: their working arrays stay in cache across iterations


def _iterate(d, origin, zr, ks, lo, hi, left, right, t):
    """Rational steps inside the bisection brackets until every root has converged, block by block."""
    n = d.size
    for start in range(0, t.size, _BLOCK):
        sl = slice(start, start + _BLOCK)
        t[sl] = _iterate_block(d, origin[sl], zr[sl], ks[sl], lo[sl], hi[sl], left[sl], right[sl], t[sl], n)
    return t


def _iterate_block(d, origin, weights, ks, lo, hi, left, right, t, n):
    """One block of roots (see :func:`_iterate`); converged roots are dropped from the working arrays."""
    t = t.copy()
    work = np.arange(t.size)
    delta = d[None, :] - origin[:, None]  # d_i - origin, exact
    below = (np.arange(n)[None, :] < ks[:, None]).astype(float)  # poles left of the root
    scale_d = _TINY * float(np.abs(d).max(initial=1.0))
    diff = np.empty_like(delta)
    r = np.empty_like(delta)
    rd = np.empty_like(delta)
    with np.errstate(all="ignore"):
        for _ in range(_MAX_ITERATIONS):
            if work.size == 0:
                break
            k = work.size
            tt = t[work]
            np.subtract(delta, tt[:, None], out=diff[:k])
            np.divide(weights, diff[:k], out=r[:k])
            np.divide(r[:k], diff[:k], out=rd[:k])
            psi = np.einsum("ri,ri->r", r[:k], below)
            dpsi = np.einsum("ri,ri->r", rd[:k], below)
            phi = r[:k].sum(axis=1) - psi
            dphi = rd[:k].sum(axis=1) - dpsi
            h = 1.0 - psi - phi
            lo_w = np.where(h > 0, tt, lo[work])
            hi_w = np.where(h > 0, hi[work], tt)
            lo[work], hi[work] = lo_w, hi_w
            new = _rational_step(tt, psi, dpsi, phi, dphi, left[work], right[work])
            scale = np.maximum(np.abs(tt), scale_d)
            # converged: the step is at rounding level, the bracket has closed, or |h| is at the rounding
            # level of its own evaluation (1 + |psi| + |phi| times a few eps; LAPACK dlaed4's test)
            done = ((np.isfinite(new) & (np.abs(new - tt) <= _TINY * scale)) | (hi_w - lo_w <= _TINY * scale)
                    | (np.abs(h) <= 2 * _TINY * (1.0 + np.abs(psi) + np.abs(phi))))
            bad = ~np.isfinite(new) | (new <= lo_w) | (new >= hi_w)
            t[work] = np.where(done, tt, np.where(bad, 0.5 * (lo_w + hi_w), new))
            if done.any():  # drop the converged roots from the working arrays
                keep = ~done
                work = work[keep]
                delta, weights, below = delta[keep], weights[keep], below[keep]
    return t


def _rational_step(t, psi, dpsi, phi, dphi, left, right):
    """Zero in (left, right) of the model ``1 - A - C - b / (left - y) - e / (right - y)`` matching h, h' at t."""
    b = dpsi * (left - t) ** 2
    e = dphi * (right - t) ** 2
    a0 = 1.0 - (psi - dpsi * (left - t)) - (phi - dphi * (right - t))
    # a0 (left - y)(right - y) - b (right - y) - e (left - y) = 0, a quadratic in y
    qb = -a0 * (left + right) + b + e
    qc = a0 * left * right - b * right - e * left
    disc = np.sqrt(np.maximum(qb * qb - 4 * a0 * qc, 0.0))
    q = -0.5 * (qb + np.copysign(disc, qb))
    y1 = q / a0
    y2 = qc / q
    inside1 = (y1 > left) & (y1 < right)
    return np.where(inside1, y1, y2)


def _vectors(d: np.ndarray, z: np.ndarray, diff: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Gu-Eisenstat eigenvectors: ``v[b, i, k] ~ z_hat_i / (d_i - x_k)`` for active i, k; ``e_k`` if k deflated.

    ``z_hat_i**2 = |d_i - x_i| prod_{k != i} |d_i - x_k| / |d_i - d_k|`` over the active k: by interlacing each
    ratio lies between neighbouring gaps, so the product is formed directly (no logarithms) without overflow.
    """
    pair = active[:, :, None] & active[:, None, :]  # (B, k, i)
    poles = np.abs(d[None, :] - d[:, None])  # (k, i)
    np.fill_diagonal(poles, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(pair, np.abs(diff) / poles, 1.0)
        zhat = np.where(active, np.copysign(np.sqrt(np.prod(ratio, axis=1)), z), 0.0)
        v = np.where(pair, zhat[:, None, :] / np.where(pair, diff, 1.0), 0.0)  # (B, k, i)
    norm = np.sqrt(np.einsum("bki,bki->bk", v, v))
    v /= np.where(norm > 0, norm, 1.0)[:, :, None]
    b_idx, k_idx = np.nonzero(~active)
    v[b_idx, k_idx, k_idx] = 1.0
    return np.swapaxes(v, 1, 2)  # (B, i, k): columns are eigenvectors
