"""The risk-minimal route: weights that minimise the exact worst-pair sigma (or the mean sigma^2),
with a certified global lower bound, and the least budget for a risk target.
"""

from netdesign.design.riskmin.budget import RiskBudgetResult, minimum_budget_for_risk
from netdesign.design.riskmin.lower_bound import RiskLowerBound, risk_lower_bound
from netdesign.design.riskmin.minimize import RiskDesignResult, RiskStart, minimize_risk, uniform_design

__all__ = [
    "RiskBudgetResult",
    "RiskDesignResult",
    "RiskLowerBound",
    "RiskStart",
    "minimize_risk",
    "minimum_budget_for_risk",
    "risk_lower_bound",
    "uniform_design",
]
