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
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np

import risk_core as rc
from netdesign.design.certify import DEFAULT_RTOL, Certificate, certify_design, design_spectrum
from netdesign.design.eigen import DENSE_EIG_MAX_N, gershgorin_max, sparse_laplacian
from netdesign.design.lambda2.sdp import MaxLambda2Program, MinBudgetProgram
from netdesign.design.solvers import CLARABEL_MAX_N, SCS_TIME_LIMIT, SolverName, SolverOutput, check_solver
from netdesign.design.lambda2.sdp_sparse import SPARSE_TIME_LIMIT, SparseMaxLambda2Program, SparseMinBudgetProgram
from netdesign.design.spec import DesignSpec, make_spec, resolve_ceiling
from netdesign.design.lambda2.targets import required_lambda2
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
    "choose_formulation",
    "estimate_seconds",
    "maximize_lambda2",
    "minimize_budget",
    "minimize_budget_for_risk",
]

#: Free weights below ``PRUNE_RTOL * max(w)`` are set to zero (solvers leave ~1e-9..1e-7
#: relative residue on edges the optimum does not use); the design is certified after pruning.
PRUNE_RTOL = 1e-6
#: The same for the sparse formulation: its optima spread weight over many edges, some of them
#: legitimately ~1e-5 of the largest, and Clarabel's residue on unused edges is ~1e-9 relative.
SPARSE_PRUNE_RTOL = 1e-9
#: Clarabel is tried as a fallback only up to this many vehicles (its cost grows like n^6).
CLARABEL_RETRY_MAX_N = 2 * CLARABEL_MAX_N
#: Relative margin by which the min-budget problems tighten the target and the ceiling
#: before solving, so that the solver's feasibility tolerance cannot leave the design
#: short of the target (Clarabel is accurate to ~1e-9, SCS to ~SCS_EPS).
_MARGIN = {"clarabel": 1e-7, "scs": 1e-6}

Kind = Literal["max_lambda2", "min_budget", "min_budget_risk"]
Formulation = Literal["dense", "sparse"]
FORMULATIONS: tuple[Formulation, ...] = ("dense", "sparse")

#: The sparse formulation is chosen automatically from this many vehicles on ...
SPARSE_MIN_N = 30
#: ... for candidate sets with at most this fraction of the n(n-1)/2 possible edges.
SPARSE_MAX_DENSITY = 0.25
#: Designs estimated to take longer than this print a one-line estimate on stderr first.
ESTIMATE_NOTICE_SECONDS = 10.0


def _density(spec: DesignSpec) -> float:
    m = spec.m + int(np.count_nonzero(spec.fixed_weights > 0))
    return m / (spec.n * (spec.n - 1) / 2)


def choose_formulation(spec: DesignSpec) -> Formulation:
    """``"sparse"`` for sparse candidate sets (``n >= SPARSE_MIN_N``, density <= ``SPARSE_MAX_DENSITY``), else ``"dense"``.

    Measured in ``benchmarks/bench_design.py``: the sparse formulation is 50-100x faster
    on band candidates; on complete candidates its LMI has no sparsity to exploit and the
    dense one (with SCS) is faster.
    """
    return "sparse" if spec.n >= SPARSE_MIN_N and _density(spec) <= SPARSE_MAX_DENSITY else "dense"


def estimate_seconds(spec: DesignSpec, formulation: Formulation, *,
                     program: SparseMaxLambda2Program | SparseMinBudgetProgram | None = None) -> float:
    """A rough wall-time estimate of one design (2 shared cores; fitted to the benchmark's runs).

    The sparse formulation's cost is set by the cliques of its LMI
    (:meth:`SparseMaxLambda2Program.estimated_seconds`; ``program``: an already built one);
    the dense one's by ``n``.
    """
    if formulation == "sparse":
        return 0.2 + (program or SparseMaxLambda2Program(spec)).estimated_seconds()
    return 2.0 + 7e-5 * spec.n ** 2 * max(1.0, 4.0 / max(_density(spec), 1e-3)) ** 0.5


@dataclass(frozen=True)
class Attempt:
    """One solver call of a design: solver, its status, the certificate's verdict and time."""

    solver: str
    tight: bool
    solver_status: str
    certificate_status: str
    seconds: float
    message: str = ""
    formulation: str = "dense"


@dataclass(frozen=True, eq=False)
class DesignResult:
    """A certified design.

    Attributes
    ----------
    kind : {"max_lambda2", "min_budget", "min_budget_risk"}
    spec : DesignSpec
    weights : ndarray, shape (m,)
        Free-edge weights after pruning (``spec.edges`` order).
    graph : PlatoonGraph
        The designed network (free and fixed edges with positive weight).
    certificate : Certificate
    solver : str
        The solver whose design is returned.
    attempts : tuple of Attempt
    seconds : float
        Wall time of the whole design (solves and certificates).
    budget : float or None
        The budget (max problem) or the certified minimum budget found (min problems).
    target_lambda2, target_risk : float or None
    formulation : {"dense", "sparse"}
        The SDP formulation of the returned design (see :func:`choose_formulation`).
    """

    kind: Kind
    spec: DesignSpec
    weights: np.ndarray
    graph: rc.PlatoonGraph
    certificate: Certificate
    solver: str
    attempts: tuple[Attempt, ...]
    seconds: float
    budget: float | None
    target_lambda2: float | None = None
    target_risk: float | None = None
    formulation: str = "dense"

    @property
    def status(self) -> str:
        """``optimal`` or ``inaccurate`` (see :mod:`netdesign.design.certify`)."""
        return self.certificate.status

    @property
    def lambda2(self) -> float:
        """Independently computed ``lambda_2`` of the design."""
        return self.certificate.lambda2

    @property
    def risk(self) -> rc.RiskReport:
        """:func:`risk_core.assess_risk` of the designed network."""
        return self.certificate.risk

    def edge_list(self) -> list[tuple[int, int, float]]:
        """``[(u, v, w), ...]`` with positive weights only."""
        return self.graph.edge_list()

    def to_dict(self) -> dict:
        """JSON-ready dict with the keys of ``netdesign design --json``."""
        c = self.certificate
        cert = c.to_dict()
        risk = self.risk.to_dict()
        return rc.json_ready({
            "status": c.status,
            "kind": self.kind,
            "candidates": self.spec.label,
            "lambda2": c.lambda2,
            "lambda_max": c.lambda_max,
            "lambda2_upper_bound": c.lambda2_upper_bound,
            "budget_lower_bound": c.budget_lower_bound,
            "gap": c.gap,
            "budget": self.budget,
            "budget_used": c.budget_used,
            "ceiling": c.ceiling,
            "ceiling_mode": c.ceiling_mode,
            "target_lambda2": self.target_lambda2,
            "target_risk": self.target_risk,
            "solver": self.solver,
            "formulation": self.formulation,
            "seconds": self.seconds,
            "edges_used": c.edges_used,
            "weights": [[u, v, w] for u, v, w in self.edge_list()],
            "certificate": {k: cert[k] for k in ("solver_value", "stable", "monotone_regime", "stability_ceiling",
                                                   "monotone_ceiling", "bound_violation", "rtol", "checks")},
            "attempts": [{"solver": a.solver, "tight": a.tight, "solver_status": a.solver_status,
                          "certificate_status": a.certificate_status, "seconds": a.seconds,
                          "formulation": a.formulation,
                          **({"message": a.message} if a.message else {})} for a in self.attempts],
            "parameters": risk["parameters"],
            "eigenvalues": cert["eigenvalues"],
            "pairs": cert["pairs"],
            "bounds": cert["bounds"],
        })


def _prune(spec: DesignSpec, w: np.ndarray, rtol: float = PRUNE_RTOL) -> np.ndarray:
    w = np.clip(w, spec.lower, spec.upper)
    top = float(w.max(initial=0.0))
    if top > 0:
        w = np.where((w < rtol * top) & (spec.lower == 0), 0.0, w)
    return w


def _blend(spec: DesignSpec, w: np.ndarray, alpha: float) -> np.ndarray:
    return np.minimum(spec.lower + alpha * (w - spec.lower), spec.upper)


def _lambda_max(spec: DesignSpec, w: np.ndarray) -> float:
    """An upper bound on ``lambda_n`` that the certificate accepts: exact for small n, else certified."""
    if spec.n <= DENSE_EIG_MAX_N:
        return float(np.linalg.eigvalsh(spec.laplacian(w))[-1])
    lap = sparse_laplacian(spec.n, np.vstack([spec.edges, spec.fixed_edges]), np.concatenate([w, spec.fixed_weights]))
    top = gershgorin_max(lap)
    return top if top <= spec.ceiling * (1 - 1e-12) else design_spectrum(spec, w).lambda_max_high


def _restore_max(spec: DesignSpec, w: np.ndarray, budget: float) -> np.ndarray:
    """Scale the part above the lower bounds down until budget and ceiling hold exactly.

    ``L(lower + a (w - lower))`` is Loewner-increasing in ``a``, so ``lambda_n`` and the
    budget decrease with ``a``; ``a = 0`` is feasible (checked when the spec was made).
    """
    extra = float((w - spec.lower).sum())
    room = budget - spec.min_budget
    alpha = 1.0 if extra <= room else max(room, 0.0) / extra
    target = spec.ceiling * (1 - 1e-12)

    def lam_n(a: float) -> float:
        return _lambda_max(spec, _blend(spec, w, a))

    top = lam_n(alpha)
    if top > target:
        lo, hi = 0.0, alpha * target / top  # exact when lower = 0 and there are no fixed edges
        if lam_n(hi) <= target:
            alpha = hi
        else:
            hi = alpha
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if lam_n(mid) <= target else (lo, mid)
            alpha = lo
    return _blend(spec, w, alpha) if alpha < 1.0 else w


def binding_budget(spec: DesignSpec) -> float:
    """A budget above which the budget constraint cannot bind: every design under the ceiling and bounds fits it.

    ``2 sum(w) = tr L(w) = lambda_2 + ... + lambda_n <= (n - 1) ceiling`` (fixed edges included), and
    ``sum(w) <= fixed + sum_e upper_e`` with the implied upper bounds of :meth:`DesignSpec.implied_upper`.
    A larger budget poses the same problem; the solvers get this one (their data stay well scaled).
    """
    return max(min((spec.n - 1) * spec.ceiling / 2.0, spec.fixed_sum + float(spec.implied_upper(None).sum())),
               spec.min_budget)


def _restore_min(spec: DesignSpec, w: np.ndarray, target: float) -> np.ndarray:
    """Scale up (at most by 1e-4) if ``lambda_2`` is a hair short of the target."""
    def lam2(a: float) -> float:
        return design_spectrum(spec, _blend(spec, w, a)).lambda2_low

    now = lam2(1.0)
    if now >= target or now <= 0:
        return w
    guess = target / now
    if guess > 1 + 1e-4:
        return w
    if lam2(guess) >= target:
        return _blend(spec, w, guess)
    return w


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
        self.spec = spec
        if formulation is None:
            auto = choose_formulation(spec)
            self.formulation: Formulation = "dense" if (auto == "sparse" and solver is not None
                                                       and str(solver).lower() == "scs") else auto
        elif str(formulation).lower() in FORMULATIONS:
            self.formulation = str(formulation).lower()  # type: ignore[assignment]
        else:
            raise rc.InvalidParameterError(f"formulation must be one of {', '.join(FORMULATIONS)}, "
                                           f"got {formulation!r}")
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
            if formulation == "sparse":
                out = self.sparse_min_program.solve(t_solve, tight=tight, ceiling=spec.ceiling * (1 - margin),
                                                    lambda_max=self._lambda_max, time_limit=SPARSE_TIME_LIMIT)
            else:
                out = self.min_program.solve(t_solve, solver=solver, tight=tight, ceiling=spec.ceiling * (1 - margin))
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
    candidates : str or graph-like
        Candidate edges (a SPEC such as ``"complete:11"`` or ``"band:20:3"``, or a graph).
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
    spec = make_spec(candidates, params=params, ceiling=ceiling, min_weight=min_weight, max_weight=max_weight,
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
    spec = make_spec(candidates, params=params, ceiling=ceiling, min_weight=min_weight, max_weight=max_weight,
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
    """
    p = params or rc.PlatoonParameters()
    lam_req = required_lambda2(target_risk, p)
    lam_star = rc.monotone_ceiling(p.beta, p.tau)
    value, mode = resolve_ceiling(ceiling, p)
    forced: str | float = value if (mode == "value" and value < lam_star) else "monotone"
    spec = make_spec(candidates, params=p, ceiling=forced, min_weight=min_weight, max_weight=max_weight, fixed=fixed)
    return Designer(spec, solver=solver, rtol=rtol).minimize(lam_req, target_risk=float(target_risk))
