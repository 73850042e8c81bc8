"""The design pipeline: two routes beside a shared specification and certificate.

Shared: :mod:`~netdesign.design.spec` (the validated problem), :mod:`~netdesign.design.solvers`
(solver names and options, the Laplacian operator, what a solve returns),
:mod:`~netdesign.design.eigen` and :mod:`~netdesign.design.chordal` (certified spectra, clique
structure) and :mod:`~netdesign.design.certify` (the independent certificate of any weights, with
:mod:`risk_core`).

Route 1, :mod:`netdesign.design.riskmin` (the default objective): weights that minimise the exact
worst-pair risk, certified by a global lower bound, and the least budget for a risk target.
Route 2, :mod:`netdesign.design.lambda2`: the paper's lambda_2 programmes (a proxy for risk, and
route 1's start). :mod:`~netdesign.design.from_problem` builds either from a problem file, above
both. Sweeps over budgets and other parameters are studies (:mod:`netdesign.study`).
"""

from netdesign.design.certify import Certificate, Check, certify_design
from netdesign.design.from_problem import design_from_problem
from netdesign.design.lambda2 import (
    Designer,
    DesignResult,
    maximize_lambda2,
    minimize_budget,
    minimize_budget_for_risk,
    required_lambda2,
    worst_case_evar_bound,
)
from netdesign.design.riskmin import (
    RiskBudgetResult,
    RiskDesignResult,
    RiskLowerBound,
    RiskStart,
    minimize_risk,
    minimum_budget_for_risk,
    risk_lower_bound,
    uniform_design,
)
from netdesign.design.spec import DesignSpec, make_spec, resolve_ceiling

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

