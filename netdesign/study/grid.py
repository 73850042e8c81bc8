"""Sweep axes -> grid points, and the key that identifies a point across runs."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from typing import Any

import numpy as np

__all__ = ["combinations", "package_version", "point_key", "product_size", "range_values"]


def package_version() -> str:
    """The installed version of netdesign (part of every point's key)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("netdesign")
    except PackageNotFoundError:  # pragma: no cover - a source tree without metadata
        return "0+unknown"


def point_key(point: dict[str, Any], version: str | None = None) -> str:
    """Hash (20 hex digits) of a point's canonical parameters and the package version.

    Examples
    --------
    >>> point_key({"budget": 1.0}, "1") == point_key({"budget": 1.0}, "1") != point_key({"budget": 2.0}, "1")
    True
    """
    text = json.dumps({"point": point, "version": version or package_version()}, sort_keys=True)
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
