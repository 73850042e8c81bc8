"""The risk-minimal route: weights that minimise the exact worst-pair sigma (or the mean sigma^2),
with a certified global lower bound, and the least budget for a risk target.

Modules, by stage:

* the design: :mod:`~.minimize` (:func:`minimize_risk`), :mod:`~.result` (result types and constants),
  :mod:`~.uniform` (uniform weights and other feasible points), :mod:`~.starts` (starts and the run-time
  estimate), :mod:`~.smooth` (the scalable smoothed descent), :mod:`~.minimax_sqp`, :mod:`~.ceiling_sqp` and
  :mod:`~.bounded_qp` (exact finishes at scale and on the ceiling), :mod:`~.slp` (the exact SLP/SQP of small
  cases), :mod:`~.kkt` (the local certificate), :mod:`~.rescale` (tiny budgets in rescaled time units);
* the certified lower bound: :mod:`~.lower_bound` (:func:`risk_lower_bound`), with its rows
  (:mod:`~.bound_rows`, :mod:`~.bound_xsdp`, :mod:`~.bound_multipliers`), their minimisation
  (:mod:`~.bound_newton`, :mod:`~.bound_ceiling`, :mod:`~.bound_descent`, :mod:`~.bound_relaxation`,
  :mod:`~.bound_saddle`) and the certificate (:mod:`~.bound_certificate`);
* the least budget for a risk target: :mod:`~.budget`;
* research stage, not used by the designer: :mod:`~.bound_boxes` and :mod:`~.bound_cover` (the tangent
  sandwich on weight boxes, :doc:`/theory/risk_bound_spread`).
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
