r"""Certified global lower bound on the risk-minimal design (issue 7, section 2).

Over every feasible weight vector ``w`` of a :class:`DesignSpec` (bounds, fixed edges,
``sum(all weights) <= B``, ``L(w) <= ceiling I``) this bounds from below

* ``objective="worst"``: ``min_w max_j sigma_j(w)``,
* ``objective="mean"``: ``min_w sum_j sigma_j(w)^2``.

Construction
------------
``sigma_j^2 = c1 e_j^T F(L) e_j`` with ``F(lam) = f(lam tau, beta tau)`` on the non-zero
spectrum. Each *minorant* ``psi_r(lam) = b_r + k_r lam + sum_i a_ri / (lam + c_i)``
(``a >= 0``, :mod:`risk_core.minorants`) is proven ``<= F`` on ``(0, ceiling]``, so

.. math:: \sigma_j^2(w) \ge c_1 \phi_r(w) := c_1\bigl(2 b_r + k_r e_j^T L e_j
          + \textstyle\sum_i a_{ri}\, e_j^T M_i(w)^{-1} e_j\bigr)

for every feasible connected ``w`` and every minorant ``r`` attached to pair ``j``, with
``M_i = L + c_i I`` (``M_i = L + mu 11^T/n`` for ``c_i = 0``: ``e_j`` is orthogonal to ``1``).
Minorants are fitted per pair to the pair's spectral measure at the reference design
(an LP), then re-fitted at the minimiser of the previous round (a cutting-plane
iteration; the bound can only grow). The convex programme

.. math:: \min_{w, S_i, t}\ t \quad\text{s.t.}\quad t \ge \phi_r(w, S),\quad
          \begin{bmatrix} M_i(w) & E \\ E^T & S_i \end{bmatrix} \succeq 0,\quad
          \text{ceiling}\,I - L(w) \succeq 0,\quad w \in W

(one LMI of size ``2n - 1`` per pole; ``S_i >= E^T M_i^{-1} E`` bounds every pair at once)
is solved with Clarabel or SCS.

Certificate (independent of the solver's accuracy)
--------------------------------------------------
For any ``p >= 0`` with ``sum p = 1`` (``worst``; for ``mean``: ``sum_r p_r = 1`` per pair),
any vectors ``u_ij`` and any ``Y >= 0``, every feasible ``w`` satisfies

.. math:: \max_j \sigma_j^2/c_1 \ \ge\ \sum_r p_r \phi_r(w) \ \ge\
          \alpha - \text{ceiling}\,\mathrm{tr}\,Y + \langle L(w), K + Y\rangle,

because ``e^T M^{-1} e >= 2 u^T e - u^T M u`` for every ``u`` and ``<Y, ceiling I - L> >= 0``;
here ``d_ij = sum_{r in pair j} p_r a_ri``, ``K = sum_r p_r k_r e_j e_j^T - sum_ij d_ij u_ij u_ij^T``
and ``alpha = sum_r 2 p_r b_r + sum_ij d_ij (2 u_ij^T e_j - u_ij^T (M_i - L) u_ij)``. The right
side is affine in ``w``; its exact minimum over the box and budget (implied finite upper
bounds of :meth:`DesignSpec.implied_upper`) is the certified bound. We take ``p`` from the
solver's multipliers of ``t >= phi_r`` (clipped, normalised), ``u_ij = M_i(w_sdp)^{-1} e_j``
computed in numpy at the solver's minimiser, and ``Y`` from the ceiling LMI's multiplier
(projected onto the PSD cone; ``Y = 0`` is also tried). Inexact duals only weaken the bound,
never invalidate it. Reported values are multiplied by ``1 - VALUE_RTOL`` against rounding.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

import risk_core as rc
from netdesign.design.certify import _min_over_nu, _psd_part
from netdesign.design.sdp import check_solver, laplacian_operator
from netdesign.design.spec import DesignSpec
from netdesign.exceptions import InfeasibleDesignError
from risk_core._validation import check_positive
from risk_core.minorants import Minorant, fit_minorant, minorant_grid, prove_minorant

__all__ = ["OBJECTIVES", "VALUE_RTOL", "RiskLowerBound", "risk_lower_bound"]

OBJECTIVES = ("worst", "mean")
#: Relative safety factor applied to the certified value (floating-point evaluation of the bound).
VALUE_RTOL = 1e-9
_MAX_ROUNDS = 4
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
        })


def _pair_matrix(n: int) -> np.ndarray:
    """``E`` of shape (n, n-1): column ``j`` is ``e_{j+1} - e_j`` (0-based nodes)."""
    e = np.zeros((n, n - 1))
    idx = np.arange(n - 1)
    e[idx + 1, idx] = 1.0
    e[idx, idx] = -1.0
    return e


def _uniform_weights(spec: DesignSpec, budget: float) -> np.ndarray:
    """Equal free weights spending the budget, clipped to the bounds and scaled into the ceiling."""
    room = budget - spec.fixed_sum
    w = np.clip(np.full(spec.m, room / max(spec.m, 1)), spec.lower, spec.implied_upper(budget))
    top = np.linalg.eigvalsh(spec.laplacian(w))[-1]
    if top > spec.ceiling:
        w = np.maximum(w * spec.ceiling / top * (1 - 1e-9), spec.lower)
    return w


def _spectrum(spec: DesignSpec, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues and the pair measures ``(e_j^T q_k)^2``, shape (n-1, n), of a design."""
    lam, q = np.linalg.eigh(spec.laplacian(w))
    return lam, (q[1:, :] - q[:-1, :]) ** 2


def _pole_family(lam: np.ndarray, ceiling: float, count: int) -> np.ndarray:
    lo = max(float(lam[1]), 1e-9 * ceiling)
    hi = max(float(lam[-1]), lo)
    return np.r_[0.0, np.geomspace(0.05 * lo, 20.0 * hi, count)] if count else np.zeros(1)


@dataclass
class _Rows:
    """Minorants attached to pairs: one row per (pair, minorant)."""

    pair: list[int] = field(default_factory=list)
    psi: list[Minorant] = field(default_factory=list)

    def add(self, j: int, psi: Minorant) -> None:
        self.pair.append(j)
        self.psi.append(psi)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        b = np.array([p.b for p in self.psi])
        k = np.array([p.k for p in self.psi])
        a = np.array([p.a for p in self.psi])
        return np.array(self.pair, dtype=int), b, k, a


def _fit_round(spec: DesignSpec, w: np.ndarray, grid, poles: np.ndarray, rows: _Rows) -> int:
    """Fit and prove one minorant per pair at design ``w``; append them; return how many were added."""
    lam, mass = _spectrum(spec, w)
    added = 0
    if lam[1] <= 1e-12 * max(1.0, lam[-1]):
        return 0
    for j in range(spec.n - 1):
        psi = fit_minorant(lam[1:], mass[j, 1:], grid, poles)
        psi = None if psi is None else prove_minorant(psi, grid)
        if psi is not None:
            rows.add(j, psi)
            added += 1
    return added


def _phi_values(spec: DesignSpec, w: np.ndarray, rows: _Rows, poles: np.ndarray) -> np.ndarray:
    """``phi_r(w)`` of every row, exactly (eigen-decomposition)."""
    lam, mass = _spectrum(spec, w)
    pair, b, k, a = rows.arrays()
    nz = lam > 1e-12 * max(1.0, lam[-1])
    if nz.sum() < spec.n - 1:
        return np.full(pair.size, np.inf)
    lin = mass[:, nz] @ lam[nz]
    inv = np.stack([mass[:, nz] @ (1.0 / (lam[nz] + c)) for c in poles], axis=1)  # (n-1, p)
    return 2.0 * b + k * lin[pair] + np.sum(a * inv[pair], axis=1)  # |e_j|^2 = 2


def _certified(spec: DesignSpec, budget: float, rows: _Rows, poles: np.ndarray, mu: float, p: np.ndarray,
               w_at: np.ndarray, y: np.ndarray | None) -> float:
    """The weak-duality bound of the module notes on ``max_j sigma_j^2 / c1`` (or the sum, for ``mean``)."""
    n = spec.n
    e = _pair_matrix(n)
    pair, b, k, a = rows.arrays()
    lap = spec.laplacian(w_at)
    ones = np.full((n, n), 1.0 / n)
    d = np.zeros((len(poles), n - 1))
    for i in range(len(poles)):
        np.add.at(d[i], pair, p * a[:, i])
    kmat = np.zeros((n, n))
    kdiag = np.zeros(n - 1)
    np.add.at(kdiag, pair, p * k)
    kmat += (e * kdiag) @ e.T
    alpha = 2.0 * float(p @ b)  # e_j^T (b I) e_j = 2 b
    for i, c in enumerate(poles):
        if not np.any(d[i] > 0):
            continue
        extra = mu * ones if c == 0 else c * np.eye(n)
        u = np.linalg.solve(lap + extra, e)  # u_ij = M_i^{-1} e_j, columns
        du = u * d[i]
        alpha += float(2.0 * np.sum(du * e) - np.sum(du * (extra @ u)))
        kmat -= du @ u.T
    best = -math.inf
    for yy in ([None] if y is None else [None, y]):
        g = kmat if yy is None else kmat + yy
        const = alpha - (0.0 if yy is None else spec.ceiling * float(np.trace(yy)))
        if spec.fixed_edges.size:
            fu, fv = spec.fixed_edges[:, 0], spec.fixed_edges[:, 1]
            const += float(spec.fixed_weights @ (g[fu, fu] + g[fv, fv] - 2 * g[fu, fv]))
        u_, v_ = spec.edges[:, 0], spec.edges[:, 1]
        ge = g[u_, u_] + g[v_, v_] - 2 * g[u_, v_]
        if spec.m:
            hi = spec.implied_upper(budget)
            const -= _min_over_nu(-ge, spec.lower, hi, budget - spec.fixed_sum)
        best = max(best, const)
    return best


class _Relaxation:
    """The convex programme of one round (scaled: weights by ``s``, objective by ``f_scale``)."""

    def __init__(self, spec: DesignSpec, budget: float, rows: _Rows, poles: np.ndarray, objective: str,
                 s: float, f_scale: float) -> None:
        n, m = spec.n, spec.m
        pair, b, k, a = rows.arrays()
        used = np.flatnonzero(a.max(axis=0) > 0)
        self.w = cp.Variable(m, nonneg=True)
        vec = laplacian_operator(n, spec.edges) @ self.w
        if spec.fixed_edges.size:
            vec = vec + spec.laplacian(np.zeros(m)).ravel(order="F") / s
        lap = cp.reshape(vec, (n, n), order="F")
        e = _pair_matrix(n)
        cons: list[cp.Constraint] = []
        diag_terms = 0
        for i in used:
            c = poles[i]
            shift = np.full((n, n), 1.0 / n) if c == 0 else (c / s) * np.eye(n)
            sv = cp.Variable((n - 1, n - 1), symmetric=True)
            cons.append(cp.bmat([[lap + shift, e], [e.T, sv]]) >> 0)
            # a / (lam + c) = (a / s) / (lam/s + c/s)
            diag_terms = diag_terms + cp.multiply(a[:, i] / (s * f_scale), cp.diag(sv)[pair])
        gmat = (e[spec.edges[:, 0], :] - e[spec.edges[:, 1], :]) ** 2  # (m, n-1): e_j^T L_e e_j
        lin = gmat.T @ self.w
        if spec.fixed_edges.size:
            gf = (e[spec.fixed_edges[:, 0], :] - e[spec.fixed_edges[:, 1], :]) ** 2
            lin = lin + (gf.T @ spec.fixed_weights) / s
        phi = 2.0 * b / f_scale + cp.multiply(k * s / f_scale, lin[pair]) + diag_terms
        self.ceiling = spec.ceiling / s * np.eye(n) - lap >> 0
        cons.append(self.ceiling)
        cons.append(cp.sum(self.w) <= (budget - spec.fixed_sum) / s)
        if np.any(spec.lower > 0):
            cons.append(self.w >= spec.lower / s)
        fin = np.isfinite(spec.upper)
        if fin.any():
            cons.append(self.w[np.flatnonzero(fin)] <= spec.upper[fin] / s)
        if objective == "worst":
            self.t = cp.Variable()
            self.epi = self.t >= phi
            goal = self.t
        else:
            self.t = cp.Variable(n - 1)
            self.epi = self.t[pair] >= phi
            goal = cp.sum(self.t)
        cons.append(self.epi)
        self.problem = cp.Problem(cp.Minimize(goal), cons)
        self.pair = pair
        self.objective = objective
        self.s, self.f_scale = s, f_scale

    def solve(self, solver: str, time_limit: float) -> tuple[str, str]:
        opts: dict[str, object] = {}
        if solver == "scs":
            opts = {"eps_abs": 1e-6, "eps_rel": 1e-6, "max_iters": 100_000, "time_limit_secs": max(time_limit, 1.0)}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self.problem.solve(solver=solver.upper(), **opts)
        except (cp.error.SolverError, ArithmeticError, ValueError) as exc:
            return "error", f"{type(exc).__name__}: {exc}"
        return str(self.problem.status), ""

    def multipliers(self, n: int) -> np.ndarray | None:
        p = self.epi.dual_value
        if p is None:
            return None
        p = np.clip(np.asarray(p, dtype=float).ravel(), 0.0, None)
        if self.objective == "worst":
            tot = p.sum()
            return p / tot if tot > 0 else None
        tot = np.zeros(n - 1)
        np.add.at(tot, self.pair, p)
        if np.any(tot <= 0):
            return None
        return p / tot[self.pair]

    def ceiling_dual(self) -> np.ndarray | None:
        y = self.ceiling.dual_value
        if y is None:
            return None
        # scaled problem: <Y_hat, ceiling/s I - L/s> with objective t/f_scale -> Y = Y_hat f_scale / s
        return _psd_part(np.asarray(y, dtype=float)) * self.f_scale / self.s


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
        Free weights of a good design (e.g. the optimiser's best local design); the
        minorants are fitted to its spectrum first. Default: equal weights spending the
        budget (scaled into the ceiling).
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
    c1 = rc.variance_constant(tau=p.tau, g=p.g)
    grid = minorant_grid(p.tau, p.beta, spec.ceiling)
    if ref is None or np.linalg.eigvalsh(spec.laplacian(ref))[1] <= 1e-12:
        ref = _uniform_weights(spec, budget)
    lam_ref = np.linalg.eigvalsh(spec.laplacian(ref))
    poles = _pole_family(lam_ref, spec.ceiling, 10 if spec.n <= 40 else 4)
    s = max(2.0 * (budget) / (spec.n - 1), 1e-12)
    s = min(s, spec.ceiling)
    f_scale = float(grid.f(np.array([s]))[0])
    mu = s

    def to_value(g: float) -> float:
        g = g * (1 - VALUE_RTOL)
        if objective == "worst":
            return math.sqrt(c1 * g) if g > 0 else 0.0
        return c1 * g if g > 0 else 0.0

    rows = _Rows()
    _fit_round(spec, ref, grid, poles, rows)
    ref_sigma = fit_ratio = None
    state = rc.steady_state(spec.graph(ref), tau=p.tau, beta=p.beta, g=p.g)
    feasible_ref = (ref.sum() + spec.fixed_sum <= budget * (1 + 1e-9)
                    and lam_ref[-1] <= spec.ceiling * (1 + 1e-9) and np.all(np.isfinite(state.sigma)))
    if rows.psi:
        phi_ref = _phi_values(spec, ref, rows, poles)
        if objective == "worst":
            ref_sigma = float(state.sigma.max())
            fit_ratio = float(c1 * phi_ref.max() / ref_sigma**2)
        else:
            ref_sigma = float(np.sum(state.sigma**2))
            best = np.full(spec.n - 1, -np.inf)
            np.maximum.at(best, np.array(rows.pair), phi_ref)
            fit_ratio = float(c1 * best.sum() / ref_sigma)
        if not feasible_ref:
            ref_sigma = None
    values: list[float] = []
    solver_values: list[float] = []
    best_value, best_w, message = 0.0, None, ""
    for _ in range(_MAX_ROUNDS):
        if not rows.psi:
            message = "no minorant could be fitted and proven"
            break
        prog = _Relaxation(spec, budget, rows, poles, objective, s, f_scale)
        status, msg = prog.solve(name, limit - (time.perf_counter() - start))
        if prog.w.value is None:
            message = f"solver {name} returned {status} {msg}".strip()
            break
        w_sdp = np.clip(np.asarray(prog.w.value, dtype=float) * s, spec.lower, spec.implied_upper(budget))
        pm = prog.multipliers(spec.n)
        solver_values.append(to_value(float(prog.problem.value) * f_scale))
        if pm is not None and np.linalg.eigvalsh(spec.laplacian(w_sdp))[1] > 0:
            g = _certified(spec, budget, rows, poles, mu, pm, w_sdp, prog.ceiling_dual())
            v = to_value(g)
            values.append(v)
            if v > best_value:
                best_value, best_w = v, w_sdp
        if time.perf_counter() - start > limit:
            break
        if len(values) >= 2 and values[-1] <= values[-2] * (1 + 1e-3):
            break
        if _fit_round(spec, w_sdp, grid, poles, rows) == 0:
            break
    seconds = time.perf_counter() - start
    status = "certified" if best_value > 0 else "failed"
    if not message:
        message = (f"certified lower bound after {len(values)} round(s)" if status == "certified"
                   else "no round produced a positive certified bound")
    return RiskLowerBound(objective, best_value, status, message, seconds, name, len(values), tuple(values),
                          tuple(solver_values), len(rows.psi), tuple(float(c) for c in poles), best_w,
                          ref_sigma, fit_ratio)
