"""Errors of the design layer (in addition to those of :mod:`risk_core.exceptions`)."""

from __future__ import annotations

from risk_core.exceptions import NetdesignError

__all__ = ["InfeasibleDesignError", "SolverFailedError"]


class InfeasibleDesignError(NetdesignError, ValueError):
    """The design constraints conflict (e.g. a target lambda_2 above the ceiling)."""


class SolverFailedError(NetdesignError, RuntimeError):
    """No solver produced a design that passes the independent certificate."""
