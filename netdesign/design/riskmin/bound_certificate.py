r"""The weak-duality certificate of the risk lower bound (module notes of :mod:`.lower_bound`).

For rows ``h_r(w) = const_r + lin_r @ w + sum_i a_ri tr(V_r^T M_i(w)^{-1} V_r)`` and any ``U``,
``tr(V^T M^{-1} V) >= 2 tr(U^T V) - tr(U^T M U)``; with ``U = M_i(w_at)^{-1} V`` this is the tangent
at ``w_at``. Every ``M_i = L + S_i`` (``S_i = c_i I``, or ``mu 11^T / n`` for the pole at 0) commutes
with ``L``, so in the eigenbasis ``L(w_at) = Q diag(lam) Q^T`` the tangent costs one
eigendecomposition and a few ``O(n^2 r)`` products per row (no inverse):
``2 tr(U^T V) = 2 sum_k d_k (Z_r)_kk``, ``tr(U^T S U) = sum_k s_k d_k^2 (Z_r)_kk`` and
``U U^T = Q (Z_r o d d^T) Q^T`` with ``d_k = 1 / (lam_k + s_k)``, ``Z_r = Q^T V V^T Q``.
The exact minimum of the resulting affine function over the box and budget is the bound.

Where the ceiling binds at ``w_at``, the multiplier ``Y >= 0`` of ``<Y, C I - L(w)> >= 0`` matters:
``Y = gamma Q_t Q_t^T`` on the eigenspace at the ceiling (a scalar search), and
``Y = U S U^T`` on the top :data:`CEILING_MODES` eigenvectors with ``S >= 0`` from one small SDP (the
dual of the box-and-budget LP, :func:`best_ceiling`). A cluster of eigenvalues at the ceiling needs the
matrix ``S``: band:25:6 at budget 75 and ceiling 3 has six eigenvalues at 3, and the scalar multiplier
leaves a 20 % gap that the matrix closes to 0.03 % (0.02 % on band:10:4 to band:16:5 with
binding ceilings, from 13-19 %). The SDP only proposes ``S``: its PSD part is
re-certified by the exact minimum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.optimize

from netdesign.design.certify import _edge_inner, _fixed_inner, _min_over_nu
from netdesign.design.riskmin.bound_rows import _Row
from netdesign.design.solvers import solve_clarabel_quietly
from netdesign.design.spec import DesignSpec

__all__ = ["VALUE_RTOL", "certified_sigma"]

#: Relative safety factor on certified values (floating-point evaluation of a certificate).
VALUE_RTOL = 1e-9


def certified_sigma(c1: float, g: float) -> float:
    """The worst-pair sigma a certified variance bound ``g`` (units of ``c1``) gives: ``sqrt(c1 g (1 - VALUE_RTOL))``,
    0.0 where ``g <= 0``."""
    return math.sqrt(c1 * g * (1 - VALUE_RTOL)) if g > 0 else 0.0

#: The ceiling multiplier ``Y = U S U^T`` of :func:`best_ceiling` lives on at most this many top
#: eigenvectors, fewer where ``m k^2`` would exceed :data:`_CEILING_ENTRIES` (the SDP's constraint
#: matrix), never fewer than the cluster at the ceiling. The SDP's time grows like ``k^3``: band:80:4 at
#: ceiling 12 takes 3 s a solve with 40 modes for the same bound as with 24 (0.5 s); band:25:6 needs all 24.
CEILING_MODES = 24
_CEILING_ENTRIES = 2e6
#: ``L(w_at)`` is at the ceiling when ``lambda_n >= (1 - _AT_CEILING_RTOL) C``.
_AT_CEILING_RTOL = 1e-5


def _shifted(n: int, c: float, mu: float) -> np.ndarray:
    """``M_i - L``: ``c I``, or ``mu 11^T / n`` for the pole at 0."""
    return np.full((n, n), mu / n) if c == 0 else c * np.eye(n)


def _shift_diag(lam: np.ndarray, q: np.ndarray, c: float, mu: float) -> np.ndarray:
    """The eigenvalues of ``S_i`` on the eigenvectors ``q`` of ``L``: ``c``, or ``mu`` on the constant mode only."""
    if c != 0:
        return np.full(lam.size, float(c))
    s = np.zeros(lam.size)
    s[int(np.argmax(np.abs(q.sum(axis=0))))] = mu  # the mode along 1 (L 1 = 0)
    return s


def _row_values(spec: DesignSpec, w: np.ndarray, rows: list[_Row], poles: np.ndarray, mu: float) -> np.ndarray:
    """Every row's value at ``w`` (one eigendecomposition of ``L(w)``)."""
    lam, q = np.linalg.eigh(spec.laplacian(w))
    out = []
    for r in rows:
        val = r.const + float(r.lin @ w)
        zdiag = np.sum((q.T @ r.vz) ** 2, axis=1)
        for i in np.flatnonzero(r.a > 0):
            val += r.a[i] * float(np.sum(zdiag / (lam + _shift_diag(lam, q, poles[i], mu))))
        out.append(val)
    return np.array(out)


def _tangent(spec: DesignSpec, rows: list[_Row], poles: np.ndarray, mu: float, pi: np.ndarray,
             w_at: np.ndarray, eig: tuple[np.ndarray, np.ndarray] | None = None
             ) -> tuple[float, np.ndarray, np.ndarray]:
    """``(alpha, K, g)`` with ``sum_r pi_r h_r(w) >= alpha + <L(w), K> + g @ w`` for every ``w`` (tangent at ``w_at``).

    ``<L(w), K>`` includes the fixed edges; ``eig``: the eigendecomposition of ``L(w_at)`` if known.
    """
    lam, q = np.linalg.eigh(spec.laplacian(w_at)) if eig is None else eig
    n = spec.n
    kr = np.zeros((n, n))  # K in the eigenbasis
    lin = np.zeros(spec.m)
    alpha = 0.0
    for r, wt in zip(rows, pi):
        alpha += wt * r.const
        lin += wt * r.lin
        use = np.flatnonzero((r.a > 0) & (wt > 0))
        if use.size == 0:
            continue
        vr = q.T @ r.vz
        zr = vr @ vr.T
        zdiag = np.diag(zr)
        dd = np.zeros((n, n))
        for i in use:
            s = _shift_diag(lam, q, poles[i], mu)
            d = 1.0 / (lam + s)
            coef = wt * r.a[i]
            alpha += coef * (2.0 * float(zdiag @ d) - float(zdiag @ (s * d * d)))
            dd += coef * np.outer(d, d)
        kr -= zr * dd
    return alpha, q @ kr @ q.T, lin


def _min_affine(spec: DesignSpec, budget: float, tangent: tuple[float, np.ndarray, np.ndarray], y: np.ndarray | None,
                zl: np.ndarray | None, ell: float, mu: float) -> float:
    """Exact minimum of the tangent minus ``<Y, ceiling I - L> + <Z_l, L + mu 11^T/n - ell I>`` over box and budget."""
    alpha, kmat, lin = tangent
    g = kmat.copy()
    const = alpha
    if y is not None:
        g += y
        const -= spec.ceiling * float(np.trace(y))
    if zl is not None:
        g -= zl
        const += -mu * float(zl.sum()) / spec.n + ell * float(np.trace(zl))
    const += _fixed_inner(spec, g)
    if spec.m:
        ge = _edge_inner(spec, g) + lin
        const -= _min_over_nu(-ge, spec.lower, spec.implied_upper(budget), budget - spec.fixed_sum)
    return const


def _certified(spec: DesignSpec, budget: float, rows: list[_Row], poles: np.ndarray, mu: float, pi: np.ndarray,
               w_at: np.ndarray, y: np.ndarray | None, zl: np.ndarray | None = None, ell: float = 0.0) -> float:
    """The weak-duality bound of the module notes, for row weights ``pi`` (valid for any ``pi``, ``w_at``, ``Y``)."""
    tangent = _tangent(spec, rows, poles, mu, pi, w_at)
    best = _min_affine(spec, budget, tangent, None, None, ell, mu)
    if y is not None or zl is not None:
        best = max(best, _min_affine(spec, budget, tangent, y, zl, ell, mu))
    return best


def _certified_at(spec: DesignSpec, budget: float, rows: list[_Row], poles: np.ndarray, mu: float,
                  w_at: np.ndarray, pi: np.ndarray | None = None, *, barrier_dual: bool = False) -> float:
    """The bound of the rows tangent at ``w_at`` (weights ``pi``, default equal), with the ceiling multiplier of
    :func:`best_ceiling` (``barrier_dual``: also the log-det barrier's, :mod:`.bound_ceiling`)."""
    lam, q = np.linalg.eigh(spec.laplacian(w_at))
    pi = np.ones(len(rows)) / len(rows) if pi is None else pi
    tangent = _tangent(spec, rows, poles, mu, pi, w_at, (lam, q))
    return best_ceiling(spec, budget, tangent, lam, q, mu, barrier_dual=barrier_dual)


def best_ceiling(spec: DesignSpec, budget: float, tangent: tuple, lam: np.ndarray, q: np.ndarray, mu: float,
                 *, barrier_dual: bool = False) -> float:
    """Exact minimum of ``tangent`` over box and budget, with the best ceiling multiplier found (module notes).

    ``lam, q``: the eigendecomposition of ``L`` at the tangent's point. Where ``lambda_n`` is at the ceiling
    there, the better of ``gamma Q_t Q_t^T`` (:func:`best_over_gamma`) and ``U S U^T`` (:func:`_ceiling_matrix`);
    ``barrier_dual`` and ``lambda_n < C``: ``Y = gamma (C I - L)^{-1}`` on ``1``-perp (the multiplier of the
    log-det barrier, :mod:`.bound_ceiling`), ``gamma`` by the same search. Every value is a certified bound
    (any ``Y >= 0`` is valid).
    """
    best = _min_affine(spec, budget, tangent, None, None, 0.0, mu)
    if spec.m == 0:
        return best
    scale = float(np.abs(_edge_inner(spec, tangent[1]) + tangent[2]).max()) or 1.0
    if barrier_dual and lam[-1] < spec.ceiling and np.isfinite(spec.ceiling):
        res = (q[:, 1:] / (spec.ceiling - lam[1:])) @ q[:, 1:].T
        res /= float(np.abs(_edge_inner(spec, res)).max()) or 1.0
        best = max(best, best_over_gamma(spec, budget, tangent, res, scale, mu))
    if lam[-1] < spec.ceiling * (1 - _AT_CEILING_RTOL):
        return best
    top = q[:, lam >= spec.ceiling * (1 - _AT_CEILING_RTOL)]
    best = max(best, best_over_gamma(spec, budget, tangent, top @ top.T, scale, mu))
    k = max(min(CEILING_MODES, int(math.sqrt(_CEILING_ENTRIES / spec.m))), top.shape[1])
    u = q[:, max(1, lam.size - k):]
    s = _ceiling_matrix(spec, budget, tangent, u)
    if s is not None:
        best = max(best, _min_affine(spec, budget, tangent, u @ s @ u.T, None, 0.0, mu))
    return best


def _ceiling_matrix(spec: DesignSpec, budget: float, tangent: tuple, u: np.ndarray) -> np.ndarray | None:
    """The PSD part of the ``S`` that maximises the minimum of ``tangent`` with ``Y = U S U^T`` (one SDP; None if it fails).

    The minimum over ``lower <= w <= upper``, ``sum w <= room`` of ``c(S)^T w`` is, by LP duality,
    ``max lower^T a - upper^T b - room nu`` over ``a, b, nu >= 0`` with ``a - b - nu 1 = c(S)``, and
    ``c_e(S) = c_e + (U^T b_e)^T S (U^T b_e)`` is linear in ``S``.
    """
    _, kmat, lin = tangent
    k = u.shape[1]
    ue = u[spec.edges[:, 0]] - u[spec.edges[:, 1]]
    gram = np.einsum("ei,ej->eij", ue, ue).reshape(spec.m, k * k)
    fixed = np.zeros((k, k))
    if spec.fixed_edges.size:
        uf = u[spec.fixed_edges[:, 0]] - u[spec.fixed_edges[:, 1]]
        fixed = (uf * spec.fixed_weights[:, None]).T @ uf
    ge = _edge_inner(spec, kmat) + lin
    scale = float(np.abs(ge).max()) or 1.0
    c = ge / scale
    s = cp.Variable((k, k), PSD=True)
    a = cp.Variable(spec.m, nonneg=True)
    b = cp.Variable(spec.m, nonneg=True)
    nu = cp.Variable(nonneg=True)
    lower, upper = spec.lower, spec.implied_upper(budget)
    objective = (cp.trace(s @ (fixed - spec.ceiling * np.eye(k))) + lower @ a - upper @ b
                 - (budget - spec.fixed_sum) * nu)
    prob = cp.Problem(cp.Maximize(objective), [a - b - nu == c + gram @ cp.vec(s, order="C")])
    if not solve_clarabel_quietly(prob) or s.value is None:
        return None
    sym = 0.5 * (s.value + s.value.T)
    ev, vec = np.linalg.eigh(sym)
    return (vec * np.clip(ev, 0.0, None)) @ vec.T * scale


def best_over_gamma(spec: DesignSpec, budget: float, tangent: tuple, proj: np.ndarray, scale: float,
                    mu: float) -> float:
    """``max over gamma >= 0`` of the exact minimum of ``tangent`` with the ceiling multiplier ``gamma proj``.

    The minimum is concave in ``gamma``: a log grid over ``scale * [1e-6, 1e3]``, then a bounded
    refinement around the best node. Every value is a certified bound (any ``gamma >= 0`` is valid).
    """
    def bound(gamma: float) -> float:
        return _min_affine(spec, budget, tangent, gamma * proj, None, 0.0, mu)

    gammas = np.r_[0.0, np.geomspace(1e-6, 1e3, 46)] * scale
    vals = np.array([bound(g) for g in gammas])
    i = int(np.argmax(vals))
    lo, hi = gammas[max(i - 1, 0)], gammas[min(i + 1, gammas.size - 1)]
    res = scipy.optimize.minimize_scalar(lambda g: -bound(g), bounds=(lo, hi), method="bounded",
                                         options={"xatol": 1e-10 * max(hi, 1e-300)})
    return max(float(vals[i]), -float(res.fun))


@dataclass(frozen=True, eq=False)
class _Setup:
    """The reference design and what every round shares."""

    objective: str
    c1: float
    grid: object
    poles: np.ndarray
    s: float
    f_scale: float
    ref: np.ndarray
    ref_obj: float
    feasible_ref: bool
    ell: float
    split: float

    def to_value(self, g: float) -> float:
        if self.objective == "worst":
            return certified_sigma(self.c1, float(g))
        g = float(g) * (1 - VALUE_RTOL)
        return self.c1 * g if g > 0 else 0.0

    def reference_value(self) -> float:
        return math.sqrt(self.c1 * self.ref_obj) if self.objective == "worst" else self.c1 * self.ref_obj
