r"""Certified global lower bound on the risk-minimal design (issue 7, section 2).

Over every feasible weight vector ``w`` of a :class:`DesignSpec` (bounds, fixed edges,
``sum(all weights) <= B``, ``L(w) <= ceiling I``) this bounds from below

* ``objective="worst"``: ``min_w max_j sigma_j(w)``,
* ``objective="mean"``: ``min_w sum_j sigma_j(w)^2``.

Notation: ``sigma_j^2 = c1 e_j^T F(L) e_j``, ``F(lam) = f(lam tau, beta tau)`` on the non-zero
spectrum, ``E = [e_1 .. e_{n-1}]``, ``P = E diag(p) E^T`` for pair weights ``p`` (``sum p = 1``
for ``worst``, ``p = 1`` for ``mean``), so ``max_j sigma_j^2 >= sum_j p_j sigma_j^2 = c1 tr(F(L) P)``.
Every matrix below lives on the complement of ``1``; ``M_i(w) = L + c_i I``, or ``L + mu 11^T/n``
for the pole ``c_i = 0`` (the same inverse on that complement).

Aggregate minorant (the main construction)
------------------------------------------
Let ``psi(lam) = b + k lam + sum_i a_i / (lam + c_i)`` (``a_i, c_i >= 0``) be proven
``0 <= psi <= sqrt(F)`` on ``[ell, ceiling]`` (:func:`risk_core.minorants.prove_minorant` with
``power=0.5``). For every feasible ``w`` with ``lambda_2 >= ell`` and every symmetric ``X``:

.. math:: \mathrm{tr}(F(L)P) \ge \mathrm{tr}(\psi(L)^2 P) \ge \mathrm{tr}((\psi X + X\psi - X^2)P)
          = 2\,\mathrm{tr}(\psi(L) Z) - \mathrm{tr}(X^2 P),\qquad Z = (XP + PX)/2,

(``F - psi^2 >= 0`` on the spectrum, ``(psi(L) - X)^2 >= 0``, ``P >= 0``). If ``Z >= 0`` the
right side ``h(w) = 2 b tr Z + 2 k <L, Z> + 2 sum_i a_i tr(M_i^{-1} Z) - tr(X^2 P)`` is
**convex** in ``w`` (``psi`` is operator convex). We fit ``psi`` to ``sqrt(F)`` on the spectral
measure of ``P`` at the reference design ``w0`` (an LP) and take ``X`` on the segment between
``psi(L0) + t Pi`` (the smallest ``t >= 0`` that makes ``sym(XP)`` PSD) and ``psi(L0)`` pinched in
the eigenbasis of ``P`` (always admissible), where ``h(w0)`` is largest; ``p`` are the KKT
multipliers of the worst-pair problem at ``w0`` (an NNLS fit of the stationarity condition).
With ``X = psi(L0)`` (``t = 0``), ``h(w0) = tr(psi(L0)^2 P)``: at a local optimum this is the
optimum up to the fit (``psi^2 / F >= 1 - 5e-4`` on the grid), and since ``h`` touches
``sum_j p_j sigma_j^2 / c1`` at ``w0`` with the same KKT multipliers, ``w0`` also minimises
``h``: the bound certifies the local optimum as (nearly) global.

Designs with ``lambda_2 < ell`` are covered separately: ``sigma_j^2 >= c1 (e_j^T q_2)^2 F(lambda_2)``,
``sum_j (e_j^T q_2)^2 = q_2^T L_path q_2 >= 2 (1 - cos(pi/n))`` and ``F`` decreases on
``(0, lam*]``, so ``max_j sigma_j^2 >= c1 F(ell) 2 (1 - cos(pi/n)) / (n - 1)`` there (``sum``: without
the ``1/(n-1)``); ``ell`` is chosen so that this exceeds 4x the reference objective, and the
reported bound is the smaller of the two.

Per-pair minorants (fallback)
-----------------------------
``psi_j <= F`` proven on ``(0, ceiling]`` gives ``sigma_j^2 >= c1 e_j^T psi_j(L) e_j`` (the
construction of the issue); one LMI ``[[M_i, E], [E^T, S_i]] >= 0`` per pole bounds every pair.
Used when no aggregate minorant can be fitted; it loses the Jensen gap of spread spectral
measures (about 17% in sigma on band:20:3, see the note).

Certificate (independent of any solver's accuracy)
--------------------------------------------------
Every row ``r`` (aggregate or per-pair) has the form ``h_r(w) = const_r + g_r @ w +
sum_i a_ri tr(V_ri^T M_i(w)^{-1} V_ri)`` and bounds the objective ``/ c1``. For row weights
``pi`` (a convex combination), any ``U_ri``, any ``Y >= 0`` and ``Z_l >= 0``, every feasible
``w`` with ``lambda_2 >= ell`` satisfies

.. math:: \text{objective}/c_1 \ge \sum_r \pi_r h_r(w) \ge \alpha + g @ w + \langle L(w), K\rangle
          - \langle Y, \text{ceiling}\,I - L\rangle - \langle Z_l, L + \mu 11^T/n - \ell I\rangle,

because ``tr(V^T M^{-1} V) >= 2 tr(U^T V) - tr(U^T M U)`` for every ``U``. The right side is
affine in ``w``; its exact minimum over the box and budget (finite implied upper bounds of
:meth:`DesignSpec.implied_upper`) is the certified bound. With ``U = M_i(w_at)^{-1} V`` this is
the tangent of the convex rows at ``w_at``. First ``w_at`` = the reference and ``Y = gamma Q_t Q_t^T``
on its eigenspace at the ceiling (``gamma`` by a 1-D search): no solver at all. If that is not
within ``_CLOSE`` of the reference, the convex programme ``min t s.t. t >= h_r(w)`` (LMIs
``[[M_i, V], [V^T, T]] >= 0``, the ceiling LMI and ``L + mu 11^T/n >= ell I``) is solved by
Clarabel or SCS, ``pi`` come from its multipliers, ``w_at`` from its minimiser and ``Y, Z_l``
from its LMI multipliers (projected on the PSD cone, and also zero); new aggregate rows are
added at the minimiser (cutting planes) for a few rounds. Inexact duals only weaken the bound,
never invalidate it. Reported values are multiplied by ``1 - VALUE_RTOL`` against rounding.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.optimize

import risk_core as rc
from netdesign.design.certify import _edge_inner, _fixed_inner, _min_over_nu, _psd_part
from netdesign.design.riskmin.uniform import uniform_weights
from netdesign.design.solvers import CLARABEL_OPTIONS, check_solver, laplacian_operator
from netdesign.design.spec import DesignSpec
from netdesign.exceptions import InfeasibleDesignError
from risk_core._validation import check_positive
from risk_core.minorants import fit_minorant, minorant_grid, prove_minorant

__all__ = ["OBJECTIVES", "VALUE_RTOL", "RiskLowerBound", "risk_lower_bound"]

OBJECTIVES = ("worst", "mean")
#: Relative safety factor applied to the certified value (floating-point evaluation of the bound).
VALUE_RTOL = 1e-9
_MAX_ROUNDS = 4
#: Stop the cutting-plane rounds once the bound is within this relative distance of the reference design.
_CLOSE = 5e-3
_DEFAULT_TIME = 60.0


@dataclass(frozen=True, eq=False)
class RiskLowerBound:
    """A certified lower bound on the risk-minimal design's objective.

    Attributes
    ----------
    objective : {"worst", "mean"}
    value : float
        ``worst``: certified lower bound on ``min_w max_j sigma_j``; ``mean``: on
        ``min_w sum_j sigma_j^2``; over *all* feasible ``w``. 0.0 when ``status == "failed"``.
    status : {"certified", "failed"}
    message : str
    seconds : float
    solver : str
    rounds : int
        Cutting-plane rounds solved.
    round_values : tuple of float
        Certified value after each round (same units as ``value``).
    solver_values : tuple of float
        The solver's own optimum of each round (not certified; same units).
    minorants : int
        Proven minorants used in the last round.
    poles : tuple of float
        Pole family ``c_i``.
    sdp_weights : ndarray or None
        The minimiser of the last round's relaxation (free weights).
    reference_sigma_max : float or None
        ``max_j sigma_j`` (``worst``) or ``sum_j sigma_j^2`` (``mean``) of the reference design,
        when it is feasible (an upper bound on the optimum; gap reference).
    fit_ratio : float or None
        At the reference design, ``max_j c1 max_r phi_r`` over ``max_j sigma_j^2`` (``worst``) or
        the sum ratio (``mean``): how much the minorants lose on the reference spectrum alone.
    """

    objective: str
    value: float
    status: str
    message: str
    seconds: float
    solver: str
    rounds: int = 0
    round_values: tuple[float, ...] = ()
    solver_values: tuple[float, ...] = ()
    minorants: int = 0
    poles: tuple[float, ...] = ()
    sdp_weights: np.ndarray | None = field(default=None, repr=False)
    reference_sigma_max: float | None = None
    fit_ratio: float | None = None
    lambda2_split: float = 0.0

    def gap(self, upper: float) -> float:
        """Relative gap ``1 - value / upper`` against an attained objective ``upper``."""
        return 1.0 - self.value / upper if upper > 0 else math.inf

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return rc.json_ready({
            "objective": self.objective, "value": self.value, "status": self.status, "message": self.message,
            "seconds": self.seconds, "solver": self.solver, "rounds": self.rounds,
            "round_values": list(self.round_values), "solver_values": list(self.solver_values),
            "minorants": self.minorants, "poles": list(self.poles),
            "sdp_weights": None if self.sdp_weights is None else self.sdp_weights.tolist(),
            "reference_sigma_max": self.reference_sigma_max, "fit_ratio": self.fit_ratio,
            "lambda2_split": self.lambda2_split,
        })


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


def _spectrum(spec: DesignSpec, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lam, q = np.linalg.eigh(spec.laplacian(w))
    return lam, q


def _pair_rows(spec: DesignSpec, w: np.ndarray, grid, poles: np.ndarray) -> list[_Row]:
    """One proven minorant ``psi_j <= F`` on ``(0, ceiling]`` per pair, fitted to its measure at ``w``."""
    lam, q = _spectrum(spec, w)
    if lam[1] <= 1e-12 * max(1.0, lam[-1]):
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


def _sigma2_gradient(spec: DesignSpec, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``sigma_j^2`` (shape (n-1,)) and ``d sigma_j^2 / d w_e`` (shape (n-1, m)) at ``w``, fixed edges included."""
    p = spec.params
    vg = rc.variance_gradient(spec.n, spec.edges, w, tau=p.tau, beta=p.beta, g=p.g,
                              extra_laplacian=spec.laplacian(np.zeros(spec.m)))
    return vg.variance, vg.gradient


def _pair_weights(spec: DesignSpec, w: np.ndarray, budget: float) -> np.ndarray:
    """Multipliers ``p`` (simplex) of the worst-pair problem at ``w``: KKT fit by NNLS on the free edges.

    Any ``p`` gives a valid bound; the KKT multipliers of a local optimum make it tight.
    Falls back to weights concentrated on the largest ``sigma_j`` when ``w`` is far from KKT.
    """
    sig2, grad = _sigma2_gradient(spec, w)
    hi = spec.implied_upper(budget)
    free = (w > spec.lower + 1e-9 * max(1.0, w.max())) & (w < hi * (1 - 1e-9))
    k = spec.n - 1
    if free.sum() >= 1:
        scale = float(np.abs(grad[:, free]).max()) or 1.0
        amat = np.hstack([grad[:, free].T / scale, np.ones((free.sum(), 1)), -np.ones((free.sum(), 1))])
        amat = np.vstack([amat, np.r_[np.ones(k), 0.0, 0.0] * 10.0])
        rhs = np.r_[np.zeros(free.sum()), 10.0]
        sol, resid = scipy.optimize.nnls(amat, rhs)
        p = sol[:k]
        if p.sum() > 0 and resid < 1e-2 * np.sqrt(free.sum()):
            return 0.98 * p / p.sum() + 0.02 / k
    p = (sig2 / sig2.max()) ** 20
    return 0.98 * p / p.sum() + 0.02 / k


def _aggregate_row(spec: DesignSpec, w: np.ndarray, p: np.ndarray, grid, poles: np.ndarray,
                   lower: float) -> _Row | None:
    """The aggregate minorant of ``tr(F(L) P)``, ``P = E diag(p) E^T``, tangent at ``w`` (module notes)."""
    n = spec.n
    lam, q = _spectrum(spec, w)
    if lam[1] <= lower:
        return None
    lam_nz, q_nz = lam[1:], q[:, 1:]
    e = _pair_matrix(n)
    mass = ((e.T @ q_nz) ** 2 * p[:, None]).sum(axis=0)  # sum_j p_j (e_j^T q_k)^2
    g = np.sqrt(grid.f(lam_nz))
    psi = fit_minorant(lam_nz, mass * g, grid, poles, power=0.5, lower=lower)
    psi = None if psi is None else prove_minorant(psi, grid, power=0.5, lower=lower)
    if psi is None:
        return None
    # work in the eigenbasis of L(w) on the complement of 1, where psi(L) is diagonal
    psi_d = psi(lam_nz)
    pmat = (e * p) @ e.T
    pr = q_nz.T @ pmat @ q_nz
    pr = 0.5 * (pr + pr.T)
    ev, vec = np.linalg.eigh(pr)

    def sym_xp(xr: np.ndarray) -> np.ndarray:
        return 0.5 * (xr @ pr + pr @ xr)

    def value(xr: np.ndarray) -> float:  # 2 tr(psi Z) - tr(X^2 P)
        return 2.0 * float(np.sum(psi_d * np.diag(sym_xp(xr)))) - float(np.sum((xr @ xr) * pr))

    # X1 = psi(L) + t Pi with the least t making sym(X1 P) PSD (exact at a KKT point of the
    # weighted problem), X2 = psi(L) pinched in the eigenbasis of P (always admissible); the best
    # point of the segment (the objective is concave, the constraint convex)
    ph = (vec / np.sqrt(ev)) @ vec.T
    x1 = np.diag(psi_d)
    x1 = x1 + max(0.0, -float(np.linalg.eigvalsh(ph @ sym_xp(x1) @ ph)[0])) * np.eye(n - 1)
    x2 = (vec * np.einsum("ki,k,ki->i", vec, psi_d, vec)) @ vec.T
    h0, h1, hm = value(x2), value(x1), value(0.5 * (x1 + x2))
    curv = 2.0 * (h0 + h1 - 2.0 * hm)  # h(theta) = h0 + slope theta + curv theta^2 / 2, curv <= 0
    slope = h1 - h0 - 0.5 * curv
    theta = 1.0 if curv >= 0 else float(np.clip(-slope / curv, 0.0, 1.0))
    theta = max((0.0, 1.0, theta), key=lambda th: value(x2 + th * (x1 - x2)))
    xr = x2 + theta * (x1 - x2)
    # in floating point, raise X by delta Pi until sym(X P) is PSD; keep its positive part only
    # (dropping PSD parts of Z lowers the row: still valid)
    for _ in range(5):
        zev, zvec = np.linalg.eigh(sym_xp(xr))
        if zev[0] >= 0:
            break
        xr = xr + (-2.0 * float(zev[0]) / float(ev[0]) + 1e-300) * np.eye(n - 1)
    else:
        return None
    x = q_nz @ xr @ q_nz.T
    keep = zev > 1e-12 * zev[-1]
    vz = q_nz @ (zvec[:, keep] * np.sqrt(zev[keep]))  # Z = vz vz^T, orthogonal to 1
    z = vz @ vz.T
    const = 2.0 * psi.b * float(np.trace(z)) - float(np.trace(x @ x @ pmat)) + 2.0 * psi.k * _fixed_inner(spec, z)
    return _Row(-1, const, 2.0 * psi.k * _edge_inner(spec, z), 2.0 * psi.a, vz)


def _shifted(n: int, c: float, mu: float) -> np.ndarray:
    """``M_i - L``: ``c I``, or ``mu 11^T / n`` for the pole at 0."""
    return np.full((n, n), mu / n) if c == 0 else c * np.eye(n)


def _row_values(spec: DesignSpec, w: np.ndarray, rows: list[_Row], poles: np.ndarray, mu: float) -> np.ndarray:
    """Every row's value at ``w``, exactly (dense solves)."""
    lap = spec.laplacian(w)
    n = spec.n
    inv = [np.linalg.inv(lap + _shifted(n, c, mu)) for c in poles]
    out = []
    for r in rows:
        val = r.const + float(r.lin @ w)
        for i in np.flatnonzero(r.a > 0):
            val += r.a[i] * float(np.sum(r.vz * (inv[i] @ r.vz)))
        out.append(val)
    return np.array(out)


def _tangent(spec: DesignSpec, rows: list[_Row], poles: np.ndarray, mu: float, pi: np.ndarray,
             w_at: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """``(alpha, K, g)`` with ``sum_r pi_r h_r(w) >= alpha + <L(w), K> + g @ w`` for every ``w`` (tangent at ``w_at``).

    Uses ``tr(V^T M^{-1} V) >= 2 tr(U^T V) - tr(U^T M U)`` with ``U = M(w_at)^{-1} V``; ``<L(w), K>``
    includes the fixed edges.
    """
    n = spec.n
    lap = spec.laplacian(w_at)
    kmat = np.zeros((n, n))
    lin = np.zeros(spec.m)
    alpha = 0.0
    for r, wt in zip(rows, pi):
        alpha += wt * r.const
        lin += wt * r.lin
    for i, c in enumerate(poles):
        idx = [t for t, r in enumerate(rows) if r.a[i] > 0 and pi[t] > 0]
        if not idx:
            continue
        extra = _shifted(n, c, mu)
        m_inv = np.linalg.inv(lap + extra)
        for t in idx:
            r = rows[t]
            d = pi[t] * r.a[i]
            u = m_inv @ r.vz
            alpha += d * (2.0 * float(np.sum(u * r.vz)) - float(np.sum(u * (extra @ u))))
            kmat -= d * (u @ u.T)
    return alpha, kmat, lin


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
                  w_at: np.ndarray) -> float:
    """The bound of one row tangent at ``w_at``, with ``Y = gamma Q_t Q_t^T`` on the eigenspace of ``L(w_at)``
    at the ceiling (``gamma`` by a search: the bound is concave in ``gamma``); no solver involved."""
    tangent = _tangent(spec, rows, poles, mu, np.ones(len(rows)) / len(rows), w_at)
    best = _min_affine(spec, budget, tangent, None, None, 0.0, mu)
    lam, q = np.linalg.eigh(spec.laplacian(w_at))
    top = q[:, lam >= spec.ceiling * (1 - 1e-5)]
    if top.shape[1] == 0:
        return best
    proj = top @ top.T
    scale = float(np.abs(_edge_inner(spec, tangent[1]) + tangent[2]).max()) or 1.0

    def bound(gamma: float) -> float:
        return _min_affine(spec, budget, tangent, gamma * proj, None, 0.0, mu)

    gammas = np.r_[0.0, np.geomspace(1e-6, 1e3, 46)] * scale
    vals = np.array([bound(g) for g in gammas])
    i = int(np.argmax(vals))
    lo, hi = gammas[max(i - 1, 0)], gammas[min(i + 1, gammas.size - 1)]
    res = scipy.optimize.minimize_scalar(lambda g: -bound(g), bounds=(lo, hi), method="bounded",
                                         options={"xatol": 1e-10 * max(hi, 1e-300)})
    return max(best, float(vals[i]), -float(res.fun))


class _Relaxation:
    """The convex programme over the rows (scaled: weights by ``s``, objective by ``f_scale``)."""

    def __init__(self, spec: DesignSpec, budget: float, rows: list[_Row], poles: np.ndarray, objective: str,
                 s: float, f_scale: float, ell: float) -> None:
        n, m = spec.n, spec.m
        self.w = cp.Variable(m, nonneg=True)
        vec = laplacian_operator(n, spec.edges) @ self.w
        if spec.fixed_edges.size:
            vec = vec + spec.laplacian(np.zeros(m)).ravel(order="F") / s
        lap = cp.reshape(vec, (n, n), order="F")
        e = _pair_matrix(n)
        cons: list[cp.Constraint] = []
        pair_rows = [t for t, r in enumerate(rows) if r.pair >= 0]
        agg_rows = [t for t, r in enumerate(rows) if r.pair < 0]
        values: list[cp.Expression] = [None] * len(rows)  # type: ignore[list-item]
        ones = np.full((n, n), 1.0 / n)
        mu_hat = max(1.0, 2.0 * ell / s)
        self.mu = mu_hat * s
        for i, c in enumerate(poles):
            shift = mu_hat * ones if c == 0 else (c / s) * np.eye(n)
            users = [t for t in pair_rows if rows[t].a[i] > 0]
            if users:
                sv = cp.Variable((n - 1, n - 1), symmetric=True)
                cons.append(cp.bmat([[lap + shift, e], [e.T, sv]]) >> 0)
                diag = cp.diag(sv)
                for t in users:
                    term = rows[t].a[i] / (s * f_scale) * diag[rows[t].pair]
                    values[t] = term if values[t] is None else values[t] + term
            for t in agg_rows:
                if rows[t].a[i] > 0:
                    vz = rows[t].vz
                    tv = cp.Variable((vz.shape[1], vz.shape[1]), symmetric=True)
                    cons.append(cp.bmat([[lap + shift, vz], [vz.T, tv]]) >> 0)
                    term = rows[t].a[i] / (s * f_scale) * cp.trace(tv)
                    values[t] = term if values[t] is None else values[t] + term
        lin = np.array([r.lin for r in rows]) * (s / f_scale)
        const = np.array([r.const for r in rows]) / f_scale
        phi = [const[t] + lin[t] @ self.w + (0 if values[t] is None else values[t]) for t in range(len(rows))]
        self.ceiling = spec.ceiling / s * np.eye(n) - lap >> 0
        cons.append(self.ceiling)
        self.lower_lmi = lap + mu_hat * ones - (ell / s) * np.eye(n) >> 0
        cons.append(self.lower_lmi)
        cons.append(cp.sum(self.w) <= (budget - spec.fixed_sum) / s)
        if np.any(spec.lower > 0):
            cons.append(self.w >= spec.lower / s)
        fin = np.isfinite(spec.upper)
        if fin.any():
            cons.append(self.w[np.flatnonzero(fin)] <= spec.upper[fin] / s)
        self.rows = rows
        self.objective = objective
        if objective == "worst":
            self.t = cp.Variable()
            self.epi = [self.t >= phi[t] for t in range(len(rows))]
            goal = self.t
        else:
            tp = cp.Variable(n - 1)
            self.t = cp.Variable()
            self.epi = [(tp[rows[t].pair] if rows[t].pair >= 0 else self.t) >= phi[t] for t in range(len(rows))]
            self.sum_con = self.t >= cp.sum(tp) if pair_rows else None
            if self.sum_con is not None:
                cons.append(self.sum_con)
            goal = self.t
        cons.extend(self.epi)
        self.problem = cp.Problem(cp.Minimize(goal), cons)
        self.s, self.f_scale = s, f_scale

    def solve(self, solver: str, time_limit: float) -> tuple[str, str]:
        opts: dict[str, object] = dict(CLARABEL_OPTIONS)
        if solver == "scs":
            opts = {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 100_000, "time_limit_secs": max(time_limit, 1.0)}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self.problem.solve(solver=solver.upper(), **opts)
        except (cp.error.SolverError, ArithmeticError, ValueError) as exc:
            return "error", f"{type(exc).__name__}: {exc}"
        return str(self.problem.status), ""

    def weights(self, n: int) -> np.ndarray | None:
        """Row weights for the certificate from the solver's multipliers (clipped, normalised)."""
        vals = [c.dual_value for c in self.epi]
        if any(v is None for v in vals):
            return None
        pi = np.clip(np.array([float(np.asarray(v).ravel()[0]) for v in vals]), 0.0, None)
        if self.objective == "worst":
            tot = pi.sum()
            return pi / tot if tot > 0 else None
        pair = np.array([r.pair for r in self.rows])
        theta0 = 0.0
        if self.sum_con is not None and self.sum_con.dual_value is not None:
            theta0 = max(float(np.asarray(self.sum_con.dual_value).ravel()[0]), 0.0)
        tot = theta0 + pi[pair < 0].sum()
        if tot <= 0:
            return None
        pi, theta0 = pi / tot, theta0 / tot
        for j in range(n - 1):  # every pair's weights must sum to theta0
            idx = np.flatnonzero(pair == j)
            if idx.size == 0:
                if theta0 > 0:
                    return None
                continue
            ssum = pi[idx].sum()
            pi[idx] = theta0 * (pi[idx] / ssum if ssum > 0 else np.eye(idx.size)[0])
        return pi

    def pair_weights(self, pi: np.ndarray, n: int) -> np.ndarray:
        """The pair weights ``p`` implied by row weights (aggregate rows spread theirs evenly)."""
        p = np.zeros(n - 1)
        for r, wt in zip(self.rows, pi):
            if r.pair >= 0:
                p[r.pair] += wt
        rest = 1.0 - p.sum()
        return p + max(rest, 0.0) / (n - 1)

    def _scaled_dual(self, con: cp.Constraint) -> np.ndarray | None:
        y = con.dual_value
        if y is None:
            return None
        # scaled problem: <Y_hat, (.)/s> with objective value / f_scale -> Y = Y_hat f_scale / s
        return _psd_part(np.asarray(y, dtype=float)) * self.f_scale / self.s

    def ceiling_dual(self) -> np.ndarray | None:
        return self._scaled_dual(self.ceiling)

    def lower_dual(self) -> np.ndarray | None:
        return self._scaled_dual(self.lower_lmi)


def _split_bound(spec: DesignSpec, ell: float, objective: str) -> float:
    """Lower bound on the objective (``/ c1``) over designs with ``0 < lambda_2 < ell`` (module notes)."""
    n = spec.n
    p = spec.params
    f_ell = float(rc.delay_integral(ell * p.tau, p.beta * p.tau))
    path = 2.0 * (1.0 - math.cos(math.pi / n))  # lambda_2 of the unweighted path: q^T L_path q >= path
    return f_ell * path / (n - 1) if objective == "worst" else f_ell * path


def _check_inputs(spec: DesignSpec, budget: float, objective: str, reference_weights: np.ndarray | None,
                  time_limit: float | None) -> tuple[float, np.ndarray | None, float]:
    if not isinstance(spec, DesignSpec):
        raise rc.InvalidParameterError(f"spec must be a DesignSpec (see make_spec), got {type(spec).__name__}")
    budget = check_positive("budget", budget)
    if objective not in OBJECTIVES:
        raise rc.InvalidParameterError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    if budget < spec.min_budget * (1 - 1e-12):
        raise InfeasibleDesignError(f"budget {budget:g} is below the minimum {spec.min_budget:g} that the fixed "
                                    "edges and min_weight already use")
    limit = _DEFAULT_TIME if time_limit is None else check_positive("time_limit", time_limit)
    ref = None
    if reference_weights is not None:
        try:
            ref = np.asarray(reference_weights, dtype=float)
        except (TypeError, ValueError):
            raise rc.InvalidParameterError(f"reference_weights must be numeric, got {reference_weights!r}") from None
        if ref.shape != (spec.m,):
            raise rc.InvalidParameterError(f"reference_weights must have shape ({spec.m},), got {ref.shape}")
        if not np.all(np.isfinite(ref)) or np.any(ref < 0):
            raise rc.InvalidParameterError("reference_weights must be finite and >= 0")
    return budget, ref, limit


def risk_lower_bound(spec: DesignSpec, budget: float, *, objective: str = "worst",
                     reference_weights: np.ndarray | None = None, solver: str | None = None,
                     time_limit: float | None = None) -> RiskLowerBound:
    """Certified lower bound on the risk-minimal objective over all feasible weights.

    Parameters
    ----------
    spec : DesignSpec
        Candidates, bounds, fixed edges, ceiling and platoon parameters.
    budget : float
        ``sum(all weights) <= budget`` (fixed edges included).
    objective : {"worst", "mean"}, default "worst"
        ``worst``: bound on ``min_w max_j sigma_j``; ``mean``: on ``min_w sum_j sigma_j^2``.
    reference_weights : ndarray of shape (m,), optional
        Free weights of a good design (e.g. the optimiser's best local design): the
        minorant is fitted, and the certificate first evaluated, there. At a local optimum
        the bound is within about 0.3% of it with no solver call. Default: equal weights
        spending the budget (scaled into the ceiling), followed by cutting-plane rounds of
        the convex relaxation; markedly weaker for large sparse problems (see the README).
    solver : {"clarabel", "scs"}, optional
        Default: Clarabel for up to 40 vehicles, SCS above.
    time_limit : float, optional
        Soft wall-time budget in seconds (default 60): no new round starts after it.

    Returns
    -------
    RiskLowerBound
        ``status == "certified"``: ``value`` is a proven lower bound (module notes).
        ``"failed"``: no round produced a positive certified bound; ``value`` is 0.0 (still valid).

    Raises
    ------
    InvalidParameterError
        Bad budget, objective, reference weights, solver or time limit.
    InfeasibleDesignError
        Budget below what the fixed edges and lower bounds use.
    """
    start = time.perf_counter()
    budget, ref, limit = _check_inputs(spec, budget, objective, reference_weights, time_limit)
    name = check_solver(solver, spec.n)
    p = spec.params
    n = spec.n
    c1 = rc.variance_constant(tau=p.tau, g=p.g)
    grid = minorant_grid(p.tau, p.beta, spec.ceiling)
    given = ref is not None and np.linalg.eigvalsh(spec.laplacian(ref))[1] > 1e-12
    if not given:
        ref = uniform_weights(spec, budget)
    lam_ref = np.linalg.eigvalsh(spec.laplacian(ref))
    poles = _pole_family(lam_ref, spec.ceiling, 6 if n <= 40 else 3)
    s = min(max(2.0 * budget / (n - 1), 1e-12), spec.ceiling)
    f_scale = float(grid.f(np.array([s]))[0])

    def to_value(g: float) -> float:
        g = float(g) * (1 - VALUE_RTOL)
        if g <= 0:
            return 0.0
        return math.sqrt(c1 * g) if objective == "worst" else c1 * g

    state = rc.steady_state(spec.graph(ref), tau=p.tau, beta=p.beta, g=p.g)
    ref_obj = float(state.sigma.max() ** 2 if objective == "worst" else np.sum(state.sigma**2)) / c1
    feasible_ref = (ref.sum() + spec.fixed_sum <= budget * (1 + 1e-9)
                    and lam_ref[-1] <= spec.ceiling * (1 + 1e-9) and np.isfinite(ref_obj))
    # designs with lambda_2 < ell are bounded by _split_bound; the relaxation covers lambda_2 >= ell
    ell = 0.25 * float(lam_ref[1])
    while ell > grid.lam[0] * 2 and _split_bound(spec, ell, objective) < 4.0 * ref_obj:
        ell *= 0.5
    ell = max(ell, float(grid.lam[1]))
    split = _split_bound(spec, ell, objective)

    rows: list[_Row] = []
    p_ref = _pair_weights(spec, ref, budget) if objective == "worst" else np.ones(n - 1)
    agg = _aggregate_row(spec, ref, p_ref, grid, poles, ell)
    # the per-pair minorants are the fallback when the aggregate one cannot be fitted or proven
    pair_rounds = agg is None
    rows = [agg] if agg is not None else _pair_rows(spec, ref, grid, poles)
    fit_ratio = None
    if rows:
        fit_ratio = float(np.max(_row_values(spec, ref, rows, poles, s)) / ref_obj)
    values: list[float] = []
    solver_values: list[float] = []
    best_value, best_w, message = 0.0, None, ""
    used_solver = "none"
    if agg is not None:  # the tangent certificate at the reference itself: no solver needed
        v = to_value(min(_certified_at(spec, budget, rows, poles, s, ref), split))
        values.append(v)
        best_value, best_w = v, ref
    for _ in range(_MAX_ROUNDS):
        if not rows:
            message = "no minorant could be fitted and proven"
            break
        if feasible_ref and best_value >= (1 - _CLOSE) * to_value(ref_obj):
            break  # the bound meets the reference design: nothing left to gain
        if time.perf_counter() - start > limit:
            break
        used_solver = name
        prog = _Relaxation(spec, budget, rows, poles, objective, s, f_scale, ell)
        status, msg = prog.solve(name, limit - (time.perf_counter() - start))
        if prog.w.value is None:
            message = f"solver {name} returned {status} {msg}".strip()
            break
        w_sdp = np.clip(np.asarray(prog.w.value, dtype=float) * s, spec.lower, spec.implied_upper(budget))
        pi = prog.weights(n)
        solver_values.append(to_value(float(prog.problem.value) * f_scale))
        if pi is not None and np.linalg.eigvalsh(spec.laplacian(w_sdp))[1] > 0:
            g = _certified(spec, budget, rows, poles, prog.mu, pi, w_sdp, prog.ceiling_dual(), prog.lower_dual(), ell)
            v = to_value(min(g, split))
            values.append(v)
            if v > best_value:
                best_value, best_w = v, w_sdp
        if len(values) >= 3 and values[-1] <= values[-2] * (1 + 1e-3):
            break
        added = 0
        if pi is not None and objective == "worst":
            agg = _aggregate_row(spec, w_sdp, prog.pair_weights(pi, n), grid, poles, ell)
        else:
            agg = _aggregate_row(spec, w_sdp, p_ref, grid, poles, ell)
        if agg is not None:
            rows.append(agg)
            added += 1
        if pair_rounds:
            new = _pair_rows(spec, w_sdp, grid, poles)
            rows.extend(new)
            added += len(new)
        if added == 0:
            break
    seconds = time.perf_counter() - start
    status = "certified" if best_value > 0 else "failed"
    if not message:
        message = (f"certified lower bound after {len(values)} round(s)" if status == "certified"
                   else "no round produced a positive certified bound")
    return RiskLowerBound(objective, best_value, status, message, seconds, used_solver, len(values), tuple(values),
                          tuple(solver_values), len(rows), tuple(float(c) for c in poles), best_w,
                          float(math.sqrt(c1 * ref_obj) if objective == "worst" else c1 * ref_obj)
                          if feasible_ref else None, fit_ratio, ell)


#: The former name of the bound's start (now the one notion of uniform weights).
_uniform_weights = uniform_weights
