r"""The QP of the bounded SQP step: a minimax over pairs with extra rows and bounds on every weight.

One step of :mod:`netdesign.design.riskmin.ceiling_sqp` solves, in the weights themselves,

.. math::

   \min_{d,\,t}\; t + \tfrac12 d^T B d \quad\text{s.t.}\quad
   v + J d \le t\,\mathbf 1,\qquad c + G d \le 0,\qquad \ell \le d \le u,

with ``J`` (k, m) the pairs' rows, ``G`` (r, m) the other rows (the ceiling's top eigenvalues,
the budget) and ``B`` a limited-memory BFGS matrix in compact form (:class:`CompactHessian`,
``B = theta I - W M W^T``). The bounds are handled by a primal-dual active set (Hintermüller, Ito
and Kunisch 2002): the weights at a bound are fixed there, the rest is an equality-constrained
minimax on the free set whose dual ``max_{y} y^T r - 1/2 y^T K y`` over ``p`` on the simplex and
``y_G >= 0`` (``K = A_F B_FF^{-1} A_F^T``, ``B_FF^{-1}`` by the Sherman-Morrison-Woodbury formula
on the compact form) is solved by an active set on its equality system; then the fixed weights whose
multiplier has the wrong sign are freed, the free ones that cross a bound are fixed, until the sets
repeat. Weights at zero can so revive, which the exponential parametrisation of
:mod:`netdesign.design.riskmin.minimax_sqp` cannot do.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg

__all__ = ["CompactHessian", "QPSolution", "minimax_qp"]

#: Rounds of the dual active set on one free set, and of the bounds' active set.
_DUAL_ROUNDS = 40
_BOUND_ROUNDS = 25


@dataclass(frozen=True)
class QPSolution:
    """Step and multipliers of :func:`minimax_qp`.

    Attributes
    ----------
    step : ndarray, shape (m,)
        ``d`` (within the bounds).
    level : float
        ``t``, the model's maximum at ``d``.
    pair_weights : ndarray, shape (k,)
        Multipliers of the pairs' rows (on the simplex).
    row_weights : ndarray, shape (r,)
        Multipliers of the other rows (nonnegative).
    bound_weights : ndarray, shape (m,)
        Multipliers of the bounds: positive at a lower bound, negative at an upper bound, 0 elsewhere.
    rounds : int
        Rounds of the bounds' active set.
    converged : bool
        Whether both active sets settled (else the last iterate, clipped into the bounds).
    """

    step: np.ndarray
    level: float
    pair_weights: np.ndarray
    row_weights: np.ndarray
    bound_weights: np.ndarray
    rounds: int
    converged: bool

    def to_dict(self) -> dict:
        return {"level": self.level, "pair_weights": self.pair_weights.tolist(),
                "row_weights": self.row_weights.tolist(), "rounds": self.rounds, "converged": self.converged}


class CompactHessian:
    """Limited-memory BFGS Hessian ``B = theta I - W M W^T`` (Byrd, Nocedal and Schnabel 1994, eq. 2.17).

    ``W = [Y, theta S]``, ``M^{-1} = [[-D, L^T], [L, theta S^T S]]`` with ``D`` the diagonal and ``L``
    the strict lower triangle of ``S^T Y``; ``theta`` is ``first`` until a pair is stored, then
    ``y^T y / s^T y`` of the newest. Updates are Powell-damped, so ``B`` stays positive definite.

    Examples
    --------
    >>> h = CompactHessian(memory=5, first=2.0)
    >>> h.matvec(np.array([1.0, 1.0])).tolist()
    [2.0, 2.0]
    >>> h.update(np.array([1.0, 0.0]), np.array([3.0, 0.0]))
    >>> h.matvec(np.array([1.0, 0.0])).round(12).tolist()  # the secant condition B s = y
    [3.0, 0.0]
    """

    def __init__(self, memory: int, first: float) -> None:
        self.memory, self.first = memory, first
        self.s: list[np.ndarray] = []
        self.y: list[np.ndarray] = []

    def reset(self) -> None:
        self.s, self.y = [], []

    def parts(self) -> tuple[float, np.ndarray | None, np.ndarray | None]:
        """``theta``, ``W`` (m, 2l) and ``M^{-1}`` (2l, 2l); ``W`` and ``M^{-1}`` None before any pair."""
        if not self.s:
            return self.first, None, None
        s_mat, y_mat = np.column_stack(self.s), np.column_stack(self.y)
        theta = float(self.y[-1] @ self.y[-1]) / float(self.s[-1] @ self.y[-1])
        sy = s_mat.T @ y_mat
        low = np.tril(sy, -1)
        m_inv = np.block([[-np.diag(np.diag(sy)), low.T], [low, theta * (s_mat.T @ s_mat)]])
        return theta, np.hstack([y_mat, theta * s_mat]), m_inv

    def matvec(self, d: np.ndarray) -> np.ndarray:
        """``B d``."""
        theta, w_mat, m_inv = self.parts()
        if w_mat is None:
            return theta * d
        return theta * d - w_mat @ np.linalg.solve(m_inv, w_mat.T @ d)

    def update(self, s: np.ndarray, y: np.ndarray) -> None:
        """Add ``(s, y)``, Powell-damped: ``y`` moved towards ``B s`` until ``s^T y >= 0.2 s^T B s``."""
        bs = self.matvec(s)
        sbs = float(s @ bs)
        if not sbs > 0:
            return
        sy = float(s @ y)
        if sy < 0.2 * sbs:
            phi = 0.8 * sbs / (sbs - sy)
            y = phi * y + (1 - phi) * bs
        self.s, self.y = (self.s + [s])[-self.memory:], (self.y + [y])[-self.memory:]


class _FreeBlock:
    """``B_FF^{-1}`` and ``B_FA`` of a compact Hessian for a free set ``F`` (Sherman-Morrison-Woodbury)."""

    def __init__(self, hess: CompactHessian, free: np.ndarray) -> None:
        self.theta, w_mat, m_inv = hess.parts()
        self.free = free
        self.w_all, self.m_inv = w_mat, m_inv
        if w_mat is not None:
            self.w_free = w_mat[free]
            inner = m_inv - (self.w_free.T @ self.w_free) / self.theta
            self.inner = scipy.linalg.lu_factor(inner)

    def solve(self, x: np.ndarray) -> np.ndarray:
        """``B_FF^{-1} x`` for ``x`` of shape (f,) or (f, r)."""
        out = x / self.theta
        if self.w_all is None:
            return out
        corr = scipy.linalg.lu_solve(self.inner, self.w_free.T @ x)
        return out + (self.w_free @ corr) / self.theta**2

    def cross(self, fixed: np.ndarray, d_fixed: np.ndarray) -> np.ndarray:
        """``B_FA d_A`` (the identity part has no off-diagonal block)."""
        if self.w_all is None or fixed.size == 0:
            return np.zeros(self.free.size)
        return -self.w_free @ np.linalg.solve(self.m_inv, self.w_all[fixed].T @ d_fixed)


def _dual_active_set(k_mat: np.ndarray, r: np.ndarray, pairs: int) -> tuple[np.ndarray, float, bool]:
    """``max y^T r - 1/2 y^T K y`` over ``y[:pairs]`` on the simplex and ``y[pairs:] >= 0``; ``(y, t, settled)``.

    Active set on ``[K_WW e_P; e_P^T 0] [y_W; t] = [r_W; 1]`` (``e_P`` marks the pairs), from the pairs
    within 5 % of the largest ``r`` and every other row with ``r >= 0``: rows with a negative multiplier
    leave, rows whose linearised constraint ``r_i - (K y)_i <= t`` (pairs) or ``<= 0`` (others) fails enter.
    """
    rp = r[:pairs]
    work = np.r_[np.flatnonzero(rp >= float(rp.max()) - 0.05 * abs(float(rp.max()))),
                 pairs + np.flatnonzero(r[pairs:] >= 0)]
    y, t = np.zeros(r.size), float(rp.max())
    for _ in range(_DUAL_ROUNDS):
        kk = work.size
        is_pair = (work < pairs).astype(float)
        a = np.zeros((kk + 1, kk + 1))
        a[:kk, :kk] = k_mat[np.ix_(work, work)]
        a[:kk, kk] = a[kk, :kk] = is_pair
        rhs = np.r_[r[work], 1.0]
        try:  # dependent rows (more active rows than free weights, repeated cuts) make the system singular
            with warnings.catch_warnings():
                warnings.simplefilter("error", scipy.linalg.LinAlgWarning)
                sol = scipy.linalg.solve(a, rhs, assume_a="sym")
        except (np.linalg.LinAlgError, ValueError, scipy.linalg.LinAlgWarning):
            sol = scipy.linalg.lstsq(a, rhs)[0]
        yw, t = sol[:kk], float(sol[kk])
        neg = yw < -1e-12 * max(float(np.abs(yw).max()), 1e-300)
        if neg.any():
            keep = ~neg
            if not np.any(keep & (work < pairs)):  # a pair must stay: the one of largest multiplier
                keep[int(np.argmax(np.where(work < pairs, yw, -np.inf)))] = True
            work = work[keep]
            continue
        y = np.zeros(r.size)
        y[work] = np.maximum(yw, 0.0)
        model = r - k_mat[:, work] @ y[work]
        level = np.r_[np.full(pairs, t), np.zeros(r.size - pairs)]
        out = np.setdiff1d(np.flatnonzero(model > level + 1e-12 * max(abs(t), 1.0)), work)
        if out.size == 0:
            y[:pairs] /= max(float(y[:pairs].sum()), 1e-300)
            return y, t, True
        work = np.union1d(work, out)
    y[:pairs] /= max(float(y[:pairs].sum()), 1e-300)
    return y, t, False


def minimax_qp(hess: CompactHessian, pair_rows: np.ndarray, pair_values: np.ndarray, rows: np.ndarray,
               row_values: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> QPSolution:
    r"""Solve ``min t + 1/2 d^T B d`` s.t. ``pair_values + pair_rows d <= t``, ``row_values + rows d <= 0``,
    ``lower <= d <= upper`` (module notes).

    Parameters
    ----------
    hess : CompactHessian
        ``B`` (positive definite).
    pair_rows : ndarray, shape (k, m)
    pair_values : ndarray, shape (k,)
    rows : ndarray, shape (r, m)
        Further linear rows (``r`` may be 0).
    row_values : ndarray, shape (r,)
    lower, upper : ndarray, shape (m,)
        Bounds of the step (``lower <= 0 <= upper``; ``upper`` may be ``inf``).

    Returns
    -------
    QPSolution

    Examples
    --------
    >>> jac = np.array([[1.0, 0.0], [0.0, 1.0]])
    >>> sol = minimax_qp(CompactHessian(5, 1.0), jac, np.array([1.0, 0.0]), np.zeros((0, 2)), np.zeros(0),
    ...                  np.array([0.0, 0.0]), np.array([np.inf, np.inf]))
    >>> sol.step.round(9).tolist(), round(sol.level, 9), sol.converged  # d_1 >= 0 binds: d = (0, 0), t = 1
    ([0.0, 0.0], 1.0, True)
    """
    k, m = pair_rows.shape
    a_all = np.vstack([pair_rows, rows])
    c_all = np.r_[pair_values, row_values]
    at_lo, at_hi = lower >= 0, upper <= 0  # weights already at a bound start fixed there
    d = np.zeros(m)
    y = np.zeros(k + rows.shape[0])
    t, settled, rounds = float(pair_values.max()), False, 0
    seen: set[bytes] = set()
    for rounds in range(1, _BOUND_ROUNDS + 1):
        fixed = np.flatnonzero(at_lo | at_hi)
        free = np.flatnonzero(~(at_lo | at_hi))
        d = np.where(at_lo, lower, np.where(at_hi, upper, 0.0))
        block = _FreeBlock(hess, free)
        a_free = a_all[:, free]
        h = block.cross(fixed, d[fixed])
        binv_at = block.solve(a_free.T)  # (f, k + r)
        k_mat = a_free @ binv_at
        k_mat = 0.5 * (k_mat + k_mat.T)
        r = c_all + a_all[:, fixed] @ d[fixed] - a_free @ block.solve(h)
        y, t, dual_ok = _dual_active_set(k_mat, r, k)
        d[free] = -block.solve(h + a_free.T @ y)
        grad = hess.matvec(d) + a_all.T @ y  # the bounds' multipliers: grad = z_lo - z_hi on the fixed set
        new_lo = (at_lo & (grad >= 0)) | (~at_lo & ~at_hi & (d < lower))
        new_hi = (at_hi & (grad <= 0)) | (~at_lo & ~at_hi & (d > upper))
        if dual_ok and np.array_equal(new_lo, at_lo) and np.array_equal(new_hi, at_hi):
            settled = True
            break
        key = np.packbits(new_lo).tobytes() + np.packbits(new_hi).tobytes()
        if key in seen:  # a cycle of the bounds' active set: stop with the last iterate
            break
        seen.add(key)
        at_lo, at_hi = new_lo, new_hi
    d = np.clip(d, lower, upper)
    grad = hess.matvec(d) + a_all.T @ y
    bound = np.where(at_lo, np.maximum(grad, 0.0), 0.0) + np.where(at_hi, np.minimum(grad, 0.0), 0.0)
    return QPSolution(d, float(t), y[:k], y[k:], bound, rounds, settled)
