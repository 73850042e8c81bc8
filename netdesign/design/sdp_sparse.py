r"""The sparse formulation of the design SDPs: a Haar basis of ``1^perp`` and chordal sparsity.

The dense programmes of :mod:`netdesign.design.sdp` pose ``L(w) + mu 11^T/n - t I >= 0``,
a dense ``n x n`` LMI whatever the candidates. Here ``lambda_2(L) >= t`` is posed as

.. math:: H^T L(w) H - t I \succeq 0,

with ``H`` (``n x (n-1)``) an *orthonormal* basis of ``1^perp``: then the LMI is
equivalent (``H^T H = I``, ``range H = 1^perp``), needs no shift ``mu``, and its slack
has the eigenvalues ``lambda_k(L) - t`` themselves, so it is as well conditioned as
the dense one. ``H`` is a Haar basis of a recursive bisection of the vehicles: each
split of a group into halves ``A | B`` gives the column ``a 1_A - b 1_B`` (unit norm,
orthogonal to ``1`` and to every column of the sub-groups). ``L(w) h`` vanishes where
``h`` is constant on both ends of every edge, so ``H^T L_e H = b_e b_e^T`` with
``b_e = H^T (e_u - e_v)`` non-zero only on the splits that separate ``u`` from ``v``
(about ``log2`` of the edge length plus one for band graphs): the LMI is sparse and
Clarabel's chordal decomposition splits it into cliques of size ~20 (band candidates)
or ~50 (random geometric graphs). For candidates that are banded in the given order
the halves are contiguous; otherwise each group is split at the median of its
Fiedler vector (spectral bisection).

(Consecutive differences ``e_j - e_{j-1}`` also span ``1^perp`` sparsely, as the issue
suggests, but ``D^T D`` has condition ~n^2: Clarabel stalls at ``AlmostSolved`` from
n = 100 and returns a wrong ``t`` at n = 400; the Haar basis is orthonormal.)

The ceiling ``L(w) <= C I`` has the sparsity of ``L`` and is added only when needed:
the programme is first solved without it; if the design violates the ceiling, it is
solved again with it (a relaxation's optimum that satisfies the ceiling is optimal, and
its multipliers are a dual point of the full problem with ``Y = 0``).

Duals
-----
The multiplier ``Z_H`` of the LMI gives the dual point ``Z = H Z_H H^T`` of the
max-``lambda_2`` problem (PSD and orthogonal to ``1`` after ``Z_H`` is projected onto
the PSD cone); it is passed on as the low-rank factor ``F = H Q Lambda_+^{1/2}``
(:class:`~netdesign.design.certify.FactorDuals`), and the certificate evaluates its
Lagrangian bound itself, valid for any dual point.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import clarabel
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from netdesign.design.certify import FactorDuals
from netdesign.design.eigen import lowest_on_complement, sparse_laplacian, top_eigenpairs
from netdesign.design.sdp import SolverOutput
from netdesign.design.spec import DesignSpec

__all__ = ["DUAL_SUBSPACE", "DUAL_SUBSPACE_RTOL", "SPARSE_TIME_LIMIT", "SparseMaxLambda2Program", "SparseMinBudgetProgram", "haar_basis",
           "subspace_dual"]

#: Wall-time limit of one Clarabel solve of the sparse formulation, seconds.
SPARSE_TIME_LIMIT = 600.0
#: Eigenvectors of the design spanning the dual point (see :func:`subspace_dual`).
DUAL_SUBSPACE = 12
#: ... doubled while the subspace relaxation is looser than this (relative).
DUAL_SUBSPACE_RTOL = 1e-5
_SQRT2 = math.sqrt(2.0)


def _all_edges(spec: DesignSpec) -> np.ndarray:
    return np.vstack([spec.edges, spec.fixed_edges[spec.fixed_weights > 0]]).astype(int).reshape(-1, 2)


def _fiedler_order(adj: sp.csr_matrix, nodes: np.ndarray) -> np.ndarray:
    """``nodes`` sorted by the Fiedler vector of their induced subgraph."""
    sub = adj[nodes][:, nodes]
    lap = sp.diags(np.asarray(sub.sum(axis=1)).ravel()) - sub
    try:
        if nodes.size <= 400:
            _, vec = sla.eigh(lap.toarray(), subset_by_index=[1, 1])
            f = vec[:, 0]
        else:
            start = np.cos(np.arange(nodes.size) * 0.7071) + 0.1
            vals, vec = spla.eigsh(sp.csc_matrix(lap), k=2, sigma=-1e-3, which="LM", v0=start)
            f = vec[:, int(np.argmax(vals))]
    except (spla.ArpackNoConvergence, RuntimeError, ValueError, np.linalg.LinAlgError):
        f = np.arange(nodes.size, dtype=float)
    return nodes[np.argsort(f, kind="stable")]


def haar_basis(n: int, edges: np.ndarray) -> sp.csc_matrix:
    """An orthonormal, sparse basis of ``1^perp`` from a recursive bisection (see the module notes).

    Parameters
    ----------
    n : int
    edges : ndarray of int, shape (m, 2)
        The edges that decide the bisection (contiguous halves when they are banded).

    Returns
    -------
    scipy.sparse.csc_matrix, shape (n, n - 1)

    Examples
    --------
    >>> import numpy as np
    >>> h = haar_basis(5, np.array([[0, 1], [1, 2], [2, 3], [3, 4]])).toarray()
    >>> bool(np.allclose(h.T @ h, np.eye(4)) and np.allclose(h.sum(axis=0), 0))
    True
    """
    edges = np.asarray(edges, dtype=int).reshape(-1, 2)
    width = int(np.abs(edges[:, 0] - edges[:, 1]).max(initial=1))
    banded = width <= max(2.0, math.sqrt(n))
    adj = None
    if not banded:
        a = sp.csr_matrix((np.ones(edges.shape[0]), (edges[:, 0], edges[:, 1])), shape=(n, n))
        adj = (a + a.T).tocsr()
    rows, cols, vals = [], [], []
    stack = [np.arange(n)]
    col = 0
    while stack:
        nodes = stack.pop()
        if nodes.size < 2:
            continue
        if adj is not None and nodes.size > 2:
            nodes = _fiedler_order(adj, nodes)
        half = nodes.size // 2
        left, right = nodes[:half], nodes[half:]
        nl, nr = left.size, right.size
        s = math.sqrt(nl * nr / (nl + nr))
        rows += [left, right]
        cols.append(np.full(nl + nr, col))
        vals += [np.full(nl, s / nl), np.full(nr, -s / nr)]
        col += 1
        stack += [left, right]
    return sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n - 1))


def _svec_pos(i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Position of entry (i, j) in Clarabel's PSD-triangle vector (upper triangle, column by column)."""
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    return hi * (hi + 1) // 2 + lo


def _outer_columns(b: sp.csc_matrix) -> sp.csc_matrix:
    """Column e: ``svec(b_e b_e^T)`` for the columns ``b_e`` of ``b`` (shape (k, m) -> (k(k+1)/2, m))."""
    k, m = b.shape
    rows, cols, vals = [], [], []
    for e in range(m):
        sl = slice(b.indptr[e], b.indptr[e + 1])
        idx, v = b.indices[sl], b.data[sl]
        ii, jj = np.meshgrid(np.arange(idx.size), np.arange(idx.size), indexing="ij")
        keep = idx[ii] <= idx[jj]
        i, j = idx[ii][keep], idx[jj][keep]
        rows.append(_svec_pos(i, j))
        cols.append(np.full(i.size, e))
        vals.append((v[ii] * v[jj])[keep] * np.where(i == j, 1.0, _SQRT2))
    return sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(k * (k + 1) // 2, m))


def _svec_sparse(mat: sp.spmatrix) -> tuple[np.ndarray, np.ndarray]:
    """``(positions, values)`` of ``svec`` of a sparse symmetric matrix."""
    c = sp.triu(mat).tocoo()
    return _svec_pos(c.row, c.col), c.data * np.where(c.row == c.col, 1.0, _SQRT2)


def _smat_dense(vec: np.ndarray, k: int) -> np.ndarray:
    i, j = np.triu_indices(k)
    pos = _svec_pos(i, j)
    out = np.zeros((k, k))
    val = vec[pos] / np.where(i == j, 1.0, _SQRT2)
    out[i, j] = val
    out[j, i] = val
    return out


class _SparseProgram:
    """Shared data: the Haar basis, ``svec(H^T L_e H)`` per edge and the ceiling operator, built once."""

    def __init__(self, spec: DesignSpec) -> None:
        self.spec = spec
        n, m = spec.n, spec.m
        self.h = haar_basis(n, _all_edges(spec))
        inc = sp.csc_matrix((np.r_[np.ones(m), -np.ones(m)], (np.r_[spec.edges[:, 0], spec.edges[:, 1]],
                                                               np.r_[np.arange(m), np.arange(m)])), shape=(n, m))
        b = (self.h.T @ inc).tocsc()
        b.data[np.abs(b.data) < 1e-13] = 0.0
        b.eliminate_zeros()
        self.k = n - 1
        self.outer = _outer_columns(b)                      # svec(H^T L_e H), (K, m)
        self.lap_fixed = _fixed_laplacian(spec)             # sparse n x n
        self.g_fixed = (self.h.T @ self.lap_fixed @ self.h).tocsr() if self.lap_fixed.nnz else None
        u, v = spec.edges[:, 0], spec.edges[:, 1]
        self.ceil_op = sp.csc_matrix((np.r_[np.ones(2 * m), -_SQRT2 * np.ones(m)],
                                      (np.r_[_svec_pos(u, u), _svec_pos(v, v), _svec_pos(u, v)],
                                       np.r_[np.arange(m), np.arange(m), np.arange(m)])), shape=(n * (n + 1) // 2, m))
        self.with_ceiling = False
        unit = sp.csr_matrix((np.r_[-np.ones(2 * m), np.ones(2 * m)], (np.r_[u, v, u, v], np.r_[v, u, u, v])),
                             shape=(n, n))
        #: lambda_2 of unit weights on the candidates (sets the units of t)
        self.unit_lambda2 = float(lowest_on_complement(unit + self.lap_fixed, 1)[0][0])

    def _assemble(self, obj_t: bool, w_scale: float, t_scale: float, t_fixed: float | None, room: float | None,
                  ceiling: float, lower: np.ndarray, upper: np.ndarray, tight: bool, time_limit: float):
        """Clarabel data; variables ``x = w / w_scale`` (and ``tau = t / t_scale`` when ``obj_t``)."""
        spec = self.spec
        m, k, n = spec.m, self.k, spec.n
        nv = m + (1 if obj_t else 0)
        blocks, rhs = [], []
        eye = sp.identity(m, format="csc")
        extra = sp.csc_matrix((m, nv - m))
        if room is not None:
            blocks.append(sp.csc_matrix(np.r_[np.ones(m), np.zeros(nv - m)].reshape(1, -1)))
            rhs.append([room / w_scale])
        blocks.append(sp.hstack([-eye, extra]))
        rhs.append(-lower / w_scale)
        finite = np.flatnonzero(np.isfinite(upper))
        if finite.size:
            blocks.append(sp.hstack([eye[finite], extra[finite]]))
            rhs.append(upper[finite] / w_scale)
        n_nonneg = sum(blk.shape[0] for blk in blocks)
        # svec(H^T L(w) H - t I) / t_scale in the PSD cone
        big = k * (k + 1) // 2
        lmi = [-(w_scale / t_scale) * self.outer]
        b_lmi = np.zeros(big)
        diag = _svec_pos(np.arange(k), np.arange(k))
        if obj_t:
            lmi.append(sp.csc_matrix((np.ones(k), (diag, np.zeros(k, dtype=int))), shape=(big, 1)))
        else:
            b_lmi[diag] -= t_fixed / t_scale
        if self.g_fixed is not None:
            pos, val = _svec_sparse(self.g_fixed)
            np.add.at(b_lmi, pos, val / t_scale)
        blocks.append(sp.hstack(lmi))
        rhs.append(b_lmi)
        cones = [clarabel.NonnegativeConeT(n_nonneg), clarabel.PSDTriangleConeT(k)]
        if self.with_ceiling:
            cbig = n * (n + 1) // 2
            b_c = np.zeros(cbig)
            b_c[_svec_pos(np.arange(n), np.arange(n))] = ceiling / t_scale
            if self.lap_fixed.nnz:
                pos, val = _svec_sparse(self.lap_fixed)
                np.add.at(b_c, pos, -val / t_scale)
            blocks.append(sp.hstack([(w_scale / t_scale) * self.ceil_op, sp.csc_matrix((cbig, nv - m))]))
            rhs.append(b_c)
            cones.append(clarabel.PSDTriangleConeT(n))
        a = sp.vstack(blocks, format="csc")
        bvec = np.concatenate([np.asarray(r, dtype=float) for r in rhs])
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.chordal_decomposition_enable = True
        settings.time_limit = time_limit
        if tight:
            settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
            settings.max_iter = 400
        return a, bvec, cones, settings

    def _solve(self, q: np.ndarray, a, bvec, cones, settings) -> tuple[str, object, float, str]:
        start = time.perf_counter()
        nv = q.size
        try:
            sol = clarabel.DefaultSolver(sp.csc_matrix((nv, nv)), q, a, bvec, cones, settings).solve()
        except (RuntimeError, ValueError, ArithmeticError) as exc:  # pragma: no cover - solver crash
            return "error", None, time.perf_counter() - start, f"{type(exc).__name__}: {exc}"
        status = {"Solved": "optimal", "AlmostSolved": "optimal_inaccurate", "PrimalInfeasible": "infeasible",
                  "AlmostPrimalInfeasible": "infeasible_inaccurate", "DualInfeasible": "unbounded",
                  "MaxTime": "time_limit", "MaxIterations": "iteration_limit"}.get(str(sol.status), str(sol.status))
        return status, sol, time.perf_counter() - start, ""


def _fixed_laplacian(spec: DesignSpec) -> sp.csr_matrix:
    n = spec.n
    e, w = spec.fixed_edges, spec.fixed_weights
    if e.size == 0:
        return sp.csr_matrix((n, n))
    u, v = e[:, 0], e[:, 1]
    return sp.csr_matrix((np.r_[-w, -w, w, w], (np.r_[u, v, u, v], np.r_[v, u, u, v])), shape=(n, n))


class SparseMaxLambda2Program(_SparseProgram):
    """The max-``lambda_2`` programme in the sparse formulation (data built once, re-solved per budget).

    ``solve`` mirrors :meth:`netdesign.design.sdp.MaxLambda2Program.solve`; ``lambda_max``
    is a function ``weights -> lambda_n`` used to decide whether the ceiling LMI is needed.
    """

    def solve(self, budget: float, *, tight: bool = False, lambda_max: Callable[[np.ndarray], float],
              time_limit: float = SPARSE_TIME_LIMIT) -> SolverOutput:
        spec = self.spec
        room = max(budget - spec.fixed_sum, 0.0)
        w_scale = max(room / max(spec.m, 1), 1e-300)
        t_scale = max(w_scale * self.unit_lambda2, 1e-300)  # lambda_2 of the uniform design, roughly
        upper = spec.implied_upper(budget)
        seconds, message = 0.0, ""
        while True:
            a, bvec, cones, settings = self._assemble(True, w_scale, t_scale, None, room, spec.ceiling,
                                                                spec.lower, upper, tight, time_limit)
            q = np.r_[np.zeros(spec.m), -1.0]
            status, sol, secs, message = self._solve(q, a, bvec, cones, settings)
            seconds += secs
            if sol is None or status.startswith("infeasible") or status == "unbounded":
                return SolverOutput("clarabel", status, None, None, None, seconds, message)
            x = np.asarray(sol.x)
            w = x[:spec.m] * w_scale
            if self.with_ceiling or lambda_max(np.clip(w, spec.lower, spec.upper)) <= spec.ceiling * (1 - 1e-9):
                break
            self.with_ceiling = True
            message = "ceiling LMI added"
        w_ok = np.clip(w, spec.lower, upper)
        mu = 1.5 * min(spec.ceiling, 2.0 * budget / (spec.n - 1))
        f, g, more = subspace_dual(spec, w_ok, budget=budget, ceiling=spec.ceiling,
                                   with_ceiling=self.with_ceiling, lambda_max=lambda_max)
        return SolverOutput("clarabel", status, w, float(x[spec.m]) * t_scale, FactorDuals(f, g, 0.0, mu),
                            seconds + more, message)


class SparseMinBudgetProgram(_SparseProgram):
    """The min-budget programme for ``lambda_2 >= target`` in the sparse formulation."""

    def solve(self, target: float, *, tight: bool = False, ceiling: float | None = None,
              lambda_max: Callable[[np.ndarray], float], time_limit: float = SPARSE_TIME_LIMIT) -> SolverOutput:
        spec = self.spec
        ceiling = spec.ceiling if ceiling is None else ceiling
        w_scale = max(target / self.unit_lambda2, 1e-300)  # uniform weights reaching the target, roughly
        t_scale = target
        upper = spec.implied_upper(None)
        seconds, message = 0.0, ""
        while True:
            a, bvec, cones, settings = self._assemble(False, w_scale, t_scale, target, None, ceiling,
                                                                spec.lower, upper, tight, time_limit)
            q = np.ones(spec.m)
            status, sol, secs, message = self._solve(q, a, bvec, cones, settings)
            seconds += secs
            if sol is None or status.startswith("infeasible") or status == "unbounded":
                return SolverOutput("clarabel", status, None, None, None, seconds, message)
            w = np.asarray(sol.x)[:spec.m] * w_scale
            if self.with_ceiling or lambda_max(np.clip(w, spec.lower, spec.upper)) <= ceiling * (1 - 1e-9):
                break
            self.with_ceiling = True
            message = "ceiling LMI added"
        f, g, more = subspace_dual(spec, np.clip(w, spec.lower, upper), target=target, ceiling=ceiling,
                                   with_ceiling=self.with_ceiling, lambda_max=lambda_max)
        seconds += more
        used = float(w.sum()) + spec.fixed_sum
        return SolverOutput("clarabel", status, w, used, FactorDuals(f, g, 0.0, 2.0 * target), seconds, message)


def _svec_upper(mat: np.ndarray) -> np.ndarray:
    i, j = np.triu_indices(mat.shape[0])
    pos = _svec_pos(i, j)
    out = np.zeros(i.size)
    out[pos] = mat[i, j] * np.where(i == j, 1.0, _SQRT2)
    return out


def _outer_dense(b: np.ndarray) -> np.ndarray:
    """Columns ``svec(b_e b_e^T)`` for the rows ``b_e`` of ``b``: shape (k(k+1)/2, m)."""
    k = b.shape[1]
    i, j = np.triu_indices(k)
    pos = _svec_pos(i, j)
    out = np.zeros((i.size, b.shape[0]))
    out[pos] = (b[:, i] * b[:, j] * np.where(i == j, 1.0, _SQRT2)).T
    return out


def subspace_dual(spec: DesignSpec, weights: np.ndarray, *, ceiling: float, with_ceiling: bool,
                  lambda_max: Callable[[np.ndarray], float], budget: float | None = None,
                  target: float | None = None, k: int = DUAL_SUBSPACE) -> tuple[np.ndarray, np.ndarray, float]:
    """The best dual point supported on the extreme eigenvectors of a (near-)optimal design.

    At the optimum the multiplier of the lower LMI lives on the ``lambda_2`` eigenspace of
    ``L(w*)`` (complementary slackness), that of the ceiling on the ``lambda_n`` one. With
    ``V`` the ``k`` lowest eigenvectors of ``L(w)`` on ``1^perp`` (and ``U`` the top ones
    when the ceiling is active), the restricted problem (``V^T L(w) V >= t I``,
    ``U^T L(w) U <= C I``, budget and box) is a relaxation; its multipliers ``W, S``
    give ``Z = V W V^T``, ``Y = U S U^T``, whose Lagrangian bound equals the relaxation's
    value and is tight when ``V`` spans the optimal eigenspace. This small conic
    programme (a ``k x k`` PSD cone) replaces the completion of Clarabel's chordal dual,
    which is not PSD to working accuracy when the optimal multiplier is singular.

    ``k`` is doubled once if the relaxation's value is more than
    ``DUAL_SUBSPACE_RTOL`` (relative) from the design's.

    Returns ``(F, G, seconds)`` with ``Z = F F^T`` and ``Y = G G^T`` in original units.
    """
    start = time.perf_counter()
    for _ in range(2):
        f, g, gap = _subspace_dual(spec, weights, ceiling=ceiling, with_ceiling=with_ceiling, lambda_max=lambda_max,
                                   budget=budget, target=target, k=k)
        if gap <= DUAL_SUBSPACE_RTOL or k >= spec.n - 1:
            break
        k = min(2 * k, spec.n - 1)
    return f, g, time.perf_counter() - start


def _subspace_dual(spec: DesignSpec, weights: np.ndarray, *, ceiling: float, with_ceiling: bool,
                   lambda_max: Callable[[np.ndarray], float], budget: float | None, target: float | None,
                   k: int) -> tuple[np.ndarray, np.ndarray, float]:
    n, m = spec.n, spec.m
    w_all = np.concatenate([weights, spec.fixed_weights])
    lap = sparse_laplacian(n, np.vstack([spec.edges, spec.fixed_edges]), w_all)
    vals, v = lowest_on_complement(lap, k)
    u = np.zeros((n, 0))
    if with_ceiling or lambda_max(weights) >= ceiling * (1 - 1e-3):
        u = top_eigenpairs(lap, k)[1]
    edges, fe, fw = spec.edges, spec.fixed_edges, spec.fixed_weights
    lam2 = max(float(vals[0]), 1e-300)
    maximise = budget is not None
    room = budget - spec.fixed_sum if maximise else None
    upper = spec.implied_upper(budget)
    w_scale = max(float(np.mean(weights)) if weights.size else 1.0, 1e-300)
    t_scale = lam2
    c = w_scale / t_scale
    nv = m + (1 if maximise else 0)
    blocks, rhs = [], []
    eye = sp.identity(m, format="csc")
    extra = sp.csc_matrix((m, nv - m))
    if maximise:
        blocks.append(sp.csc_matrix(np.r_[np.ones(m), 0.0].reshape(1, -1)))
        rhs.append([room / w_scale])
    blocks += [sp.hstack([-eye, extra]), sp.hstack([eye, extra])]
    rhs += [-spec.lower / w_scale, upper / w_scale]
    n_nonneg = sum(blk.shape[0] for blk in blocks)
    kk = v.shape[1]
    bv = v[edges[:, 0]] - v[edges[:, 1]]
    gf = np.zeros((kk, kk))
    if fe.size:
        df = v[fe[:, 0]] - v[fe[:, 1]]
        gf = (df * fw[:, None]).T @ df
    cols = [-c * _outer_dense(bv)]
    b_lmi = _svec_upper(gf) / t_scale
    if maximise:
        cols.append(_svec_upper(np.eye(kk))[:, None])
    else:
        b_lmi = b_lmi - _svec_upper(np.eye(kk)) * (target / t_scale)
    blocks.append(sp.csc_matrix(np.hstack(cols)))
    rhs.append(b_lmi)
    cones = [clarabel.NonnegativeConeT(n_nonneg), clarabel.PSDTriangleConeT(kk)]
    p = u.shape[1]
    if p:
        bu = u[edges[:, 0]] - u[edges[:, 1]]
        hf = np.zeros((p, p))
        if fe.size:
            du = u[fe[:, 0]] - u[fe[:, 1]]
            hf = (du * fw[:, None]).T @ du
        blocks.append(sp.csc_matrix(np.hstack([c * _outer_dense(bu), np.zeros((p * (p + 1) // 2, nv - m))])))
        rhs.append(_svec_upper(ceiling * np.eye(p) - hf) / t_scale)
        cones.append(clarabel.PSDTriangleConeT(p))
    a = sp.vstack(blocks, format="csc")
    bvec = np.concatenate([np.asarray(r, dtype=float) for r in rhs])
    q = np.r_[np.zeros(m), -1.0] if maximise else np.ones(m)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
    settings.max_iter = 400
    settings.time_limit = 60.0
    try:
        sol = clarabel.DefaultSolver(sp.csc_matrix((nv, nv)), q, a, bvec, cones, settings).solve()
        z = np.asarray(sol.z)
    except (RuntimeError, ValueError, ArithmeticError):  # pragma: no cover - solver crash
        return np.zeros((n, 0)), np.zeros((n, 0)), math.inf
    x = np.asarray(sol.x)
    if maximise:
        gap = (float(x[m]) * t_scale - lam2) / lam2
    else:
        used = float(weights.sum())
        gap = (used - float(x[:m].sum()) * w_scale) / max(used, 1e-300)
    # Lagrangian in original units: max problem -t - <W, L - tI> ... (W as is); min problem scaled by w_scale/t_scale
    scale = 1.0 if maximise else w_scale / t_scale
    f = _factor_of(_smat_dense(z[n_nonneg:n_nonneg + kk * (kk + 1) // 2], kk), v, scale)
    g = np.zeros((n, 0))
    if p:
        start_c = n_nonneg + kk * (kk + 1) // 2
        g = _factor_of(_smat_dense(z[start_c:start_c + p * (p + 1) // 2], p), u, scale)
    return f, g, gap if math.isfinite(gap) else math.inf


def _factor_of(mat: np.ndarray, basis: np.ndarray, scale: float) -> np.ndarray:
    """``basis Q Lambda_+^{1/2} sqrt(scale)``: a factor of ``basis P_+(mat) basis^T`` times ``scale``."""
    lam, vec = np.linalg.eigh(mat)
    keep = lam > 0
    return (basis @ vec[:, keep]) * np.sqrt(lam[keep] * scale)
