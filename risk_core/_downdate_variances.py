r"""Pair variances after rank-one Laplacian downdates, without any eigendecomposition of the new Laplacian.

The numerics of :func:`risk_core.contingency` (``method="rank-one"``). In the eigenbasis of the nominal
Laplacian (non-zero modes ``D = diag(d)``, pair coordinates ``G = E^T Q``, ``(pairs, N)``), removing a
link is ``A' = D - z z^T`` with ``z = sqrt(w_e) Q^T b_e``, and every pair variance after the failure is

.. math:: \sigma_j'^2 = c_1\, g_j^T F(A') g_j .

``F`` is replaced by the certified expansion of :mod:`risk_core.expansion`,
``r(lambda) = a0 / (lambda tau)^2 + a1 / (lambda tau) + Q(lambda tau)`` with ``|r - F| <= eta F`` on an
interval that contains the spectrum of every ``A'`` (proven: see :func:`spectrum_floor`). Since
``sigma_j'^2`` is a positive combination of values of ``F``, the ``r``-value is within ``eta`` of it
relatively. Each piece of ``r(A')`` is a low-rank change of ``r(D)``:

* poles (Sherman-Morrison): with ``y = D^{-1} z`` and ``gamma = 1 / (1 - z^T y)``,
  ``A'^{-1} = D^{-1} + gamma y y^T`` and
  ``A'^{-2} = D^{-2} + gamma (D^{-1} y y^T + y y^T D^{-1}) + gamma^2 |y|^2 y y^T``;
* the polynomial (a Chebyshev series ``Q = sum_k q_k T_k`` in ``X = 2 tau lambda / S - 1``): for the
  bivariate divided difference ``(Q(x) - Q(y)) / (x - y) = sum_{a,c} K_ac T_a(x) T_c(y)`` (an exact
  polynomial identity, so it holds with the left factor ``X'`` and the right factor ``X``
  substituted in that order),
  ``Q(X') - Q(X) = sum_{a,c} K_ac T_a(X') (X' - X) T_c(X) = -sum_{a,c} K_ac (T_a(X') z_x)(T_c(X) z_x)^T``.

The Krylov spaces of ``X`` and ``X'`` on ``z_x`` coincide, so ``T_a(X') z_x = sum_c R_ac T_c(X) z_x`` with
coefficients from a recurrence on the moments ``z_x^T T_c(X) z_x`` (:func:`_krylov_coefficients`). Per
failure only ``m + 2`` vectors ``s_c o z`` (``m`` the degree of ``Q``) matter; their pair coordinates are
differences of two columns of precomputed ``G diag(s_c) Q^T`` (or one BLAS-3 product per block of
failures). Repeated eigenvalues and zero components of ``z`` (deflation in the secular approach) need no
special treatment.

The rounding of every term is estimated a posteriori (a first-order bound with the terms' magnitudes);
a failure whose estimate exceeds :data:`ROUNDING_RTOL`, or whose downdate is nearly singular
(``1 - z^T D^{-1} z <`` :data:`MIN_SCHUR`: the link is nearly a bridge), is reported for exact
recomputation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from risk_core.expansion import CertifiedExpansion

__all__ = ["MIN_SCHUR", "ROUNDING_RTOL", "DowndateVariances", "chebyshev_divided_difference",
           "downdate_variances", "spectrum_floor"]

#: Smallest accepted ``1 - w_e R_eff(e) = 1 - z^T D^{-1} z``; below it ``gamma`` loses too many digits.
MIN_SCHUR = 1e-4
#: Largest accepted estimated rounding error of the computed ``sigma_j'^2``, relative to ``max_j sigma_j'^2``
#: (so ``sigma_max`` is within about half of it relatively).
ROUNDING_RTOL = 1e-10
_EPS = np.finfo(float).eps
_BLOCK_ELEMENTS = 2_000_000  # entries of one (block, m + 2, N) array
_PRECOMPUTE_ELEMENTS = 40_000_000  # entries of the precomputed (m + 4, pairs, n) matrices (320 MB)


def chebyshev_divided_difference(coef: np.ndarray) -> np.ndarray:
    """``K`` with ``(p(x) - p(y)) / (x - y) = sum_{a,c} K[a, c] T_a(x) T_c(y)`` for ``p = sum_k coef[k] T_k``.

    From ``T_{n+1}(x) - T_{n+1}(y) = 2 x (T_n(x) - T_n(y)) + 2 (x - y) T_n(y) - (T_{n-1}(x) - T_{n-1}(y))``:
    ``K_{n+1} = 2 x K_n + 2 e_0 e_n^T - K_{n-1}`` with ``x T_a = (T_{a+1} + T_{|a-1|}) / 2``; integer arithmetic
    up to the final combination, so ``K`` is exact to rounding.

    Parameters
    ----------
    coef : ndarray, shape (m + 1,)
        Chebyshev coefficients of ``p`` (degree ``m``).

    Returns
    -------
    ndarray, shape (m, m)

    Examples
    --------
    >>> import numpy as np
    >>> from numpy.polynomial import chebyshev as cheb
    >>> c = np.array([0.5, -1.0, 0.25, 2.0])
    >>> k = chebyshev_divided_difference(c)
    >>> x, y = 0.3, -0.7
    >>> lhs = (cheb.chebval(x, c) - cheb.chebval(y, c)) / (x - y)
    >>> bool(abs(cheb.chebval(x, k @ cheb.chebvander(np.array([y]), 2)[0]) - lhs) < 1e-14)
    True
    """
    coef = np.asarray(coef, dtype=float)
    m = max(coef.size - 1, 0)
    out = np.zeros((m, m))
    prev, cur = np.zeros((m + 1, m + 1)), np.zeros((m + 1, m + 1))
    if m >= 1:
        cur[0, 0] = 1.0  # (T_1(x) - T_1(y)) / (x - y) = 1
        out += coef[1] * cur[:m, :m]
    for n in range(1, m):
        times_x = np.zeros_like(cur)  # x * sum_a cur[a, c] T_a(x)
        times_x[1:, :] += 0.5 * cur[:-1, :]
        times_x[:-1, :] += 0.5 * cur[1:, :]
        times_x[1, :] += 0.5 * cur[0, :]  # x T_0 = T_1: the a = 0 row gave T_1 / 2 above, add the other half
        nxt = 2.0 * times_x - prev
        nxt[0, n] += 2.0
        prev, cur = cur, nxt
        out += coef[n + 1] * cur[:m, :m]
    return out


def spectrum_floor(d: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(schur, floor)`` per row of ``z``: ``1 - z^T D^{-1} z`` and a proven lower bound of ``lambda_min(D - z z^T)``.

    For ``0 <= t < d_1``, ``D - z z^T - t I`` is positive definite iff ``z^T (D - t)^{-1} z < 1`` (Schur
    complement), and ``1 / (d_i - t) <= (1 / d_i) d_1 / (d_1 - t)`` for ``d_i >= d_1``; so
    ``lambda_min > schur * d_1`` whenever ``schur > 0``. The floor returned is that value less a rounding margin.
    """
    schur = 1.0 - np.einsum("bi,bi->b", z, z / d[None, :])
    margin = 64 * d.size * _EPS
    floor = np.maximum(schur - margin, 0.0) * float(d[0]) * (1.0 - margin)
    return schur, floor


@dataclass(frozen=True)
class DowndateVariances:
    """Per failure: ``c1 g_j^T r(A') g_j`` for every pair, and whether it passed the checks."""

    variance: np.ndarray  # (B, pairs)
    ok: np.ndarray  # (B,) bool
    rounding: np.ndarray  # (B,) estimated rounding error of every pair, relative to the largest variance


def downdate_variances(d: np.ndarray, q_nz: np.ndarray, edges: np.ndarray, weights: np.ndarray,
                       expansion: CertifiedExpansion, c1: float) -> DowndateVariances:
    """Pair variances ``c1 g_j^T r(D - z_e z_e^T) g_j`` after removing each edge (see the module notes).

    Parameters
    ----------
    d : ndarray, shape (N,)
        Non-zero nominal eigenvalues (any order, repeats allowed).
    q_nz : ndarray, shape (n, N)
        Their orthonormal eigenvectors (columns); the pair coordinates are ``G = q_nz[1:] - q_nz[:-1]``.
    edges : ndarray of int, shape (B, 2)
        The links removed, one per failure.
    weights : ndarray, shape (B,)
        Their weights; ``z_e = sqrt(w_e) (q_nz[u] - q_nz[v])``.
    expansion : CertifiedExpansion
        Must cover the spectra of every ``D - z_e z_e^T`` (the caller checks with :func:`spectrum_floor`).
    c1 : float
        ``g^2 tau^3 / (2 pi)``.

    Returns
    -------
    DowndateVariances

    Notes
    -----
    The pair coordinates of the ``m + 2`` vectors per failure are differences of two columns of
    precomputed ``(pairs, n)`` matrices ``G diag(s) Q^T`` when more links fail than there are vehicles and
    the matrices fit in :data:`_PRECOMPUTE_ELEMENTS`; otherwise one GEMM per block of failures.
    """
    coords = q_nz[1:] - q_nz[:-1]
    alpha = 2.0 * expansion.tau / expansion.s_high
    dx = alpha * d - 1.0
    m = max(expansion.q_coef.size - 1, 0)
    kmat = chebyshev_divided_difference(expansion.q_coef)
    cheb_d = np.empty((max(m, 1), d.size))  # T_c(dx), c < m
    cheb_d[0] = 1.0
    if m > 1:
        cheb_d[1] = dx
    for c in range(2, m):
        cheb_d[c] = 2.0 * dx * cheb_d[c - 1] - cheb_d[c - 2]
    cheb_d = cheb_d[:m]
    scales = np.vstack([1.0 / d, 1.0 / (d * d), np.sqrt(alpha) * cheb_d])  # (m + 2, N): y1, y2, t_c = scale o z
    base = (coords * coords) @ expansion(d)  # g_j^T r(D) g_j
    pre = None
    if edges.shape[0] > q_nz.shape[0] and (m + 4) * coords.size <= _PRECOMPUTE_ELEMENTS:
        mats = np.matmul(coords[None, :, :] * scales[:, None, :], q_nz.T)  # (m + 2, pairs, n)
        abs_mats = np.matmul(np.abs(coords)[None], np.abs(scales[:2, :, None] * q_nz.T[None]))  # (2, pairs, n)
        row_norms = np.sqrt((q_nz * q_nz) @ (scales[2:] ** 2).T)  # (n, m): |scale_c o q_u|
        pre = (np.ascontiguousarray(np.moveaxis(mats, 2, 0)), np.ascontiguousarray(np.moveaxis(abs_mats, 2, 0)),
               row_norms)  # vehicle first: a failure gathers two contiguous blocks
    block = max(1, _BLOCK_ELEMENTS // ((m + 2) * d.size))
    parts = []
    for lo in range(0, edges.shape[0], block):
        u, v = edges[lo:lo + block, 0], edges[lo:lo + block, 1]
        root_w = np.sqrt(weights[lo:lo + block])
        z = root_w[:, None] * (q_nz[u] - q_nz[v])
        proj, abs_pole, dt = _projections(z, u, v, root_w, coords, scales, pre)
        parts.append(_block(d, z, proj, abs_pole, dt, expansion, kmat, cheb_d, alpha, base, m))
    var = c1 * np.concatenate([p[0] for p in parts]) if parts else np.zeros((0, coords.shape[0]))
    rounding = np.concatenate([p[1] for p in parts]) if parts else np.zeros(0)
    schur = np.concatenate([p[2] for p in parts]) if parts else np.zeros(0)
    ok = (schur >= MIN_SCHUR) & (rounding <= ROUNDING_RTOL) & np.all(np.isfinite(var) & (var > 0), axis=1)
    return DowndateVariances(var, ok, rounding)


def _projections(z, u, v, root_w, coords, scales, pre):
    """``G (scale_c o z)`` for every column, with their rounding allowances: ``(proj, abs_pole, dt)``.

    ``proj`` (B, m + 2, pairs); ``abs_pole`` (B, 2, pairs) bounds ``|G| |x|`` of the two pole columns
    componentwise; ``dt`` (B, m, 1) bounds ``|x|`` of the polynomial columns in norm (times ``|g_j| = sqrt 2``
    and ``n eps`` by the caller).
    """
    bsz, n_modes = z.shape
    if pre is not None:  # differences of two precomputed columns per failure
        mats, abs_mats, row_norms = pre
        proj = root_w[:, None, None] * (mats[u] - mats[v])
        abs_pole = root_w[:, None, None] * (abs_mats[u] + abs_mats[v])
        dt = (root_w[:, None] * (row_norms[u] + row_norms[v]))[:, :, None]
        return proj, abs_pole, dt
    stack = scales[None, :, :] * z[:, None, :]
    proj = np.matmul(stack.reshape(-1, n_modes), coords.T).reshape(bsz, scales.shape[0], -1)  # one GEMM
    abs_pole = np.matmul(np.abs(stack[:, :2]).reshape(-1, n_modes), np.abs(coords).T).reshape(bsz, 2, -1)
    dt = np.sqrt(np.einsum("bci,bci->bc", stack[:, 2:], stack[:, 2:]))[:, :, None]
    return proj, abs_pole, dt


def _krylov_coefficients(mu: np.ndarray, m: int) -> np.ndarray:
    """``R[b, a, c]`` with ``T_a(X') z_x = sum_c R[b, a, c] T_c(X) z_x`` (``X' = X - z_x z_x^T``), ``a, c < m``.

    The Krylov spaces of ``X`` and ``X'`` on ``z_x`` coincide. With ``t_c = T_c(X) z_x``: ``X t_c =
    (t_{c+1} + t_{|c-1|}) / 2`` and ``z_x^T v = sum_c R_c mu_c`` (``mu_c = z_x^T t_c``, Chebyshev moments), so
    ``v_{a+1} = 2 X' v_a - v_{a-1}`` is a recurrence on the coefficient rows.
    """
    bsz = mu.shape[0]
    r = np.zeros((bsz, m, m + 1))
    if m == 0:
        return r[:, :, :0]
    r[:, 0, 0] = 1.0

    def times_x_prime(row):  # coefficients of X' v for v = sum_c row_c t_c
        out = np.zeros_like(row)
        out[:, 1:] += 0.5 * row[:, :-1]
        out[:, :-1] += 0.5 * row[:, 1:]
        out[:, 1] += 0.5 * row[:, 0]
        out[:, 0] -= np.einsum("bc,bc->b", row[:, :m], mu)
        return out

    if m > 1:
        r[:, 1] = times_x_prime(r[:, 0])
    for a in range(2, m):
        r[:, a] = 2.0 * times_x_prime(r[:, a - 1]) - r[:, a - 2]
    return r[:, :, :m]


def _block(d, z, proj, abs_pole, dt, expansion, kmat, cheb_d, alpha, base, m):
    """One block of failures: ``(g_j^T r(A') g_j, estimated relative rounding, schur)``."""
    n = z.shape[1]
    y1 = z / d[None, :]
    schur = 1.0 - np.einsum("bi,bi->b", z, y1)
    with np.errstate(divide="ignore", invalid="ignore"):
        gamma = 1.0 / schur
    zx = np.sqrt(alpha) * z
    g1, g2, gt = proj[:, 0], proj[:, 1], proj[:, 2:]
    mu = np.einsum("bi,ci->bc", zx * zx, cheb_d)
    rk = _krylov_coefficients(mu, m)  # T_a(X') z_x = sum_c R_ac t_c
    smat = np.einsum("bac,ae->bce", rk, kmat)  # poly = -sum_{c,e} S_ce (g^T t_c)(g^T t_e)
    poly = -_quadratic(gt, smat, gt)
    y1sq = np.einsum("bi,bi->b", y1, y1)
    a0t, a1t = expansion.a0 / expansion.tau**2, expansion.a1 / expansion.tau
    gm = gamma[:, None]
    pole2 = 2.0 * gm * g2 * g1 + (gm * gm * y1sq[:, None]) * g1 * g1
    pole1 = gm * g1 * g1
    total = base[None, :] + a0t * pole2 + a1t * pole1 + poly
    return total, _rounding(locals()), schur


def _quadratic(left: np.ndarray, mat: np.ndarray, right: np.ndarray) -> np.ndarray:
    """``out[b, j] = sum_{c,e} left[b, c, j] mat[b, c, e] right[b, e, j]`` (batched matmul, then a column sum)."""
    return np.einsum("bcj,bcj->bj", left, np.matmul(mat, right))


def _rounding(v: dict) -> np.ndarray:
    """First-order rounding estimate of ``total``, relative to its largest entry, per failure.

    Dot products: ``n eps |G| |x|`` componentwise for the two pole columns (they dominate), ``n eps |g_j| |x|``
    for the polynomial columns; ``gamma``: relative ``4 n eps / schur``; recurrences: ``4 m eps`` of the
    coefficient magnitudes; every sum: ``8 eps`` of its terms' magnitudes.
    """
    n, m, gt, g1, g2, gm = v["n"], v["m"], v["gt"], v["g1"], v["g2"], v["gm"]
    a0t, a1t, y1sq = abs(v["a0t"]), abs(v["a1t"]), v["y1sq"][:, None]
    eps_n = n * _EPS
    d1, d2 = eps_n * v["abs_pole"][:, 0], eps_n * v["abs_pole"][:, 1]
    dt = eps_n * np.sqrt(2.0) * v["dt"]
    rel_gamma = (4.0 * eps_n / np.maximum(v["schur"], 1e-300))[:, None]
    size2 = 2.0 * gm * np.abs(g2 * g1) + gm * gm * y1sq * g1 * g1
    err_pole = (a0t * (2.0 * gm * (np.abs(g2) * d1 + np.abs(g1) * d2) + gm * gm * y1sq * 2.0 * np.abs(g1) * d1
                       + 2.0 * rel_gamma * size2)
                + a1t * gm * (2.0 * np.abs(g1) * d1 + rel_gamma * g1 * g1))
    amat = np.einsum("bac,ae->bce", np.abs(v["rk"]), np.abs(v["kmat"]))  # >= |S| entrywise
    agt = np.abs(gt)
    cross = _quadratic(agt, amat, agt)
    err_poly = 2.0 * _quadratic(agt, amat, dt) + _quadratic(dt, amat, dt)
    err_poly += 4.0 * (m + 1) * _EPS * cross
    magnitude = np.abs(v["base"])[None, :] + a0t * size2 + a1t * v["pole1"] + cross
    err = err_pole + err_poly + 8.0 * _EPS * magnitude
    total = v["total"]
    with np.errstate(divide="ignore", invalid="ignore"):  # relative to the largest variance: what sigma_max needs
        return np.where(np.all(total > 0, axis=1), err.max(axis=1) / total.max(axis=1), np.inf)
