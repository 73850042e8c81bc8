"""Strict-JSON conversion shared by every report."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["json_ready"]


def json_ready(value: object) -> object:
    """Recursively turn floats into strict-JSON values: ``inf`` becomes the string ``"inf"``.

    NaN is never produced by the toolkit; meeting one here is a bug, so it raises.
    """
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if math.isnan(v):
            raise ValueError("internal error: NaN reached a report")
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return v
    return value
