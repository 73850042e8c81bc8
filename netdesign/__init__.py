"""netdesign: certified design of platoon communication networks.

The design layer (semidefinite programmes, certificates, budget comparison)
and the ``netdesign`` command line, built on :mod:`risk_core`.
"""

from netdesign.exceptions import InfeasibleDesignError, SolverFailedError

__all__ = ["InfeasibleDesignError", "SolverFailedError"]
