r"""Chordal sparsity: maximal cliques, and partial matrices whose clique blocks are PSD.

Why partial matrices are enough for a dual bound
------------------------------------------------
Let ``E`` be a chordal sparsity pattern (diagonal included) with maximal cliques
``C_1, ..., C_p``. A PSD matrix ``S`` supported on ``E`` is a sum
``S = sum_c T_c^T S_c T_c`` of PSD matrices on the cliques (Agler et al., 1988; see
Vandenberghe and Andersen, *Chordal Graphs and Semidefinite Optimization*, 2015,
Thm. 9.2). Hence, for any symmetric ``Z`` given only on ``E`` whose clique blocks
``Z[C_c, C_c]`` are PSD,

.. math:: \langle Z, S\rangle = \sum_c \langle Z[C_c, C_c], S_c\rangle \ge 0 .

This is all a Lagrangian bound needs from a multiplier of ``S(w) \succeq 0``: ``Z``
never has to be completed to a PSD ``n x n`` matrix (which is exactly what fails to
working accuracy when the optimal multiplier is singular). The certificate
(:mod:`netdesign.design.certify`) finds the cliques itself with
:func:`maximal_cliques` and shifts ``Z`` by ``max(0, -min_c lambda_min(Z[C_c, C_c]))
I``, so the bound is valid for any partial matrix, exact or not.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["clique_lambda_min", "clique_psd_part", "elimination_cliques", "maximal_cliques"]


def maximal_cliques(pattern: sp.spmatrix) -> list[np.ndarray] | None:
    """The maximal cliques of a chordal sparsity pattern, or ``None`` if it is not chordal.

    Maximum cardinality search (Tarjan and Yannakakis, 1984) orders the vertices; its
    reverse is a perfect elimination ordering exactly when the graph is chordal, which
    is checked (every vertex's later neighbours, less the first of them, are later
    neighbours of that first one). The cliques are each vertex with its later
    neighbours, less those contained in a child's.

    Parameters
    ----------
    pattern : scipy.sparse matrix, shape (k, k)
        Structurally symmetric; its nonzeros (diagonal ignored) are the edges.

    Returns
    -------
    list of ndarray of int (sorted vertex indices), or None

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> path = sp.diags([1.0, 1.0], [-1, 1], shape=(4, 4))
    >>> sorted(c.tolist() for c in maximal_cliques(path))
    [[0, 1], [1, 2], [2, 3]]
    >>> cycle = path + sp.coo_matrix(([1, 1], ([0, 3], [3, 0])), shape=(4, 4))
    >>> maximal_cliques(cycle) is None
    True
    """
    pat = sp.csr_matrix(pattern)
    k = pat.shape[0]
    indptr, indices = pat.indptr, pat.indices
    weight = np.zeros(k, dtype=int)
    numbered = np.zeros(k, dtype=bool)
    buckets: list[set[int]] = [set(range(k))]
    order: list[int] = []
    top = 0
    for _ in range(k):
        while not buckets[top]:
            top -= 1
        v = buckets[top].pop()
        numbered[v] = True
        order.append(v)
        for u in indices[indptr[v]:indptr[v + 1]]:
            if u != v and not numbered[u]:
                buckets[weight[u]].discard(u)
                weight[u] += 1
                if weight[u] == len(buckets):
                    buckets.append(set())
                buckets[weight[u]].add(u)
        top = min(top + 1, len(buckets) - 1)
    peo = order[::-1]
    pos = np.empty(k, dtype=int)
    pos[peo] = np.arange(k)
    later = []
    for v in peo:
        nb = indices[indptr[v]:indptr[v + 1]]
        later.append({int(u) for u in nb if pos[u] > pos[v]})
    keep = np.ones(k, dtype=bool)
    for i, rest in enumerate(later):
        if not rest:
            continue
        first = min(rest, key=lambda u: pos[u])
        parent = later[pos[first]]
        if not rest - {first} <= parent:
            return None
        if len(parent) == len(rest) - 1:  # the parent's clique is inside this one
            keep[pos[first]] = False
    return [np.array(sorted(later[i] | {v})) for i, v in enumerate(peo) if keep[i]]


def elimination_cliques(pattern: sp.spmatrix) -> list[np.ndarray]:
    """Cliques of a chordal extension of ``pattern`` by minimum-degree elimination.

    The elimination game: repeatedly remove a vertex of least degree and join its
    neighbours; each vertex with its neighbours at removal is a clique of the filled
    (chordal) graph, and every maximal clique is among them. An estimate of what a
    chordal decomposition costs (sizes within ~10 % of Clarabel's AMD-based cliques on
    band candidates); not used by any certificate.
    """
    import heapq

    pat = sp.csr_matrix(pattern)
    adj = [set(pat.indices[pat.indptr[i]:pat.indptr[i + 1]].tolist()) - {i} for i in range(pat.shape[0])]
    heap = [(len(a), i) for i, a in enumerate(adj)]
    heapq.heapify(heap)
    done = np.zeros(len(adj), dtype=bool)
    order, neighbours = [], []
    while heap:
        degree, v = heapq.heappop(heap)
        if done[v] or degree != len(adj[v]):
            continue  # a stale entry
        done[v] = True
        nb = adj[v]
        order.append(v)
        neighbours.append(nb)
        for u in nb:
            adj[u].discard(v)
            adj[u].update(nb - {u})
            heapq.heappush(heap, (len(adj[u]), u))
        adj[v] = set()
    rank = np.empty(len(adj), dtype=int)
    rank[order] = np.arange(len(order))
    keep = np.ones(len(order), dtype=bool)
    for nb in neighbours:
        if nb:
            parent = rank[min(nb, key=lambda u: rank[u])]
            if len(neighbours[parent]) == len(nb) - 1:  # the parent's clique is inside this one
                keep[parent] = False
    return [np.array(sorted(nb | {v})) for v, nb, k in zip(order, neighbours, keep) if k]


def clique_lambda_min(mat: sp.spmatrix, cliques: list[np.ndarray]) -> float:
    """``min_c lambda_min(mat[C_c, C_c])`` over the cliques (``inf`` without cliques)."""
    csr = sp.csr_matrix(mat)
    low = np.inf
    for c in cliques:
        block = csr[c][:, c].toarray()
        low = min(low, float(np.linalg.eigvalsh(0.5 * (block + block.T))[0]))
    return low


def clique_psd_part(mat: sp.spmatrix, cliques: list[np.ndarray]) -> sp.csr_matrix:
    """``mat`` plus a small PSD correction on each clique, so that every clique block is PSD.

    The cliques are visited in turn and the negative part of the current block is
    removed (``B <- B - V_- Lambda_- V_-^T``). Each correction is PSD and supported on
    its clique, so it adds a PSD principal block to every other clique block: blocks
    already visited stay PSD, and after one pass all are (to rounding). Much cheaper
    in a Lagrangian bound than a uniform shift: it moves only the few directions in
    which the solver's multiplier is slightly indefinite.
    """
    out = sp.lil_matrix(sp.csr_matrix(mat, dtype=float))
    for c in cliques:
        block = out[np.ix_(c, c)].toarray()
        block = 0.5 * (block + block.T)
        lam, vec = np.linalg.eigh(block)
        neg = lam < 0
        if neg.any():
            out[np.ix_(c, c)] = block - (vec[:, neg] * lam[neg]) @ vec[:, neg].T
    return out.tocsr()
