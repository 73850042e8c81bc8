"""What a lambda_2 design returns: :class:`DesignResult` (the certified design) and its :class:`Attempt` s."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

import risk_core as rc
from netdesign.design.certify import Certificate
from netdesign.design.spec import DesignSpec

__all__ = ["Attempt", "DesignResult", "Kind"]

Kind = Literal["max_lambda2", "min_budget", "min_budget_risk"]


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
