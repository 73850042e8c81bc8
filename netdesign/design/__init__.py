"""The design pipeline: specification, semidefinite programmes, certificates, targets, budget sweeps.

Data flows one way: :mod:`~netdesign.design.spec` (validated problem) ->
:mod:`~netdesign.design.sdp` (cvxpy programmes) -> :mod:`~netdesign.design.certify`
(independent certificate with :mod:`risk_core`) -> :mod:`~netdesign.design.designer`
(solve, retry, certify). The budget comparison is a study (:mod:`netdesign.study.budgets`);
its names stay importable from here, loaded on first use.
"""

from netdesign.design.certify import Certificate, Check, certify_design
from netdesign.design.designer import (
    Designer,
    DesignResult,
    design_from_problem,
    maximize_lambda2,
    minimize_budget,
    minimize_budget_for_risk,
)
from netdesign.design.risk_bound import RiskLowerBound, risk_lower_bound
from netdesign.design.risk_budget import RiskBudgetResult, minimum_budget_for_risk
from netdesign.design.riskmin import RiskDesignResult, RiskStart, minimize_risk, uniform_design
from netdesign.design.spec import DesignSpec, make_spec, resolve_ceiling
from netdesign.design.targets import required_lambda2, worst_case_evar_bound

__all__ = [
    "BudgetComparison",
    "BudgetRow",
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
    "compare_budgets",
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


def __getattr__(name: str):
    if name in ("BudgetComparison", "BudgetRow", "compare_budgets"):
        from netdesign.study import budgets

        return getattr(budgets, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
