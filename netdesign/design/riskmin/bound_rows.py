"""The minorant rows of the risk lower bound: per-pair rows and aggregate rows (see :mod:`.lower_bound`).

A row is ``h(w) = const + lin @ w + sum_i a[i] tr(V^T M_i(w)^{-1} V)`` with ``M_i = L + c_i I``
(``L + mu 11^T/n`` for the pole at 0); it bounds ``sigma_pair^2 / c1`` (per-pair row) or
``sum_j p_j sigma_j^2 / c1`` (aggregate row) from below over the designs with ``lambda_2 >= ell``.
An aggregate row is built from a proven ``0 <= psi <= sqrt(F)`` and a symmetric ``X`` (in the
eigenbasis of ``L(w)``, not necessarily symmetric) with ``Z = (X P + P X^T) / 2 >= 0``:
``h = 2 tr(psi(L) Z) - tr(X P X^T)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from netdesign.design.certify import _edge_inner, _fixed_inner
from netdesign.design.spec import DesignSpec
from risk_core.minorants import Minorant, fit_minorant, prove_minorant

__all__: list[str] = []


def _pair_matrix(n: int) -> np.ndarray:
    """``E`` of shape (n, n-1): column ``j`` is ``e_{j+1} - e_j`` (0-based nodes)."""
    e = np.zeros((n, n - 1))
    idx = np.arange(n - 1)
    e[idx + 1, idx] = 1.0
    e[idx, idx] = -1.0
    return e


def _pole_family(lam: np.ndarray, ceiling: float, count: int) -> np.ndarray:
    lo = max(float(lam[1]), 1e-9 * ceiling)
    hi = max(float(lam[-1]), lo)
    return np.r_[0.0, np.geomspace(0.05 * lo, 20.0 * hi, count)] if count else np.zeros(1)


def spec_poles(lam: np.ndarray, spec: DesignSpec) -> np.ndarray:
    """The minorants' pole family for a spectrum ``lam`` of ``spec``: six poles up to 40 vehicles, three above."""
    return _pole_family(lam, spec.ceiling, 6 if spec.n <= 40 else 3)


@dataclass(frozen=True, eq=False)
class _Row:
    """One convex minorant ``h(w) = const + lin @ w + sum_i a[i] tr(V^T M_i(w)^{-1} V)``.

    ``pair >= 0``: a per-pair row (``V = e_pair``, bounds ``sigma_pair^2 / c1``); ``pair == -1``:
    an aggregate row (``V = vz``, bounds ``sum_j p_j sigma_j^2 / c1`` with ``sum p = 1``, or
    ``sum_j sigma_j^2 / c1`` for the mean objective).
    """

    pair: int
    const: float
    lin: np.ndarray
    a: np.ndarray
    vz: np.ndarray


def _edge_norms(vz: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """``|b_e^T vz|^2 = <L_e, vz vz^T>`` for every edge ``(u, v)`` of ``edges`` (shape (m, 2))."""
    if edges.size == 0:
        return np.zeros(0)
    d = vz[edges[:, 0]] - vz[edges[:, 1]]
    return np.einsum("er,er->e", d, d)


def _spectrum(spec: DesignSpec, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lam, q = np.linalg.eigh(spec.laplacian(w))
    return lam, q


def _pair_rows(spec: DesignSpec, w: np.ndarray, grid, poles: np.ndarray) -> list[_Row]:
    """One proven minorant ``psi_j <= F`` on ``(0, ceiling]`` per pair, fitted to its measure at ``w``."""
    lam, q = _spectrum(spec, w)
    if lam[-1] <= 0 or lam[1] <= 1e-12 * lam[-1]:
        return []
    e = _pair_matrix(spec.n)
    mass = (q[1:, 1:] - q[:-1, 1:]) ** 2
    rows = []
    for j in range(spec.n - 1):
        psi = fit_minorant(lam[1:], mass[j], grid, poles)
        psi = None if psi is None else prove_minorant(psi, grid)
        if psi is None:
            continue
        ee = np.outer(e[:, j], e[:, j])
        gmat = _edge_inner(spec, ee)
        rows.append(_Row(j, 2.0 * psi.b + psi.k * _fixed_inner(spec, ee), psi.k * gmat, psi.a.copy(), e[:, [j]]))
    return rows


@dataclass(frozen=True, eq=False)
class _Aggregate:
    """What every aggregate row at ``w`` shares: the spectrum, ``P`` in its eigenbasis, the proven ``psi``."""

    lam_nz: np.ndarray  # (n-1,) non-zero eigenvalues of L(w)
    q_nz: np.ndarray  # (n, n-1) their eigenvectors
    p: np.ndarray  # (n-1,) pair weights
    pr: np.ndarray  # (n-1, n-1) Q^T P Q
    pr_ev: np.ndarray  # eigenvalues of pr (ascending)
    pr_vec: np.ndarray  # its eigenvectors
    psi: Minorant
    psi_d: np.ndarray  # psi at lam_nz

    def sym_xp(self, xr: np.ndarray) -> np.ndarray:
        """``Z = sym(X P) = (X P + P X^T) / 2`` (in the eigenbasis; ``X`` need not be symmetric)."""
        return 0.5 * (xr @ self.pr + self.pr @ xr.T)

    def cost(self, xr: np.ndarray) -> float:
        """``tr(X P X^T)`` (``= tr(X^2 P)`` for symmetric ``X``)."""
        return float(np.sum((xr @ self.pr) * xr))

    def value(self, xr: np.ndarray) -> float:
        """``2 tr(psi Z) - tr(X P X^T)`` at ``w`` (the row's value at its own point)."""
        return 2.0 * float(np.sum(self.psi_d * np.diag(self.sym_xp(xr)))) - self.cost(xr)


def _aggregate_parts(spec: DesignSpec, w: np.ndarray, p: np.ndarray, grid, poles: np.ndarray,
                     lower: float) -> _Aggregate | None:
    """Fit and prove ``0 <= psi <= sqrt(F)`` on ``[lower, ceiling]`` to the measure of ``P`` at ``w``."""
    lam, q = _spectrum(spec, w)
    if lam[1] <= lower:
        return None
    lam_nz, q_nz = lam[1:], q[:, 1:]
    coords = q_nz[1:, :] - q_nz[:-1, :]  # E^T Q: pair vectors in the eigenbasis, O(n^2)
    mass = (coords**2 * p[:, None]).sum(axis=0)  # sum_j p_j (e_j^T q_k)^2
    g = np.sqrt(grid.f(lam_nz))
    psi = fit_minorant(lam_nz, mass * g, grid, poles, power=0.5, lower=lower)
    psi = None if psi is None else prove_minorant(psi, grid, power=0.5, lower=lower)
    if psi is None:
        return None
    pr = coords.T @ (p[:, None] * coords)
    pr = 0.5 * (pr + pr.T)
    ev, vec = np.linalg.eigh(pr)
    if ev[0] <= 0:
        return None
    return _Aggregate(lam_nz, q_nz, p, pr, ev, vec, psi, psi(lam_nz))


def _segment_x(agg: _Aggregate) -> np.ndarray:
    """The best ``X`` on the segment between ``psi(L) + t Pi`` and ``psi(L)`` pinched in the eigenbasis of ``P``.

    ``X1 = psi(L) + t Pi`` with the least ``t`` making ``sym(X1 P)`` PSD (exact at a KKT point of the
    weighted problem), ``X2`` = the pinching (always admissible); the objective is concave along the
    segment and the constraint convex.
    """
    ev, vec, psi_d = agg.pr_ev, agg.pr_vec, agg.psi_d
    k = psi_d.size
    ph = (vec / np.sqrt(ev)) @ vec.T
    x1 = np.diag(psi_d)
    x1 = x1 + max(0.0, -float(np.linalg.eigvalsh(ph @ agg.sym_xp(x1) @ ph)[0])) * np.eye(k)
    x2 = (vec * np.einsum("ki,k,ki->i", vec, psi_d, vec)) @ vec.T
    h0, h1, hm = agg.value(x2), agg.value(x1), agg.value(0.5 * (x1 + x2))
    curv = 2.0 * (h0 + h1 - 2.0 * hm)  # h(theta) = h0 + slope theta + curv theta^2 / 2, curv <= 0
    slope = h1 - h0 - 0.5 * curv
    theta = 1.0 if curv >= 0 else float(np.clip(-slope / curv, 0.0, 1.0))
    values = {0.0: h0, 1.0: h1}  # the quadratic's maximiser, checked against both ends (rounding)
    values.setdefault(theta, agg.value(x2 + theta * (x1 - x2)))
    theta = max(values, key=values.__getitem__)
    return x2 + theta * (x1 - x2)


def _row_from_x(spec: DesignSpec, agg: _Aggregate, xr: np.ndarray) -> _Row | None:
    """The aggregate row of ``X = Q xr Q^T``, with ``X`` raised by ``delta Pi`` until ``sym(X P)`` is PSD in floating point.

    ``(psi(L) - X) P (psi(L) - X)^T >= 0`` for *every* ``X`` (symmetric or not), so
    ``tr(psi^2 P) >= 2 tr(psi Z) - tr(X P X^T)`` with ``Z = (X P + P X^T) / 2``. Only the positive part
    of ``Z`` is kept (dropping PSD parts of ``Z`` lowers the row: still valid).
    """
    for _ in range(5):
        zev, zvec = np.linalg.eigh(agg.sym_xp(xr))
        if zev[0] >= 0:
            break
        xr = xr + (-2.0 * float(zev[0]) / float(agg.pr_ev[0]) + 1e-300) * np.eye(xr.shape[0])
    else:
        return None
    psi, q_nz = agg.psi, agg.q_nz
    keep = zev > 1e-12 * zev[-1]
    vr = zvec[:, keep] * np.sqrt(zev[keep])
    vz = q_nz @ vr  # Z = vz vz^T, orthogonal to 1
    # tr(X P X^T) = tr(xr pr xr^T) in the eigenbasis; <L_e, Z> = |b_e^T vz|^2, O(m n)
    const = 2.0 * psi.b * float(np.sum(vr * vr)) - agg.cost(xr)
    const += 2.0 * psi.k * _edge_norms(vz, spec.fixed_edges) @ spec.fixed_weights
    return _Row(-1, const, 2.0 * psi.k * _edge_norms(vz, spec.edges), 2.0 * psi.a, vz)


def _aggregate_row(spec: DesignSpec, w: np.ndarray, p: np.ndarray, grid, poles: np.ndarray,
                   lower: float) -> _Row | None:
    """The aggregate minorant of ``tr(F(L) P)``, ``P = E diag(p) E^T``, at ``w`` with the segment ``X``."""
    agg = _aggregate_parts(spec, w, p, grid, poles, lower)
    return None if agg is None else _row_from_x(spec, agg, _segment_x(agg))
