r"""A convex row of the risk lower bound minimised where the eigenvalue ceiling binds (issue 14).

Above ``XSDP_MAX_N`` vehicles the bound minimises its reference row ``h`` over the box, budget and
ceiling ``L(w) <= C I`` (:mod:`.bound_newton`) and certifies the tangent at the minimiser found. Where
the reference design sits on the ceiling (a ceiling-binding optimum, e.g. ``geometric:500:8:10`` at
budget 5000, ``lambda_n / C = 1 - 1e-6``) every Newton step that raises ``lambda_n`` is refused and
the tangent at the reference alone is certified: 0 on ``band:80:4`` with ceiling 12 (budget 400).

Here the ceiling enters through the log-det barrier (the primal barrier method): for ``kappa > 0``

.. math:: \phi_\kappa(w) = h(w) - \kappa \sum_{k \ge 2} \log(C - \lambda_k(L(w))),

convex and smooth on ``lambda_n < C``, with (``R = (C I - L)^{-1}`` on ``1``-perp, ``b_e`` the
incidence vector of edge ``e``)

.. math:: \partial_e \phi_\kappa = \partial_e h + \kappa\, b_e^\top R b_e, \qquad
          \partial_e \partial_f \phi_\kappa = \partial_e \partial_f h + \kappa\,(b_e^\top R b_f)^2,

the same Hadamard structure as the row's own Hessian (:func:`.bound_newton.hadamard_hessian`), so the
projected Newton of :mod:`.bound_newton` minimises ``phi_kappa`` over the box and budget (the line search
refuses ``lambda_n >= C``). ``kappa`` starts where ``w`` is most central (at most ``|h| / (n - 1)``) and falls tenfold per stage
(each stage warm-started) down to ``KAPPA_FINAL |h| / (n - 1)``; after a stage that ends well below the
ceiling, plain projected Newton is tried from there (the row's minimiser may not touch the ceiling).

Certificate. At the last point ``w_k`` the matrix ``Y = kappa R`` (on ``1``-perp) is a valid ceiling
multiplier (``Y >= 0``) and makes the Lagrangian ``h(w) + <Y, L(w) - C I>`` stationary where
``phi_kappa`` is: the weak-duality bound of :func:`.bound_certificate._certified_at` with that ``Y``
(``barrier_dual=True``: ``Y`` proportional to ``R``, the factor by the same concave 1-D search as the
top-eigenspace multiplier) is ``h(w_k) - kappa (n - 1)`` minus the Frank-Wolfe gap of ``phi_kappa``. The
barrier only proposes ``w_k``; the bound is valid for any point and any ``Y >= 0``.
"""

from __future__ import annotations

import time

import numpy as np

from netdesign.design.certify import _edge_inner
from netdesign.design.riskmin.bound_newton import (
    GAP_RTOL,
    MAX_STEPS,
    _project,
    _row_terms,
    hadamard_hessian,
    minimise_row,
    newton_loop,
    row_value_gradient,
)
from netdesign.design.riskmin.bound_rows import _Row
from netdesign.design.spec import DesignSpec

__all__ = ["KAPPA_FINAL", "minimise_row_in_ceiling"]

#: The barrier's last weight: ``kappa (n - 1) = KAPPA_FINAL |h|`` (what the certificate gives up for it).
KAPPA_FINAL = 1e-5
#: The largest first weight (``kappa (n - 1) / |h|``; :func:`_first_kappa`) and the factor between stages.
_KAPPA_FIRST = 1.0
_KAPPA_RATE = 0.1
#: A start with ``lambda_n >= (1 - _NEAR) C`` takes the barrier path directly ...
_NEAR = 1e-3
#: ... from the point scaled towards the lower bounds until ``lambda_n <= (1 - _INSIDE) C``.
_INSIDE = 1e-2
#: After a stage that ends this far below the ceiling (relative), plain Newton (no barrier) is tried from there:
#: where the ceiling does not bind at the row's minimiser it ends the path.
_PLAIN_FROM = 0.05
#: A step may cut the distance ``C - lambda_n`` to this fraction at most (fraction to the boundary).
_FRACTION = 0.05
#: Below this many free edges the barrier's Newton systems are factored in double precision (near the
#: ceiling the barrier's rank-one terms make them ill-conditioned; ``m^3 / 3`` is small there).
_DOUBLE_MAX_M = 4000


def _interior(spec: DesignSpec, w: np.ndarray) -> np.ndarray | None:
    """``lo + t (w - lo)`` with the largest ``t`` in ``[0, 1]`` (bisection) that puts ``lambda_n`` at most
    ``(1 - _INSIDE) C``; None if even the lower bounds and fixed edges reach that."""
    lo = spec.lower
    target = (1.0 - _INSIDE) * spec.ceiling

    def top(t: float) -> float:
        return float(np.linalg.eigvalsh(spec.laplacian(lo + t * (w - lo)))[-1])

    if top(1.0) <= target:
        return w
    if top(0.0) > target:
        return None
    a, b = 0.0, 1.0
    for _ in range(40):
        t = 0.5 * (a + b)
        a, b = (t, b) if top(t) <= target else (a, t)
    return lo + a * (w - lo)


def _resolvent(eig: tuple[np.ndarray, np.ndarray], ceiling: float) -> np.ndarray:
    """``(C I - L)^{-1}`` restricted to ``1``-perp (the modes ``k >= 2``)."""
    lam, q = eig
    return (q[:, 1:] / (ceiling - lam[1:])) @ q[:, 1:].T


def _barrier_stage(spec: DesignSpec, budget: float, row: _Row, poles: np.ndarray, mu: float, w: np.ndarray,
                   kappa: float, gap_rtol: float, gap_scale: float, deadline: float
                   ) -> tuple[np.ndarray, list[float]]:
    """Projected Newton on ``phi_kappa`` from ``w`` (module notes)."""
    ceiling = spec.ceiling
    slack = [ceiling - float(np.linalg.eigvalsh(spec.laplacian(w))[-1])]  # of the current point

    def evaluate(x: np.ndarray):
        eig = np.linalg.eigh(spec.laplacian(x))
        lam = eig[0]
        if lam[1] <= 1e-9 * max(1.0, float(lam[-1])) or ceiling - lam[-1] <= _FRACTION * slack[0]:
            return None
        value, grad = row_value_gradient(spec, row, poles, mu, x, eig)
        value -= kappa * float(np.sum(np.log(ceiling - lam[1:])))
        return value, grad + kappa * _edge_inner(spec, _resolvent(eig, ceiling)), eig

    def hessian(eig: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        res = _resolvent(eig, ceiling)
        return hadamard_hessian(spec, [*_row_terms(row, poles, mu, eig), (kappa, res, res)])

    def accepted(cur: tuple) -> None:
        slack[0] = ceiling - float(cur[2][0][-1])

    return newton_loop(spec, budget, evaluate, hessian, w, gap_rtol=gap_rtol, gap_scale=gap_scale,
                       max_steps=MAX_STEPS, deadline=deadline, double=spec.m <= _DOUBLE_MAX_M, reuse=1,
                       accepted=accepted)


def _first_kappa(spec: DesignSpec, grad: np.ndarray, eig: tuple[np.ndarray, np.ndarray], scale: float) -> float:
    """The barrier weight that makes ``w`` most central: ``argmin_kappa |grad h + kappa r|`` (``r_e = b_e^T R b_e``)
    on the edges off their lower bounds, within ``[KAPPA_FINAL, _KAPPA_FIRST] |h| / (n - 1)``."""
    r = _edge_inner(spec, _resolvent(eig, spec.ceiling))
    kappa = -float(grad @ r) / max(float(r @ r), 1e-300)
    unit = scale / (spec.n - 1)
    return float(np.clip(kappa, KAPPA_FINAL * unit, _KAPPA_FIRST * unit))


def minimise_barrier(spec: DesignSpec, budget: float, row: _Row, poles: np.ndarray, mu: float, w_start: np.ndarray,
                     *, deadline: float = float("inf"), kappa_final: float = KAPPA_FINAL,
                     gap_rtol: float = GAP_RTOL) -> tuple[np.ndarray, list[float]]:
    """The barrier path of the module notes from ``w_start``: the last point and the relative gaps of every stage.

    The gaps are Frank-Wolfe gaps of ``phi_kappa`` over ``|h(w_start)|``; the intermediate stages stop
    at a tenth of their ``kappa (n - 1) / |h|``, the last at ``gap_rtol``. Returns ``w_start`` and ``[]``
    when no point strictly below the ceiling is found.
    """
    w = _project(np.asarray(w_start, dtype=float), spec.lower, spec.implied_upper(budget), budget - spec.fixed_sum)
    w = _interior(spec, w)
    if w is None:
        return np.asarray(w_start, dtype=float), []
    eig = np.linalg.eigh(spec.laplacian(w))
    value, grad = row_value_gradient(spec, row, poles, mu, w, eig)
    scale = abs(value) or 1.0
    kappa = _first_kappa(spec, grad, eig, scale)
    gaps: list[float] = []
    while True:
        final = kappa * (spec.n - 1) <= kappa_final * scale * (1 + 1e-9) or time.perf_counter() > deadline
        tol = gap_rtol if final else 0.1 * kappa * (spec.n - 1) / scale
        w, stage = _barrier_stage(spec, budget, row, poles, mu, w, kappa, tol, scale, deadline)
        gaps.extend(stage)
        if final or not stage:
            return w, gaps
        if float(np.linalg.eigvalsh(spec.laplacian(w))[-1]) <= (1.0 - _PLAIN_FROM) * spec.ceiling:
            w_plain, plain = minimise_row(spec, budget, row, poles, mu, w, deadline=deadline, gap_rtol=gap_rtol)
            if plain and plain[-1] <= gap_rtol:  # the ceiling does not bind at the row's minimiser
                return w_plain, gaps + plain
        kappa = max(kappa * _KAPPA_RATE, kappa_final * scale / (spec.n - 1))


def minimise_row_in_ceiling(spec: DesignSpec, budget: float, row: _Row, poles: np.ndarray, mu: float,
                            w_start: np.ndarray, *, deadline: float = float("inf")) -> np.ndarray:
    """A point near the minimiser of the row over the box, budget and ceiling, for the certificate.

    Plain projected Newton (:func:`.bound_newton.minimise_row`) unless the start is within ``_NEAR``
    of the ceiling, or the Newton iterates stop short of ``GAP_RTOL`` near it; then the barrier path
    (:func:`minimise_barrier`) from there.

    Examples
    --------
    >>> from netdesign.design.riskmin.bound_certificate import _certified_at
    >>> from netdesign.design.spec import make_spec
    >>> spec, budget = make_spec("complete:5", ceiling=3.0), 8.0  # uniform weights would reach lambda = 4
    >>> q = np.linalg.eigh(spec.laplacian(np.ones(spec.m)))[1][:, 1:]
    >>> row = _Row(-1, 0.0, np.zeros(spec.m), np.array([1.0]), q)  # h(w) = tr(L(w)^+)
    >>> w0 = np.full(spec.m, 3.0 / 5.0)  # every eigenvalue on the ceiling: the constrained minimiser
    >>> w = minimise_row_in_ceiling(spec, budget, row, np.zeros(1), 1.0, w0)
    >>> exact = 4 / 3.0
    >>> value = _certified_at(spec, budget, [row], np.zeros(1), 1.0, w, barrier_dual=True)
    >>> bool(exact * (1 - 1e-4) <= value <= exact)
    True
    """
    w0 = np.asarray(w_start, dtype=float)
    top = float(np.linalg.eigvalsh(spec.laplacian(w0))[-1])
    if top < (1.0 - _NEAR) * spec.ceiling:
        w, gaps = minimise_row(spec, budget, row, poles, mu, w0, deadline=deadline)
        near = float(np.linalg.eigvalsh(spec.laplacian(w))[-1]) >= (1.0 - _NEAR) * spec.ceiling
        if (gaps and gaps[-1] <= GAP_RTOL) or not near or time.perf_counter() > deadline:
            return w
        w0 = w
    return minimise_barrier(spec, budget, row, poles, mu, w0, deadline=deadline)[0]
