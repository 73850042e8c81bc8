r"""The best aggregate row of the risk lower bound: the saddle point of the row family, by cutting planes.

Every aggregate row (:mod:`.bound_rows`) is fixed by a matrix ``X`` and pair weights ``p``; in the
eigenbasis of the reference ``L(w0)``, with ``G = X_r P_r`` (``P_r = Q^T E diag(p) E^T Q``),

.. math:: h_{G,p}(w) = 2\,\mathrm{tr}(\psi(L(w))\,\mathrm{sym}\,G) - \mathrm{tr}(G P_r^{-1} G^T),
          \qquad \mathrm{sym}\,G \succeq 0,\ p \in \Delta,

a valid lower bound on ``max_j sigma_j^2 / c1`` for every feasible ``w`` with ``lambda_2 >= ell``. It is
**convex in** ``w`` (``psi`` operator convex, ``sym G >= 0``) and **jointly concave in** ``(G, p)``
(``tr(G P^{-1} G^T)`` is matrix-fractional, ``P_r`` affine in ``p``). The feasible ``w`` form a compact
convex set, so by Sion's minimax theorem

.. math:: \min_w \max_{G,p} h_{G,p}(w) = \max_{G,p} \min_w h_{G,p}(w):

the best bound of the whole family is attained by **one** row, and no combination of rows (cutting
planes, several floors, LP row weights) can exceed it. That value is ``max`` of the concave function
``phi(G, p) = min_w h_{G,p}(w)``; :func:`saddle_bound` maximises it by proximal cutting planes:

1. master: ``max_{G,p} min_i h_{G,p}(w_i) - rho/2 |(G, p) - centre|^2`` over the points ``w_i`` found so
   far, one SDP: ``tr(G P_r^{-1} G^T) = sum_j |H e_j|^2 / p_j`` for ``G = H E^T Q`` (one second-order
   cone per pair) and ``sym G >= 0``; the centre is the best row so far (first: the SDP row of
   :mod:`.bound_xsdp`, whose minimiser is a second cut, when :func:`.lower_bound.risk_lower_bound` computed
   it; else the segment ``X`` row of the KKT weights).
   Without the proximal term (``rho = 0``, Kelley) the master value is an *upper* bound on the
   family's best (``h`` at the ``w_i`` only);
2. the row of the master's ``(G, p)`` is minimised over the box, budget and ceiling
   (:func:`.bound_descent.minimise_rows`), and its weak-duality certificate at the minimiser
   (:func:`.bound_certificate._certified_at`) is a certified lower bound, valid for any ``(G, p)``;
3. the minimiser is added to the points.

Above ``CLARABEL_MASTER_MAX_N`` (40) vehicles the interior-point master is too slow (18-27 s CPU a solve at
``n = 60``, growing like ``n^6``): the master is solved by SCS, warm-started from round to round
(:class:`_WarmMaster`), and its proposal repaired in numpy before the row is built (``sym G`` projected on
the PSD cone, ``p`` re-optimised for ``G`` by :func:`best_pair_weights`, which raises the row at every
``w``). On ``geometric:60:6:1..5`` (budget 360) the gaps fall from 10.60 / 13.00 / 9.19 / 11.54 / 8.11 % to
8.13 / 10.54 / 7.10 / 9.81 / 6.69 % for 14-26 s CPU more per design (:doc:`/theory/risk_bound_spread`).

The solver only proposes rows and points; each certified value is rebuilt in numpy, so an inexact
SDP or minimiser weakens the bound, never invalidates it. On ``geometric:30:6:1`` (budget 180) plain
Kelley's master falls from 0.992 to 0.888 of the local optimum's ``sigma^2`` in 16 rounds while the
certified value rises to 0.886: this family cannot certify 5 % in ``sigma`` there (that needs 0.9025),
however its rows are chosen (:doc:`/theory/risk_bound_spread`). The proximal rounds reach 0.886 in five,
and from the SDP row 0.888 of the ``sigma^2`` of the design of today's ``minimize_risk`` (0.7968) in three.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from netdesign.design.riskmin.bound_certificate import _certified_at
from netdesign.design.riskmin.bound_descent import minimise_rows
from netdesign.design.riskmin.bound_multipliers import with_floor
from netdesign.design.riskmin.bound_rows import _Aggregate, _aggregate_parts, _Row, _row_from_x, _segment_x
from netdesign.design.riskmin.bound_xsdp import XSDP_MAX_N
from netdesign.design.solvers import CLARABEL_OPTIONS
from netdesign.design.spec import DesignSpec

__all__: list[str] = []

#: Largest ``n`` for which the saddle stage runs: that of the SDP row it starts from (:mod:`.bound_xsdp`). Its master
#: has an ``(n-1) x (n-1)`` PSD block and ``n-1`` cones of size ``n + 1``: Clarabel up to ``CLARABEL_MASTER_MAX_N``
#: (about 7 s per round at ``n = 30`` on two cores at load 8), SCS with warm starts above (:class:`_WarmMaster`).
SADDLE_MAX_N = XSDP_MAX_N
#: Share of the pair weights spread evenly in the master (keeps ``P_r`` invertible).
PAIR_FLOOR = 1e-3
#: Stop when the master's model (at its solution; with ``rho = 0`` an upper bound) and the best certified value are
#: this close (relative), unless the model still reaches the goal (``geometric:30:6:2``: 0.1 % below the 5 % goal
#: after two rounds, at it after three).
SADDLE_RTOL = 2e-3
#: Most rounds of the cutting-plane loop.
MAX_ROUNDS = 12
#: Weight of the proximal term towards the best row so far (scaled units). On ``geometric:30:6:1``
#: (budget 180) 1.0 reaches 0.882 / 0.885 / 0.886 of sigma^2 in 2 / 3 / 5 rounds; plain Kelley (0) needs
#: 7 / 9 / 14, its first rounds spent on rows that are high at ``w0`` and poor elsewhere.
PROXIMAL = 1.0
#: The stage runs only when the certified gap in sigma after the earlier stages is above this, and stops
#: once it is reached: the issue's "certified" (5 %). It would gain below it too (``communities:24:3:1``,
#: budget 150: 2.57 % -> 2.30 % in three rounds, 8.5 s at load 6), but every round costs an SDP, and a
#: gap under 5 % is what the issue asks of these candidate sets; 0 runs it whenever time remains.
SADDLE_GAP = 0.05
#: The stage starts only with at least this many seconds left before the deadline (one round at
#: ``n = 30`` takes 3-20 s); after that no new round starts past the deadline (a round may overrun it).
START_SECONDS = 10.0
#: Clarabel tolerances of the master (it only proposes rows; every value is certified in numpy): 10 interior-point
#: iterations instead of 12 on ``geometric:30:6:1``, the master's value changed by 1e-6 relative.
MASTER_TOLERANCES = {"tol_gap_abs": 1e-5, "tol_gap_rel": 1e-5, "tol_feas": 1e-6}
#: Largest ``n`` whose master is solved by Clarabel (interior point); above it by SCS with warm starts
#: (:class:`_WarmMaster`).
CLARABEL_MASTER_MAX_N = 40
#: SCS tolerances (absolute and relative) of the master above ``CLARABEL_MASTER_MAX_N``. On ``geometric:60:6:1``
#: (budget 360) 1e-4 takes 2000 iterations from scratch and 125-350 warm; 3e-4 proposes rows that certify less
#: in the first six rounds (0.738-0.815 of sigma^2 against 0.834-0.842).
SCS_MASTER_EPS = 1e-4
#: SCS iteration limit of one master.
SCS_MASTER_ITERS = 20000
#: Proximal weight and most rounds with the SCS master. On ``geometric:60:6:1`` the proximal weights
#: 1.0 / 0.3 / 0.1 / 0.03 certify 0.8383 (stopped after two rounds: the model within ``SADDLE_RTOL``) /
#: 0.8440 / 0.8424 / 0.8432 of sigma^2 in six to ten rounds, the gain after the fourth round below 0.1 %;
#: plain Kelley's master (an upper bound on the family) is still at 0.848 after eight rounds.
PROXIMAL_SCS = 0.1
SCS_MAX_ROUNDS = 8


@dataclass
class _SaddleProgress:
    """What :func:`saddle_bound` found (``/ c1`` units, like the rows); an internal progress record.

    Attributes
    ----------
    value : float
        Best certified lower bound (``-inf`` if no round produced one).
    upper : float
        With ``rho = 0`` (plain Kelley) the least master value: an upper bound on what any row of the
        family can certify; ``inf`` otherwise.
    rounds : int
    rows : list of _Row
        The rows of every round (each valid on its own).
    w_best : ndarray or None
        The point whose certificate gave ``value``.
    center : tuple of ndarray or None
        ``(G, p)`` of the best row (scaled units; ``p`` its pair weights).
    points : list of ndarray
        The cut points (the reference and every round's minimiser).
    history : list of tuple of float
        ``(model, certified)`` per round: the cutting-plane model at the master's solution and the
        certified value of its row.
    """

    value: float = -np.inf
    upper: float = np.inf
    rounds: int = 0
    rows: list[_Row] = field(default_factory=list)
    w_best: np.ndarray | None = None
    center: tuple[np.ndarray, np.ndarray] | None = None
    points: list[np.ndarray] = field(default_factory=list)
    history: list[tuple[float, float]] = field(default_factory=list)


@dataclass(frozen=True, eq=False)
class SaddleStart:
    """Where the saddle stage starts: a row of the earlier stages and its certified minimum.

    Attributes
    ----------
    agg : _Aggregate
        The reference's spectrum, proven ``psi`` and the row's pair weights.
    xr : ndarray of shape (n-1, n-1)
        The row's ``X`` in the eigenbasis of the reference (the first proximal centre is its ``(G, p)``).
    w : ndarray of shape (m,)
        The point at which the row was certified (a second cut point besides the reference).
    value : float
        The certified value there (``/ c1`` units): a round must beat it to move the centre.
    """

    agg: _Aggregate
    xr: np.ndarray
    w: np.ndarray
    value: float


def _psi_in_basis(spec: DesignSpec, agg: _Aggregate, w: np.ndarray) -> np.ndarray:
    """``Q0^T psi(L(w)) Q0`` on the complement of ``1`` (``Q0``: the reference's non-zero eigenvectors)."""
    lam, v = np.linalg.eigh(spec.laplacian(w))
    m = agg.q_nz.T @ v[:, 1:]
    return (m * agg.psi(lam[1:])) @ m.T


def _master_problem(coords: np.ndarray, mats: list[np.ndarray], floor: float,
                    center: tuple[np.ndarray, np.ndarray] | None, rho: float):
    """The master of :func:`_master` as a cvxpy problem: ``(problem, H, p, s)``."""
    k = coords.shape[1]
    p = cp.Variable(k, nonneg=True)
    h = cp.Variable((k, k))
    s = cp.Variable()
    t = cp.Variable()
    g = h @ coords
    cons = [cp.sum(p) == 1, p >= floor / k, (g + g.T) / 2 >> 0,
            cp.sum(cp.hstack([cp.quad_over_lin(h[:, j], p[j]) for j in range(k)])) <= t]
    # tr(M sym G) = tr(M H C) = <(C M)^T, H> for symmetric M: each cut is linear in H
    cons += [s <= 2 * cp.sum(cp.multiply((coords @ mat).T, h)) - t for mat in mats]
    goal = s
    if center is not None and rho > 0:  # p is scaled by k so that both parts are of order one
        # |H C - G0|^2 = vec(H)^T (C C^T kron I) vec(H) - 2 <G0 C^T, H> + |G0|^2 (column-major vec)
        gram = sp.kron(sp.csr_matrix(coords @ coords.T), sp.identity(k)).tocsc()
        dist = (cp.quad_form(cp.vec(h, order="F"), cp.psd_wrap(gram))
                - 2 * cp.sum(cp.multiply(center[0] @ coords.T, h)) + float(np.sum(center[0] ** 2)))
        goal = s - rho / 2 * (dist + k * cp.sum_squares(p - center[1]))
    return cp.Problem(cp.Maximize(goal), cons), h, p, s


def _master(coords: np.ndarray, mats: list[np.ndarray], floor: float, center: tuple[np.ndarray, np.ndarray] | None,
            rho: float) -> tuple[float, np.ndarray, np.ndarray] | None:
    """``max_{G,p} min_i [2 tr(M_i sym G) - tr(G P^{-1} G^T)] - rho/2 |(G, p) - center|^2`` (scaled units).

    With ``C = E^T Q`` (``coords``, invertible) ``P_r = C^T diag(p) C``, so for ``G = H C``
    ``tr(G P_r^{-1} G^T) = sum_j |H e_j|^2 / p_j``: one second-order cone per pair instead of a
    ``2(n-1)`` Schur block (about 10x faster in Clarabel at ``n = 30``), under one epigraph shared by the
    cuts. The proximal term in ``G`` is the quadratic form ``vec(H)^T (C C^T kron I) vec(H)`` plus a linear
    term (cvxpy then needs no copy of ``G``: 25 % less CPU than ``sum_squares(H C - centre)`` at
    ``n = 30``, the same solution). Returns ``(model value, G, p)`` (the model ``min_i ...`` at the
    solution, without the proximal term; with ``rho = 0`` it is Kelley's upper bound) or None.
    """
    k = coords.shape[1]
    prob, h, p, s = _master_problem(coords, mats, floor, center, rho)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prob.solve(solver="CLARABEL", **CLARABEL_OPTIONS, **MASTER_TOLERANCES)
    except (cp.error.SolverError, ArithmeticError, ValueError):
        return None
    if h.value is None or p.value is None or s.value is None:
        return None
    pv = np.clip(np.asarray(p.value, dtype=float), floor / k, None)
    return float(s.value), np.asarray(h.value, dtype=float) @ coords, pv / pv.sum()


class _WarmMaster:
    """The master of :func:`_master` solved by SCS, each round warm-started from the previous round's solution.

    Above ``CLARABEL_MASTER_MAX_N`` vehicles the interior-point master is dense in the ``(n-1)^2`` entries of
    ``H`` (18-27 s CPU a solve at ``n = 60``, growing like ``n^6``); SCS (first order) solves the same problem
    to ``SCS_MASTER_EPS`` in 5-8 s from scratch and in less from the previous round's primal and dual point.
    Every round poses the problem with ``slots`` cuts (the unused slots repeat the first cut, which leaves the
    minimum unchanged), so that its conic data keep their shape and the previous point is a valid start
    (``get_problem_data``, the solver's ``solve_via_data`` with a cache kept here, ``unpack_results``). The
    solution only proposes a row: :func:`_row_of` projects ``sym G`` on the PSD cone and re-optimises ``p``
    for ``G`` before the row is built and certified in numpy.
    """

    def __init__(self, coords: np.ndarray, rho: float, slots: int):
        self.coords, self.rho, self.slots = coords, rho, slots
        self.cache: dict = {}

    def solve(self, mats: list[np.ndarray], center: tuple[np.ndarray, np.ndarray]
              ) -> tuple[float, np.ndarray, np.ndarray] | None:
        """``(model value, G, p)`` for the cuts ``mats`` (the last ``slots`` of them) and ``center``, or None."""
        mats = mats[-self.slots:]
        mats = mats + [mats[0]] * (self.slots - len(mats))
        prob, h, p, s = _master_problem(self.coords, mats, PAIR_FLOOR, center, self.rho)
        opts = {"eps_abs": SCS_MASTER_EPS, "eps_rel": SCS_MASTER_EPS, "max_iters": SCS_MASTER_ITERS}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                data, chain, inverse = prob.get_problem_data(solver="SCS")
                raw = chain.solver.solve_via_data(data, bool(self.cache), False, opts, solver_cache=self.cache)
                prob.unpack_results(raw, chain, inverse)
        except (cp.error.SolverError, ArithmeticError, ValueError, KeyError):
            return None
        if h.value is None or p.value is None or s.value is None:
            return None
        return float(s.value), np.asarray(h.value, dtype=float) @ self.coords, np.asarray(p.value, dtype=float)


def best_pair_weights(norms: np.ndarray, floor: float) -> np.ndarray:
    """``argmin sum_j norms_j^2 / p_j`` over ``sum p = 1``, ``p >= floor``: ``p_j = max(floor, norms_j / t)``.

    For a fixed ``G = H C`` only the cost ``tr(G P_r^{-1} G^T) = sum_j |H e_j|^2 / p_j`` of the row depends
    on ``p``, so these weights raise the row at *every* ``w``: the master's own ``p`` (inexact with a
    first-order solver, where ``p_j`` slightly too small makes ``|H e_j|^2 / p_j`` large) is replaced by them.
    ``t`` is found by bisection on ``sum_j max(floor, norms_j / t) = 1`` (decreasing in ``t``).
    """
    norms = np.asarray(norms, dtype=float)
    k = norms.size
    if not np.any(norms > 0) or floor * k >= 1.0:
        return np.full(k, 1.0 / k)
    lo, hi = float(norms.sum()) * 1e-300 + 1e-300, float(norms.sum()) / (1.0 - floor * k)
    for _ in range(200):  # at hi the sum is <= 1 (max(floor, x) <= floor + x), near 0 it is large
        mid = 0.5 * (lo + hi)
        if np.maximum(floor, norms / mid).sum() > 1.0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * hi:
            break
    p = np.maximum(floor, norms / hi)
    return p / p.sum()


def _row_of(spec: DesignSpec, agg: _Aggregate, coords: np.ndarray, g: np.ndarray, p: np.ndarray,
            root: float, *, repair: bool = False) -> _Row | None:
    """The aggregate row of ``(G, p)`` (``X_r = G P_r^{-1}``), with ``agg``'s proven ``psi``.

    ``repair`` (the SCS master's proposals): ``sym G`` is first projected on the PSD cone (``G`` keeps its skew
    part) and ``p`` replaced by :func:`best_pair_weights` for that ``G``. A first-order master leaves ``sym G``
    slightly indefinite, and :func:`.bound_rows._row_from_x` would repair that by ``delta I`` on ``X``, i.e.
    ``delta P`` on ``G``, with ``delta`` the negative eigenvalue over the least of ``P`` (the pair floor): rows
    whose certified values were negative on ``geometric:60:6:1``. Clarabel's proposals are used as they are (the
    repair moved the gaps of ``geometric:30:6:3`` / ``:5`` from 6.09 / 5.55 % to 6.12 / 5.59 %: the same rows up to
    1e-5, another path of the cutting planes).
    """
    if repair:
        ev, vec = np.linalg.eigh(0.5 * (g + g.T))
        if ev[0] < 0:
            g = g + (vec * np.clip(-ev, 0.0, None)) @ vec.T
        p = best_pair_weights(np.linalg.norm(np.linalg.solve(coords.T, g.T), axis=1), PAIR_FLOOR / p.size)
    pr = coords.T @ (p[:, None] * coords)
    pr = 0.5 * (pr + pr.T)
    ev, vec = np.linalg.eigh(pr)
    if ev[0] <= 0:
        return None
    agg_p = _Aggregate(agg.lam_nz, agg.q_nz, p, pr, ev, vec, agg.psi, agg.psi_d)
    return _row_from_x(spec, agg_p, g @ np.linalg.solve(pr, np.eye(pr.shape[0])) * root)


def saddle_bound(spec: DesignSpec, budget: float, agg: _Aggregate, poles: np.ndarray, mu: float,
                 w0: np.ndarray, scale: float, *, deadline: float, goal: float = np.inf,
                 rho: float | None = None, max_rounds: int | None = None, start: SaddleStart | None = None,
                 master: str | None = None) -> _SaddleProgress:
    """Cutting planes for the family's best row (module notes); every reported value is certified.

    Parameters
    ----------
    spec, budget : DesignSpec, float
    agg : _Aggregate
        The reference's spectrum, proven ``psi`` and pair weights (the first proximal centre is the
        segment ``X`` row of these weights, unless ``start`` is given; after that ``p`` is free).
    poles : ndarray
        Pole family of ``psi``.
    mu : float
        Shift of the pole at 0 (:func:`.bound_certificate._shifted`).
    w0 : ndarray of shape (m,)
        The reference design (first cut, and the start of the first row minimisation).
    scale : float
        The order of the objective ``/ c1`` (the SDP is solved in units of it).
    deadline : float
        ``time.perf_counter()`` value after which no new round starts.
    goal : float, default inf
        Stop once the certified value reaches it (``/ c1`` units); rounds whose model is at least the goal
        go on even when the certified value is within ``SADDLE_RTOL`` of the model.
    rho : float, optional
        Weight of the proximal term (scaled units); 0: plain Kelley, whose master values are upper
        bounds on the family's best (``_SaddleProgress.upper``; with the SCS master only as accurate
        as ``SCS_MASTER_EPS``). Default ``PROXIMAL`` (Clarabel master) or ``PROXIMAL_SCS``.
    max_rounds : int, optional
        Default ``MAX_ROUNDS`` (Clarabel master) or ``SCS_MAX_ROUNDS``.
    start : SaddleStart, optional
        A row of the earlier stages (same ``psi``, e.g. :mod:`.bound_xsdp`'s): its ``(G, p)`` is the first
        centre, its point a second cut, its certified value the one to beat (``value`` stays ``-inf``
        and ``w_best`` None when no round beats it).
    master : {"clarabel", "scs"}, optional
        The master's solver; default Clarabel up to ``CLARABEL_MASTER_MAX_N`` vehicles, SCS with warm
        starts above. Either only proposes rows: every value is certified in numpy.

    Returns
    -------
    _SaddleProgress
    """
    root = float(np.sqrt(scale))
    coords = agg.q_nz[1:, :] - agg.q_nz[:-1, :]
    out = _SaddleProgress(points=[w0])
    mats = [_psi_in_basis(spec, agg, w0) / root]
    center = (_segment_x(agg) @ agg.pr / root, agg.p.copy())
    to_beat, w_from = -np.inf, w0
    if start is not None:
        center = (start.xr @ start.agg.pr / root, start.agg.p.copy())
        to_beat, w_from = start.value, start.w
        out.points.append(start.w)
        mats.append(_psi_in_basis(spec, agg, start.w) / root)
    scs = (master or ("scs" if uses_scs_master(spec) else "clarabel")) == "scs"
    rho = (PROXIMAL_SCS if scs else PROXIMAL) if rho is None else rho
    max_rounds = (SCS_MAX_ROUNDS if scs else MAX_ROUNDS) if max_rounds is None else max_rounds
    scs_master = _WarmMaster(coords, rho, max_rounds + len(mats)) if scs else None
    while out.rounds < max_rounds and time.perf_counter() < deadline:
        if scs_master is not None:
            master = scs_master.solve(mats, center)
        else:
            master = _master(coords, mats, PAIR_FLOOR, center, rho)
        if master is None:
            break
        model, g, p = master
        if rho == 0:
            out.upper = min(out.upper, model * scale)
        out.rounds += 1
        row = _row_of(spec, agg, coords, g, p, root, repair=scs)
        if row is None:
            break
        w_min = minimise_rows(spec, budget, [row], poles, mu, w_from)  # from the best point so far
        value = -np.inf
        if np.linalg.eigvalsh(spec.laplacian(w_min))[1] > 1e-9:
            value = _certified_at(spec, budget, [row], poles, mu, w_min)
        out.rows.append(row)
        out.history.append((model * scale, value))
        if value > max(out.value, to_beat):  # a serious step: the centre moves to the best row
            out.value, out.w_best, center, w_from = value, w_min, (g, p), w_min
            out.center = center
        best = max(out.value, to_beat)
        if best >= goal or (model * scale < goal and best >= model * scale * (1 - SADDLE_RTOL)):
            break  # the goal reached, or the model (at its own solution) neither reaches it nor promises more
        mats.append(_psi_in_basis(spec, agg, w_min) / root)
        out.points.append(w_min)
    return out


def uses_scs_master(spec: DesignSpec) -> bool:
    """Whether the master of :func:`saddle_bound` is SCS's (:class:`_WarmMaster`) by default: above ``CLARABEL_MASTER_MAX_N``."""
    return spec.n > CLARABEL_MASTER_MAX_N


def gap_above_goal(st, value: float) -> bool:
    """Whether the certified ``value`` (reported units) leaves a gap in ``sigma`` above ``SADDLE_GAP`` to the reference."""
    return value < (1.0 - SADDLE_GAP) * st.reference_value()


def saddle_follows(spec: DesignSpec, st) -> bool:
    """Whether :func:`saddle_stage` can run after the earlier stages (worst-pair objective, a feasible reference,
    ``n <= SADDLE_MAX_N``, free edges); it then runs if their gap is above ``SADDLE_GAP`` and time is left."""
    return st.objective == "worst" and st.feasible_ref and spec.n <= SADDLE_MAX_N and spec.m > 0


def saddle_stage(spec: DesignSpec, budget: float, st, p_ref: np.ndarray, best_value: float,
                 deadline: float, *, warm: SaddleStart | None = None) -> tuple[float, np.ndarray] | None:
    """The final stage of :func:`.lower_bound.risk_lower_bound`: ``(certified value, point)`` or None.

    Runs only where :func:`saddle_follows`, with a gap in ``sigma`` above ``SADDLE_GAP`` after the earlier
    stages (``best_value``, in the reported units) and at least ``START_SECONDS`` left. ``st`` is the
    bound's setup (reference, proven grid, poles, split). ``warm``: the SDP row of :mod:`.bound_xsdp`
    (10 % floor, the same ``psi``), where the cutting planes start (:func:`saddle_bound`); without it
    the segment row of the 10 %-floored ``p_ref``. The value is in the reported units (``sigma``), already
    capped by the split bound and the rounding factor; None when no round beats ``best_value``'s row.
    """
    if not saddle_follows(spec, st) or deadline - time.perf_counter() < START_SECONDS:
        return None
    if not gap_above_goal(st, best_value):
        return None
    agg = warm.agg if warm is not None else _aggregate_parts(spec, st.ref, with_floor(p_ref, 0.1), st.grid,
                                                             st.poles, st.ell)
    if agg is None:
        return None
    goal = (1.0 - SADDLE_GAP) ** 2 * st.ref_obj / (1.0 - 1e-9)  # the gap target, in rows' units
    found = saddle_bound(spec, budget, agg, st.poles, st.s, st.ref, st.ref_obj, deadline=deadline, goal=goal,
                         start=warm)
    if found.w_best is None or not np.isfinite(found.value):
        return None
    return st.to_value(min(found.value, st.split)), found.w_best
