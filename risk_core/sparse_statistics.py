r"""Exact pair variances of large sparse platoons without an eigendecomposition.

Pair coordinates
----------------
With the difference operator ``D`` (row p is ``e_{p+1} - e_p``) every pair variance is a diagonal entry of
``c1 D F(L) D^T``. Let ``S`` be the cumulative sum (``(S d)_k = sum_{i<k} d_i``), so ``D S = I`` and
``L = D^T M D`` with ``M = S^T L S = sum_edges w_uv 1_{[u, v)} 1_{[u, v)}^T`` (an edge ``u < v`` covers the
pairs ``u..v-1``): ``M`` is banded when edges are short, plus a low-rank term for the few long ones (the
closing edge of a ring). From ``A g(BA) = g(AB) A`` with ``A = D``, ``B = D^T M``, and ``T = D D^T`` (the
tridiagonal ``2, -1`` matrix):

.. math:: D L^{+} D^T = M^{-1}, \qquad D L^{+2} D^T = (M T M)^{-1}.

With the certified expansion ``F ~ a0/(lambda tau)^2 + a1/(lambda tau) + Q(lambda tau)``
(:mod:`risk_core.expansion`, relative error ``eta`` proven on the certified spectrum interval)

.. math:: \sigma_p^2 = c_1 \left(\frac{a_0}{\tau^2} [(MTM)^{-1}]_{pp} + \frac{a_1}{\tau} [M^{-1}]_{pp}
   + [D\,Q(\tau L)\,D^T]_{pp}\right),

and since ``sigma_p^2`` is a positive combination of ``F(lambda_k)``, the same ``eta`` bounds every pair.
The diagonals of ``M^{-1}`` and ``(MTM)^{-1}`` come from banded Cholesky factors by the (block) Takahashi
recurrence (selected inversion), long edges by Woodbury, and ``Q(tau L)`` is a sparse matrix polynomial
(Clenshaw). Cost ``O(n max(b, 64)^2 + n b deg^2)`` (blocks of 64 rows in the recurrence); memory
``O(n b deg)`` (checked before the polynomial is built).

Rounding is checked, not bounded: for a few pairs the same three terms are recomputed by an independent
route (banded solves for ``M^{-1} e_p``, the explicit vector ``P S M^{-1} e_p`` whose squared norm is
``[(MTM)^{-1}]_{pp}``), and the largest relative difference is reported as ``rounding_check``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from risk_core._limits import check_memory
from risk_core.exceptions import InvalidParameterError
from risk_core.expansion import CertifiedExpansion
from risk_core.graphs import PlatoonGraph

__all__ = ["MAX_LONG_EDGES", "MAX_SPAN", "PairVariances", "pair_structure_problem", "sparse_pair_variances"]

#: Edges spanning at most this many pairs go into the band of ``M``; longer ones are low-rank terms.
MAX_SPAN = 24
#: At most this many long edges (beyond, the sparse method does not apply).
MAX_LONG_EDGES = 16
_CHECK_PAIRS = 8


@dataclass(frozen=True, eq=False)
class PairVariances:
    """Per-pair variances by the sparse method, with what bounds them.

    Attributes
    ----------
    variance : ndarray, shape (n-1,)
        ``sigma_p^2``.
    eta : float
        Proven relative error bound of the expansion (hence of every ``sigma_p^2``), rounding aside.
    rounding_check : float
        Largest relative difference of ``sigma_p^2`` between the selected inversion and an independent
        solve, over a sample of pairs (an estimate of the rounding, not a bound).
    bandwidth : int
        Bandwidth of ``M`` (its long-edge part aside).
    long_edges : int
    """

    variance: np.ndarray
    eta: float
    rounding_check: float
    bandwidth: int
    long_edges: int


def pair_structure_problem(pg: PlatoonGraph) -> str:
    """Why the pair-coordinate method does not apply to ``pg`` (``""`` when it does)."""
    u, v = np.sort(pg.edges, axis=1).T if len(pg.weights) else (np.zeros(0, int), np.zeros(0, int))
    span = v - u
    long_count = int(np.count_nonzero(span > MAX_SPAN))
    if long_count > MAX_LONG_EDGES:
        return (f"{long_count} edges link vehicles more than {MAX_SPAN} places apart (at most {MAX_LONG_EDGES} "
                "allowed); the sparse method needs nearly banded graphs in platoon order")
    covered = np.zeros(pg.n, dtype=int)
    short = span <= MAX_SPAN
    np.add.at(covered, u[short], 1)
    np.add.at(covered, v[short], -1)
    gaps = np.flatnonzero(np.cumsum(covered)[:-1] == 0)
    if gaps.size:
        return (f"pair {gaps[0] + 1} (vehicles {gaps[0]} and {gaps[0] + 1}) is spanned by no edge of at most "
                f"{MAX_SPAN} places")
    return ""


def _band_of_m(pg: PlatoonGraph) -> tuple[np.ndarray, int, np.ndarray, np.ndarray]:
    """``M`` without long edges in upper banded storage, its bandwidth, and the long edges ``(u, v, w)``."""
    u, v = np.sort(pg.edges, axis=1).T
    w = pg.weights
    span = v - u
    short = span <= MAX_SPAN
    bw = int(span[short].max()) - 1
    m = pg.n - 1
    band = np.zeros((bw + 1, m))
    for k in range(bw + 1):  # M[p, p+k] = sum of w over short edges covering pairs p..p+k
        sel = short & (span > k)
        diff = np.zeros(m + 1)
        np.add.at(diff, u[sel], w[sel])
        np.add.at(diff, v[sel] - k, -w[sel])
        band[bw - k, k:] = np.cumsum(diff)[:m - k]
    long_edges = ~short
    return band, bw, np.stack([u[long_edges], v[long_edges]], axis=1), w[long_edges]


def _band_to_sparse(band: np.ndarray) -> sp.csr_matrix:
    bw, m = band.shape[0] - 1, band.shape[1]
    diags = [band[bw - k, k:] for k in range(bw + 1)]
    upper = sp.diags(diags, list(range(bw + 1)), shape=(m, m))
    return (upper + sp.triu(upper, 1).T).tocsr()


def _sparse_to_band(mat: sp.spmatrix, bw: int) -> np.ndarray:
    m = mat.shape[0]
    band = np.zeros((bw + 1, m))
    mat = sp.csr_matrix(mat)
    for k in range(bw + 1):
        band[bw - k, k:] = mat.diagonal(k)
    return band


def _inverse_diagonal(chol: np.ndarray) -> np.ndarray:
    """``diag(A^{-1})`` from the upper banded Cholesky factor ``A = U^T U`` (block Takahashi recurrence).

    In blocks of ``nb >= b`` rows ``U`` is block upper bidiagonal, and ``Z = A^{-1}`` satisfies ``U Z = U^{-T}``:
    from the last block up, ``Z_{i,i+1} = -U_ii^{-1} U_{i,i+1} Z_{i+1,i+1}`` and
    ``Z_ii = U_ii^{-1} (U_ii^{-T} - U_{i,i+1} Z_{i+1,i})``. Only the diagonal blocks of ``Z`` are kept:
    ``O(n nb^2)`` work in dense level-3 operations.
    """
    bw, m = chol.shape[0] - 1, chol.shape[1]
    if bw == 0:
        return 1.0 / (chol[0] * chol[0])
    nb = max(64, bw)

    def block(r0: int, r1: int, c0: int, c1: int) -> np.ndarray:  # dense U[r0:r1, c0:c1] from the band
        r, c = np.ogrid[r0:r1, c0:c1]
        k = bw + r - c
        inside = (k >= 0) & (k <= bw)
        return np.where(inside, chol[np.clip(k, 0, bw), np.broadcast_to(c, inside.shape)], 0.0)

    starts = list(range(0, m, nb))
    out = np.empty(m)
    z_next = None
    for idx in range(len(starts) - 1, -1, -1):
        r0, r1 = starts[idx], min(starts[idx] + nb, m)
        u_ii = block(r0, r1, r0, r1)
        inv_t = sla.solve_triangular(u_ii, np.eye(r1 - r0), trans="T", lower=False, check_finite=False)
        if z_next is None:
            z_ii = sla.solve_triangular(u_ii, inv_t, lower=False, check_finite=False)
        else:
            r2 = min(r1 + nb, m)
            u_next = block(r0, r1, r1, r2)
            z_off = -sla.solve_triangular(u_ii, u_next @ z_next, lower=False, check_finite=False)
            z_ii = sla.solve_triangular(u_ii, inv_t - u_next @ z_off.T, lower=False, check_finite=False)
        z_ii = 0.5 * (z_ii + z_ii.T)
        out[r0:r1] = np.diag(z_ii)
        z_next = z_ii
    return out


class _Woodbury:
    """``A = A0 + V G V^T`` with ``A0`` banded SPD: its inverse's diagonal and solves."""

    def __init__(self, band: np.ndarray, v: np.ndarray | None, g_inv: np.ndarray | None, what: str) -> None:
        try:
            self.chol = sla.cholesky_banded(band, lower=False, check_finite=False)
        except np.linalg.LinAlgError:
            raise InvalidParameterError(f"the pair matrix {what} is not numerically positive definite; "
                                        "use method='dense'") from None
        self.v = v
        if v is not None:
            self.z = self._solve0(v)
            self.core = np.linalg.inv(g_inv + v.T @ self.z)

    def _solve0(self, rhs: np.ndarray) -> np.ndarray:
        return sla.cho_solve_banded((self.chol, False), rhs, check_finite=False)

    def inverse_diagonal(self) -> np.ndarray:
        d = _inverse_diagonal(self.chol)
        if self.v is not None:
            d = d - np.einsum("ij,jk,ik->i", self.z, self.core, self.z)
        return d

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        x = self._solve0(rhs)
        if self.v is not None:
            x = x - self.z @ (self.core @ (self.v.T @ x))
        return x


def _indicator(m: int, long_uv: np.ndarray) -> np.ndarray:
    c = np.zeros((m, len(long_uv)))
    for i, (u, v) in enumerate(long_uv):
        c[u:v, i] = 1.0
    return c


def _pair_systems(pg: PlatoonGraph) -> tuple[_Woodbury, _Woodbury, int, int]:
    """``M`` and ``K = M T M`` as banded-plus-low-rank systems, the bandwidth of ``M`` and the long edges."""
    band, bw, long_uv, long_w = _band_of_m(pg)
    m = pg.n - 1
    b_mat = _band_to_sparse(band)
    t_mat = sp.diags([-np.ones(m - 1), 2.0 * np.ones(m), -np.ones(m - 1)], [-1, 0, 1], format="csr")
    k0 = _sparse_to_band(b_mat @ t_mat @ b_mat, 2 * bw + 1)
    if len(long_w) == 0:
        return _Woodbury(band, None, None, "M"), _Woodbury(k0, None, None, "M T M"), bw, 0
    c = _indicator(m, long_uv)
    w_inv = np.diag(1.0 / long_w)
    a1 = b_mat @ (t_mat @ c)
    k_low = len(long_w)
    # M T M = K0 + [A1, C] [[0, W], [W, W C^T T C W]] [A1, C]^T; inverse of the core in closed form.
    core_inv = np.block([[-(c.T @ (t_mat @ c)), w_inv], [w_inv, np.zeros((k_low, k_low))]])
    return (_Woodbury(band, c, w_inv, "M"), _Woodbury(k0, np.hstack([a1, c]), core_inv, "M T M"), bw, k_low)


def _polynomial_part(pg: PlatoonGraph, expansion: CertifiedExpansion) -> np.ndarray:
    """``[D Q(tau L) D^T]_pp`` for every pair: Clenshaw on sparse matrices."""
    n = pg.n
    spans = np.abs(np.diff(pg.edges, axis=1)).ravel()
    span = int(spans[spans <= MAX_SPAN].max())  # long edges add fill only near their ends (a ring's corners)
    reach = min(n, 2 * span * max(len(expansion.q_coef) - 1, 1) + 1)  # band of Q(tau L)
    check_memory(f"the sparse method's matrix polynomial of degree {len(expansion.q_coef) - 1} on {n} vehicles",
                 3 * 12.0 * n * reach, hint="use fewer vehicles, or method='dense' for a small dense graph")
    lap = pg.laplacian_sparse().tocsr()
    x = (2.0 * expansion.tau / expansion.s_high) * lap - sp.identity(n, format="csr")
    coef = expansion.q_coef
    eye = sp.identity(n, format="csr")
    b1 = sp.csr_matrix((n, n))
    b2 = sp.csr_matrix((n, n))
    for c in coef[:0:-1]:
        b1, b2 = c * eye + 2.0 * (x @ b1) - b2, b1
    q = (coef[0] * eye + x @ b1 - b2).tocsr()
    diag = q.diagonal()
    off = q.diagonal(1)
    return diag[1:] + diag[:-1] - 2.0 * off


def _rounding_check(pg: PlatoonGraph, m_sys: _Woodbury, t1: np.ndarray, t2: np.ndarray) -> float:
    """Largest relative difference of ``t1``, ``t2`` against explicit solves at a few pairs."""
    m = pg.n - 1
    pairs = np.unique(np.linspace(0, m - 1, min(m, _CHECK_PAIRS)).astype(int))
    rhs = np.zeros((m, pairs.size))
    rhs[pairs, np.arange(pairs.size)] = 1.0
    y = m_sys.solve(rhs)
    direct1 = y[pairs, np.arange(pairs.size)]
    s = np.vstack([np.zeros((1, pairs.size)), np.cumsum(y, axis=0)])  # S M^{-1} e_p, length n
    s -= s.mean(axis=0)
    direct2 = (s * s).sum(axis=0)
    return float(max(np.max(np.abs(direct1 / t1[pairs] - 1)), np.max(np.abs(direct2 / t2[pairs] - 1))))


def sparse_pair_variances(pg: PlatoonGraph, expansion: CertifiedExpansion, *, c1: float) -> PairVariances:
    """``sigma_p^2`` of every pair of a connected graph by the pair-coordinate method (module notes).

    Parameters
    ----------
    pg : PlatoonGraph
        Connected, with :func:`pair_structure_problem` empty.
    expansion : CertifiedExpansion
        Certified on an enclosure of the graph's non-zero spectrum.
    c1 : float
        ``g^2 tau^3 / (2 pi)``.

    Returns
    -------
    PairVariances

    Examples
    --------
    >>> import numpy as np
    >>> from risk_core import as_graph, delay_integral
    >>> from risk_core.expansion import certified_expansion
    >>> pg = as_graph("path:3")  # eigenvalues 0, 1, 3
    >>> e = certified_expansion(0.5, 3.5, tau=0.01, beta=1/3)
    >>> v = sparse_pair_variances(pg, e, c1=0.01**3 / (2 * np.pi))
    >>> f1, f3 = delay_integral(np.array([0.01, 0.03]), 0.01 / 3)
    >>> exact = 0.01**3 / (2 * np.pi) * (0.5 * f1 + 1.5 * f3)  # (e_j^T q_2)^2 = 1/2, (e_j^T q_3)^2 = 3/2
    >>> bool(np.allclose(v.variance, exact, rtol=1e-10))
    True
    """
    from threadpoolctl import threadpool_limits

    problem = pair_structure_problem(pg)
    if problem:
        raise InvalidParameterError(f"method='sparse' does not apply: {problem}")
    with threadpool_limits(limits=1):  # small dense blocks: BLAS threads only contend (100x slower under load)
        m_sys, k_sys, bw, n_long = _pair_systems(pg)
        t1 = m_sys.inverse_diagonal()
        t2 = k_sys.inverse_diagonal()
    t3 = _polynomial_part(pg, expansion)
    tau = expansion.tau
    variance = c1 * (expansion.a0 / tau**2 * t2 + expansion.a1 / tau * t1 + t3)
    return PairVariances(variance, expansion.eta, _rounding_check(pg, m_sys, t1, t2), bw, n_long)
