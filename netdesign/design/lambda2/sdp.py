r"""The semidefinite programmes of the design layer, posed with cvxpy.

Maximise ``lambda_2``::

    maximise    t
    subject to  L(w) + mu 11^T/n - t I  >= 0        (lower LMI, dual Z)
                ceiling I - L(w)        >= 0        (ceiling LMI, dual Y)
                sum(w) <= B,  lower <= w <= upper   (budget, dual nu)

and the reverse problem, the minimum budget for ``lambda_2 >= T``::

    minimise    sum(w)
    subject to  L(w) + mu 11^T/n - T I  >= 0,   ceiling I - L(w) >= 0,   lower <= w <= upper.

Well-posedness
--------------
``L(w) - t (I - 11^T/n) >= 0`` is singular for every ``w`` (``1`` is always in its
kernel): no strictly feasible point exists and interior-point solvers return
inaccurate or failed solves. The rank-one shift ``mu 11^T/n`` moves the eigenvalue
of ``L(w)`` along ``1`` from 0 to ``mu`` and leaves ``lambda_2..lambda_n`` alone, so
the lower LMI says ``t <= min(mu, lambda_2(L(w)))``. Any ``mu`` at least as large as
every attainable ``t`` gives the exact problem. Since
``lambda_2 <= tr L / (n - 1) = 2 sum(w) / (n - 1) <= 2B / (n - 1)`` and
``lambda_2 <= lambda_n <= ceiling``, we take ``mu = 1.5 min(ceiling, 2B/(n-1))``
(``mu = 2T`` in the reverse problem): the factor 1.5 keeps the shifted direction
strictly inside the cone at the optimum, so the optimal face is not made more
degenerate. Unlike projecting onto the complement of ``1`` (``Q^T L(w) Q``, dense in
``w``), the shift keeps ``L(w)`` *sparse in w*: ``vec L(w) = A w`` with a sparse
``n^2 x m`` matrix ``A`` with 4 non-zeros per column, which is what makes cvxpy's
compilation fast (see ``benchmarks/bench_design.py``).

Scaling and parameters
----------------------
Both problems are solved in units of a scale ``s`` (``min(ceiling, 2B/(n-1))``, resp.
``T``), so the optimum is O(1) whatever the budget; then ``mu / s`` is a constant.
Budget, ceiling, bounds and fixed weights (all divided by ``s``) are cvxpy
Parameters: the problem is compiled once (it is DPP) and a budget sweep only
re-solves, with warm starts for SCS. The dual variables of the scaled problem are
those of the original one (every constraint and the objective scale by ``1/s``).

Solvers
-------
Clarabel (interior point, ~1e-8 accurate) by default for ``n <= CLARABEL_MAX_N``;
its cost grows like the cube of the PSD cone size ``n (n + 1) / 2`` (measured on 2
cores: n = 30 in 0.3 s, n = 45 in 2.4 s, n = 60 in 8.5 s, n = 80 in 20-27 s), so
SCS (first order) is chosen above that; it solves complete candidates at n = 200 in
about 2 s. SCS runs with ``eps_abs = eps_rel = SCS_EPS``, which gives certified
relative gaps below 1e-4 on the problems of the test-suite and benchmark. Sparse,
ill-conditioned candidate sets converge much more slowly (band:100:5 needs ~14000
iterations, ~40 s); each SCS solve stops after ``SCS_TIME_LIMIT`` seconds and the
certificate then decides whether the design is ``optimal`` or only ``inaccurate``.
"""

from __future__ import annotations

import math
import time
import warnings

import cvxpy as cp
import numpy as np

from netdesign.design.solvers import (
    CLARABEL_OPTIONS,
    SCS_EPS,
    SCS_MAX_ITERS,
    SCS_TIME_LIMIT,
    Duals,
    SolverName,
    SolverOutput,
    laplacian_operator,
)
from netdesign.design.spec import DesignSpec

__all__ = [
    "MaxLambda2Program",
    "MinBudgetProgram",
    "projected_max_lambda2_problem",
]

_MU_MAX = 1.5   # mu / s in the max-lambda_2 problem
_MU_MIN = 2.0   # mu / T in the min-budget problem


class _Program:
    """Shared construction: the scaled, parametrised LMIs of a :class:`DesignSpec`."""

    def __init__(self, spec: DesignSpec, mu_hat: float) -> None:
        self.spec = spec
        n, m = spec.n, spec.m
        self.A = laplacian_operator(n, spec.edges)
        self.w = cp.Variable(m, nonneg=True, name="w")
        vec = self.A @ self.w
        self._fixed = None
        if np.any(spec.fixed_weights > 0):
            self._fixed = cp.Parameter(n * n, name="fixed")
            self._fixed_vec = spec.laplacian(np.zeros(m)).ravel(order="F")
            vec = vec + self._fixed
        self.L = cp.reshape(vec, (n, n), order="F")
        self.ceiling = cp.Parameter(nonneg=True, name="ceiling")
        self.mu_hat = mu_hat
        self.bound_constraints: list[cp.Constraint] = []
        self._lower = self._upper = None
        if np.any(spec.lower > 0):
            self._lower = cp.Parameter(m, nonneg=True, name="lower")
            self.bound_constraints.append(self.w >= self._lower)
        finite = np.isfinite(spec.upper)
        self._finite = finite
        if finite.any():
            self._upper = cp.Parameter(int(finite.sum()), nonneg=True, name="upper")
            self.bound_constraints.append(self.w[np.flatnonzero(finite)] <= self._upper)
        self.P = np.full((n, n), 1.0 / n)
        self.I = np.eye(n)

    def _set_common(self, scale: float, ceiling: float, upper_cap: float = math.inf) -> None:
        spec = self.spec
        self.ceiling.value = ceiling / scale
        if self._fixed is not None:
            self._fixed.value = self._fixed_vec / scale
        if self._lower is not None:
            self._lower.value = spec.lower / scale
        if self._upper is not None:
            self._upper.value = np.minimum(spec.upper[self._finite], upper_cap) / scale

    def _run(self, problem: cp.Problem, solver: SolverName, *, tight: bool, warm: bool) -> tuple[str, float, str]:
        start = time.perf_counter()
        opts: dict[str, object]
        if solver == "scs":
            eps = SCS_EPS / (100.0 if tight else 1.0)
            opts = {"eps_abs": eps, "eps_rel": eps, "max_iters": SCS_MAX_ITERS * (2 if tight else 1),
                    "time_limit_secs": SCS_TIME_LIMIT}
        else:
            opts = {**CLARABEL_OPTIONS, **({"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10,
                                            "max_iter": 400} if tight else {})}
        message = ""
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # cvxpy's "solution may be inaccurate": the certificate judges
                problem.solve(solver=solver.upper(), warm_start=warm, **opts)
            status = str(problem.status)
        except (cp.error.SolverError, ArithmeticError, ValueError) as exc:
            status, message = "error", f"{type(exc).__name__}: {exc}"
        except BaseException as exc:  # a Rust panic of Clarabel is a BaseException: a failed attempt, not a crash
            if not _is_solver_panic(exc):
                raise
            status, message = "error", f"solver panic: {exc}"
        return status, time.perf_counter() - start, message


def _is_solver_panic(exc: BaseException) -> bool:
    """Whether ``exc`` is a panic of a solver written in Rust (pyo3's ``PanicException``, a BaseException)."""
    return type(exc).__name__ == "PanicException"


#: How far above a redundant bound (2B on lambda_n, B on a weight) the max programme caps the ceiling and bounds.
_REDUNDANT = 1e8


class MaxLambda2Program(_Program):
    """The max-``lambda_2`` SDP of a spec, compiled once, re-solved for any budget.

    Parameters
    ----------
    spec : DesignSpec

    Attributes
    ----------
    problem : cvxpy.Problem
        DPP (``problem.is_dpp()`` is True).
    """

    def __init__(self, spec: DesignSpec) -> None:
        super().__init__(spec, _MU_MAX)
        self.t = cp.Variable(name="t")
        self.budget = cp.Parameter(nonneg=True, name="budget")
        self.lower_lmi = self.L + self.mu_hat * self.P - self.t * self.I >> 0
        self.ceiling_lmi = self.ceiling * self.I - self.L >> 0
        self.budget_constraint = cp.sum(self.w) <= self.budget
        self.problem = cp.Problem(cp.Maximize(self.t),
                                  [self.lower_lmi, self.ceiling_lmi, self.budget_constraint, *self.bound_constraints])
        self._solved: set[str] = set()

    @staticmethod
    def scale(spec: DesignSpec, budget: float) -> float:
        """``min(ceiling, 2B/(n-1))``: an upper bound on every attainable ``lambda_2``."""
        return min(spec.ceiling, 2.0 * budget / (spec.n - 1))

    def solve(self, budget: float, *, solver: SolverName, tight: bool = False) -> SolverOutput:
        """Solve for total budget ``budget`` (fixed edges included); no checks here."""
        spec = self.spec
        s = self.scale(spec, budget)
        # lambda_n <= 2 sum(w) <= 2B and w_e <= B for every feasible point, so a ceiling above 2B and upper
        # bounds above B are redundant: capping them (only when far above them: their duals, which the
        # certificate prices at the true ceiling, must stay ~0) keeps the scaled data bounded for a tiny budget (SCS
        # fails on a scaled ceiling of 1e300) without changing the feasible set.
        self._set_common(s, min(spec.ceiling, _REDUNDANT * 2.0 * budget), upper_cap=_REDUNDANT * budget)
        self.budget.value = max(budget - spec.fixed_sum, 0.0) / s
        warm = solver in self._solved
        status, seconds, message = self._run(self.problem, solver, tight=tight, warm=warm)
        self._solved.add(solver)
        if self.w.value is None or self.t.value is None or status in ("infeasible", "unbounded", "error"):
            return SolverOutput(solver, status, None, None, None, seconds, message)
        duals = _duals(self.lower_lmi, self.ceiling_lmi, self.budget_constraint, self.mu_hat * s)
        return SolverOutput(solver, status, np.asarray(self.w.value, dtype=float) * s, float(self.t.value) * s,
                            duals, seconds, message)


class MinBudgetProgram(_Program):
    """The minimum-budget SDP for ``lambda_2 >= target`` of a spec (compiled once)."""

    def __init__(self, spec: DesignSpec) -> None:
        super().__init__(spec, _MU_MIN)
        self.lower_lmi = self.L + self.mu_hat * self.P - self.I >> 0   # t = target / s = 1
        self.ceiling_lmi = self.ceiling * self.I - self.L >> 0
        self.problem = cp.Problem(cp.Minimize(cp.sum(self.w)),
                                  [self.lower_lmi, self.ceiling_lmi, *self.bound_constraints])
        self._solved: set[str] = set()

    def solve(self, target: float, *, solver: SolverName, tight: bool = False,
              ceiling: float | None = None) -> SolverOutput:
        """Solve for ``lambda_2 >= target`` under ``ceiling`` (default: the spec's)."""
        spec = self.spec
        self._set_common(target, spec.ceiling if ceiling is None else ceiling)
        warm = solver in self._solved
        status, seconds, message = self._run(self.problem, solver, tight=tight, warm=warm)
        self._solved.add(solver)
        if self.w.value is None or status in ("infeasible", "unbounded", "error"):
            return SolverOutput(solver, status, None, None, None, seconds, message)
        duals = _duals(self.lower_lmi, self.ceiling_lmi, None, self.mu_hat * target)
        w = np.asarray(self.w.value, dtype=float) * target
        used = float(self.problem.value) * target + spec.fixed_sum
        return SolverOutput(solver, status, w, used, duals, seconds, message)


def _duals(lower: cp.Constraint, ceiling: cp.Constraint, budget: cp.Constraint | None, mu: float) -> Duals | None:
    z, y = lower.dual_value, ceiling.dual_value
    if z is None or y is None:
        return None
    nu = 0.0 if budget is None or budget.dual_value is None else float(np.asarray(budget.dual_value).ravel()[0])
    return Duals(np.asarray(z, dtype=float), np.asarray(y, dtype=float), nu, float(mu))


def projected_max_lambda2_problem(n: int, edges: np.ndarray, *, budget: float,
                                  ceiling: float | None) -> tuple[cp.Problem, cp.Variable, cp.Variable]:
    """The straightforward formulation, kept as a baseline and an independent check.

    ``maximise t s.t. Bp diag(w) Bp^T >= t I,  Bp diag(w) Bp^T <= ceiling I,
    sum(w) <= budget, w >= 0`` with the projected incidence matrix ``Bp = Q^T B``
    (``Q``: orthonormal basis of the complement of ``1``, shape (n, n-1)). Well posed,
    but ``Bp`` is dense, so cvxpy compiles an ``(n-1)^2 x m`` dense operator: slow.
    ``ceiling=None`` omits the ceiling LMI.

    Returns
    -------
    (problem, w, t)
    """
    edges = np.asarray(edges, dtype=int).reshape(-1, 2)
    m = edges.shape[0]
    inc = np.zeros((n, m))
    inc[edges[:, 0], np.arange(m)] = 1.0
    inc[edges[:, 1], np.arange(m)] = -1.0
    q, _ = np.linalg.qr(np.hstack([np.ones((n, 1)), np.eye(n)[:, : n - 1]]))
    bp = q[:, 1:].T @ inc
    w = cp.Variable(m, nonneg=True)
    t = cp.Variable()
    lap = bp @ cp.diag(w) @ bp.T
    eye = np.eye(n - 1)
    constraints = [lap - t * eye >> 0, cp.sum(w) <= budget]
    if ceiling is not None:
        constraints.append(ceiling * eye - lap >> 0)
    problem = cp.Problem(cp.Maximize(t), constraints)
    return problem, w, t
