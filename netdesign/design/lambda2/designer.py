"""Certified network design: maximise ``lambda_2``, or minimise the budget for a target.

Every design goes through the same pipeline: solve the SDP of :mod:`netdesign.design.lambda2.sdp`;
clean the weights (clip to the bounds, prune negligible weights, restore exact
feasibility by a scaling that only loses rounding-level accuracy); certify them
independently with :func:`netdesign.design.certify.certify_design`. A design that is not
certified ``optimal`` is re-solved: Clarabel's with SCS at a tighter tolerance,
SCS's with SCS at a tighter tolerance (unless it stopped at its iteration or time
limit) and then, up to ``CLARABEL_RETRY_MAX_N`` vehicles, with Clarabel; if no attempt
is optimal the best feasible design is returned with status ``inaccurate``, and
:class:`SolverFailedError` is raised when none is feasible. Conflicting
constraints raise :class:`InfeasibleDesignError` naming them.
"""

from __future__ import annotations

import sys
import time
from functools import cached_property

import numpy as np

import risk_core as rc
from netdesign.design.certify import DEFAULT_RTOL, Certificate, certify_design
from netdesign.design.lambda2.cleaning import (
    PRUNE_RTOL,
    SPARSE_PRUNE_RTOL,
    _lambda_max,
    _prune,
    _restore_max,
    _restore_min,
    binding_budget,
)
from netdesign.design.lambda2.formulation import (
    ESTIMATE_NOTICE_SECONDS,
    FORMULATIONS,
    SPARSE_MAX_DENSITY,
    SPARSE_MIN_N,
    Formulation,
    choose_formulation,
    estimate_seconds,
)
from netdesign.design.lambda2.result import Attempt, DesignResult, Kind
from netdesign.design.lambda2.sdp import MaxLambda2Program, MinBudgetProgram
from netdesign.design.lambda2.sdp_sparse import SPARSE_TIME_LIMIT, SparseMaxLambda2Program, SparseMinBudgetProgram
from netdesign.design.lambda2.targets import required_lambda2
from netdesign.design.solvers import CLARABEL_MAX_N, SCS_TIME_LIMIT, SolverName, SolverOutput, check_solver
from netdesign.design.spec import DesignSpec, as_spec, make_spec, resolve_ceiling
from netdesign.exceptions import InfeasibleDesignError, SolverFailedError
from risk_core._validation import check_positive, duration_text

__all__ = [
    "CLARABEL_RETRY_MAX_N",
    "ESTIMATE_NOTICE_SECONDS",
    "FORMULATIONS",
    "PRUNE_RTOL",
    "SPARSE_MAX_DENSITY",
    "SPARSE_MIN_N",
    "SPARSE_PRUNE_RTOL",
    "Attempt",
    "DesignResult",
    "Designer",
    "binding_budget",
    "choose_formulation",
    "estimate_seconds",
    "maximize_lambda2",
    "minimize_budget",
    "minimize_budget_for_risk",
]

#: Clarabel is tried as a fallback only up to this many vehicles (its cost grows like n^6).
CLARABEL_RETRY_MAX_N = 2 * CLARABEL_MAX_N
#: Relative margin by which the min-budget problems tighten the target and the ceiling
#: before solving, so that the solver's feasibility tolerance cannot leave the design
#: short of the target (Clarabel is accurate to ~1e-9, SCS to ~SCS_EPS).
_MARGIN = {"clarabel": 1e-7, "scs": 1e-6}
#: The min-budget programme poses the ceiling at most this multiple of the target (the programme is scaled
#: by the target: a ceiling of 1e148 target units, at target 1e-146, made both solvers return garbage).
#: A tighter ceiling only shrinks the feasible set, and the certificate is taken against the real one.
CEILING_TARGET_RATIO = 1e9


class Designer:
    """Solve several design problems on one spec, building each SDP once.

    Parameters
    ----------
    spec : DesignSpec
    solver : {"clarabel", "scs"}, optional
        Default: Clarabel up to ``CLARABEL_MAX_N`` vehicles, SCS above (dense
        formulation); the sparse formulation always uses Clarabel, so ``solver="scs"``
        selects the dense formulation unless ``formulation="sparse"``.
    rtol : float, default DEFAULT_RTOL
        Tolerance of the certificate (solver agreement and certified gap).
    formulation : {"dense", "sparse"}, optional
        Default: :func:`choose_formulation` (sparse for sparse candidate sets).
    progress : bool, optional
        A progress bar (tqdm) over the attempts and a one-line estimate for long designs,
        on stderr; default: when stderr is a terminal.

    Notes
    -----
    The programmes are built once per Designer (:attr:`max_program`, :attr:`min_program`
    and their sparse counterparts) and re-solved for every budget or target with new
    parameter values, so a budget sweep pays the construction once.
    """

    def __init__(self, spec: DesignSpec, *, solver: str | None = None, rtol: float = DEFAULT_RTOL,
                 formulation: str | None = None, progress: bool | None = None) -> None:
        if not isinstance(spec, DesignSpec):
            raise rc.InvalidParameterError(f"spec must be a DesignSpec (see netdesign.make_spec), got "
                                           f"{type(spec).__name__}")
        self.spec = spec
        if formulation is None:
            auto = choose_formulation(spec)
            self.formulation: Formulation = "dense" if (auto == "sparse" and solver is not None
                                                       and str(solver).lower() == "scs") else auto
        else:
            self.formulation = rc._validation.check_choice(  # type: ignore[assignment]
                "formulation", formulation.lower() if isinstance(formulation, str) else formulation, FORMULATIONS)
        self.solver = check_solver(solver, spec.n) if self.formulation == "dense" else check_solver(
            solver or "clarabel", spec.n)
        self.rtol = check_positive("rtol", rtol)
        self.progress = progress
        self._noticed = False

    @cached_property
    def max_program(self) -> MaxLambda2Program:
        """The compiled max-``lambda_2`` programme (built on first use)."""
        return MaxLambda2Program(self.spec)

    @cached_property
    def min_program(self) -> MinBudgetProgram:
        """The compiled min-budget programme (built on first use)."""
        return MinBudgetProgram(self.spec)

    @cached_property
    def sparse_max_program(self) -> SparseMaxLambda2Program:
        """The sparse max-``lambda_2`` programme (built on first use)."""
        return SparseMaxLambda2Program(self.spec)

    @cached_property
    def sparse_min_program(self) -> SparseMinBudgetProgram:
        """The sparse min-budget programme (built on first use)."""
        return SparseMinBudgetProgram(self.spec)

    def _plan(self) -> list[tuple[SolverName, bool, Formulation]]:
        if self.formulation == "sparse":
            plan: list[tuple[SolverName, bool, Formulation]] = [("clarabel", False, "sparse"),
                                                                  ("clarabel", True, "sparse")]
            if self.spec.n <= CLARABEL_RETRY_MAX_N:
                plan.append(("scs", True, "dense"))
            return plan
        first = self.solver
        plan = [(first, False, "dense")]
        if first == "clarabel":
            plan.append(("scs", True, "dense"))
        else:
            plan.append(("scs", True, "dense"))
            if self.spec.n <= CLARABEL_RETRY_MAX_N:
                plan.append(("clarabel", False, "dense"))
        return plan

    def _lambda_max(self, w: np.ndarray) -> float:
        return _lambda_max(self.spec, w)

    def maximize(self, budget: float) -> DesignResult:
        """Maximise ``lambda_2`` subject to ``sum(w) <= budget`` (fixed edges included)."""
        spec = self.spec
        budget = check_positive("budget", budget)
        if budget < spec.min_budget:
            raise InfeasibleDesignError(
                f"budget {budget:g} is smaller than the fixed edge weights ({spec.fixed_sum:g}) plus the minimum "
                f"weights ({spec.min_budget - spec.fixed_sum:g}) = {spec.min_budget:g}; raise the budget or lower them")
        posed = min(budget, binding_budget(spec))  # the same feasible set; a budget of 1e300 crashed Clarabel

        def solve(solver: SolverName, tight: bool, formulation: Formulation) -> tuple[SolverOutput, np.ndarray | None]:
            if formulation == "sparse":
                out = self.sparse_max_program.solve(posed, tight=tight, lambda_max=self._lambda_max,
                                                    time_limit=SPARSE_TIME_LIMIT)
            else:
                out = self.max_program.solve(posed, solver=solver, tight=tight)
            if out.weights is None:
                return out, None
            prune = SPARSE_PRUNE_RTOL if formulation == "sparse" else PRUNE_RTOL
            return out, _restore_max(spec, _prune(spec, out.weights, prune), posed)

        def cert(w: np.ndarray, out: SolverOutput) -> Certificate:
            return certify_design(spec, w, budget=posed, output=out, rtol=self.rtol)

        return self._run("max_lambda2", solve, cert, budget=budget)

    def minimize(self, target_lambda2: float, *, target_risk: float | None = None) -> DesignResult:
        """Minimise the budget subject to ``lambda_2 >= target_lambda2`` under the ceiling."""
        spec = self.spec
        target = check_positive("target_lambda2", target_lambda2)
        if target > spec.ceiling:
            raise InfeasibleDesignError(
                f"target lambda_2 = {target:.6g} is above the {spec.ceiling_mode} ceiling {spec.ceiling:.6g}: "
                "lambda_2 <= lambda_n <= ceiling for every design; lower the target or raise the ceiling")

        def solve(solver: SolverName, tight: bool, formulation: Formulation) -> tuple[SolverOutput, np.ndarray | None]:
            margin = _MARGIN[solver] / (10.0 if tight else 1.0)
            t_solve = min(target * (1 + margin), spec.ceiling * (1 - margin))
            ceiling = min(spec.ceiling * (1 - margin), CEILING_TARGET_RATIO * t_solve)
            if formulation == "sparse":
                out = self.sparse_min_program.solve(t_solve, tight=tight, ceiling=ceiling,
                                                    lambda_max=self._lambda_max, time_limit=SPARSE_TIME_LIMIT)
            else:
                out = self.min_program.solve(t_solve, solver=solver, tight=tight, ceiling=ceiling)
            if out.weights is None:
                return out, None
            prune = SPARSE_PRUNE_RTOL if formulation == "sparse" else PRUNE_RTOL
            return out, _restore_min(spec, _prune(spec, out.weights, prune), target)

        def cert(w: np.ndarray, out: SolverOutput) -> Certificate:
            # The Lagrangian bound is for the problem as posed (target and ceiling without margins).
            return certify_design(spec, w, target_lambda2=target, target_risk=target_risk, output=out, rtol=self.rtol)

        kind: Kind = "min_budget" if target_risk is None else "min_budget_risk"
        return self._run(kind, solve, cert, target_lambda2=target, target_risk=target_risk)

    def _show(self) -> bool:
        return sys.stderr.isatty() if self.progress is None else bool(self.progress)

    def _notice(self, kind: Kind) -> None:
        """One line on stderr before a long design (once per Designer)."""
        if self._noticed or not self._show():
            return
        self._noticed = True
        program = None  # the sparse programme this design solves, so that it is built once
        if self.formulation == "sparse":
            program = self.sparse_max_program if kind == "max_lambda2" else self.sparse_min_program
        est = estimate_seconds(self.spec, self.formulation, program=program)
        if est >= ESTIMATE_NOTICE_SECONDS:
            limit = SPARSE_TIME_LIMIT if self.formulation == "sparse" else SCS_TIME_LIMIT
            sys.stderr.write(f"netdesign: {self.spec.n} vehicles, {self.spec.m} candidate edges, {self.formulation} "
                             f"formulation: estimated {duration_text(est)} per design "
                             f"(time limit {limit:.0f} s per attempt)\n")
            sys.stderr.flush()

    def _run(self, kind: Kind, solve, cert, *, budget: float | None = None, target_lambda2: float | None = None,
             target_risk: float | None = None) -> DesignResult:
        start = time.perf_counter()
        attempts: list[Attempt] = []
        best: tuple[Certificate, np.ndarray, str, str] | None = None
        said_infeasible = []
        self._notice(kind)
        plan = self._plan()
        bar = None
        if self._show():
            from tqdm import tqdm

            bar = tqdm(total=len(plan), desc=f"design ({self.formulation})", unit="attempt", file=sys.stderr,
                       leave=False)
        try:
            for solver, tight, formulation in plan:
                if bar is not None:
                    bar.set_postfix_str(f"{formulation}/{solver}{' tight' if tight else ''}")
                if tight and any(a.solver == "scs" and a.solver_status != "optimal" and a.formulation == formulation
                                 for a in attempts):
                    continue  # SCS stopped at its iteration or time limit: a tighter tolerance cannot help
                out, w = solve(solver, tight, formulation)
                if bar is not None:
                    bar.update(1)
                if w is None:
                    attempts.append(Attempt(solver, tight, out.status, "none", out.seconds, out.message, formulation))
                    if out.status.startswith("infeasible"):
                        said_infeasible.append(solver)
                    continue
                c = cert(w, out)
                attempts.append(Attempt(solver, tight, out.status, c.status, out.seconds, out.message, formulation))
                if c.status == "optimal":
                    best = (c, w, solver, formulation)
                    break
                if c.status == "inaccurate" and (best is None or c.gap < best[0].gap):
                    best = (c, w, solver, formulation)
        finally:
            if bar is not None:
                bar.close()
        if best is None:
            if said_infeasible and kind != "max_lambda2":
                self._explain_infeasible(target_lambda2, target_risk)  # raises if certified infeasible
            tried = ", ".join(f"{a.solver}{' (tight)' if a.tight else ''}: {a.solver_status}/{a.certificate_status}"
                              for a in attempts)
            raise SolverFailedError(
                f"no solver produced a design that passes the certificate ({tried}); try the other solver "
                "(--solver clarabel|scs), a --max-weight bound, a budget of a different size, or fewer candidate edges "
                "(--candidates)")
        c, w, solver, formulation = best
        found_budget = budget if kind == "max_lambda2" else c.budget_used
        return DesignResult(kind, self.spec, w, self.spec.graph(w), c, solver, tuple(attempts),
                            time.perf_counter() - start, found_budget, target_lambda2, target_risk, formulation)

    def _explain_infeasible(self, target: float | None, target_risk: float | None) -> None:
        """Certify that ``target`` is out of reach (solver said infeasible) and raise with the reason."""
        spec = self.spec
        roomy = spec.fixed_sum + float(spec.implied_upper(None).sum())  # every design under the ceiling fits
        try:
            best = self.maximize(max(roomy, spec.min_budget) * (1 + 1e-9))
        except SolverFailedError:
            return
        ub = best.certificate.lambda2_upper_bound
        assert target is not None
        if ub is not None and ub < target:
            bounds = []
            if np.any(np.isfinite(spec.upper)):
                bounds.append("max_weight")
            if np.any(spec.lower > 0):
                bounds.append("min_weight")
            if spec.fixed_edges.size:
                bounds.append("the fixed edges")
            extra = f" with {', '.join(bounds)}" if bounds else ""
            what = f"target_risk = {target_risk:g} needs lambda_2 >= {target:.6g}, but" if target_risk is not None \
                else f"target lambda_2 = {target:.6g} is unreachable:"
            raise InfeasibleDesignError(
                f"{what} under the {spec.ceiling_mode} ceiling lambda_n <= {spec.ceiling:.6g}{extra}, the candidate "
                f"edges {spec.label} allow at most lambda_2 = {ub:.6g} (certified dual bound) whatever the budget; "
                "add candidate edges, relax the bounds or lower the target")


def maximize_lambda2(candidates: object, *, budget: float, params: rc.PlatoonParameters | None = None,
                     ceiling: str | float = "stability", min_weight: float | np.ndarray = 0.0,
                     max_weight: float | np.ndarray | None = None, fixed: object = (),
                     solver: str | None = None, rtol: float = DEFAULT_RTOL) -> DesignResult:
    """Edge weights that maximise ``lambda_2`` under a budget and an eigenvalue ceiling, certified.

    Parameters
    ----------
    candidates : str or graph-like or DesignSpec
        Candidate edges (a SPEC such as ``"complete:11"`` or ``"band:20:3"``, or a graph), or a validated
        spec (then ``params``, ``ceiling``, the bounds and ``fixed`` are ignored).
    budget : float
        ``sum(w) <= budget``, fixed edges included.
    params : PlatoonParameters, optional
        Default: the paper's case study.
    ceiling : {"stability", "monotone"} or float, default "stability"
        ``L(w) <= ceiling I``; see :func:`netdesign.resolve_ceiling`.
    min_weight, max_weight : float or ndarray of shape (m,), optional
        Per-edge bounds on the free candidate weights.
    fixed : iterable of (u, v, weight), optional
        Edges with fixed weights.
    solver : {"clarabel", "scs"}, optional
        Default: Clarabel for up to 40 vehicles, SCS above.
    rtol : float, default 1e-4
        Relative tolerance for the status ``optimal``.

    Returns
    -------
    DesignResult

    Raises
    ------
    InvalidParameterError
        Malformed input.
    InfeasibleDesignError
        Conflicting constraints (e.g. a budget below the fixed weights).
    SolverFailedError
        No solver produced a feasible design.

    Notes
    -----
    With complete candidates and only a budget, the optimum is uniform with
    ``lambda_2 = 2B/(n-1)``; when ``2B/(n-1)`` exceeds the ceiling, it is uniform with
    ``lambda_2 = ceiling``.

    Examples
    --------
    >>> r = maximize_lambda2("complete:6", budget=15.0)
    >>> r.status, round(r.lambda2, 6)  # 2 * 15 / 5
    ('optimal', 6.0)
    """
    spec = as_spec(candidates, params=params, ceiling=ceiling, min_weight=min_weight, max_weight=max_weight,
                   fixed=fixed)
    return Designer(spec, solver=solver, rtol=rtol).maximize(budget)


def minimize_budget(candidates: object, *, target_lambda2: float, params: rc.PlatoonParameters | None = None,
                    ceiling: str | float = "stability", min_weight: float | np.ndarray = 0.0,
                    max_weight: float | np.ndarray | None = None, fixed: object = (),
                    solver: str | None = None, rtol: float = DEFAULT_RTOL) -> DesignResult:
    """The smallest budget with ``lambda_2 >= target_lambda2`` under the ceiling, certified.

    Parameters are those of :func:`maximize_lambda2`, with ``target_lambda2 > 0`` in place
    of the budget. ``result.budget`` is the budget found; the certificate's
    ``budget_lower_bound`` is a Lagrangian lower bound on the true minimum.

    Raises
    ------
    InfeasibleDesignError
        The target is above the ceiling, or no weights reach it under the ceiling and
        bounds (the message gives the certified largest attainable ``lambda_2``).

    Examples
    --------
    >>> r = minimize_budget("complete:6", target_lambda2=6.0)
    >>> round(r.budget, 4)  # (n - 1) * target / 2, up to the 1e-7 safety margin on the target
    15.0
    """
    spec = as_spec(candidates, params=params, ceiling=ceiling, min_weight=min_weight, max_weight=max_weight,
                   fixed=fixed)
    return Designer(spec, solver=solver, rtol=rtol).minimize(target_lambda2)


def minimize_budget_for_risk(candidates: object, *, target_risk: float, params: rc.PlatoonParameters | None = None,
                             ceiling: str | float = "monotone", min_weight: float | np.ndarray = 0.0,
                             max_weight: float | np.ndarray | None = None, fixed: object = (),
                             solver: str | None = None, rtol: float = DEFAULT_RTOL) -> DesignResult:
    """The smallest budget whose certified worst-case EVaR is at most ``target_risk``.

    The certificate is Theorem 2's bound at ``lambda_2``, valid when
    ``lambda_n <= lambda*``: the risk target becomes ``lambda_2 >= lambda_delta``
    (:func:`netdesign.required_lambda2`) and the ceiling is forced to the monotone
    ceiling ``lambda*`` (or a numeric ``ceiling`` if that is lower).

    Parameters
    ----------
    target_risk : float
        delta >= 0; EVaR at level ``params.eps`` with spacing ``params.d``.
    ceiling : {"stability", "monotone"} or float, default "monotone"
        A number below ``lambda*`` tightens the ceiling; anything else means ``lambda*``.

    Other parameters are those of :func:`maximize_lambda2`.

    Raises
    ------
    InfeasibleDesignError
        delta is not certifiable even at ``lambda_2 = lambda*``, or the candidates
        cannot reach ``lambda_delta`` with ``lambda_n <= lambda*``.

    Examples
    --------
    On the complete graph on 4 vehicles the optimum is uniform, ``w = lambda_delta / 4`` on 6 edges:
    budget ``1.5 lambda_delta`` (up to the 1e-7 safety margin on the target). All its eigenvalues are
    equal, so Theorem 2's bound is the exact risk, which :func:`risk_core.assess_risk` confirms:

    >>> import risk_core as rc
    >>> from netdesign import required_lambda2
    >>> r = minimize_budget_for_risk("complete:4", target_risk=0.5)
    >>> lam_delta = required_lambda2(0.5, rc.PlatoonParameters())
    >>> r.status, round(lam_delta, 4), round(r.budget / (1.5 * lam_delta), 6)
    ('optimal', 8.8789, 1.0)
    >>> round(rc.assess_risk(r.graph).worst("evar"), 6)
    0.5
    """
    p = params or rc.PlatoonParameters()
    lam_req = required_lambda2(target_risk, p)
    lam_star = rc.monotone_ceiling(p.beta, p.tau)
    value, mode = resolve_ceiling(ceiling, p)
    forced: str | float = value if (mode == "value" and value < lam_star) else "monotone"
    spec = make_spec(candidates, params=p, ceiling=forced, min_weight=min_weight, max_weight=max_weight, fixed=fixed)
    return Designer(spec, solver=solver, rtol=rtol).minimize(lam_req, target_risk=float(target_risk))
