"""Results of the risk-minimal design: its constants, the per-start record and the design result.

:func:`risk_design_at` packages any free weights as a :class:`RiskDesignResult` with every
``sigma_j`` re-evaluated exactly by :func:`risk_core.assess_risk` (never the optimiser's own
numbers).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

import risk_core as rc
from netdesign.design.spec import DesignSpec
from netdesign.exceptions import InfeasibleDesignError
from risk_core._validation import check_positive

__all__ = [
    "ACTIVE_RTOL",
    "CERTIFIED_GAP",
    "KKT_TOL",
    "OBJECTIVES",
    "RiskDesignResult",
    "RiskObjective",
    "RiskStart",
    "check_budget",
    "check_objective",
    "risk_design_at",
]

RiskObjective = Literal["worst", "mean"]
OBJECTIVES: tuple[RiskObjective, ...] = ("worst", "mean")

#: Largest relative gap ``1 - lower / value`` for the status ``certified``.
CERTIFIED_GAP = 0.05
#: Largest KKT residual of a local optimum (see :mod:`netdesign.design.riskmin.kkt` for its scale).
KKT_TOL = 1e-3
#: Relative tolerance that makes a pair, a bound, the budget or an eigenvalue "active".
ACTIVE_RTOL = 1e-3


@dataclass(frozen=True)
class RiskStart:
    """One start of the local search: its name, the value reached, its sigma_max and time (None: not run)."""

    name: str
    objective_value: float | None
    sigma_max: float | None
    start_sigma_max: float | None
    iterations: int
    seconds: float
    message: str = ""

    def to_dict(self) -> dict:
        return rc.json_ready({"name": self.name, "objective_value": self.objective_value, "sigma_max": self.sigma_max,
                              "start_sigma_max": self.start_sigma_max, "iterations": self.iterations,
                              "seconds": self.seconds, **({"message": self.message} if self.message else {})})


@dataclass(frozen=True, eq=False)
class RiskDesignResult:
    """A risk-minimal (or baseline) design with its local and global certificates.

    Attributes
    ----------
    spec : DesignSpec
    objective : {"worst", "mean"}
    budget : float
    graph : PlatoonGraph
        The designed network (free and fixed edges with positive weight).
    weights : ndarray, shape (m,)
        Free-edge weights (``spec.edges`` order).
    sigma : ndarray, shape (n-1,)
        Exact per-pair standard deviations, re-evaluated by :func:`risk_core.assess_risk`.
    risk : RiskReport
        VaR, CVaR, EVaR per pair (exact, from ``sigma``).
    sigma_max : float
        ``max_j sigma_j`` (exact).
    objective_value : float
        ``sigma_max`` (worst) or ``sum_j sigma_j**2`` (mean), exact.
    sigma_lower_bound : float or None
        Certified lower bound on the optimal ``max_j sigma_j`` over all feasible weights
        (objective ``worst``; None for ``mean`` or without a bound).
    objective_lower_bound : float or None
        Certified lower bound on the optimal objective (``sigma`` for worst,
        ``sum_j sigma_j**2`` for mean); None without a bound.
    gap : float or None
        ``1 - objective_lower_bound / objective_value``.
    kkt_residual : float or None
        Relative KKT residual of the returned point (None for a baseline design).
    starts : tuple of RiskStart
    status : str
        ``certified``, ``local``, ``unconverged`` or ``baseline`` (uniform / given weights).
    seconds : float
    lambda2, lambda_max : float
        Independently computed ``lambda_2`` and ``lambda_n``.
    bound : dict or None
        ``RiskLowerBound.to_dict()`` of the global bound, if one was computed.
    message : str
    kind : str
    pair_weights : ndarray of shape (n-1,) or None
        The optimiser's pair multipliers at the returned point (on the simplex for
        ``worst``; None for a baseline design), as passed to the lower bound.
    """

    spec: DesignSpec
    objective: RiskObjective
    budget: float
    graph: rc.PlatoonGraph
    weights: np.ndarray
    sigma: np.ndarray
    risk: rc.RiskReport
    sigma_max: float
    objective_value: float
    sigma_lower_bound: float | None
    objective_lower_bound: float | None
    gap: float | None
    kkt_residual: float | None
    starts: tuple[RiskStart, ...]
    status: str
    seconds: float
    lambda2: float
    lambda_max: float
    bound: dict | None = None
    message: str = ""
    kind: str = field(default="min_risk")
    pair_weights: np.ndarray | None = None

    @property
    def budget_used(self) -> float:
        """Total weight, fixed edges included."""
        return float(self.weights.sum()) + self.spec.fixed_sum

    def edge_list(self) -> list[tuple[int, int, float]]:
        """``[(u, v, w), ...]`` with positive weights only."""
        return self.graph.edge_list()

    def to_dict(self) -> dict:
        """JSON-ready dict with the keys of ``netdesign design --objective risk --json``."""
        risk = self.risk.to_dict()
        return rc.json_ready({
            "status": self.status,
            "kind": self.kind,
            "objective": "risk",
            "risk_objective": self.objective,
            "candidates": self.spec.label,
            "sigma_max": self.sigma_max,
            "objective_value": self.objective_value,
            "sigma_lower_bound": self.sigma_lower_bound,
            "objective_lower_bound": self.objective_lower_bound,
            "gap": self.gap,
            "kkt_residual": self.kkt_residual,
            "lambda2": self.lambda2,
            "lambda_max": self.lambda_max,
            "budget": self.budget,
            "budget_used": self.budget_used,
            "ceiling": self.spec.ceiling,
            "ceiling_mode": self.spec.ceiling_mode,
            "stability_ceiling": risk["stability_ceiling"],
            "monotone_ceiling": risk["monotone_ceiling"],
            "seconds": self.seconds,
            "edges_used": int(self.graph.edges.shape[0]),
            "weights": [[u, v, w] for u, v, w in self.edge_list()],
            "starts": [s.to_dict() for s in self.starts],
            "lower_bound": self.bound,
            "message": self.message,
            "parameters": risk["parameters"],
            "eigenvalues": risk["eigenvalues"],
            "pairs": risk["pairs"],
            "bounds": risk["bounds"],
        })


def check_objective(objective: object) -> RiskObjective:
    """``objective`` if it is one of :data:`OBJECTIVES`, else :class:`risk_core.InvalidParameterError`."""
    if objective not in OBJECTIVES:
        raise rc.InvalidParameterError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    return objective  # type: ignore[return-value]


def check_budget(spec: DesignSpec, budget: object) -> float:
    """A positive budget that covers the fixed edges and the minimum weights."""
    b = check_positive("budget", budget)
    if b < spec.min_budget:
        raise InfeasibleDesignError(
            f"budget {b:g} is smaller than the fixed edge weights ({spec.fixed_sum:g}) plus the minimum "
            f"weights ({spec.min_budget - spec.fixed_sum:g}) = {spec.min_budget:g}; raise the budget or lower them")
    return b


def risk_design_at(spec: DesignSpec, weights: np.ndarray, budget: float, *, objective: str = "worst",
                   starts: tuple[RiskStart, ...] = (), kkt_residual: float | None = None,
                   bound: dict | None = None, status: str = "baseline", seconds: float = 0.0,
                   message: str = "", kind: str = "min_risk") -> RiskDesignResult:
    """Assess given free weights exactly and package them as a :class:`RiskDesignResult`.

    Every ``sigma_j`` comes from :func:`risk_core.assess_risk` of the network (not from the
    optimiser); the gap is computed from ``bound`` if given.
    """
    objective = check_objective(objective)
    w = np.asarray(weights, dtype=float)
    graph = spec.graph(w)
    report = rc.assess_risk(graph, spec.params)
    sigma = np.asarray(report.sigma, dtype=float)
    sigma_max = float(sigma.max())
    value = sigma_max if objective == "worst" else float(np.sum(sigma**2))
    lower = gap = None
    if bound is not None and bound.get("status") == "certified":
        lower = float(bound["value"])
        gap = max(1.0 - lower / value, 0.0) if value > 0 else 0.0
    lam = report.eigenvalues
    return RiskDesignResult(spec, objective, float(budget), graph, w, sigma, report, sigma_max, value,
                            lower if objective == "worst" else None, lower, gap,
                            kkt_residual, tuple(starts), status, seconds, float(lam[1]), float(lam[-1]), bound,
                            message, kind)

