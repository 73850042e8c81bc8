"""The resilient (N-1) design: weights that survive any single link failure, with a certified bound.

Modules: :mod:`~.scenarios` (the failure scenarios and their spectra at once), :mod:`~.engine` (the
smooth minimax over scenarios x pairs), :mod:`~.bound` (the certified lower bound) and
:mod:`~.design` (:func:`minimize_resilient_risk` and its result), :mod:`~.best_rows` (each scenario's best row,
a stage of the bound, and the upper bound on every certificate of the row family); research stage, not hooked:
:mod:`~.sandwich` (the tangent sandwich on failure Laplacians, a certified bound over a weight box).
"""

from netdesign.design.resilient.bound import ResilientLowerBound, resilient_lower_bound
from netdesign.design.resilient.design import ResilientDesignResult, minimize_resilient_risk

__all__ = ["ResilientDesignResult", "ResilientLowerBound", "minimize_resilient_risk", "resilient_lower_bound"]
