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

Where the active pairs' vectors spread over the spectrum (issue 14)
-------------------------------------------------------------------
On candidates where adjacent vehicles are not always linked (``geometric:N:D:S``,
``communities:N:B:S``) the active pair ``e_j`` joins two vehicles that are far apart in the
graph: its spectral measure spreads over one to two decades (``geometric:30:6:1``, budget 180:
78 % of ``e_j^T F e_j`` from ``[lambda_2, 2.5 lambda_2]``, the rest up to ``100 lambda_2``). The fit
of ``psi`` is then still fine (``tr(psi^2 P) / tr(F P) = 0.9995``); what fails is ``X``:
``sym(psi(L0) P)`` is far from PSD, and the segment ``X`` keep only 0.43 (geometric) / 0.74
(communities) of ``tr(psi^2 P)``; with a rank-one ``P`` any admissible ``X`` loses exactly the
variance of ``psi`` under the pair's measure. Two changes close most of it:

* ``X`` need not be symmetric: ``(psi - X) P (psi - X)^T >= 0`` for every ``X``, so
  ``tr(psi^2 P) >= 2 tr(psi Z) - tr(X P X^T)`` with ``Z = (X P + P X^T) / 2``;
* the ``X`` that maximises the *tangent certificate* at the reference (not ``h(w0)``) is one small
  SDP (:mod:`.bound_xsdp`, ``n <= 72``), with a 10 % floor on the pair weights (more freedom
  for ``X`` at a small cost in the weighting); rows with 50 % and 100 % floors and the segment
  ``X`` are tried too (cheap at any ``n``), except where the saddle stage follows (its free pair
  weights contain them: on ``geometric:30:6:S`` they certified nothing);
* the SDP's row weighs its value at the reference too, and is minimised over the polytope in
  numpy, the certificate taken at the minimiser (:mod:`.bound_descent`, the second-order
  certificate: ``geometric:30:6:1`` 9.9 % -> 7.1 %).

Per-pair minorants do not help there (``psi_j <= F`` keeps 0.34-0.44 of ``e_j^T F e_j``: the Jensen
gap of ``F ~ 1/lambda^2`` over a spread measure), nor negative poles on ``lambda_2 >= ell``
(0.82 at ``ell = 0.95 lambda_2``).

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

Scale
-----
The tangent is computed in the eigenbasis of ``L(w_at)`` (:mod:`.bound_certificate`: one
eigendecomposition and ``O(n^2 r)`` products per row, no inverse), row data from ``O(m n)`` edge
norms, and the multipliers from the near-active pairs only with a low-rank form of the divided
differences (:mod:`.bound_multipliers`); the ``n x n`` LMIs of the relaxation are solved only up
to ``RELAX_MAX_N`` vehicles.

The tangent at the reference loses about ``m`` times the relative stationarity residual of the
row there (the affine minimum moves the budget to the edges with the most negative reduced
gradient): at ``band:1000:5`` (``m = 4985``, budget 10 000) the row keeps 0.9994 of the objective at
the design (KKT residual 1.3e-4) but its tangent only 0.83 (gap 8.9 % in sigma). Above
``XSDP_MAX_N`` vehicles (up to ``NEWTON_MAX_M`` free edges, :func:`minimises_rows`) the reference
row is therefore minimised over the box, budget and ceiling by projected Newton
(:mod:`.bound_newton`: exact Hessian, ``m^3 / 3`` per step, 5-7 steps to a relative Frank-Wolfe gap
of ``1e-6``) and the certificate is taken at its minimiser: ``band:1000:5`` 0.95 %, ``band:300:5``
0.11 %. What is left there is the pair weighting: at the row's minimiser ``sum_j p_j sigma_j^2`` is
1.4 % below the objective (the fitted multipliers of a residual-1e-4 design move the weighted sum's
minimiser by 1341 edges to zero), and the row loses 0.5 % against it; a supergradient step on
``p`` (``p_j <- p_j (sigma_j^2(w_min) / mean)^20``) lost 2 % more, so none is taken.

Where the reference sits on the eigenvalue ceiling the Newton steps that raise ``lambda_n`` are
refused; the row is then minimised over the box, budget and ceiling along the log-det barrier path
(:mod:`.bound_ceiling`), and certified with the barrier's multiplier ``Y = kappa (C I - L)^{-1}``
(``barrier_dual`` of :func:`.bound_certificate._certified_at`): ``band:80:4`` with ceiling 12 (budget
400) from no bound to 4.1 %, ``geometric:500:8:10`` (budget 5000) to 79 % (its rows keep 0.12 of the
objective at the reference). The KKT fit of ``p`` includes the ceiling's multipliers there.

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
from dataclasses import dataclass, field, replace

import numpy as np

import risk_core as rc
from netdesign.design.riskmin.bound_ceiling import minimise_row_in_ceiling
from netdesign.design.riskmin.bound_certificate import (  # noqa: F401  (re-exported for the tests)
    VALUE_RTOL,
    _certified,
    _certified_at,
    _min_affine,
    _row_values,
    _Setup,
    _shifted,
    _tangent,
    certified_sigma,
)
from netdesign.design.riskmin.bound_multipliers import check_pair_weights, kkt_pair_weights, with_floor
from netdesign.design.riskmin.bound_reference import (  # noqa: F401  (_CLOSE, _NEWTON_FLOPS: re-exported)
    _CLOSE,
    _NEWTON_FLOPS,
    _close,
    _newton_rows_count,
    _reference_rows,
    minimises_rows,
)
from netdesign.design.riskmin.bound_relaxation import _Relaxation
from netdesign.design.riskmin.bound_rows import (  # noqa: F401
    _aggregate_parts,
    _aggregate_row,
    _pair_matrix,
    _pair_rows,
    _pole_family,
    _Row,
    _row_from_x,
    _segment_x,
    _spectrum,
    spec_poles,
)
from netdesign.design.riskmin.bound_saddle import saddle_follows, saddle_stage
from netdesign.design.riskmin.uniform import uniform_weights
from netdesign.design.solvers import check_solver
from netdesign.design.spec import DesignSpec
from netdesign.exceptions import InfeasibleDesignError
from risk_core._validation import check_positive
from risk_core.minorants import minorant_grid

__all__ = ["OBJECTIVES", "VALUE_RTOL", "RiskLowerBound", "minimises_rows", "risk_lower_bound"]

OBJECTIVES = ("worst", "mean")
_MAX_ROUNDS = 4
_DEFAULT_TIME = 60.0
#: Largest ``n`` for which the convex relaxation (``n x n`` LMIs in cvxpy) is solved; above it the
#: tangent certificates at the reference design are the bound.
RELAX_MAX_N = 80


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
        The point (free weights) at which the best certificate was taken: the reference, a row's
        minimiser (projected Newton, above ``XSDP_MAX_N`` vehicles) or a relaxation's minimiser.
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


def _split_bound(spec: DesignSpec, ell: float, objective: str) -> float:
    """Lower bound on the objective (``/ c1``) over designs with ``0 < lambda_2 < ell`` (module notes)."""
    n = spec.n
    p = spec.params
    f_ell = float(rc.delay_integral(ell * p.tau, p.beta * p.tau))
    path = 2.0 * (1.0 - math.cos(math.pi / n))  # lambda_2 of the unweighted path: q^T L_path q >= path
    return f_ell * path / (n - 1) if objective == "worst" else f_ell * path


#: The ceiling is lowered to ``2 budget`` (:func:`implied_ceiling`) where it is more than this many times higher.
IMPLIED_CEILING_RATIO = 100.0


def implied_ceiling(spec: DesignSpec, budget: float) -> DesignSpec:
    """``spec`` with its ceiling lowered to ``2 budget`` where that is far lower: the same feasible set.

    ``lambda_n(L(w)) <= sum_e w_e lambda_n(b_e b_e^T) = 2 sum_e w_e <= 2 budget`` for every design within
    the budget, so the ceiling ``min(ceiling, 2 budget)`` excludes none. The minorants are proven on
    ``[ell, ceiling]`` over a grid six decades deep: at tiny budgets (band:20:3 from about 1e-2 down) the
    spectrum sits below it, and on the implied interval a minorant is found. Only where the ceiling is more
    than :data:`IMPLIED_CEILING_RATIO` times ``2 budget``: nearer, the lower ceiling changes nothing but the
    time of the minorant fits (the resilient band:20:3 at budget 60, ceiling 157 against 120: the same bound,
    11.8 s against 8.9 s).
    """
    return spec if spec.ceiling <= IMPLIED_CEILING_RATIO * 2.0 * budget else replace(spec, ceiling=2.0 * budget)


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
    ref = None if reference_weights is None else spec.check_weights("reference_weights", reference_weights)
    return budget, ref, limit


def _setup(spec: DesignSpec, budget: float, objective: str, ref: np.ndarray | None) -> _Setup:
    p = spec.params
    n = spec.n
    c1 = rc.variance_constant(tau=p.tau, g=p.g)
    grid = minorant_grid(p.tau, p.beta, spec.ceiling)
    given = ref is not None and np.linalg.eigvalsh(spec.laplacian(ref))[1] > 1e-12
    if not given:
        ref = uniform_weights(spec, budget)
    lam_ref = np.linalg.eigvalsh(spec.laplacian(ref))
    poles = spec_poles(lam_ref, spec)
    s = min(max(2.0 * budget / (n - 1), 1e-12), spec.ceiling)
    f_scale = float(grid.f(np.array([s]))[0])
    state = rc.steady_state(spec.graph(ref), tau=p.tau, beta=p.beta, g=p.g)
    ref_obj = float(state.sigma.max() ** 2 if objective == "worst" else np.sum(state.sigma**2)) / c1
    feasible_ref = bool(ref.sum() + spec.fixed_sum <= budget * (1 + 1e-9)
                        and lam_ref[-1] <= spec.ceiling * (1 + 1e-9) and np.isfinite(ref_obj))
    # designs with lambda_2 < ell are bounded by _split_bound; the rows cover lambda_2 >= ell
    ell = 0.25 * float(lam_ref[1])
    while ell > grid.lam[0] * 2 and _split_bound(spec, ell, objective) < 4.0 * ref_obj:
        ell *= 0.5
    ell = max(ell, float(grid.lam[1]))
    return _Setup(objective, c1, grid, poles, s, f_scale, ref, ref_obj, feasible_ref, ell,
                  _split_bound(spec, ell, objective))




@dataclass
class _Progress:
    rows: list[_Row]
    values: list[float] = field(default_factory=list)
    solver_values: list[float] = field(default_factory=list)
    best_value: float = 0.0
    best_w: np.ndarray | None = None
    message: str = ""
    used_solver: str = "none"


def _newton_rows(spec: DesignSpec, budget: float, st: _Setup, pr: _Progress, deadline: float) -> None:
    """Reference rows minimised over the polytope (:mod:`.bound_newton`), each certified at its minimiser, in place.

    Rows in decreasing order of their value at the reference (an upper bound on their minimum; a row
    below the best certificate so far cannot beat it), at most :func:`_newton_rows_count` of them.
    """
    if not st.feasible_ref:
        return
    at_ref = _row_values(spec, st.ref, pr.rows, st.poles, st.s)
    for t, k in enumerate(np.argsort(-at_ref)):
        if t >= _newton_rows_count(spec) or time.perf_counter() > deadline:
            break
        if st.to_value(min(at_ref[k], st.split)) <= pr.best_value:
            break
        w_min = minimise_row_in_ceiling(spec, budget, pr.rows[k], st.poles, st.s, st.ref, deadline=deadline)
        v = st.to_value(min(_certified_at(spec, budget, [pr.rows[k]], st.poles, st.s, w_min, barrier_dual=True),
                            st.split))
        pr.values.append(v)
        if v > pr.best_value:
            pr.best_value, pr.best_w = v, w_min
        if _close(st, pr.best_value):
            return


def _relaxation_rounds(spec: DesignSpec, budget: float, st: _Setup, p_ref: np.ndarray, pr: _Progress,
                       pair_rounds: bool, name: str, start: float, limit: float) -> None:
    """Cutting-plane rounds of the convex relaxation (module notes), updating ``pr`` in place."""
    n = spec.n
    for _ in range(_MAX_ROUNDS):
        if not pr.rows:
            pr.message = "no minorant could be fitted and proven"
            return
        if _close(st, pr.best_value) or time.perf_counter() - start > limit:
            return  # the bound meets the reference design, or the time is up
        pr.used_solver = name
        prog = _Relaxation(spec, budget, pr.rows, st.poles, st.objective, st.s, st.f_scale, st.ell)
        status, msg = prog.solve(name, limit - (time.perf_counter() - start))
        if prog.w.value is None:
            pr.message = f"solver {name} returned {status} {msg}".strip()
            return
        w_sdp = np.clip(np.asarray(prog.w.value, dtype=float) * st.s, spec.lower, spec.implied_upper(budget))
        pi = prog.weights(n)
        pr.solver_values.append(st.to_value(float(prog.problem.value) * st.f_scale))
        if pi is not None and np.linalg.eigvalsh(spec.laplacian(w_sdp))[1] > 0:
            g = _certified(spec, budget, pr.rows, st.poles, prog.mu, pi, w_sdp, prog.ceiling_dual(),
                           prog.lower_dual(), st.ell)
            v = st.to_value(min(g, st.split))
            pr.values.append(v)
            if v > pr.best_value:
                pr.best_value, pr.best_w = v, w_sdp
        if len(pr.values) >= 3 and pr.values[-1] <= pr.values[-2] * (1 + 1e-3):
            return
        p_new = prog.pair_weights(pi, n) if pi is not None and st.objective == "worst" else p_ref
        new = [] if (agg := _aggregate_row(spec, w_sdp, p_new, st.grid, st.poles, st.ell)) is None else [agg]
        if pair_rounds:
            new.extend(_pair_rows(spec, w_sdp, st.grid, st.poles))
        if not new:
            return
        pr.rows.extend(new)


def _failed_why(fit_ratio: float | None, start: float, limit: float) -> str:
    """Why no round certified anything, where the time limit stopped the later rounds (geometric:500:8:1, budget 5000:
    the certificate at the design is 0, the rows minimised over the polytope certify 0.236 after 150 CPU s)."""
    if time.perf_counter() - start < limit:
        return ""
    fit = "" if fit_ratio is None else f"; the rows reach {fit_ratio:.2g} of the design's weighted variance there"
    return (f" within the time limit of {limit:.3g} s (none above 0 at the reference design{fit}); a longer "
            "time limit lets the later rounds run")


def risk_lower_bound(spec: DesignSpec, budget: float, *, objective: str = "worst",
                     reference_weights: np.ndarray | None = None, pair_weights: np.ndarray | None = None,
                     solver: str | None = None, time_limit: float | None = None) -> RiskLowerBound:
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
        the bound is within about 0.3% of it with no solver call on banded candidates.
        Default: equal weights spending the budget (scaled into the ceiling), followed by
        cutting-plane rounds of the convex relaxation; markedly weaker for large sparse problems.
    pair_weights : ndarray of shape (n-1,), optional
        ``objective="worst"``: the multipliers ``p`` of the active pairs at the reference design
        (non-negative; normalised onto the simplex), e.g. from the local optimiser. Any
        ``p`` gives a valid bound; the KKT multipliers make it tight. Default: fitted at the
        reference design from the near-active pairs' gradients
        (:func:`.bound_multipliers.kkt_pair_weights`, ``O(n^3 + |active| m n r)``). Ignored for
        ``mean`` (whose pair weights are all 1).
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
        Bad budget, objective, reference weights, pair weights, solver or time limit.
    InfeasibleDesignError
        Budget below what the fixed edges and lower bounds use.

    Examples
    --------
    >>> from netdesign.design.spec import make_spec
    >>> b = risk_lower_bound(make_spec("band:8:2"), 20.0)
    >>> b.status, bool(0 < b.value <= b.reference_sigma_max)
    ('certified', True)
    """
    start = time.perf_counter()
    budget, ref, limit = _check_inputs(spec, budget, objective, reference_weights, time_limit)
    spec = implied_ceiling(spec, budget)
    p_given = None
    if pair_weights is not None and objective == "worst":
        p_given = check_pair_weights(pair_weights, spec.n)
    name = check_solver(solver, spec.n)
    n = spec.n
    st = _setup(spec, budget, objective, ref)
    if objective != "worst":
        p_ref = np.ones(n - 1)
    else:
        p_ref = with_floor(p_given) if p_given is not None else kkt_pair_weights(spec, st.ref, budget)
    given = reference_weights is not None
    saddle_next = given and saddle_follows(spec, st)
    rows, first, pair_rounds, warm = _reference_rows(spec, budget, st, p_ref, saddle_next=saddle_next)
    fit_ratio = float(np.max(_row_values(spec, st.ref, rows, st.poles, st.s)) / st.ref_obj) if rows else None
    pr = _Progress(rows, [max(first)] if first else [])  # round 0: the best tangent certificate at the reference
    if first:
        pr.best_value, pr.best_w = max(first), st.ref
    # the relaxation's cutting planes pay off from a poor reference (uniform weights); from a local
    # optimum where the tangent-optimal X rows were needed they gain ~1 % at 20x the time
    if minimises_rows(spec) and rows and not pair_rounds and not _close(st, pr.best_value):
        _newton_rows(spec, budget, st, pr, start + limit)
    if n <= RELAX_MAX_N and not (given and (len(first) > 1 or saddle_next)):
        _relaxation_rounds(spec, budget, st, p_ref, pr, pair_rounds, name, start, limit)
    elif not rows:
        pr.message = "no minorant could be fitted and proven"
    if rows and given and (found := saddle_stage(spec, budget, st, p_ref, pr.best_value, start + limit,
                                                   warm=warm)) is not None:
        pr.values.append(found[0])  # the family's best row (bound_saddle), when the gap is still above 5 %
        if found[0] > pr.best_value:
            pr.best_value, pr.best_w = found
    status = "certified" if pr.best_value > 0 else "failed"
    message = pr.message or (f"certified lower bound after {len(pr.values)} round(s)" if status == "certified"
                             else "no round produced a positive certified bound" + _failed_why(fit_ratio, start, limit))
    return RiskLowerBound(objective, pr.best_value, status, message, time.perf_counter() - start, pr.used_solver,
                          len(pr.values), tuple(pr.values), tuple(pr.solver_values), len(pr.rows),
                          tuple(float(c) for c in st.poles), pr.best_w,
                          st.reference_value() if st.feasible_ref else None, fit_ratio, st.ell)
