"""risk_core: exact steady-state statistics and collision risk of delayed stochastic platoons.

Pure numerics, no optimisation. See the README and ``../shared/PAPER-NOTES.md``
for conventions.

The public names are imported on first use (``_LAZY`` maps each to its module): a command that
needs only the exact statistics does not load the simulator, scipy.optimize or scipy.special.
"""

from __future__ import annotations

import importlib

# Eager: the submodule of the same name would otherwise shadow the function once imported (numpy only).
from risk_core.delay_integral import delay_integral

_LAZY = {
    "ContingencyReport": "risk_core.link_failures",
    "LinkFailure": "risk_core.link_failures",
    "contingency": "risk_core.link_failures",
    "DelayMargin": "risk_core.delay_margins",
    "crossing_frequency": "risk_core.delay_margins",
    "delay_margin": "risk_core.delay_margins",
    "delay_margin_ceiling": "risk_core.delay_margins",
    "mode_delay_margin": "risk_core.delay_margins",
    "report_delay_margin": "risk_core.delay_margins",
    "RobustStability": "risk_core.weight_errors",
    "WeightErrorBound": "risk_core.weight_errors",
    "WeightErrorSample": "risk_core.weight_errors",
    "robust_stability": "risk_core.weight_errors",
    "weight_error_distribution": "risk_core.weight_errors",
    "worst_case_sigma": "risk_core.weight_errors",
    "GraphError": "risk_core.exceptions",
    "INFINITE_RISK": "risk_core.report",
    "InvalidParameterError": "risk_core.exceptions",
    "MEASURES": "risk_core.measures",
    "Minorant": "risk_core.minorants",
    "MinorantGrid": "risk_core.minorants",
    "NetdesignError": "risk_core.exceptions",
    "PairRisk": "risk_core.report",
    "PlatoonGraph": "risk_core.graphs",
    "PlatoonParameters": "risk_core.parameters",
    "ProblemFileError": "risk_core.exceptions",
    "RiskReport": "risk_core.report",
    "SpacingCertificate": "risk_core.spacing",
    "SpectralBounds": "risk_core.bounds",
    "StabilityReport": "risk_core.stability",
    "SteadyState": "risk_core.statistics",
    "PairSpectrum": "risk_core.sensitivity",
    "VarianceGradient": "risk_core.sensitivity",
    "as_graph": "risk_core.graphs",
    "assess_risk": "risk_core.report",
    "boundary_frequency": "risk_core.stability",
    "check_spectrum": "risk_core.stability",
    "chernoff_bound": "risk_core.measures",
    "cvar": "risk_core.measures",
    "delay_integral_and_derivative": "risk_core.delay_integral",
    "delay_integral_derivative": "risk_core.delay_integral",
    "distance_covariance": "risk_core.statistics",
    "divided_differences": "risk_core.sensitivity",
    "evar": "risk_core.measures",
    "fit_minorant": "risk_core.minorants",
    "graph_from_spec": "risk_core.graphs",
    "in_stability_region": "risk_core.stability",
    "infinite_risk_note": "risk_core.report",
    "is_family_spec": "risk_core.graphs",
    "json_ready": "risk_core.serialization",
    "measure_factor": "risk_core.measures",
    "minimal_eps": "risk_core.spacing",
    "minimal_spacing": "risk_core.spacing",
    "minorant_grid": "risk_core.minorants",
    "monotone_ceiling": "risk_core.delay_integral",
    "monotone_ceiling_s1": "risk_core.delay_integral",
    "prove_minorant": "risk_core.minorants",
    "read_edge_csv": "risk_core.graphs",
    "rightmost_roots": "risk_core.characteristic_roots",
    "risk_from_threshold": "risk_core.measures",
    "sample_risk": "risk_core.sample_measures",
    "sample_threshold": "risk_core.sample_measures",
    "small_s1_lower_bound": "risk_core.minorants",
    "spectral_bounds": "risk_core.bounds",
    "stability_ceiling": "risk_core.stability",
    "stability_limit_s1": "risk_core.stability",
    "stability_limit_s1_array": "risk_core.stability",
    "steady_state": "risk_core.statistics",
    "threshold": "risk_core.measures",
    "var": "risk_core.measures",
    "variance_constant": "risk_core.statistics",
    "pair_spectrum": "risk_core.sensitivity",
    "variance_gradient": "risk_core.sensitivity",
    "with_random_weights": "risk_core.graphs",
    "write_edge_csv": "risk_core.graphs",
}

__all__ = [
    "ContingencyReport",
    "DelayMargin",
    "GraphError",
    "INFINITE_RISK",
    "InvalidParameterError",
    "LinkFailure",
    "MEASURES",
    "Minorant",
    "MinorantGrid",
    "NetdesignError",
    "PairRisk",
    "PairSpectrum",
    "PlatoonGraph",
    "PlatoonParameters",
    "ProblemFileError",
    "RiskReport",
    "RobustStability",
    "SpacingCertificate",
    "SpectralBounds",
    "StabilityReport",
    "SteadyState",
    "VarianceGradient",
    "WeightErrorBound",
    "WeightErrorSample",
    "as_graph",
    "assess_risk",
    "boundary_frequency",
    "check_spectrum",
    "chernoff_bound",
    "contingency",
    "crossing_frequency",
    "cvar",
    "delay_integral",
    "delay_integral_and_derivative",
    "delay_integral_derivative",
    "delay_margin",
    "delay_margin_ceiling",
    "distance_covariance",
    "divided_differences",
    "evar",
    "fit_minorant",
    "graph_from_spec",
    "in_stability_region",
    "infinite_risk_note",
    "is_family_spec",
    "json_ready",
    "measure_factor",
    "minimal_eps",
    "minimal_spacing",
    "minorant_grid",
    "mode_delay_margin",
    "monotone_ceiling",
    "monotone_ceiling_s1",
    "pair_spectrum",
    "prove_minorant",
    "read_edge_csv",
    "report_delay_margin",
    "rightmost_roots",
    "risk_from_threshold",
    "robust_stability",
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
    "weight_error_distribution",
    "with_random_weights",
    "worst_case_sigma",
    "write_edge_csv",
]


def __getattr__(name: str) -> object:
    """Import a public name (or a submodule such as ``_validation``) on first use (PEP 562)."""
    module = _LAZY.get(name)
    if module is None:
        try:
            return importlib.import_module(f"risk_core.{name}")
        except ModuleNotFoundError:
            raise AttributeError(f"module 'risk_core' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
