"""netdesign: certified design of platoon communication networks.

Layers, each importing only the ones before it: :mod:`risk_core` (model numerics and the
Monte Carlo simulator that validates them) -> :mod:`netdesign.problems` (canned problems)
-> :mod:`netdesign.design` (programmes, certificates, budget sweeps) ->
:mod:`netdesign.plots` (figures from plain data) -> :mod:`netdesign.cli` (the command line).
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
from netdesign.exceptions import InfeasibleDesignError, SolverFailedError
from netdesign.plots import plot_budgets, plot_design, plot_study
from risk_core.characteristic_roots import rightmost_roots
from risk_core.simulation import (  # the simulator lives with the model numerics it validates
    PairSimulation,
    SimulationResult,
    TailProbability,
    euler_stationary_sigma,
    simulate,
    simulate_distances,
)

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
    "minimize_risk",
    "minimum_budget_for_risk",
    "plot_budgets",
    "plot_design",
    "plot_study",
    "required_lambda2",
    "resolve_ceiling",
    "rightmost_roots",
    "risk_lower_bound",
    "run_study",
    "simulate",
    "simulate_distances",
    "uniform_design",
    "worst_case_evar_bound",
]

#: Names loaded on first use (the study engine imports pandas, pyarrow and Dask).
_LAZY = {"BudgetComparison": "netdesign.study.budgets", "BudgetRow": "netdesign.study.budgets",
         "compare_budgets": "netdesign.study.budgets", "load_study": "netdesign.study.store",
         "run_study": "netdesign.study.engine"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
