"""Strict-JSON conversion shared by every report."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["json_ready"]


def json_ready(value: object) -> object:
    """Recursively turn floats into strict-JSON values: ``inf`` becomes the string ``"inf"``.

    NaN is never produced by the toolkit; meeting one here is a bug, so it raises.

    Parameters
    ----------
    value : object
        Dicts, lists, tuples and arrays are converted item by item; numpy scalars become Python
        ``bool``, ``int`` or ``float``; anything else is returned as it is.

    Returns
    -------
    object

    Raises
    ------
    ValueError
        On a NaN.

    Examples
    --------
    >>> import json
    >>> import numpy as np
    >>> report = {"sigma": np.float64(0.25), "evar": float("inf"), "pairs": np.arange(1, 3), "stable": np.bool_(True)}
    >>> json.dumps(json_ready(report), allow_nan=False)  # strict JSON: no Infinity
    '{"sigma": 0.25, "evar": "inf", "pairs": [1, 2], "stable": true}'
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
