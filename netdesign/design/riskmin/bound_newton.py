r"""Projected Newton minimisation of one convex row of the risk lower bound (issue 14, the bound at scale).

A row (:class:`.bound_rows._Row`)

.. math:: h(w) = \mathrm{const} + g^\top w + \sum_i a_i \operatorname{tr}\bigl(Z M_i(w)^{-1}\bigr),
          \qquad Z = V V^\top \succeq 0,\quad M_i = L(w) + S_i,

is convex and smooth where ``lambda_2 > 0``. Its tangent at any ``w_bar`` (connected) is below it,
so the certificate ``h(w_bar) + min over the polytope of grad h(w_bar)^T (w - w_bar)`` (the
Frank-Wolfe gap form of :func:`.bound_certificate._certified_at`) is valid at *every* ``w_bar`` and
tight at the row's minimiser. At ``n = 1000`` (``m = 4985``) the tangent loses about ``m`` times the
relative stationarity residual of ``h`` at ``w_bar``, so ``w_bar`` must minimise ``h`` to about
``1e-7``: a second-order method. In the eigenbasis ``L(w) = Q diag(lam) Q^T``, with
``d_i = 1 / (lam + s_i)`` and ``Z_q = Q^T Z Q``,

.. math:: \partial_e h = g_e - \sum_i a_i\, b_e^\top N_i b_e,\qquad
          \partial_e \partial_f h = 2 \sum_i a_i\, (b_e^\top M_i^{-1} b_f)(b_e^\top N_i b_f),
          \qquad N_i = Q (Z_q \circ d_i d_i^\top) Q^T

(``b_e`` the incidence vector of edge ``e``): one eigendecomposition, three ``n x n`` products per
pole and ``O(m^2)`` gathers per Hessian; the ``m x m`` Newton system costs ``m^3 / 3``.

Each step fixes the edges at a bound whose reduced gradient pushes them outward (the active set),
solves the Newton system on the others with the budget as an equality when it binds (its multiplier
is the budget price ``nu``), and searches along the projection of the Newton point onto the box and
budget (Bertsekas' projected Newton) with an Armijo rule; points above the eigenvalue ceiling or
below ``lambda_2 > 0`` are refused. The minimiser only *proposes* ``w_bar``: the bound is the
certificate computed there in numpy (:func:`.bound_certificate._certified_at`).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg
import scipy.sparse

from netdesign.design.certify import _min_over_nu
from netdesign.design.riskmin.bound_certificate import _shift_diag
from netdesign.design.riskmin.bound_rows import _Row
from netdesign.design.spec import DesignSpec

__all__: list[str] = []

#: Largest number of free edges for the dense ``m x m`` Hessian (``8 m^2`` bytes each for it and its factor).
NEWTON_MAX_M = 12_000
#: Hessians (fresh Newton steps) at most.
MAX_STEPS = 12
#: Stop when the Frank-Wolfe gap (what the tangent loses) is below this fraction of ``h``.
GAP_RTOL = 1e-6
#: Steps taken with one Hessian (the lazy Newton method: a Hessian and its factor cost about six evaluations
#: at ``n = 1000``) ...
_REUSE = 2
#: ... and further steps with it while the gap falls by at least this factor per step ...
_CHORD_RATE = 0.3
#: ... and only below this relative gap (near the minimiser, where the Hessian changes little).
_CHORD_FROM = 0.05
#: Edges per block of the Hessian assembly (bounds the temporaries to ``2 x 8 x block x m`` bytes).
_BLOCK = 512


def _pole_terms(row: _Row, lam: np.ndarray, q: np.ndarray, poles: np.ndarray, mu: float
                ) -> tuple[np.ndarray, list[tuple[float, np.ndarray]]]:
    """``Z_q = Q^T Z Q`` and the (coefficient, ``d_i``) of every pole used by the row."""
    vr = q.T @ row.vz
    zq = vr @ vr.T
    terms = [(float(row.a[i]), 1.0 / (lam + _shift_diag(lam, q, poles[i], mu))) for i in np.flatnonzero(row.a > 0)]
    return zq, terms


def row_value_gradient(spec: DesignSpec, row: _Row, poles: np.ndarray, mu: float, w: np.ndarray,
                       eig: tuple[np.ndarray, np.ndarray]) -> tuple[float, np.ndarray]:
    """``h(w)`` and ``grad h(w)`` (shape ``(m,)``) of one row, from the eigendecomposition ``eig`` of ``L(w)``."""
    lam, q = eig
    zq, terms = _pole_terms(row, lam, q, poles, mu)
    zdiag = np.diag(zq)
    value = row.const + float(row.lin @ w)
    dd = np.zeros_like(zq)
    for a, d in terms:
        value += a * float(zdiag @ d)
        dd += a * np.outer(d, d)
    y = q @ (zq * dd)  # K = Y Q^T: only its entries on the edges are needed, O(m n)
    u, v = spec.edges[:, 0], spec.edges[:, 1]
    k_uv = np.einsum("ek,ek->e", y[u], q[v])
    k_diag = np.einsum("ik,ik->i", y, q)
    return value, row.lin - (k_diag[u] + k_diag[v] - 2.0 * k_uv)


def _incidence_t(spec: DesignSpec) -> scipy.sparse.csr_matrix:
    """``B^T`` (shape ``(m, n)``, sparse): row ``e`` is ``b_e^T = e_u^T - e_v^T``."""
    m, idx = spec.m, np.arange(spec.m)
    rows, cols = np.r_[idx, idx], np.r_[spec.edges[:, 0], spec.edges[:, 1]]
    return scipy.sparse.csr_matrix((np.r_[np.ones(m), -np.ones(m)], (rows, cols)), shape=(m, spec.n))


def row_hessian(spec: DesignSpec, row: _Row, poles: np.ndarray, mu: float, eig: tuple[np.ndarray, np.ndarray]
                ) -> np.ndarray:
    """The Hessian ``d^2 h / dw_e dw_f`` (shape ``(m, m)``) of one row (module notes)."""
    lam, q = eig
    zq, terms = _pole_terms(row, lam, q, poles, mu)
    m = spec.m
    bt = _incidence_t(spec)
    hess = np.zeros((m, m))
    for a, d in terms:
        minv_b = (bt @ ((q * d) @ q.T)).T  # M_i^{-1} B (symmetric M_i), shape (n, m)
        n_b = (bt @ ((q @ (zq * np.outer(d, d))) @ q.T)).T  # N_i B
        for s in range(0, m, _BLOCK):  # the upper triangle by blocks of rows (f >= the block's first edge)
            blk = slice(s, min(s + _BLOCK, m))
            r_blk = bt[blk] @ minv_b[:, s:]  # b_e^T M^{-1} b_f for e in the block
            r_blk *= bt[blk] @ n_b[:, s:]
            r_blk *= 2.0 * a
            hess[blk, s:] += r_blk
    for s in range(0, m, _BLOCK):  # mirror in place (no m x m temporaries: 800 MB each at n = 2000)
        e = min(s + _BLOCK, m)
        hess[e:, s:e] = hess[s:e, e:].T
        diag = hess[s:e, s:e]
        hess[s:e, s:e] = np.triu(diag) + np.triu(diag, 1).T
    return hess


def _project(y: np.ndarray, lo: np.ndarray, hi: np.ndarray, room: float) -> np.ndarray:
    """Euclidean projection of ``y`` onto ``{lo <= w <= hi, sum w <= room}`` (bisection on the shift)."""
    w = np.clip(y, lo, hi)
    if w.sum() <= room:
        return w
    a, b = 0.0, float(np.max(y - lo))
    for _ in range(200):
        t = 0.5 * (a + b)
        if np.clip(y - t, lo, hi).sum() > room:
            a = t
        else:
            b = t
        if b - a <= 1e-15 * max(1.0, abs(b)):
            break
    return np.clip(y - b, lo, hi)


def frank_wolfe_gap(spec: DesignSpec, budget: float, grad: np.ndarray, w: np.ndarray) -> float:
    """``grad @ w - min over the box and budget of grad @ v``: what the tangent at ``w`` loses against ``h(w)``."""
    return float(grad @ w) + _min_over_nu(-grad, spec.lower, spec.implied_upper(budget), budget - spec.fixed_sum)


class _Factor:
    """The free edges' Hessian, Jacobi-scaled (``S = D^-1/2 H D^-1/2``), and its Cholesky factor in single precision
    (half the time of double at ``m = 5000``), solves refined in double against ``S`` (at most six times, to a
    residual of ``1e-13``); double precision
    when the single-precision factorisation fails."""

    def __init__(self, hess: np.ndarray, free: np.ndarray) -> None:
        s = hess[np.ix_(free, free)]
        diag = np.diag(s).copy()
        if not np.all(diag > 0):
            raise np.linalg.LinAlgError("Hessian diagonal not positive")
        self.scale = 1.0 / np.sqrt(diag)
        s *= self.scale[:, None]
        s *= self.scale[None, :]
        self.s = s
        try:
            self.chol = scipy.linalg.cho_factor(s.astype(np.float32), overwrite_a=True, check_finite=False)
            self.refine = 6
        except np.linalg.LinAlgError:
            shifted = s + 1e-12 * np.eye(s.shape[0])
            self.chol = scipy.linalg.cho_factor(shifted, overwrite_a=True, check_finite=False)
            self.refine = 0

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """``H_ff^{-1} rhs`` (columns of ``rhs``)."""
        b = rhs * self.scale[:, None]
        dtype = self.chol[0].dtype
        y = scipy.linalg.cho_solve(self.chol, b.astype(dtype), check_finite=False).astype(float)
        for _ in range(self.refine):
            r = b - self.s @ y
            if np.abs(r).max() <= 1e-13 * np.abs(b).max():
                break
            y += scipy.linalg.cho_solve(self.chol, r.astype(dtype), check_finite=False)
        return y * self.scale[:, None]


def _factor(hess: np.ndarray, free: np.ndarray) -> _Factor | None:
    """The factorisation of the Hessian on the free edges, or None if it is not definite."""
    try:
        return _Factor(hess, free)
    except np.linalg.LinAlgError:
        return None


def _newton_direction(grad: np.ndarray, factor: _Factor, free: np.ndarray, budget_active: bool
                      ) -> tuple[np.ndarray, float]:
    """The Newton step on the free edges (the budget as an equality when active) and the budget price ``nu``."""
    d = np.zeros(grad.size)
    sol = factor.solve(np.column_stack([grad[free], np.ones(int(free.sum()))]))
    nu = 0.0
    if budget_active:
        nu = -float(sol[:, 0].sum()) / float(sol[:, 1].sum())
    d[free] = -(sol[:, 0] + nu * sol[:, 1])
    return d, nu


def _line_search(evaluate, w: np.ndarray, d: np.ndarray, value: float, grad: np.ndarray, lo: np.ndarray,
                 hi: np.ndarray, room: float) -> tuple | None:
    """Armijo search along the projection of ``w + t d`` (``t = 1, 1/2, ...``): the new point and its evaluation."""
    step = 1.0
    for _ in range(30):
        trial = _project(w + step * d, lo, hi, room)
        got = evaluate(trial)
        if got is not None and got[0] <= value + 1e-4 * float(grad @ (trial - w)):
            return trial, got
        step *= 0.5
    return None


def minimise_row(spec: DesignSpec, budget: float, row: _Row, poles: np.ndarray, mu: float, w_start: np.ndarray,
                 *, deadline: float = float("inf"), max_steps: int = MAX_STEPS) -> tuple[np.ndarray, list[float]]:
    """A minimiser of the convex row ``h`` over the box, budget and ceiling, from ``w_start`` (projected Newton).

    Returns the best point found and the relative Frank-Wolfe gap at each iterate (the tangent's loss
    there over ``h``). Each Hessian serves ``_REUSE`` steps, and more while the gap falls by
    ``_CHORD_RATE`` per step near the minimiser (such a step costs one evaluation and, when the free
    edges change, one factorisation, instead of a Hessian). Only proposes a point: the bound is
    certified at it by the caller.

    Examples
    --------
    >>> from netdesign.design.riskmin.bound_certificate import _certified_at
    >>> from netdesign.design.riskmin.bound_rows import _Row
    >>> from netdesign.design.spec import make_spec
    >>> spec, budget = make_spec("complete:5"), 8.0
    >>> q = np.linalg.eigh(spec.laplacian(np.ones(spec.m)))[1][:, 1:]
    >>> row = _Row(-1, 0.0, np.zeros(spec.m), np.array([1.0]), q)  # h(w) = tr(L(w)^+): uniform weights are best
    >>> w0 = np.random.default_rng(0).dirichlet(np.ones(spec.m)) * budget
    >>> w, gaps = minimise_row(spec, budget, row, np.zeros(1), 1.0, w0)
    >>> bool(gaps[-1] <= GAP_RTOL), bool(np.allclose(w, budget / spec.m, rtol=1e-3))
    (True, True)
    >>> exact = 4 / (2 * budget / 4)  # four eigenvalues 2 B / (n - 1) = 4
    >>> bool(exact * (1 - GAP_RTOL) <= _certified_at(spec, budget, [row], np.zeros(1), 1.0, w) <= exact)
    True
    """
    lo, hi = spec.lower, spec.implied_upper(budget)
    room = budget - spec.fixed_sum
    w = _project(np.asarray(w_start, dtype=float), lo, hi, room)

    def evaluate(x: np.ndarray):
        eig = np.linalg.eigh(spec.laplacian(x))
        if eig[0][1] <= 1e-9 * max(1.0, float(eig[0][-1])) or eig[0][-1] > spec.ceiling:
            return None
        return (*row_value_gradient(spec, row, poles, mu, x, eig), eig)

    cur = evaluate(w)
    if cur is None:
        return w, []
    gaps: list[float] = []
    nu, hess, factor, free_at, age, hessians = 0.0, None, None, None, 0, 0
    fresh = True
    for _ in range(4 * max_steps):
        value, grad, eig = cur
        gaps.append(frank_wolfe_gap(spec, budget, grad, w) / max(abs(value), 1e-300))
        if gaps[-1] <= GAP_RTOL or time.perf_counter() > deadline:
            break
        tol = 1e-9 * max(1.0, float(np.abs(w).max()))
        at_lo, at_hi = w <= lo + tol, w >= hi - tol
        budget_active = float(w.sum()) >= room * (1 - 1e-9)
        if not nu and budget_active:  # first price: the weighted mean of the gradient over the spent weight
            share = w - lo
            nu = max(0.0, -float(grad @ share) / max(float(share.sum()), 1e-300))
        red = grad + (nu if budget_active else 0.0)
        free = ~((at_lo & (red > 0)) | (at_hi & (red < 0)))
        if not free.any():
            break
        fast = len(gaps) > 1 and gaps[-1] <= _CHORD_RATE * gaps[-2] and gaps[-1] <= _CHORD_FROM
        if fresh or hess is None or not (age < _REUSE or fast):
            hessians += 1
            if hessians > max_steps:
                break
            hess, age, factor = row_hessian(spec, row, poles, mu, eig), 0, None
        if factor is None or not np.array_equal(free, free_at):
            factor, free_at = _factor(hess, free), free
            if factor is None:
                break
        d, nu_new = _newton_direction(grad, factor, free, budget_active)
        nu = nu_new if budget_active else 0.0
        new = _line_search(evaluate, w, d, value, grad, lo, hi, room)
        if new is None:
            if age:  # a reused Hessian: take a fresh one at the same point
                fresh = True
                gaps.pop()
                continue
            break
        w, cur = new
        age, fresh = age + 1, False
    return w, gaps
