"""The one validator used at every public entry point."""

from __future__ import annotations

import math
import re
from numbers import Real

import numpy as np

from risk_core.exceptions import InvalidParameterError


class _Shown(str):
    """Text that a message shows as it is (its ``repr`` has no quotes)."""

    def __repr__(self) -> str:
        return str(self)


def _plain(value: object) -> object:
    """``value`` as a message shows it: numpy scalars as Python ones (``-1.0``, not ``np.float64(-1.0)``), arrays
    on one line (``array of shape (2, 2)``; numpy's repr of a matrix spans lines), huge integers by their size."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        if value.size <= 6 and value.ndim <= 1:
            return _Shown(f"array({value.tolist()!r})")
        return _Shown(f"array of shape {value.shape} and dtype {value.dtype}")
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10 ** 30:
        return _Shown(f"an integer of {len(str(abs(value)))} digits")
    return value


def check_real(name: str, value: object) -> float:
    """Return ``value`` as a finite float or raise naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (Real, np.floating, np.integer)):
        raise InvalidParameterError(f"{name} must be a real number, got {_plain(value)!r}")
    try:
        x = float(value)
    except OverflowError:  # an int beyond floating point (10**400)
        x = math.inf
    if not math.isfinite(x):
        raise InvalidParameterError(f"{name} must be finite, got {_plain(value)!r}")
    return x


def check_positive(name: str, value: object) -> float:
    """Return ``value`` as a float that is positive and finite."""
    x = check_real(name, value)
    if x <= 0:
        raise InvalidParameterError(f"{name} must be positive and finite, got {_plain(value)!r}")
    return x


def check_nonnegative(name: str, value: object) -> float:
    """Return ``value`` as a float that is >= 0 and finite."""
    x = check_real(name, value)
    if x < 0:
        raise InvalidParameterError(f"{name} must be >= 0 and finite, got {_plain(value)!r}")
    return x


def check_eps(value: object, name: str = "eps") -> float:
    """Return a confidence level in the open interval (0, 1)."""
    x = check_real(name, value)
    if not 0.0 < x < 1.0:
        raise InvalidParameterError(f"{name} must be in (0, 1), got {_plain(value)!r}")
    return x


def check_c(value: object, name: str = "c") -> float:
    """Return the extreme-event offset ``c >= 1``."""
    x = check_real(name, value)
    if x < 1.0:
        raise InvalidParameterError(f"{name} must be >= 1, got {_plain(value)!r}")
    return x


def check_choice(name: str, value: object, allowed: tuple[str, ...]) -> str:
    """Return ``value`` if it is one of the strings ``allowed``, else raise naming ``name`` and the choices.

    Examples
    --------
    >>> check_choice("measure", "evar", ("var", "cvar", "evar"))
    'evar'
    """
    if not isinstance(value, str) or value not in allowed:
        raise InvalidParameterError(f"{name} must be one of {', '.join(allowed)}, got {_short(value)!r}")
    return value


def check_count(name: str, value: object, low: int = 0) -> int:
    """Return ``value`` as an int ``>= low`` (a Python or numpy integer; not a bool, not a float)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise InvalidParameterError(f"{name} must be an integer >= {low}, got {_plain(value)!r}")
    return int(value)


def check_seed(seed: object, name: str = "seed") -> int | None:
    """A seed for :func:`numpy.random.default_rng`: an integer >= 0, or None (fresh entropy)."""
    return None if seed is None else check_count(name, seed, 0)


def check_path(name: str, value: object) -> str:
    """A file path: a non-empty ``str`` or ``os.PathLike`` (not an int, which ``open`` takes for a file descriptor)."""
    import os

    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    if not isinstance(value, str) or not value.strip():
        raise InvalidParameterError(f"{name} must be a path (a non-empty str or os.PathLike), got "
                                    f"{_short(value)!r}")
    return value


def check_platoon(*, tau: object, beta: object, g: object) -> tuple[float, float, float]:
    """Validate the dynamics parameters shared by every platoon computation."""
    return check_positive("tau", tau), check_positive("beta", beta), check_positive("g", g)


def check_array(name: str, value: object, *, ndim: int | None = None) -> np.ndarray:
    """Return ``value`` as a float array with only finite entries."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be numeric, got {_short(value)!r}") from None
    except OverflowError:
        raise InvalidParameterError(f"{name} must contain only finite numbers, got an integer beyond floating "
                                    "point") from None
    if ndim is not None and arr.ndim != ndim:
        raise InvalidParameterError(f"{name} must be {ndim}-dimensional, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidParameterError(f"{name} must contain only finite numbers (no NaN or inf)")
    return arr


_DECIMAL = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)
_SPECIAL = re.compile(r"[+-]?(?:inf|infinity|nan)", re.ASCII | re.IGNORECASE)
_INTEGER = re.compile(r"[+-]?[0-9]+", re.ASCII)
_BLANKS = " \t"


def parse_number(text: str, name: str = "number") -> float:
    """The float written in ``text``: ASCII decimal notation only (``1.5``, ``-2e-3``, ``inf``, ``nan``).

    Python's ``float`` also reads ``1_0e-2`` (as 0.1) and full-width or other Unicode digits
    (``１１``); a command line or a SPEC that says ``1_0e-2`` is a typo, not a number, so those
    are refused here. Spaces and tabs around the number are allowed. The one number parser of
    the command line and the graph SPEC grammar; finiteness is the caller's to check.

    Raises
    ------
    InvalidParameterError
        Naming ``name`` and the text, when ``text`` is not a decimal number.

    Examples
    --------
    >>> parse_number("2.5e-3", "--tau")
    0.0025
    >>> parse_number("1_0e-2", "--tau")
    Traceback (most recent call last):
    ...
    risk_core.exceptions.InvalidParameterError: --tau must be a number, got '1_0e-2' (ASCII decimal notation, e.g. 0.01 or 1e-2)
    """
    core = text.strip(_BLANKS) if isinstance(text, str) else None
    if core is None or not (_DECIMAL.fullmatch(core) or _SPECIAL.fullmatch(core)):
        raise InvalidParameterError(f"{name} must be a number, got {_short(text)!r} (ASCII decimal notation, "
                                    "e.g. 0.01 or 1e-2)")
    return float(core)


def parse_integer(text: str, name: str = "integer") -> int:
    """The integer written in ``text``: ASCII digits with an optional sign (no ``1_000``, ``１１``, ``1e3``).

    Raises
    ------
    InvalidParameterError
        Naming ``name`` and the text, when ``text`` is not a decimal integer.

    Examples
    --------
    >>> parse_integer(" 11", "N")
    11
    """
    core = text.strip(_BLANKS) if isinstance(text, str) else None
    if core is None or not _INTEGER.fullmatch(core):
        raise InvalidParameterError(f"{name} must be an integer, got {_short(text)!r} (ASCII digits)")
    if len(core) > _MAX_DIGITS:  # int() refuses longer ones (CPython's limit on str -> int conversions)
        raise InvalidParameterError(f"{name} has {len(core)} digits; at most {_MAX_DIGITS} are allowed")
    return int(core)


_MAX_DIGITS = 4000


def _short(text: object, width: int = 60) -> object:
    """``text`` cut to ``width`` characters for a one-line message (a 100 000-character argument stays readable)."""
    text = _plain(text)
    if isinstance(text, str):
        return text if len(text) <= width else text[:width] + f"...({len(text)} characters)"
    shown = repr(text)  # a list of 10**400, say
    return text if len(shown) <= 3 * width and "\n" not in shown else _Shown(" ".join(shown.split())[:width] + "...")


def duration_text(seconds: float) -> str:
    """``"about 3.2 s"``, ``"about 5 min"``, ... ``"about 2.22 years"`` for run-time estimates.

    Examples
    --------
    >>> [duration_text(s) for s in (0.043, 3.21, 110.0, 300.0, 7.2e6)]
    ['about 0.043 s', 'about 3.2 s', 'about 110 s', 'about 5 min', 'about 83.3 days']
    """
    for unit, scale in (("years", 3.15576e7), ("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= 2 * scale:
            return f"about {seconds / scale:.3g} {unit}"
    return f"about {seconds:.0f} s" if seconds >= 10 else f"about {seconds:.2g} s"


#: Estimated run time (seconds) above which a command refuses to start unless asked (``--yes``, ``--time-limit``).
LONG_RUN_SECONDS = 3600.0


_LONG_RUN_HOW = "pass --yes to run it anyway, or --time-limit SECONDS to accept a longer estimate"


def check_run_time(what: str, seconds: float, limit: float | None, *, how: str = _LONG_RUN_HOW) -> None:
    """Refuse a run whose estimated wall time exceeds ``limit`` (None or inf: no limit), before it starts.

    Examples
    --------
    >>> check_run_time("simulate", 10.0, 3600.0)
    >>> try:
    ...     check_run_time("simulate", 7.2e6, 3600.0)
    ... except InvalidParameterError as exc:
    ...     print(str(exc).split(";")[0])
    simulate: estimated run time about 83.3 days, above the limit of about 60 min
    """
    if limit is not None and seconds > limit:
        raise InvalidParameterError(f"{what}: estimated run time {duration_text(seconds)}, above the limit of "
                                    f"{duration_text(limit)}; {how}")
