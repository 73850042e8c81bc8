"""The risk-minimal route: weights that minimise the exact worst-pair sigma (or the mean sigma^2),
with a certified global lower bound, and the least budget for a risk target.

Modules: :mod:`~.result` (result types and constants), :mod:`~.uniform` (uniform weights and
other feasible points), :mod:`~.smooth` (the scalable local method), :mod:`~.slp` (the exact
SLP/SQP), :mod:`~.kkt` (the local certificate), :mod:`~.starts` (starts and run-time estimate),
:mod:`~.minimize` (:func:`minimize_risk`), :mod:`~.lower_bound` and :mod:`~.budget`.
"""

from netdesign.design.riskmin.budget import RiskBudgetResult, minimum_budget_for_risk
from netdesign.design.riskmin.lower_bound import RiskLowerBound, risk_lower_bound
from netdesign.design.riskmin.minimize import RiskDesignResult, RiskStart, minimize_risk, uniform_design
from netdesign.design.riskmin.starts import estimate_risk_seconds
from netdesign.design.riskmin.uniform import uniform_weights

__all__ = [
    "RiskBudgetResult",
    "RiskDesignResult",
    "RiskLowerBound",
    "RiskStart",
    "estimate_risk_seconds",
    "minimize_risk",
    "minimum_budget_for_risk",
    "risk_lower_bound",
    "uniform_design",
    "uniform_weights",
]
