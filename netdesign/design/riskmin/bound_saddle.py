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
``phi(G, p) = min_w h_{G,p}(w)``; :func:`saddle_bound` maximises it by Kelley's cutting planes:

1. master: ``max_{G,p} min_i h_{G,p}(w_i)`` over the points ``w_i`` found so far, one SDP with the
   Schur block ``[[T, G], [G^T, P_r]] >= 0`` (``tr T >= tr(G P_r^{-1} G^T)``) and ``sym G >= 0``; its value
   is an *upper* bound on the family's best (``h`` at the ``w_i`` only);
2. the row of the master's ``(G, p)`` is minimised over the box, budget and ceiling
   (:func:`.bound_descent.minimise_rows`), and its weak-duality certificate at the minimiser
   (:func:`.bound_certificate._certified_at`) is a certified lower bound, valid for any ``(G, p)``;
3. the minimiser is added to the points.

The solver only proposes rows and points; each certified value is rebuilt in numpy, so an inexact
SDP or minimiser weakens the bound, never invalidates it. On ``geometric:30:6:1`` (budget 180) the
master falls from 0.992 to 0.890 of the local optimum's ``sigma^2`` in ten rounds while the certified
value rises to 0.885: this family cannot certify 5 % in ``sigma`` there (that needs 0.9025), however
its rows are chosen (:doc:`/theory/risk_bound_spread`).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

from netdesign.design.riskmin.bound_certificate import _certified_at
from netdesign.design.riskmin.bound_descent import minimise_rows
from netdesign.design.riskmin.bound_multipliers import with_floor
from netdesign.design.riskmin.bound_rows import _Aggregate, _aggregate_parts, _Row, _row_from_x
from netdesign.design.solvers import CLARABEL_OPTIONS
from netdesign.design.spec import DesignSpec

__all__: list[str] = []

#: Largest ``n`` for which the saddle stage runs (its SDP has a ``2(n-1)`` Schur block: about 5-20 s
#: per round at ``n = 30`` on two shared cores, several times that at ``n = 60``).
SADDLE_MAX_N = 40
#: Share of the pair weights spread evenly in the master (keeps ``P_r`` invertible).
PAIR_FLOOR = 1e-3
#: Stop when the master (upper) and the best certified value are this close (relative).
SADDLE_RTOL = 2e-3
#: Most rounds of the cutting-plane loop.
MAX_ROUNDS = 16
#: The stage runs only when the certified gap in sigma after the earlier stages is above this, and stops
#: once it is reached: the issue's "certified" (5 %). Below it the earlier stages are already as good as
#: this family gets on the cases measured (communities: 2.6 %, pcycle: about 1 %), and each round costs an SDP.
SADDLE_GAP = 0.05
#: The stage starts only with at least this many seconds left before the deadline (one round at
#: ``n = 30`` takes 3-20 s); after that no new round starts past the deadline (a round may overrun it).
START_SECONDS = 10.0


@dataclass
class SaddleResult:
    """What :func:`saddle_bound` found (``/ c1`` units, like the rows).

    Attributes
    ----------
    value : float
        Best certified lower bound (``-inf`` if no round produced one).
    upper : float
        The last master value: an upper bound on what any row of the family can certify
        (``inf`` if no master was solved).
    rounds : int
    rows : list of _Row
        The rows of every round (each valid on its own).
    w_best : ndarray or None
        The point whose certificate gave ``value``.
    history : list of tuple of float
        ``(master, certified)`` per round.
    """

    value: float = -np.inf
    upper: float = np.inf
    rounds: int = 0
    rows: list[_Row] = field(default_factory=list)
    w_best: np.ndarray | None = None
    history: list[tuple[float, float]] = field(default_factory=list)


def _psi_in_basis(spec: DesignSpec, agg: _Aggregate, w: np.ndarray) -> np.ndarray:
    """``Q0^T psi(L(w)) Q0`` on the complement of ``1`` (``Q0``: the reference's non-zero eigenvectors)."""
    lam, v = np.linalg.eigh(spec.laplacian(w))
    m = agg.q_nz.T @ v[:, 1:]
    return (m * agg.psi(lam[1:])) @ m.T


def _master(coords: np.ndarray, mats: list[np.ndarray], floor: float) -> tuple[float, np.ndarray, np.ndarray] | None:
    """``max_{G,p} min_i 2 tr(M_i sym G) - tr(G P^{-1} G^T)`` (scaled units); ``(value, G, p)`` or None."""
    k = coords.shape[1]
    p = cp.Variable(k, nonneg=True)
    g = cp.Variable((k, k))
    t = cp.Variable((k, k), symmetric=True)
    s = cp.Variable()
    pr = coords.T @ cp.diag(p) @ coords
    z = (g + g.T) / 2
    cons = [cp.sum(p) == 1, p >= floor / k, cp.bmat([[t, g], [g.T, (pr + pr.T) / 2]]) >> 0, z >> 0]
    cons += [s <= 2 * cp.trace(mat @ z) - cp.trace(t) for mat in mats]
    prob = cp.Problem(cp.Maximize(s), cons)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prob.solve(solver="CLARABEL", **CLARABEL_OPTIONS)
    except (cp.error.SolverError, ArithmeticError, ValueError):
        return None
    if g.value is None or p.value is None or prob.value is None:
        return None
    pv = np.clip(np.asarray(p.value, dtype=float), floor / k, None)
    return float(prob.value), np.asarray(g.value, dtype=float), pv / pv.sum()


def _row_of(spec: DesignSpec, agg: _Aggregate, coords: np.ndarray, g: np.ndarray, p: np.ndarray,
            root: float) -> _Row | None:
    """The aggregate row of ``(G, p)`` (``X_r = G P_r^{-1}``), with ``agg``'s proven ``psi``."""
    pr = coords.T @ (p[:, None] * coords)
    pr = 0.5 * (pr + pr.T)
    ev, vec = np.linalg.eigh(pr)
    if ev[0] <= 0:
        return None
    agg_p = _Aggregate(agg.lam_nz, agg.q_nz, p, pr, ev, vec, agg.psi, agg.psi_d)
    return _row_from_x(spec, agg_p, g @ np.linalg.solve(pr, np.eye(pr.shape[0])) * root)


def saddle_bound(spec: DesignSpec, budget: float, agg: _Aggregate, poles: np.ndarray, mu: float,
                 w0: np.ndarray, scale: float, *, deadline: float, goal: float = np.inf,
                 points: list[np.ndarray] | None = None, max_rounds: int = MAX_ROUNDS) -> SaddleResult:
    """Kelley's cutting planes for the family's best row (module notes); every reported value is certified.

    Parameters
    ----------
    spec, budget : DesignSpec, float
    agg : _Aggregate
        The reference's spectrum and proven ``psi`` (its pair weights are not used: ``p`` is free).
    poles : ndarray
        Pole family of ``psi``.
    mu : float
        Shift of the pole at 0 (:func:`.bound_certificate._shifted`).
    w0 : ndarray of shape (m,)
        The reference design (first cut, and the start of every row minimisation).
    scale : float
        The order of the objective ``/ c1`` (the SDP is solved in units of it).
    deadline : float
        ``time.perf_counter()`` value after which no new round starts.
    goal : float, default inf
        Stop once the certified value reaches it (``/ c1`` units).
    points : list of ndarray, optional
        Further designs to cut at from the start.
    max_rounds : int, default MAX_ROUNDS

    Returns
    -------
    SaddleResult
    """
    root = float(np.sqrt(scale))
    coords = agg.q_nz[1:, :] - agg.q_nz[:-1, :]
    mats = [_psi_in_basis(spec, agg, w) / root for w in [w0, *(points or [])]]
    out = SaddleResult()
    while out.rounds < max_rounds and time.perf_counter() < deadline:
        master = _master(coords, mats, PAIR_FLOOR)
        if master is None:
            break
        upper, g, p = master
        out.upper = min(out.upper, upper * scale)
        out.rounds += 1
        row = _row_of(spec, agg, coords, g, p, root)
        if row is None:
            break
        w_min = minimise_rows(spec, budget, [row], poles, mu, w0)
        value = -np.inf
        if np.linalg.eigvalsh(spec.laplacian(w_min))[1] > 1e-9:
            value = _certified_at(spec, budget, [row], poles, mu, w_min)
        out.rows.append(row)
        out.history.append((upper * scale, value))
        if value > out.value:
            out.value, out.w_best = value, w_min
        if out.value >= goal or out.value >= out.upper * (1 - SADDLE_RTOL):
            break
        mats.append(_psi_in_basis(spec, agg, w_min) / root)
    return out


def saddle_stage(spec: DesignSpec, budget: float, st, p_ref: np.ndarray, best_value: float,
                 deadline: float) -> tuple[float, np.ndarray] | None:
    """The final stage of :func:`.lower_bound.risk_lower_bound`: ``(certified value, point)`` or None.

    Runs only for the worst-pair objective with a feasible reference, ``n <= SADDLE_MAX_N``, a gap in
    ``sigma`` above ``SADDLE_GAP`` after the earlier stages (``best_value``, in the reported units) and at
    least ``START_SECONDS`` left. ``st`` is the bound's setup (reference, proven grid, poles, split).
    The value is in the reported units (``sigma``), already capped by the split bound and the rounding factor.
    """
    if (st.objective != "worst" or not st.feasible_ref or spec.n > SADDLE_MAX_N or spec.m == 0
            or deadline - time.perf_counter() < START_SECONDS):
        return None
    ref_value = st.reference_value()
    if best_value >= (1.0 - SADDLE_GAP) * ref_value:
        return None
    agg = _aggregate_parts(spec, st.ref, with_floor(p_ref, 0.1), st.grid, st.poles, st.ell)
    if agg is None:
        return None
    goal = (1.0 - SADDLE_GAP) ** 2 * st.ref_obj / (1.0 - 1e-9)  # the gap target, in rows' units
    found = saddle_bound(spec, budget, agg, st.poles, st.s, st.ref, st.ref_obj, deadline=deadline, goal=goal)
    if found.w_best is None or not np.isfinite(found.value):
        return None
    return st.to_value(min(found.value, st.split)), found.w_best
