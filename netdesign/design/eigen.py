"""Sparse incidence and Laplacian builders of the design layer, and the certified extreme eigenvalues.

The certified ``lambda_2`` / ``lambda_n`` enclosures live in :mod:`risk_core.extreme_eigenvalues` (model
numerics, also used by the sparse exact risk); their names are re-exported here unchanged.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from risk_core.extreme_eigenvalues import (
    DENSE_EIG_MAX_N,
    CertifiedSpectrum,
    certified_extremes,
    gershgorin_max,
    inertia_below,
    lowest_on_complement,
)

__all__ = ["DENSE_EIG_MAX_N", "CertifiedSpectrum", "certified_extremes", "gershgorin_max", "inertia_below",
           "incidence_matrix", "lowest_on_complement", "sparse_laplacian"]


def incidence_matrix(n: int, edges: np.ndarray) -> sp.csc_matrix:
    """Signed incidence matrix, shape (n, m): column e is ``e_u - e_v`` for edge ``(u, v)``."""
    e = np.asarray(edges, dtype=int).reshape(-1, 2)
    m = e.shape[0]
    cols = np.r_[np.arange(m), np.arange(m)]
    return sp.csc_matrix((np.r_[np.ones(m), -np.ones(m)], (np.r_[e[:, 0], e[:, 1]], cols)), shape=(n, m))


def sparse_laplacian(n: int, edges: np.ndarray, weights: np.ndarray) -> sp.csr_matrix:
    """Sparse Laplacian of weighted edges (duplicates summed)."""
    e = np.asarray(edges, dtype=int).reshape(-1, 2)
    w = np.asarray(weights, dtype=float)
    u, v = e[:, 0], e[:, 1]
    return sp.csr_matrix((np.concatenate([-w, -w, w, w]), (np.concatenate([u, v, u, v]), np.concatenate([v, u, u, v]))),
                         shape=(n, n))
