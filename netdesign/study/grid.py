"""Sweep axes -> grid points, and the key that identifies a point across runs."""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["code_version", "combinations", "package_version", "point_key", "product_size", "range_values",
           "source_hash"]


def package_version() -> str:
    """The installed version of netdesign (the release number, as in ``netdesign --version``)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("netdesign")
    except PackageNotFoundError:  # pragma: no cover - a source tree without metadata
        return "0+unknown"


#: File types whose content is part of :func:`source_hash` (code and the canned problem files).
SOURCE_SUFFIXES = (".py", ".toml", ".csv")


def source_hash(roots: list[Path] | tuple[Path, ...] | None = None) -> str:
    """Hash (12 hex digits) of the source files under ``roots`` (default: the installed packages).

    Every ``*.py``, ``*.toml`` and ``*.csv`` file below each root counts, by its path relative to the
    root and its bytes (``__pycache__`` is skipped), so any edit of the code or of a canned problem
    changes the hash.

    Examples
    --------
    >>> len(source_hash()) == 12
    True
    """
    h = hashlib.sha256()
    for root in _package_roots() if roots is None else [Path(r) for r in roots]:
        files = sorted(f for f in root.rglob("*") if f.suffix in SOURCE_SUFFIXES and f.is_file()
                       and "__pycache__" not in f.parts)
        for f in files:
            h.update(f.relative_to(root).as_posix().encode())
            h.update(b"\0")
            h.update(f.read_bytes())
            h.update(b"\0")
    return h.hexdigest()[:12]


def _package_roots() -> list[Path]:
    import netdesign
    import netdesign.problems
    import risk_core

    return [Path(m.__file__).parent for m in (risk_core, netdesign, netdesign.problems)]


def _is_development_install() -> bool:
    """Whether the code runs from a checkout (``pip install -e``, or a source tree on ``sys.path``).

    A release install places the packages in a ``site-packages`` (or ``dist-packages``) folder; an
    editable install leaves them in the checkout, whatever its metadata says.
    """
    return not any(set(root.parts) & {"site-packages", "dist-packages"} for root in _package_roots())


@functools.cache
def code_version() -> str:
    """The version that identifies the code behind a result (part of every point's key).

    A release install: its version (``"0.1.0"``). A development install (``pip install -e``, or
    a source tree; see :func:`_is_development_install`): the version and a hash of the packages'
    source, ``"0.1.0+src.1a2b3c4d5e6f"``,
    so that results computed by other code are never reused by ``--resume`` even when the
    version number was not bumped. Computed once per process.
    """
    version = package_version()
    if _is_development_install():
        return f"{version}+src.{source_hash()}"
    return version


def point_key(point: dict[str, Any], version: str | None = None) -> str:
    """Hash (20 hex digits) of a point's canonical parameters and the code version (:func:`code_version`).

    Examples
    --------
    >>> point_key({"budget": 1.0}, "1") == point_key({"budget": 1.0}, "1") != point_key({"budget": 2.0}, "1")
    True
    """
    text = json.dumps({"point": point, "version": version or code_version()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def range_values(start: float, stop: float, num: int, scale: str) -> list[float]:
    """``num`` values from ``start`` to ``stop`` (both included, exactly as given), linear or log spaced.

    Examples
    --------
    >>> range_values(10, 1000, 3, "log")
    [10.0, 100.0, 1000.0]
    """
    values = [float(v) for v in (np.geomspace(start, stop, num) if scale == "log" else np.linspace(start, stop, num))]
    if num > 1:
        values[0], values[-1] = float(start), float(stop)
    return values


def combinations(axes: dict[str, tuple], grid: str) -> list[dict[str, Any]]:
    """The grid points as dicts axis -> value: the Cartesian product, or the axes zipped.

    Examples
    --------
    >>> combinations({"a": (1, 2), "b": ("x", "y")}, "zip")
    [{'a': 1, 'b': 'x'}, {'a': 2, 'b': 'y'}]
    >>> len(combinations({"a": (1, 2), "b": ("x", "y")}, "product"))
    4
    """
    if not axes:
        return [{}]
    names = list(axes)
    rows = zip(*axes.values()) if grid == "zip" else itertools.product(*axes.values())
    return [dict(zip(names, r)) for r in rows]


def product_size(axes: dict[str, tuple]) -> int:
    """Number of points of the product grid."""
    return math.prod(len(v) for v in axes.values())
