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
below ``lambda_2 > 0`` are refused. Should the projection turn a step uphill (edges near a bound that
the step pushes across it, with the budget binding), the step is recomputed with Bertsekas'
epsilon-active set and those edges held. The minimiser only *proposes* ``w_bar``: the bound is the
certificate computed there in numpy (:func:`.bound_certificate._certified_at`). Where the ceiling
binds, :mod:`.bound_ceiling` runs the same loop (:func:`newton_loop`) on a barrier function.

Memory (``band:2000:5``, ``m = 9985``): the Hessian (``8 m^2`` bytes, dense since ``M_i^{-1}`` is) is
assembled by blocks of ``_BLOCK`` edges straight from the sparse incidence matrix, the previous
Hessian and factor are released before the next is built, and the factor is formed in place from the
Hessian's blocks (``4 k^2`` bytes in single precision for ``k`` free edges, no double copy of the free
block); peak 1.9 GB for the bound, from 3.6 GB.
"""

from __future__ import annotations

import time
from collections.abc import Callable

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
#: After a failed line search at a fresh Hessian, edges within ``eps`` of a bound (``eps`` at most this fraction of
#: the largest weight, Bertsekas' epsilon-active set) are held there when their reduced gradient pushes outward.
_EPS_ACTIVE = 1e-2
#: Predicted decreases below this fraction of the value are rounding: the line search then takes the first
#: admissible point (:func:`_line_search`).
_FLAT = 1e-13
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


def hadamard_hessian(spec: DesignSpec, terms: list[tuple[float, np.ndarray, np.ndarray]]) -> np.ndarray:
    """``sum_t coef_t (B^T A_t B) o (B^T C_t B)`` (shape ``(m, m)``) for ``terms = [(coef_t, A_t, C_t)]``.

    Assembled by blocks of ``_BLOCK`` edges, upper triangle first, from the sparse incidence matrix:
    the temporaries are ``O(_BLOCK m)`` (no ``n x m`` or second ``m x m`` array). ``C_t is A_t``
    squares the block instead of forming it twice.
    """
    m = spec.m
    bt = _incidence_t(spec)
    hess = np.zeros((m, m))
    for s in range(0, m, _BLOCK):
        blk = slice(s, min(s + _BLOCK, m))
        tail = bt[s:]
        acc = None
        for coef, a, c in terms:
            left = np.asarray(tail @ np.asarray(bt[blk] @ a).T).T  # b_e^T A b_f, e in the block, f >= s
            if c is a:
                left *= left
            else:
                left *= np.asarray(tail @ np.asarray(bt[blk] @ c).T).T
            left *= coef
            acc = left if acc is None else acc + left
        if acc is not None:
            hess[blk, s:] = acc
    for s in range(0, m, _BLOCK):  # mirror in place
        e = min(s + _BLOCK, m)
        hess[e:, s:e] = hess[s:e, e:].T
        diag = hess[s:e, s:e]
        hess[s:e, s:e] = np.triu(diag) + np.triu(diag, 1).T
    return hess


def _row_terms(row: _Row, poles: np.ndarray, mu: float, eig: tuple[np.ndarray, np.ndarray]
               ) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """The Hessian terms ``(2 a_i, M_i^{-1}, N_i)`` of one row (module notes)."""
    lam, q = eig
    zq, terms = _pole_terms(row, lam, q, poles, mu)
    return [(2.0 * a, (q * d) @ q.T, (q @ (zq * np.outer(d, d))) @ q.T) for a, d in terms]


def row_hessian(spec: DesignSpec, row: _Row, poles: np.ndarray, mu: float, eig: tuple[np.ndarray, np.ndarray]
                ) -> np.ndarray:
    """The Hessian ``d^2 h / dw_e dw_f`` (shape ``(m, m)``) of one row (module notes)."""
    return hadamard_hessian(spec, _row_terms(row, poles, mu, eig))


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
    """The free edges' Hessian, Jacobi-scaled (``S = D^-1/2 H D^-1/2``), and its Cholesky factor.

    Single precision by default (half the time of double at ``m = 5000``, half the memory), solves
    refined in double against ``S`` (at most six times, to a residual of ``1e-13``); double precision
    when asked (``double=True``) or when the single-precision factorisation fails. Memory-light: ``S`` is
    never formed in double; the factor is built column block by column block in Fortran order (so
    LAPACK factors it in place) and the refinement's products read the blocks of ``hess`` on the fly,
    so the factor adds ``4 k^2`` bytes (``k`` free edges) to the ``8 m^2`` of ``hess``.
    """

    def __init__(self, hess: np.ndarray, free: np.ndarray, double: bool = False) -> None:
        self.hess, self.idx = hess, np.flatnonzero(free)
        diag = hess[self.idx, self.idx]
        if not np.all(diag > 0):
            raise np.linalg.LinAlgError("Hessian diagonal not positive")
        self.scale = 1.0 / np.sqrt(diag)
        self.refine = 0 if double else 6
        if not double:
            try:
                self.chol = scipy.linalg.cho_factor(self._scaled(np.float32), overwrite_a=True, check_finite=False)
                return
            except np.linalg.LinAlgError:
                self.refine = 0
        s = self._scaled(np.float64)
        s[np.diag_indices_from(s)] += 1e-12
        self.chol = scipy.linalg.cho_factor(s, overwrite_a=True, check_finite=False)

    def _scaled(self, dtype: type) -> np.ndarray:
        """``S`` in ``dtype``, Fortran order, filled by column blocks from ``hess`` (symmetric)."""
        k = self.idx.size
        out = np.empty((k, k), dtype=dtype, order="F")
        for a in range(0, k, _BLOCK):
            cols = slice(a, min(a + _BLOCK, k))
            blk = self.hess[np.ix_(self.idx[cols], self.idx)]  # rows of H = columns of the symmetric H
            blk *= self.scale[cols, None]
            blk *= self.scale[None, :]
            out[:, cols] = blk.T
        return out

    def _matvec(self, y: np.ndarray) -> np.ndarray:
        """``S @ y`` in double, from the blocks of ``hess``."""
        out = np.empty_like(y)
        ys = y * self.scale[:, None]
        for a in range(0, self.idx.size, _BLOCK):
            rows = slice(a, min(a + _BLOCK, self.idx.size))
            out[rows] = (self.hess[np.ix_(self.idx[rows], self.idx)] @ ys) * self.scale[rows, None]
        return out

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """``H_ff^{-1} rhs`` (columns of ``rhs``)."""
        b = rhs * self.scale[:, None]
        dtype = self.chol[0].dtype
        y = scipy.linalg.cho_solve(self.chol, b.astype(dtype), check_finite=False).astype(float)
        for _ in range(self.refine):
            r = b - self._matvec(y)
            if np.abs(r).max() <= 1e-13 * np.abs(b).max():
                break
            y += scipy.linalg.cho_solve(self.chol, r.astype(dtype), check_finite=False)
        return y * self.scale[:, None]


def _factor(hess: np.ndarray, free: np.ndarray, double: bool = False) -> _Factor | None:
    """The factorisation of the Hessian on the free edges, or None if it is not definite."""
    try:
        return _Factor(hess, free, double)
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
    """Armijo search along the projection of ``w + t d`` (``t = 1, 1/2, ...``): the new point and its evaluation.

    Where the predicted decrease ``-grad @ d`` is below the rounding of ``value`` (``_FLAT`` relative) the first
    admissible point is taken: Newton steps still shrink the gradient there (the barrier's stiff directions)."""
    step = 1.0
    flat = -float(grad @ d) <= _FLAT * max(abs(value), 1e-300)
    for _ in range(30):
        trial = _project(w + step * d, lo, hi, room)
        got = evaluate(trial)
        if got is not None and (flat or got[0] <= value + 1e-4 * float(grad @ (trial - w))):
            return trial, got
        step *= 0.5
    return None


def _hold_across(hess: np.ndarray, grad: np.ndarray, factor: _Factor, free: np.ndarray, at_lo: np.ndarray,
                 at_hi: np.ndarray, d: np.ndarray, nu: float, budget_active: bool, double: bool) -> tuple:
    """The Newton step with the edges at a bound that it would push across the bound held there (up to five
    rounds): ``(factor, free, d, nu)``; ``factor`` None when the reduced Hessian is not definite."""
    for _ in range(5):
        across = free & ((at_lo & (d < 0)) | (at_hi & (d > 0)))
        if not across.any() or across.sum() == free.sum():
            break
        free = free & ~across
        factor = _factor(hess, free, double)
        if factor is None:
            break
        d, nu = _newton_direction(grad, factor, free, budget_active)
    return factor, free, d, nu


def newton_loop(spec: DesignSpec, budget: float, evaluate: Callable, hessian: Callable, w: np.ndarray, *,
                gap_rtol: float = GAP_RTOL, gap_scale: float | None = None, max_steps: int = MAX_STEPS,
                deadline: float = float("inf"), double: bool = False, reuse: int = _REUSE,
                accepted: Callable | None = None) -> tuple[np.ndarray, list[float]]:
    """Projected (lazy) Newton on a smooth convex function over the box and budget, from ``w`` (module notes).

    ``evaluate(x)`` gives ``(value, gradient, eig)`` or None where ``x`` is refused (the line search
    then halves the step); ``hessian(eig)`` the ``(m, m)`` Hessian there. Stops when the Frank-Wolfe
    gap over ``gap_scale`` (default: ``|value|`` at the iterate) is at most ``gap_rtol``, after
    ``max_steps`` Hessians, at ``deadline``, or when no step is accepted. Returns the last point and the
    relative gaps (empty when ``w`` itself is refused). The previous Hessian and factor are released
    before the next is assembled (peak ``12 m^2`` bytes in single precision). ``reuse``: steps per
    Hessian (more near the minimiser, see :func:`minimise_row`); ``accepted(cur)`` is called with each
    accepted point's evaluation.
    """
    lo, hi = spec.lower, spec.implied_upper(budget)
    room = budget - spec.fixed_sum
    cur = evaluate(w)
    if cur is None:
        return w, []
    gaps: list[float] = []
    nu, hess, factor, free_at, age, hessians = 0.0, None, None, None, 0, 0
    fresh, widened = True, False
    for _ in range(4 * max_steps):
        value, grad, eig = cur
        scale = abs(value) if gap_scale is None else gap_scale
        gaps.append(frank_wolfe_gap(spec, budget, grad, w) / max(scale, 1e-300))
        if gaps[-1] <= gap_rtol or time.perf_counter() > deadline:
            break
        budget_active = float(w.sum()) >= room * (1 - 1e-9)
        if not nu and budget_active:  # first price: the weighted mean of the gradient over the spent weight
            share = w - lo
            nu = max(0.0, -float(grad @ share) / max(float(share.sum()), 1e-300))
        red = grad + (nu if budget_active else 0.0)
        tol = 1e-9 * max(1.0, float(np.abs(w).max()))
        if widened:  # Bertsekas' epsilon-active set: bounds within eps that the reduced gradient pushes against
            tol = max(tol, min(_EPS_ACTIVE * float(np.abs(w).max()), float(np.abs(w - np.clip(w - red, lo, hi)).max())))
        at_lo, at_hi = w <= lo + tol, w >= hi - tol
        free = ~((at_lo & (red > 0)) | (at_hi & (red < 0)))
        if not free.any():
            break
        fast = len(gaps) > 1 and gaps[-1] <= _CHORD_RATE * gaps[-2] and gaps[-1] <= _CHORD_FROM
        if fresh or hess is None or not (age < reuse or fast):
            hessians += 1
            if hessians > max_steps:
                break
            hess = factor = None  # release both before the next m x m array is assembled
            hess, age = hessian(eig), 0
        if factor is None or not np.array_equal(free, free_at):
            factor = None
            factor, free_at = _factor(hess, free, double), free
            if factor is None:
                break
        d, nu_new = _newton_direction(grad, factor, free, budget_active)
        if widened:
            factor, free_at, d, nu_new = _hold_across(hess, grad, factor, free, at_lo, at_hi, d, nu_new,
                                                      budget_active, double)
            if factor is None:
                break
        nu = nu_new if budget_active else 0.0
        new = _line_search(evaluate, w, d, value, grad, lo, hi, room)
        if new is None:
            if age:  # a reused Hessian: take a fresh one at the same point
                fresh = True
                gaps.pop()
                continue
            if not widened:  # edges near a bound pushed across it spoil the projected step: hold them too
                widened = True
                gaps.pop()
                continue
            break
        w, cur = new
        age, fresh = age + 1, False
        if accepted is not None:
            accepted(cur)
    return w, gaps


def minimise_row(spec: DesignSpec, budget: float, row: _Row, poles: np.ndarray, mu: float, w_start: np.ndarray,
                 *, deadline: float = float("inf"), max_steps: int = MAX_STEPS,
                 gap_rtol: float = GAP_RTOL) -> tuple[np.ndarray, list[float]]:
    """A minimiser of the convex row ``h`` over the box, budget and ceiling, from ``w_start`` (projected Newton).

    Returns the best point found and the relative Frank-Wolfe gap at each iterate (the tangent's loss
    there over ``h``). Each Hessian serves ``_REUSE`` steps, and more while the gap falls by
    ``_CHORD_RATE`` per step near the minimiser (such a step costs one evaluation and, when the free
    edges change, one factorisation, instead of a Hessian). Points above the ceiling are refused
    (where the ceiling binds, :func:`.bound_ceiling.minimise_row_in_ceiling` follows a barrier
    instead). Only proposes a point: the bound is certified at it by the caller.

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
    w = _project(np.asarray(w_start, dtype=float), spec.lower, spec.implied_upper(budget), budget - spec.fixed_sum)

    def evaluate(x: np.ndarray):
        eig = np.linalg.eigh(spec.laplacian(x))
        if eig[0][1] <= 1e-9 * max(1.0, float(eig[0][-1])) or eig[0][-1] > spec.ceiling:
            return None
        return (*row_value_gradient(spec, row, poles, mu, x, eig), eig)

    return newton_loop(spec, budget, evaluate, lambda eig: row_hessian(spec, row, poles, mu, eig), w,
                       gap_rtol=gap_rtol, max_steps=max_steps, deadline=deadline)
