"""netdesign: certified design of platoon communication networks.

The design layer (semidefinite programmes, certificates, budget comparison)
and the ``netdesign`` command line, built on :mod:`risk_core`.
"""

from netdesign.budgets import BudgetComparison, BudgetRow, compare_budgets
from netdesign.certify import Certificate, Check, certify_design
from netdesign.design import (
    DesignResult,
    Designer,
    design_from_problem,
    maximize_lambda2,
    minimize_budget,
    minimize_budget_for_risk,
)
from netdesign.exceptions import InfeasibleDesignError, SolverFailedError
from netdesign.plots import plot_budgets, plot_design
from netdesign.simulate import (  # `simulate` itself stays netdesign.simulate.simulate: the module keeps its name
    PairSimulation,
    SimulationResult,
    TailProbability,
    euler_stationary_sigma,
    rightmost_roots,
    simulate_distances,
)
from netdesign.spec import DesignSpec, make_spec, resolve_ceiling
from netdesign.targets import required_lambda2, worst_case_evar_bound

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
    "SimulationResult",
    "SolverFailedError",
    "TailProbability",
    "certify_design",
    "compare_budgets",
    "design_from_problem",
    "euler_stationary_sigma",
    "make_spec",
    "maximize_lambda2",
    "minimize_budget",
    "minimize_budget_for_risk",
    "plot_budgets",
    "plot_design",
    "required_lambda2",
    "resolve_ceiling",
    "rightmost_roots",
    "simulate_distances",
    "worst_case_evar_bound",
]
