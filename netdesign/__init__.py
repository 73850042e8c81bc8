"""netdesign: certified design of platoon communication networks.

Layers, each importing only the ones before it: :mod:`risk_core` (model numerics and the
Monte Carlo simulator that validates them) -> :mod:`netdesign.problems` (canned problems)
-> :mod:`netdesign.design` (programmes, certificates, budget sweeps) ->
:mod:`netdesign.plots` (figures from plain data) -> :mod:`netdesign.cli` (the command line).

The public names are imported on first use (:data:`_LAZY` maps each to its module), so that
``import netdesign`` and every command line call do not pay for cvxpy, matplotlib or the
simulator unless they use them. A new public name is one line in :data:`_LAZY` and one in the
sorted ``__all__`` (a test checks that the two agree).
"""

from __future__ import annotations

import importlib

_LAZY = {
    "BudgetComparison": "netdesign.study.budgets",
    "BudgetRow": "netdesign.study.budgets",
    "Certificate": "netdesign.design.certify",
    "Check": "netdesign.design.certify",
    "DesignResult": "netdesign.design.lambda2.designer",
    "DesignSpec": "netdesign.design.spec",
    "Designer": "netdesign.design.lambda2.designer",
    "InfeasibleDesignError": "netdesign.exceptions",
    "PairSimulation": "risk_core.simulation",  # the simulator lives with the model numerics it validates
    "ResilientDesignResult": "netdesign.design.resilient.design",
    "ResilientLowerBound": "netdesign.design.resilient.bound",
    "RiskBudgetResult": "netdesign.design.riskmin.budget",
    "RiskDesignResult": "netdesign.design.riskmin.minimize",
    "RiskLowerBound": "netdesign.design.riskmin.lower_bound",
    "RiskStart": "netdesign.design.riskmin.minimize",
    "SimulationResult": "risk_core.simulation",
    "SolverFailedError": "netdesign.exceptions",
    "TailProbability": "risk_core.simulation",
    "certify_design": "netdesign.design.certify",
    "compare_budgets": "netdesign.study.budgets",
    "design_from_problem": "netdesign.design.from_problem",
    "euler_stationary_sigma": "risk_core.simulation",
    "load_study": "netdesign.study.store",
    "make_spec": "netdesign.design.spec",
    "maximize_lambda2": "netdesign.design.lambda2.designer",
    "minimize_budget": "netdesign.design.lambda2.designer",
    "minimize_budget_for_risk": "netdesign.design.lambda2.designer",
    "minimize_risk": "netdesign.design.riskmin.minimize",
    "minimize_resilient_risk": "netdesign.design.resilient.design",
    "minimum_budget_for_risk": "netdesign.design.riskmin.budget",
    "modal_stationary_sigma": "risk_core.simulation",
    "plot_budgets": "netdesign.plots",
    "plot_design": "netdesign.plots",
    "plot_study": "netdesign.plots",
    "required_lambda2": "netdesign.design.lambda2.targets",
    "resilient_lower_bound": "netdesign.design.resilient.bound",
    "resolve_ceiling": "netdesign.design.spec",
    "rightmost_roots": "risk_core.characteristic_roots",
    "risk_lower_bound": "netdesign.design.riskmin.lower_bound",
    "run_study": "netdesign.study.engine",
    "simulate": "risk_core.simulation",
    "simulate_distances": "risk_core.simulation",
    "uniform_design": "netdesign.design.riskmin.minimize",
    "worst_case_evar_bound": "netdesign.design.lambda2.targets",
}

__all__ = [
    "BudgetComparison",
    "BudgetRow",
    "Certificate",
    "Check",
    "DesignResult",
    "DesignSpec",
    "Designer",
    "InfeasibleDesignError",
    "PairSimulation",
    "ResilientDesignResult",
    "ResilientLowerBound",
    "RiskBudgetResult",
    "RiskDesignResult",
    "RiskLowerBound",
    "RiskStart",
    "SimulationResult",
    "SolverFailedError",
    "TailProbability",
    "certify_design",
    "compare_budgets",
    "design_from_problem",
    "euler_stationary_sigma",
    "load_study",
    "make_spec",
    "maximize_lambda2",
    "minimize_budget",
    "minimize_budget_for_risk",
    "minimize_resilient_risk",
    "minimize_risk",
    "minimum_budget_for_risk",
    "modal_stationary_sigma",
    "plot_budgets",
    "plot_design",
    "plot_study",
    "required_lambda2",
    "resilient_lower_bound",
    "resolve_ceiling",
    "rightmost_roots",
    "risk_lower_bound",
    "run_study",
    "simulate",
    "simulate_distances",
    "uniform_design",
    "worst_case_evar_bound",
]


def __getattr__(name: str) -> object:
    """Import a public name from its module on first use (PEP 562)."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'netdesign' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
