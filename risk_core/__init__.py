"""risk_core: exact steady-state statistics and collision risk of delayed stochastic platoons.

Pure numerics, no optimisation. See the README and ``../shared/PAPER-NOTES.md``
for conventions.
"""

from risk_core.bounds import SpectralBounds, spectral_bounds
from risk_core.characteristic_roots import rightmost_roots
from risk_core.delay_integral import (
    delay_integral,
    delay_integral_and_derivative,
    delay_integral_derivative,
    monotone_ceiling,
    monotone_ceiling_s1,
)
from risk_core.exceptions import GraphError, InvalidParameterError, NetdesignError, ProblemFileError
from risk_core.graphs import PlatoonGraph, as_graph, graph_from_spec, read_edge_csv, with_random_weights, write_edge_csv
from risk_core.measures import MEASURES, chernoff_bound, cvar, evar, measure_factor, risk_from_threshold, threshold, var
from risk_core.minorants import (
    Minorant,
    MinorantGrid,
    fit_minorant,
    minorant_grid,
    prove_minorant,
    small_s1_lower_bound,
)
from risk_core.parameters import PlatoonParameters
from risk_core.report import PairRisk, RiskReport, assess_risk
from risk_core.sample_measures import sample_risk, sample_threshold
from risk_core.sensitivity import VarianceGradient, divided_differences, variance_gradient
from risk_core.serialization import json_ready
from risk_core.spacing import SpacingCertificate, minimal_eps, minimal_spacing
from risk_core.stability import (
    StabilityReport,
    boundary_frequency,
    check_spectrum,
    in_stability_region,
    stability_ceiling,
    stability_limit_s1,
    stability_limit_s1_array,
)
from risk_core.statistics import SteadyState, distance_covariance, steady_state, variance_constant

__all__ = [
    "MEASURES",
    "GraphError",
    "InvalidParameterError",
    "Minorant",
    "MinorantGrid",
    "NetdesignError",
    "PairRisk",
    "PlatoonGraph",
    "PlatoonParameters",
    "ProblemFileError",
    "RiskReport",
    "SpacingCertificate",
    "SpectralBounds",
    "StabilityReport",
    "SteadyState",
    "VarianceGradient",
    "as_graph",
    "assess_risk",
    "boundary_frequency",
    "check_spectrum",
    "chernoff_bound",
    "cvar",
    "delay_integral",
    "delay_integral_and_derivative",
    "delay_integral_derivative",
    "distance_covariance",
    "divided_differences",
    "evar",
    "fit_minorant",
    "graph_from_spec",
    "in_stability_region",
    "json_ready",
    "measure_factor",
    "minimal_eps",
    "minimal_spacing",
    "minorant_grid",
    "monotone_ceiling",
    "monotone_ceiling_s1",
    "prove_minorant",
    "read_edge_csv",
    "rightmost_roots",
    "risk_from_threshold",
    "sample_risk",
    "sample_threshold",
    "small_s1_lower_bound",
    "spectral_bounds",
    "stability_ceiling",
    "stability_limit_s1",
    "stability_limit_s1_array",
    "steady_state",
    "threshold",
    "var",
    "variance_constant",
    "variance_gradient",
    "with_random_weights",
    "write_edge_csv",
]
