"""Conic solver plumbing shared by both design routes: solver names and options, the Laplacian operator,
and what one solve returns.

Clarabel (interior point, ~1e-8 accurate) is the automatic choice up to :data:`CLARABEL_MAX_N`
vehicles in the dense lambda_2 programme, SCS (first order) above; every Clarabel call (cvxpy and
direct) uses :data:`CLARABEL_OPTIONS`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp

import risk_core as rc

__all__ = [
    "CLARABEL_MAX_N",
    "CLARABEL_OPTIONS",
    "solve_clarabel_quietly",
    "SCS_EPS",
    "SCS_MAX_ITERS",
    "SCS_TIME_LIMIT",
    "SOLVERS",
    "Duals",
    "SolverName",
    "SolverOutput",
    "check_solver",
    "choose_solver",
    "laplacian_operator",
]

SolverName = Literal["clarabel", "scs"]
SOLVERS: tuple[SolverName, ...] = ("clarabel", "scs")

#: Largest number of vehicles for which Clarabel is the automatic choice.
CLARABEL_MAX_N = 40
#: Options of every Clarabel solve (cvxpy and direct): one thread. On 2 shared cores its threaded
#: factorisation is 1.7-3x slower than one thread (benchmarks/bench_design.py, bench_riskmin.py).
CLARABEL_OPTIONS: dict[str, object] = {"max_threads": 1}
#: SCS primal/dual tolerances (absolute and relative) in the scaled problem.
SCS_EPS = 1e-8
#: SCS iteration limit.
SCS_MAX_ITERS = 200_000
#: SCS wall-time limit per solve, seconds (an unfinished solve is then judged by the certificate).
SCS_TIME_LIMIT = 600.0
def solve_clarabel_quietly(prob) -> bool:
    """Solve a cvxpy problem with Clarabel (:data:`CLARABEL_OPTIONS`), warnings silenced; False if the solver failed.

    For the bound's auxiliary programmes, whose answers are only proposals re-certified in numpy.
    """
    import cvxpy as cp

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prob.solve(solver="CLARABEL", **CLARABEL_OPTIONS)
    except (cp.error.SolverError, ArithmeticError, ValueError):
        return False
    return True


def check_solver(solver: str | None, n: int) -> SolverName:
    """Validate a solver option; ``None`` picks one with :func:`choose_solver`."""
    if solver is None:
        return choose_solver(n)
    return rc._validation.check_choice("solver", solver.lower() if isinstance(solver, str) else solver, SOLVERS)  # type: ignore[return-value]


def choose_solver(n: int) -> SolverName:
    """``"clarabel"`` for ``n <= CLARABEL_MAX_N`` vehicles, else ``"scs"`` (see the module notes)."""
    return "clarabel" if n <= CLARABEL_MAX_N else "scs"


def laplacian_operator(n: int, edges: np.ndarray) -> sp.csc_matrix:
    """The sparse matrix ``A`` with ``vec L(w) = A @ w`` (column-major ``vec``).

    Parameters
    ----------
    n : int
        Number of vehicles.
    edges : ndarray of int, shape (m, 2)

    Returns
    -------
    scipy.sparse.csc_matrix, shape (n*n, m)
        Column ``e = (u, v)`` holds ``+1`` at ``(u, u)``, ``(v, v)`` and ``-1`` at
        ``(u, v)``, ``(v, u)``: 4 non-zeros.

    Examples
    --------
    >>> import numpy as np
    >>> A = laplacian_operator(3, np.array([[0, 1], [1, 2]]))
    >>> (A @ np.array([1.0, 2.0])).reshape(3, 3, order="F").astype(int).tolist()
    [[1, -1, 0], [-1, 3, -2], [0, -2, 2]]
    """
    edges = np.asarray(edges, dtype=int).reshape(-1, 2)
    m = edges.shape[0]
    u, v = edges[:, 0], edges[:, 1]
    rows = np.stack([u * n + u, v * n + v, u * n + v, v * n + u], axis=1).ravel()
    cols = np.repeat(np.arange(m), 4)
    vals = np.tile([1.0, 1.0, -1.0, -1.0], m)
    return sp.csc_matrix((vals, (rows, cols)), shape=(n * n, m))


@dataclass(frozen=True, eq=False)
class Duals:
    """Dual variables of one solve, in the meaning of the unscaled problem.

    Attributes
    ----------
    lower_lmi : ndarray, shape (n, n)
        ``Z`` of the lower LMI ``L(w) + mu 11^T/n - t I >= 0``.
    ceiling_lmi : ndarray, shape (n, n)
        ``Y`` of the ceiling LMI.
    budget : float
        ``nu`` of the budget constraint (0.0 in the min-budget problem).
    mu : float
        The shift used.
    """

    lower_lmi: np.ndarray
    ceiling_lmi: np.ndarray
    budget: float
    mu: float


@dataclass(frozen=True, eq=False)
class SolverOutput:
    """What one solver call returned (not yet checked).

    Attributes
    ----------
    solver : str
    status : str
        cvxpy's status, or ``"error"`` when the solver raised.
    weights : ndarray of shape (m,) or None
        Free weights in original units.
    value : float or None
        The solver's ``t`` (max problem) or budget ``sum(w)`` including fixed edges (min problem).
    duals : Duals or None
    seconds : float
        Wall time of the call, compilation included.
    message : str
    """

    solver: str
    status: str
    weights: np.ndarray | None
    value: float | None
    duals: Duals | None
    seconds: float
    message: str = ""
