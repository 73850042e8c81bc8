"""Exception hierarchy of the toolkit.

Every exception inherits from a built-in so that callers may catch either the
specific class or the built-in (``ValueError``, ``RuntimeError``).
"""

from __future__ import annotations

__all__ = ["GraphError", "InvalidParameterError", "NetdesignError", "ProblemFileError"]


class NetdesignError(Exception):
    """Base class of every error raised on purpose by ``risk_core`` and ``netdesign``."""


class InvalidParameterError(NetdesignError, ValueError):
    """An argument is outside its allowed range or of the wrong type."""


class GraphError(InvalidParameterError):
    """A communication graph is malformed (self-loop, duplicate edge, bad node...)."""


class ProblemFileError(InvalidParameterError):
    """A problem or edge-list file is unreadable or malformed."""
