"""The design pipeline: specification, semidefinite programmes, certificates, targets, risk-minimal designs.

Data flows one way: :mod:`~netdesign.design.spec` (validated problem) ->
:mod:`~netdesign.design.sdp` (cvxpy programmes) -> :mod:`~netdesign.design.certify`
(independent certificate with :mod:`risk_core`) -> :mod:`~netdesign.design.designer`
(solve, retry, certify); :mod:`~netdesign.design.riskmin` (the risk-minimal design, certified by
:mod:`~netdesign.design.risk_bound`) and :mod:`~netdesign.design.risk_budget` (the smallest budget
for a risk target); :mod:`~netdesign.design.from_problem` (designs from problem files, above
both). Sweeps over budgets and other parameters are studies (:mod:`netdesign.study`).
"""

from netdesign.design.certify import Certificate, Check, certify_design
from netdesign.design.designer import (
    Designer,
    DesignResult,
    maximize_lambda2,
    minimize_budget,
    minimize_budget_for_risk,
)
from netdesign.design.from_problem import design_from_problem
from netdesign.design.risk_bound import RiskLowerBound, risk_lower_bound
from netdesign.design.risk_budget import RiskBudgetResult, minimum_budget_for_risk
from netdesign.design.riskmin import RiskDesignResult, RiskStart, minimize_risk, uniform_design
from netdesign.design.spec import DesignSpec, make_spec, resolve_ceiling
from netdesign.design.targets import required_lambda2, worst_case_evar_bound

__all__ = [
    "Certificate",
    "Check",
    "DesignResult",
    "DesignSpec",
    "Designer",
    "RiskBudgetResult",
    "RiskDesignResult",
    "RiskLowerBound",
    "RiskStart",
    "certify_design",
    "design_from_problem",
    "make_spec",
    "maximize_lambda2",
    "minimize_budget",
    "minimize_budget_for_risk",
    "minimize_risk",
    "minimum_budget_for_risk",
    "required_lambda2",
    "resolve_ceiling",
    "risk_lower_bound",
    "uniform_design",
    "worst_case_evar_bound",
]

