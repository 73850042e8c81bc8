"""Monte Carlo simulation of the delayed stochastic platoon, the independent check of the exact statistics.

Modules: :mod:`~risk_core.simulation.scheme` (the time-stepping kernels: per-mode and full-network Euler),
:mod:`~risk_core.simulation.euler_bias` (exact stationary statistics of the discrete chains, step choice),
:mod:`~risk_core.simulation.estimates` (results with confidence intervals),
:mod:`~risk_core.simulation.monte_carlo` (the driver :func:`simulate`).
"""

from risk_core.simulation.constants import BIAS_TOL, DEFAULT_HORIZON, DEFAULT_PATHS, MEMORY_LIMIT, METHODS
from risk_core.simulation.estimates import PairSimulation, SimulationResult, TailProbability
from risk_core.simulation.euler_bias import euler_stationary_sigma, modal_stationary_sigma, steps_per_delay
from risk_core.simulation.monte_carlo import simulate
from risk_core.simulation.scheme import simulate_distances

__all__ = [
    "BIAS_TOL",
    "DEFAULT_HORIZON",
    "DEFAULT_PATHS",
    "MEMORY_LIMIT",
    "METHODS",
    "PairSimulation",
    "SimulationResult",
    "TailProbability",
    "euler_stationary_sigma",
    "modal_stationary_sigma",
    "simulate",
    "simulate_distances",
    "steps_per_delay",
]
