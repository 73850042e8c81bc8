"""Memory limits: estimate what a request needs before allocating it, and refuse what does not fit.

The limit is half the physical memory available when the check runs (``os.sysconf``), or
``NETDESIGN_MEMORY_LIMIT`` bytes when that environment variable is set (e.g. ``4e9``); a value
that is not a positive finite number is an error, not ignored.
"""

from __future__ import annotations

import math
import os

from risk_core.exceptions import InvalidParameterError

__all__ = ["check_memory", "dense_eigh_bytes", "format_bytes", "memory_limit"]

_FALLBACK = 4e9  # bytes, when the platform does not report its memory


def memory_limit() -> float:
    """Bytes one request may use: ``NETDESIGN_MEMORY_LIMIT`` or half the available physical memory."""
    env = os.environ.get("NETDESIGN_MEMORY_LIMIT")
    if env and env.strip():
        from risk_core._validation import parse_number

        try:
            value = parse_number(env, "NETDESIGN_MEMORY_LIMIT")
        except InvalidParameterError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):  # 0, -5 or nan are refused, not read as "no limit set"
            raise InvalidParameterError(f"NETDESIGN_MEMORY_LIMIT must be a positive finite number of bytes "
                                        f"(e.g. 4e9), got {env!r}; unset it for half the available memory")
        return value
    try:
        return 0.5 * os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return _FALLBACK


def format_bytes(nbytes: float) -> str:
    """``nbytes`` in the largest unit that keeps the number >= 1 (``3.2 GB``)."""
    for unit, size in (("EB", 1e18), ("PB", 1e15), ("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if nbytes >= size:
            return f"{nbytes / size:.3g} {unit}"
    return f"{nbytes:.0f} B"


def dense_eigh_bytes(n: int) -> float:
    """Memory of a dense symmetric eigendecomposition of order n: matrix, eigenvectors, LAPACK workspace."""
    return 4.0 * 8.0 * float(n) * float(n)


def check_memory(what: str, nbytes: float, *, hint: str = "") -> None:
    """Raise :class:`InvalidParameterError` when ``what`` would need more than :func:`memory_limit`."""
    limit = memory_limit()
    if nbytes > limit:
        source = "NETDESIGN_MEMORY_LIMIT" if os.environ.get("NETDESIGN_MEMORY_LIMIT") else "half the available memory"
        raise InvalidParameterError(f"{what} needs about {format_bytes(nbytes)} of memory; the limit is "
                                    f"{format_bytes(limit)} ({source}){'; ' + hint if hint else ''}")
