r"""The sparse formulation of the design SDPs: a Haar basis of ``1^perp`` and chordal sparsity.

The dense programmes of :mod:`netdesign.design.lambda2.sdp` pose ``L(w) + mu 11^T/n - t I >= 0``,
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
or ~45 (random geometric graphs). For candidates that are banded in the given order
the halves are contiguous; otherwise the vehicles are laid out in 2-D by the
eigenvectors 2 and 3 of the candidates' Laplacian and each group is sorted along its
principal axis there and split where the fewest candidate edges cross, within 20 % of
the median (the split need not be even: ``H`` stays orthonormal). On geometric:500:8:10
this cuts the estimated solve time (:meth:`_SparseProgram.estimated_seconds`) from 135 s
with recursive Fiedler bisection at the median to ~36 s (90-120 s at the median of the
principal axis, depending on arbitrary tie-breaks).

(Consecutive differences ``e_j - e_{j-1}`` also span ``1^perp`` sparsely, as the issue
suggests, but their Gram matrix has condition ~n^2: Clarabel stalls at ``AlmostSolved`` from
n = 100 and returns a wrong ``t`` at n = 400; the Haar basis is orthonormal.)

The ceiling ``L(w) <= C I`` has the sparsity of ``L`` and is added only when needed:
the programme is first solved without it; if the design violates the ceiling, it is
solved again with it (a relaxation's optimum that satisfies the ceiling is optimal, and
its multipliers are a dual point of the full problem with ``Y = 0``).

Scaling
-------
The LMI is posed as ``D (H^T L(w) H - t I) D >= 0`` (a congruence, so equivalent) with
the Jacobi scaling ``D = diag(H^T L_ref H)^{-1/2}`` of unit weights on the candidates.
Without it the slack's diagonal spans ``lambda_2`` (coarse Haar columns) to
``lambda_n`` (fine ones), ``~n^2`` apart on band candidates, and Clarabel stops at
points that are measurably suboptimal (band:1000:5: ``lambda_2`` 0.002681 reported
``Solved``, 10.6 % below the optimum 0.0029998 that the scaled programme reaches and
certifies to 4e-8) and whose multipliers cannot certify better than ~1e-3 (a dual error
``delta`` costs ``~delta lambda_n / lambda_2`` in the bound). Hierarchical bases with a
diagonal scaling are classical preconditioners of Laplacians; here the certified gaps
are 1e-6 to 4e-8.

Duals
-----
Clarabel's chordal decomposition gives the multiplier ``Z'`` of the scaled LMI only on
its (chordal) pattern, with PSD clique blocks up to its tolerance. The clique blocks
are made PSD exactly by :func:`netdesign.design.chordal.clique_psd_part` and
unscaled (``Z = D Z' D``); with the ceiling's multiplier, treated likewise, they form a
:class:`~netdesign.design.certify.CliqueDuals`, whose Lagrangian bound the
certificate evaluates itself, valid for any such dual point. (The *completed* dual is
not used: completing a singular multiplier is unstable, ``||Z|| ~ 1e18`` at band:300:5.)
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

from netdesign.design.certify import CliqueDuals
from netdesign.design.chordal import clique_psd_part, elimination_cliques, maximal_cliques
from netdesign.design.eigen import incidence_matrix, lowest_on_complement, sparse_laplacian
from netdesign.design.solvers import CLARABEL_OPTIONS, SolverOutput
from netdesign.design.spec import DesignSpec

__all__ = ["SPARSE_TIME_LIMIT", "SparseMaxLambda2Program", "SparseMinBudgetProgram", "haar_basis"]

#: Wall-time limit of one Clarabel solve of the sparse formulation, seconds.
SPARSE_TIME_LIMIT = 600.0
_SQRT2 = math.sqrt(2.0)


def _all_edges(spec: DesignSpec) -> np.ndarray:
    return np.vstack([spec.edges, spec.fixed_edges[spec.fixed_weights > 0]]).astype(int).reshape(-1, 2)


def _spectral_embedding(adj: sp.csr_matrix) -> np.ndarray:
    """Eigenvectors 2 and 3 of the graph's (unweighted) Laplacian: a 2-D layout of the vehicles."""
    n = adj.shape[0]
    lap = sp.diags(np.asarray(adj.sum(axis=1)).ravel()) - adj
    try:
        if n <= 400:
            return sla.eigh(lap.toarray(), subset_by_index=[1, 2])[1]
        start = np.cos(np.arange(n) * 0.7071) + 0.1
        vals, vec = spla.eigsh(sp.csc_matrix(lap), k=3, sigma=-1e-3, which="LM", v0=start)
        return vec[:, np.argsort(vals)[1:]]
    except (spla.ArpackNoConvergence, RuntimeError, ValueError, np.linalg.LinAlgError):
        return np.arange(n, dtype=float)[:, None] * np.ones((1, 2))


#: Non-banded candidates: a group is split within this fraction of its median, where fewest edges cross.
SPLIT_SLACK = 0.2


def _fewest_cut(adj: sp.csr_matrix, nodes: np.ndarray) -> int:
    """The split ``nodes[:k] | nodes[k:]`` cut by the fewest edges, ``k`` within ``SPLIT_SLACK`` of the median."""
    size = nodes.size
    lo, hi = max(1, int(size * (0.5 - SPLIT_SLACK))), min(size - 1, math.ceil(size * (0.5 + SPLIT_SLACK)))
    sub = sp.triu(adj[nodes][:, nodes], format="coo")
    first, last = np.minimum(sub.row, sub.col), np.maximum(sub.row, sub.col)
    # edge (i, j), i < j in the order, crosses the split at k when i < k <= j
    cut = np.cumsum(np.bincount(first + 1, minlength=size + 1) - np.bincount(last + 1, minlength=size + 1))
    ks = np.arange(lo, hi + 1)
    return int(ks[np.lexsort((np.abs(ks - size // 2), cut[ks]))[0]])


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
    layout = None if adj is None else _spectral_embedding(adj)
    rows, cols, vals = [], [], []
    stack = [np.arange(n)]
    col = 0
    while stack:
        nodes = stack.pop()
        if nodes.size < 2:
            continue
        half = nodes.size // 2
        if layout is not None and nodes.size > 2:  # split across the group's principal axis in the layout
            x = layout[nodes] - layout[nodes].mean(axis=0)
            axis = np.linalg.eigh(x.T @ x)[1][:, -1]
            nodes = nodes[np.argsort(x @ axis, kind="stable")]
            half = _fewest_cut(adj, nodes)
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


def _svec_to_sparse(vec: np.ndarray, k: int) -> sp.csr_matrix:
    """The symmetric ``k x k`` matrix of a Clarabel PSD-triangle vector, keeping only its nonzeros."""
    pos = np.flatnonzero(vec)
    j = np.floor((np.sqrt(8.0 * pos + 1.0) - 1.0) / 2.0).astype(np.int64)
    j[(j + 1) * (j + 2) // 2 <= pos] += 1  # guard the float square root
    j[j * (j + 1) // 2 > pos] -= 1
    i = pos - j * (j + 1) // 2
    val = vec[pos] / np.where(i == j, 1.0, _SQRT2)
    off = i != j
    return sp.csr_matrix((np.r_[val, val[off]], (np.r_[i, j[off]], np.r_[j, i[off]])), shape=(k, k))


def _clique_psd(mat: sp.csr_matrix) -> sp.csr_matrix:
    """:func:`clique_psd_part` on the cliques of ``mat``'s own pattern (unchanged if it is not chordal)."""
    cliques = maximal_cliques(abs(mat) + sp.identity(mat.shape[0], format="csr"))
    return mat if cliques is None else clique_psd_part(mat, cliques)


class _SparseProgram:
    """Shared data: the Haar basis, ``svec(H^T L_e H)`` per edge and the ceiling operator, built once."""

    def __init__(self, spec: DesignSpec) -> None:
        self.spec = spec
        n, m = spec.n, spec.m
        self.h = haar_basis(n, _all_edges(spec))
        b = (self.h.T @ incidence_matrix(n, spec.edges)).tocsc()
        b.data[np.abs(b.data) < 1e-13] = 0.0
        b.eliminate_zeros()
        self.b = b                                          # H^T (e_u - e_v) per edge, (n - 1, m)
        self.k = n - 1
        self.lap_fixed = sparse_laplacian(n, spec.fixed_edges, spec.fixed_weights)  # sparse n x n
        g_fixed = (self.h.T @ self.lap_fixed @ self.h).tocsr()
        # Jacobi scaling D of H^T L H at unit weights (see the module notes)
        self.d = 1.0 / np.sqrt(np.asarray(b.multiply(b).sum(axis=1)).ravel() + g_fixed.diagonal())
        scale = sp.diags(self.d)
        self.outer = _outer_columns((scale @ b).tocsc())    # svec(D H^T L_e H D), (K, m)
        self.g_fixed = (scale @ g_fixed @ scale).tocsr() if self.lap_fixed.nnz else None
        u, v = spec.edges[:, 0], spec.edges[:, 1]
        self.ceil_op = sp.csc_matrix((np.r_[np.ones(2 * m), -_SQRT2 * np.ones(m)],
                                      (np.r_[_svec_pos(u, u), _svec_pos(v, v), _svec_pos(u, v)],
                                       np.r_[np.arange(m), np.arange(m), np.arange(m)])), shape=(n * (n + 1) // 2, m))
        self.with_ceiling = False
        unit = sparse_laplacian(n, spec.edges, np.ones(m))
        #: lambda_2 of unit weights on the candidates (sets the units of t)
        self.unit_lambda2 = float(lowest_on_complement(unit + self.lap_fixed, 1)[0][0])

    def _assemble(self, obj_t: bool, w_scale: float, t_scale: float, t_fixed: float | None, room: float | None,
                  ceiling: float, lower: np.ndarray, upper: np.ndarray, tight: bool, time_limit: float,
                  tol: float | None = None):
        """Clarabel data; variables ``x = w / w_scale`` (and ``tau = t / t_scale`` when ``obj_t``).

        ``tol`` (a loose solve, e.g. ``1e-4``): Clarabel's gap and feasibility tolerances (and its KKT ratio
        at least ``1e-6``); ``None``: its defaults (``1e-8``), or ``1e-10`` when ``tight``.
        """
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
        # svec(D (H^T L(w) H - t I) D) / w_scale in the PSD cone: O(1) entries at uniform weights
        big = k * (k + 1) // 2
        lmi = [-self.outer]
        b_lmi = np.zeros(big)
        diag = _svec_pos(np.arange(k), np.arange(k))
        if obj_t:
            t_col = self.d ** 2 * (t_scale / w_scale)
            lmi.append(sp.csc_matrix((t_col, (diag, np.zeros(k, dtype=int))), shape=(big, 1)))
        else:
            b_lmi[diag] -= self.d ** 2 * (t_fixed / w_scale)
        if self.g_fixed is not None:
            pos, val = _svec_sparse(self.g_fixed)
            np.add.at(b_lmi, pos, val / w_scale)
        blocks.append(sp.hstack(lmi))
        rhs.append(b_lmi)
        cones = [clarabel.NonnegativeConeT(n_nonneg), clarabel.PSDTriangleConeT(k)]
        if self.with_ceiling:
            cbig = n * (n + 1) // 2
            b_c = np.zeros(cbig)
            b_c[_svec_pos(np.arange(n), np.arange(n))] = ceiling / w_scale
            if self.lap_fixed.nnz:
                pos, val = _svec_sparse(self.lap_fixed)
                np.add.at(b_c, pos, -val / w_scale)
            blocks.append(sp.hstack([self.ceil_op, sp.csc_matrix((cbig, nv - m))]))
            rhs.append(b_c)
            cones.append(clarabel.PSDTriangleConeT(n))
        a = sp.vstack(blocks, format="csc")
        bvec = np.concatenate([np.asarray(r, dtype=float) for r in rhs])
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.chordal_decomposition_enable = True
        settings.chordal_decomposition_complete_dual = False  # the clique blocks are what the bound needs
        for key, value in CLARABEL_OPTIONS.items():  # one thread (band:100:5 0.41 s vs 1.18 s threaded)
            setattr(settings, key, value)
        settings.time_limit = time_limit
        if tight:
            settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
            settings.max_iter = 400
        elif tol is not None:
            settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = tol
            settings.tol_ktratio = max(settings.tol_ktratio, tol)
        return a, bvec, cones, settings

    def estimated_seconds(self) -> float:
        """A rough wall time of one solve (2 shared cores), from the chordal cliques of the LMI.

        Clarabel's cost per iteration grows with ``sum_c (|C|(|C|+1)/2)^2`` over the
        cliques (the dense blocks of its KKT system); fitted on band:100:5 to band:1000:5
        and geometric:500:8:10 (0.4 s to 135 s), within about 2x.
        """
        pattern = abs(self.b) @ abs(self.b).T
        sizes = np.array([c.size for c in elimination_cliques(pattern)], dtype=float)
        cost = float(np.sum((sizes * (sizes + 1) / 2) ** 2))
        return 3.8e-7 * cost ** 1.146

    def duals(self, sol) -> CliqueDuals:
        """The clique duals of a solve: ``Z = D Z' D`` and ``Y = Y'`` (see the module notes).

        Both cones' rows are divided by ``w_scale`` and the objectives are ``-t`` and
        ``sum(w) / w_scale``, so these are the multipliers of the unscaled problems.
        """
        z = np.asarray(sol.z)
        k, n = self.k, self.spec.n
        n_nonneg = z.size - k * (k + 1) // 2 - (n * (n + 1) // 2 if self.with_ceiling else 0)
        start = n_nonneg + k * (k + 1) // 2
        dz = sp.diags(self.d)
        lower = (dz @ _clique_psd(_svec_to_sparse(z[n_nonneg:start], k)) @ dz).tocsr()
        ceiling = None
        if self.with_ceiling:
            ceiling = _clique_psd(_svec_to_sparse(z[start:start + n * (n + 1) // 2], n))
        return CliqueDuals(self.h, lower, ceiling)

    def _solve(self, q: np.ndarray, a, bvec, cones, settings) -> tuple[str, object, float, str]:
        start = time.perf_counter()
        nv = q.size
        try:
            sol = clarabel.DefaultSolver(sp.csc_matrix((nv, nv)), q, a, bvec, cones, settings).solve()
        except (RuntimeError, ValueError, ArithmeticError) as exc:  # pragma: no cover - solver crash
            return "error", None, time.perf_counter() - start, f"{type(exc).__name__}: {exc}"
        except BaseException as exc:  # pragma: no cover - a Rust panic (pyo3's PanicException)
            if type(exc).__name__ != "PanicException":
                raise
            return "error", None, time.perf_counter() - start, f"solver panic: {exc}"
        status = {"Solved": "optimal", "AlmostSolved": "optimal_inaccurate", "PrimalInfeasible": "infeasible",
                  "AlmostPrimalInfeasible": "infeasible_inaccurate", "DualInfeasible": "unbounded",
                  "MaxTime": "time_limit", "MaxIterations": "iteration_limit"}.get(str(sol.status), str(sol.status))
        return status, sol, time.perf_counter() - start, ""


class SparseMaxLambda2Program(_SparseProgram):
    """The max-``lambda_2`` programme in the sparse formulation (data built once, re-solved per budget).

    ``solve`` mirrors :meth:`netdesign.design.sdp.MaxLambda2Program.solve`; ``lambda_max``
    is a function ``weights -> lambda_n`` used to decide whether the ceiling LMI is needed.
    """

    def solve(self, budget: float, *, tight: bool = False, lambda_max: Callable[[np.ndarray], float],
              time_limit: float = SPARSE_TIME_LIMIT, tol: float | None = None,
              with_ceiling: bool = False) -> SolverOutput:
        """One solve (two when the ceiling LMI has to be added); ``tol``: a loose solve (see ``_assemble``);
        ``with_ceiling``: pose the ceiling LMI from the first solve (one solve where the ceiling binds)."""
        spec = self.spec
        self.with_ceiling = self.with_ceiling or with_ceiling
        room = max(budget - spec.fixed_sum, 0.0)
        w_scale = max(room / max(spec.m, 1), 1e-300)
        t_scale = max(w_scale * self.unit_lambda2, 1e-300)  # lambda_2 of the uniform design, roughly
        upper = spec.implied_upper(budget)
        seconds = 0.0
        while True:
            a, bvec, cones, settings = self._assemble(True, w_scale, t_scale, None, room, spec.ceiling,
                                                      spec.lower, upper, tight, time_limit, tol)
            q = np.r_[np.zeros(spec.m), -1.0]
            status, sol, secs, error = self._solve(q, a, bvec, cones, settings)
            message = "; ".join(x for x in (error, "ceiling LMI added" if self.with_ceiling else "") if x)
            seconds += secs
            if sol is None or status.startswith("infeasible") or status == "unbounded":
                return SolverOutput("clarabel", status, None, None, None, seconds, message)
            x = np.asarray(sol.x)
            w = x[:spec.m] * w_scale
            if self.with_ceiling or lambda_max(np.clip(w, spec.lower, spec.upper)) <= spec.ceiling * (1 - 1e-9):
                break
            self.with_ceiling = True
        start = time.perf_counter()
        duals = self.duals(sol)
        return SolverOutput("clarabel", status, w, float(x[spec.m]) * t_scale, duals,
                            seconds + time.perf_counter() - start, message)


class SparseMinBudgetProgram(_SparseProgram):
    """The min-budget programme for ``lambda_2 >= target`` in the sparse formulation."""

    def solve(self, target: float, *, tight: bool = False, ceiling: float | None = None,
              lambda_max: Callable[[np.ndarray], float], time_limit: float = SPARSE_TIME_LIMIT) -> SolverOutput:
        spec = self.spec
        ceiling = spec.ceiling if ceiling is None else ceiling
        w_scale = max(target / self.unit_lambda2, 1e-300)  # uniform weights reaching the target, roughly
        t_scale = target
        upper = spec.implied_upper(None)
        seconds = 0.0
        while True:
            a, bvec, cones, settings = self._assemble(False, w_scale, t_scale, target, None, ceiling,
                                                                spec.lower, upper, tight, time_limit)
            q = np.ones(spec.m)
            status, sol, secs, error = self._solve(q, a, bvec, cones, settings)
            message = "; ".join(x for x in (error, "ceiling LMI added" if self.with_ceiling else "") if x)
            seconds += secs
            if sol is None or status.startswith("infeasible") or status == "unbounded":
                return SolverOutput("clarabel", status, None, None, None, seconds, message)
            w = np.asarray(sol.x)[:spec.m] * w_scale
            if self.with_ceiling or lambda_max(np.clip(w, spec.lower, spec.upper)) <= ceiling * (1 - 1e-9):
                break
            self.with_ceiling = True
        start = time.perf_counter()
        duals = self.duals(sol)
        used = float(w.sum()) + spec.fixed_sum
        return SolverOutput("clarabel", status, w, used, duals, seconds + time.perf_counter() - start, message)
