r"""Certified lower bounds on the worst-pair risk over a box of weights (issue 14, research stage).

Not a row of the aggregate family of :mod:`.lower_bound` (which rests on operator convexity of
``psi`` and cannot exceed 0.888 of ``sigma*^2`` on ``geometric:30:6:1``): a region bound from the Loewner
order of the Laplacians, for a branch and bound over the weights.

Loewner sandwich
----------------
On a box ``l <= w <= u`` (free weights; fixed edges as in the spec) ``L(l) <= L(w) <= L(u)``. Let
``0 <= psi <= sqrt(F)`` be proven on ``[ell, C]`` (:func:`risk_core.minorants.prove_minorant`,
``power=0.5``) with ``ell <= lambda_2(L(l))``, and split ``psi = psi_dec + k lam`` with
``psi_dec = b + sum_i a_i / (lam + c_i)`` operator monotone decreasing (``a_i >= 0``; the pole ``c = 0``
is ``L^+`` on the complement of ``1``). Then, on that complement,

.. math:: A = \psi_{dec}(L(u)) + k^+ L(l) + k^- L(u) \preceq \psi(L(w))
          \preceq \psi_{dec}(L(l)) + k^+ L(u) + k^- L(l) = A + \Delta ,

so with ``D = psi(L(w)) - A`` (``0 <= D <= Delta``) and any vector ``z``, for every feasible ``w`` in the box

.. math:: \sigma_j^2 / c_1 \ge |\psi(L) e_j|^2 = |(A + D) e_j|^2 \ge 2 z^T A e_j - |z|^2
          + 2 \min_{0 \preceq D \preceq \Delta} z^T D e_j ,

and the last minimum is the sum of the negative eigenvalues of ``Delta^{1/2} sym(e_j z^T) Delta^{1/2}``
(substitute ``D = Delta^{1/2} T Delta^{1/2}``, ``0 <= T <= I``): a closed form, no solver. ``z`` is only
proposed (a few fixed-point steps ``z <- (A + D*(z)) e_j``); every value is recomputed from it. The budget
tightens the upper corner first: ``u_e <= l_e + B - fixed - sum_f l_f``.

Split bound
-----------
Every design has ``max_j sigma_j^2 >= c1 F(lambda_2) 2 (1 - cos(pi/n)) / (n - 1)``
(:func:`.lower_bound._split_bound`), and ``lambda_2(L(l)) <= lambda_2(L(w)) <= lambda_2(L(u))`` with ``F``
decreasing up to the monotone ceiling ``lambda*`` and increasing after, so ``F(lambda_2(w))`` is at least
the minimum of ``F`` over that interval. It is what bounds boxes whose lower corner is disconnected.

Limits (measured, :doc:`/theory/risk_bound_spread`): the sandwich ignores the budget inside the box, so it
loses about what scaling the weights by ``1 + delta`` loses (``sigma^2 ~ 1 / lambda^2``): on boxes
``w* (1 +- delta)`` of ``geometric:30:6:1`` 0.977 / 0.934 / 0.804 of ``sigma*^2`` at ``delta`` 1 / 3 / 10 %.
A best-first bisection of the weight box with this bound and the split bound stalls even on five edges
(``pcycle:5:2``, budget 10: lower 0.19 against a design of 0.388 after 5000 boxes and 60 s): boxes must be
a few percent wide in every weight before the budget-blind upper corner stops dominating. The function is
a building block for a region bound that also uses the budget, not a stage of :func:`.lower_bound.risk_lower_bound`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import risk_core as rc
from netdesign.design.riskmin.bound_certificate import certified_sigma
from netdesign.design.riskmin.bound_rows import _pair_matrix, _pole_family
from netdesign.design.spec import DesignSpec
from risk_core._validation import check_positive
from risk_core.delay_integral import monotone_ceiling_s1
from risk_core.minorants import Minorant, fit_minorant, minorant_grid, prove_minorant
from risk_core.sensitivity import divided_differences

__all__ = ["BoxBound", "box_bound", "tangent_box_bound"]

#: Fixed-point steps proposing ``z`` per pair.
_Z_STEPS = 8


@dataclass(frozen=True, eq=False)
class BoxBound:
    """A certified lower bound on ``max_j sigma_j`` over the feasible designs of a weight box.

    Attributes
    ----------
    value : float
        Lower bound on ``max_j sigma_j(w)`` for every feasible ``w`` with ``lower <= w <= upper``
        (``inf`` when the box holds no feasible connected design).
    sandwich, split : float
        The two certified parts (``value`` is their maximum; 0.0 where a part does not apply).
    pair : int
        0-based pair of the sandwich bound (-1: none).
    """

    value: float
    sandwich: float
    split: float
    pair: int

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return rc.json_ready({"value": self.value, "sandwich": self.sandwich, "split": self.split, "pair": self.pair})


@dataclass(frozen=True, eq=False)
class _Psi:
    """A proven ``0 <= psi <= sqrt(F)`` on ``[ell, ceiling]``."""

    psi: Minorant
    ell: float


def _basis(n: int) -> np.ndarray:
    """Orthonormal basis of the complement of ``1``, shape (n, n-1)."""
    q, _ = np.linalg.qr(np.eye(n) - 1.0 / n)
    return q[:, : n - 1]


def _check_box(spec: DesignSpec, budget: float, lower: object, upper: object) -> tuple[float, np.ndarray, np.ndarray]:
    budget = check_positive("budget", budget)
    out = [spec.check_weights(name, x) for name, x in (("lower", lower), ("upper", upper))]
    if np.any(out[0] > out[1]):
        raise rc.InvalidParameterError("lower must be <= upper in every edge")
    return budget, out[0], out[1]


def _fit_psi(spec: DesignSpec, w: np.ndarray, ell: float) -> _Psi | None:
    """``psi`` fitted to the uniform pair measure of ``L(w)`` and proven on ``[ell, ceiling]``."""
    p = spec.params
    grid = minorant_grid(p.tau, p.beta, spec.ceiling)
    lam, q = np.linalg.eigh(spec.laplacian(w))
    if lam[-1] >= spec.ceiling:  # fit where F is finite: scale down into the ceiling
        lam = lam * (spec.ceiling / lam[-1] * (1 - 1e-6))
    if lam[1] <= ell:
        return None
    coords = q[1:, 1:] - q[:-1, 1:]
    mass = (coords**2).sum(axis=0) * np.sqrt(grid.f(lam[1:]))
    psi = fit_minorant(lam[1:], mass, grid, _pole_family(lam, spec.ceiling, 6), power=0.5, lower=ell)
    psi = None if psi is None else prove_minorant(psi, grid, power=0.5, lower=ell)
    return None if psi is None else _Psi(psi, ell)


def _psi_dec(psi: Minorant, lt: np.ndarray) -> np.ndarray:
    """``b I + sum_i a_i (L + c_i I)^{-1}`` of a Laplacian ``lt`` given on the complement of ``1`` (positive definite)."""
    lam, q = np.linalg.eigh(lt)
    vals = psi.b + (psi.a[None, :] / (lam[:, None] + psi.poles[None, :])).sum(axis=1)
    return (q * vals) @ q.T


def _pair_certificate(a: np.ndarray, dh: np.ndarray, e: np.ndarray) -> float:
    """Best of the fixed-point ``z`` of ``2 z^T A e - |z|^2 + 2 negsum(Delta^{1/2} sym(e z^T) Delta^{1/2})``."""
    best, z = -math.inf, a @ e
    for _ in range(_Z_STEPS):
        s = dh @ (0.5 * (np.outer(e, z) + np.outer(z, e))) @ dh
        ev, vec = np.linalg.eigh(s)
        neg = ev < 0
        value = 2.0 * float(z @ (a @ e)) - float(z @ z) + 2.0 * float(ev[neg].sum())
        best = max(best, value)
        d_star = dh @ (vec[:, neg] @ vec[:, neg].T) @ dh  # the minimising D for this z
        z = (a + d_star) @ e
    return best


def _sandwich(spec: DesignSpec, lo: np.ndarray, hi: np.ndarray, psi: _Psi) -> tuple[float, int]:
    """Largest per-pair sandwich certificate (``/ c1``, before the safety factor) and its pair."""
    n = spec.n
    v = _basis(n)
    ll, lu = v.T @ spec.laplacian(lo) @ v, v.T @ spec.laplacian(hi) @ v
    kp, km = max(psi.psi.k, 0.0), min(psi.psi.k, 0.0)
    a = _psi_dec(psi.psi, lu) + kp * ll + km * lu
    top = _psi_dec(psi.psi, ll) + kp * lu + km * ll
    a, top = 0.5 * (a + a.T), 0.5 * (top + top.T)
    ev, vec = np.linalg.eigh(top - a)
    # Delta >= 0 in exact arithmetic; widen by the rounding of the two matrices (a wider range only weakens)
    pad = 1e-12 * (np.abs(np.linalg.eigvalsh(top)).max() + np.abs(np.linalg.eigvalsh(a)).max())
    dh = (vec * np.sqrt(np.maximum(ev, 0.0) + pad)) @ vec.T
    e = v.T @ _pair_matrix(n)
    values = [_pair_certificate(a, dh, e[:, j]) for j in range(n - 1)]
    j = int(np.argmax(values))
    return values[j], j


def _split(spec: DesignSpec, lam2_lo: float, lam2_hi: float) -> float:
    """``min F`` over ``[lam2_lo, lam2_hi]`` times the split factor (``/ c1``)."""
    p = spec.params
    s1_star, f_min = monotone_ceiling_s1(p.beta * p.tau)
    star = s1_star / p.tau
    if lam2_lo < star < lam2_hi:
        f = f_min * (1 - 1e-6)  # a numerical minimum: the true one is below it by second order in the argmin's error
    else:
        f = float(rc.delay_integral((lam2_hi if lam2_hi <= star else lam2_lo) * p.tau, p.beta * p.tau))
    return f * 2.0 * (1.0 - math.cos(math.pi / spec.n)) / (spec.n - 1)


def _box_value(spec: DesignSpec, budget: float, lo: np.ndarray, hi: np.ndarray, psi: _Psi | None,
               c1: float) -> tuple[BoxBound, _Psi | None]:
    room = budget - spec.fixed_sum - float(lo.sum())
    if room < -1e-12 * budget:
        return BoxBound(math.inf, 0.0, 0.0, -1), psi  # no design of the box meets the budget
    hi = np.minimum(hi, lo + max(room, 0.0))
    lam_lo, lam_hi = np.linalg.eigvalsh(spec.laplacian(lo)), np.linalg.eigvalsh(spec.laplacian(hi))
    if lam_lo[-1] > spec.ceiling * (1 + 1e-12) or lam_hi[1] <= 1e-12 * max(lam_hi[-1], 1e-300):
        return BoxBound(math.inf, 0.0, 0.0, -1), psi  # above the ceiling, or every design disconnected
    split = certified_sigma(c1, _split(spec, lam_lo[1], lam_hi[1]))
    sandwich, pair = 0.0, -1
    if lam_lo[1] > 1e-9 * lam_lo[-1]:
        if psi is None or psi.ell > lam_lo[1]:
            psi = _fit_psi(spec, _centre_in_budget(lo, hi, budget - spec.fixed_sum), 0.999 * lam_lo[1])
        if psi is not None:
            g, pair = _sandwich(spec, lo, hi, psi)
            sandwich = certified_sigma(c1, g)
    return BoxBound(max(split, sandwich), sandwich, split, pair), psi


def box_bound(spec: DesignSpec, budget: float, lower: np.ndarray, upper: np.ndarray) -> BoxBound:
    """Certified lower bound on ``max_j sigma_j`` over the feasible designs in a box of free weights.

    Parameters
    ----------
    spec : DesignSpec
        Candidates, fixed edges, ceiling and platoon parameters.
    budget : float
        ``sum(all weights) <= budget``.
    lower, upper : ndarray of shape (m,)
        The box ``lower <= w <= upper`` (free weights).

    Returns
    -------
    BoxBound
        ``value`` bounds ``max_j sigma_j(w)`` from below for every ``w`` of the box meeting the budget
        and the ceiling (module notes); ``inf`` when there is none.

    Raises
    ------
    InvalidParameterError
        Bad budget, or bounds of the wrong shape, negative, non-finite or crossed.

    Examples
    --------
    >>> import numpy as np, risk_core as rc
    >>> from netdesign.design.spec import make_spec
    >>> spec = make_spec("band:5:2")
    >>> w = np.full(spec.m, 2.0)
    >>> b = box_bound(spec, 14.0, 0.98 * w, 1.02 * w)
    >>> sigma = rc.steady_state(spec.graph(w)).sigma.max()
    >>> bool(0.9 * sigma < b.value <= sigma)
    True
    """
    budget, lo, hi = _check_box(spec, budget, lower, upper)
    c1 = rc.variance_constant(tau=spec.params.tau, g=spec.params.g)
    return _box_value(spec, budget, lo, hi, None, c1)[0]


def _min_over_box(g: np.ndarray, lo: np.ndarray, hi: np.ndarray, room: float) -> float:
    """Exact ``min g @ x`` over ``lo <= x <= hi``, ``sum(x) <= room`` (``sum(lo) <= room``): fill the most negative first."""
    value, left = float(g @ lo), room - float(lo.sum())
    for e in np.argsort(g):
        if g[e] >= 0 or left <= 0:
            break
        step = min(hi[e] - lo[e], left)
        value += float(g[e]) * step
        left -= step
    return value


def _tangent_parts(spec: DesignSpec, v: np.ndarray, psi: Minorant, w0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A(x) = A0 + sum_e x_e A_e``: the tangent of ``psi_dec`` at ``L(w0)`` plus ``k L(x)``, on the complement of ``1``.

    ``psi_dec`` is operator convex, so ``psi_dec(L(x)) >= psi_dec(L0) + D psi_dec(L0)[L(x) - L0]`` in the Loewner
    order for every ``x`` (Daleckii-Krein: ``D psi(L0)[H] = Q (Gamma o Q^T H Q) Q^T``).
    """
    lam, q = np.linalg.eigh(v.T @ spec.laplacian(w0) @ v)
    shifted = lam[:, None] + psi.poles[None, :]
    vals = psi.b + (psi.a[None, :] / shifted).sum(axis=1)
    gamma = divided_differences(lam, vals, -(psi.a[None, :] / shifted**2).sum(axis=1))
    bt = (v[spec.edges[:, 0]] - v[spec.edges[:, 1]]).T  # (n-1, m): b_e in the basis v
    c = q.T @ bt
    tang = np.einsum("ai,ie,ij,je,bj->eab", q, c, gamma, c, q, optimize=True)  # T_e
    edge = np.einsum("ae,be->eab", bt, bt)  # b_e b_e^T
    fixed = v.T @ spec.laplacian(np.zeros(spec.m)) @ v
    base = (q * vals) @ q.T - np.einsum("e,eab->ab", w0, tang) + psi.k * fixed
    return base, tang + psi.k * edge


def _propose(a0: np.ndarray, parts: np.ndarray, top: np.ndarray, e: np.ndarray, pairs: np.ndarray, lo: np.ndarray,
             hi: np.ndarray, room: float) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The SDP ``min_{x, D} max_j |(A(x) + D) e_j|^2``, ``0 <= D``, ``A(x) + D <= top``: its ``p``, ``z_j`` and ``Y``."""
    import cvxpy as cp

    from netdesign.design.solvers import solve_clarabel_quietly

    k, m = a0.shape[0], parts.shape[0]
    x, d, t = cp.Variable(m), cp.Variable((k, k), symmetric=True), cp.Variable()
    g = a0 + cp.reshape(parts.reshape(m, k * k).T @ x, (k, k), order="C") + d
    g = 0.5 * (g + g.T)
    cap = top - g
    epi = [cp.sum_squares(g @ e[:, j]) <= t for j in pairs]
    lmi = cap >> 0
    prob = cp.Problem(cp.Minimize(t), [x >= lo, x <= hi, cp.sum(x) <= room, d >> 0, lmi, *epi])
    if not solve_clarabel_quietly(prob) or x.value is None or lmi.dual_value is None:
        return None
    p = np.array([max(float(np.ravel(c.dual_value)[0]), 0.0) for c in epi])
    if p.sum() <= 0:
        return None
    gv = np.asarray(g.value)
    return p / p.sum(), gv @ e[:, pairs], np.asarray(lmi.dual_value, dtype=float)


def _tangent_certificate(a0: np.ndarray, parts: np.ndarray, top: np.ndarray, e: np.ndarray, p: np.ndarray,
                         z: np.ndarray, y: np.ndarray, lo: np.ndarray, hi: np.ndarray, room: float) -> float:
    """``min_x <A(x), S + Y> - <Y, top> - sum_j p_j |z_j|^2`` over the box and budget (module notes), for any ``p, z, Y``.

    ``Y`` is projected onto the PSD cone and raised by the negative part of ``S + Y``, so that both
    ``Y >= 0`` and ``S + Y >= 0`` hold: then the value bounds ``sum_j p_j |G e_j|^2`` for every
    ``A(x) <= G <= top``.
    """
    s = (z * p) @ e.T
    s = s + s.T  # sum_j p_j (z_j e_j^T + e_j z_j^T)
    ev, vec = np.linalg.eigh(0.5 * (y + y.T))
    y = (vec * np.maximum(ev, 0.0)) @ vec.T
    ev, vec = np.linalg.eigh(s + y)
    y = y + (vec * np.maximum(-ev, 0.0)) @ vec.T
    w = s + y
    g = np.einsum("eab,ab->e", parts, w)
    const = float(np.sum(a0 * w)) - float(np.sum(y * top)) - float(p @ np.sum(z * z, axis=0))
    return const + _min_over_box(g, lo, hi, room)


def tangent_box_bound(spec: DesignSpec, budget: float, lower: np.ndarray, upper: np.ndarray, *,
                      reference: np.ndarray | None = None) -> BoxBound:
    """Certified lower bound on ``max_j sigma_j`` over a weight box that uses the budget inside the box.

    As :func:`box_bound`, but the lower side of the sandwich is the tangent of the operator convex
    ``psi_dec`` at ``L(reference)`` (affine in ``w``, a Loewner lower bound for *every* ``w``), so that
    ``psi(L(w)) = A(w) + D`` with ``0 <= D <= top - A(w)``; the minimum over the box, the budget and
    ``D`` is proposed by one SDP (Clarabel) and certified in numpy by weak duality with its ``p, z, Y``
    (:func:`_tangent_certificate`). On ``geometric:30:6:1`` the orthant ``w >= 0.3 w*`` keeps 0.91 of
    ``sigma*^2``, where every row of the aggregate family keeps at most 0.888 on the whole polytope.

    Parameters
    ----------
    spec : DesignSpec
    budget : float
    lower, upper : ndarray of shape (m,)
        The box; ``L(lower)`` must be connected for the sandwich (else only the split bound applies).
    reference : ndarray of shape (m,), optional
        Design of the tangent and of the fit of ``psi``; default: the box centre scaled into the budget.

    Returns
    -------
    BoxBound

    Examples
    --------
    >>> import numpy as np, risk_core as rc
    >>> from netdesign.design.spec import make_spec
    >>> spec = make_spec("band:5:2")
    >>> w = np.full(spec.m, 2.0)
    >>> b = tangent_box_bound(spec, 14.0, 0.5 * w, 3.0 * w, reference=w)
    >>> bool(0 < b.value <= rc.steady_state(spec.graph(w)).sigma.max())
    True
    """
    budget, lo, hi = _check_box(spec, budget, lower, upper)
    c1 = rc.variance_constant(tau=spec.params.tau, g=spec.params.g)
    base, _ = _box_value(spec, budget, lo, hi, None, c1)
    room = budget - spec.fixed_sum
    if not math.isfinite(base.value) or np.linalg.eigvalsh(spec.laplacian(lo))[1] <= 1e-9:
        return base
    hi = np.minimum(hi, lo + (room - float(lo.sum())))
    ref = _centre_in_budget(lo, hi, room) if reference is None else np.asarray(reference, dtype=float)
    if ref.shape != (spec.m,) or not np.all(np.isfinite(ref)) or np.any(ref < 0):
        raise rc.InvalidParameterError(f"reference must be finite weights >= 0 of shape ({spec.m},), got {ref.shape}")
    if np.linalg.eigvalsh(spec.laplacian(ref))[1] <= 1e-12:
        raise rc.InvalidParameterError("reference must be a connected design (lambda_2 > 0)")
    lam_lo = float(np.linalg.eigvalsh(spec.laplacian(lo))[1])
    fitted = _fit_psi(spec, ref, 0.999 * min(lam_lo, float(np.linalg.eigvalsh(spec.laplacian(ref))[1])))
    if fitted is None:
        return base
    psi, v = fitted.psi, _basis(spec.n)
    a0, parts = _tangent_parts(spec, v, psi, ref)
    ll, lu = v.T @ spec.laplacian(lo) @ v, v.T @ spec.laplacian(hi) @ v
    top = _psi_dec(psi, ll) + max(psi.k, 0.0) * lu + min(psi.k, 0.0) * ll
    e = v.T @ _pair_matrix(spec.n)
    at_ref = np.sum(((a0 + np.einsum("e,eab->ab", ref, parts)) @ e) ** 2, axis=0)
    scale = 1.0 / math.sqrt(float(at_ref.max()))
    pairs = np.flatnonzero(at_ref >= 0.3 * at_ref.max())
    a0s, parts_s, top_s = scale * a0, scale * parts, scale * (0.5 * (top + top.T))
    got = _propose(a0s, parts_s, top_s, e, pairs, lo, hi, room)
    if got is None:
        return base
    p, z, y = got
    g = _tangent_certificate(a0s, parts_s, top_s, e[:, pairs], p, z, y, lo, hi, room) / scale**2
    value = certified_sigma(c1, g)
    pair = int(pairs[int(np.argmax(p))])
    return BoxBound(max(base.value, value), value, base.split, pair)


def _centre_in_budget(lo: np.ndarray, hi: np.ndarray, room: float) -> np.ndarray:
    w = 0.5 * (lo + hi)
    extra = w - lo
    over = float(w.sum()) - room
    if over > 0 and extra.sum() > 0:
        w = lo + extra * max(0.0, 1.0 - over / float(extra.sum()))
    return w
