"""The lambda_2 route: the paper's semidefinite programmes (maximise lambda_2, or the least budget for a
lambda_2 or risk target), dense and sparse, solved, retried and certified by :class:`Designer`.

A proxy for risk (PAPER-NOTES item 8): the risk-minimal route (:mod:`netdesign.design.riskmin`)
uses its optimum as a start.
"""

from netdesign.design.lambda2.designer import (
    Designer,
    DesignResult,
    maximize_lambda2,
    minimize_budget,
    minimize_budget_for_risk,
)
from netdesign.design.lambda2.targets import required_lambda2, worst_case_evar_bound

__all__ = [
    "DesignResult",
    "Designer",
    "maximize_lambda2",
    "minimize_budget",
    "minimize_budget_for_risk",
    "required_lambda2",
    "worst_case_evar_bound",
]
