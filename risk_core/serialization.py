"""Strict-JSON conversion shared by every report."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["Record", "json_ready"]


def json_ready(value: object) -> object:
    """Recursively turn floats into strict-JSON values: ``inf`` becomes the string ``"inf"``.

    NaN is never produced by the toolkit; meeting one here is a bug, so it raises.

    Parameters
    ----------
    value : object
        Dicts, lists, tuples and arrays are converted item by item; results with a ``to_dict()``
        by it; numpy scalars become Python ``bool``, ``int`` or ``float``; anything else is returned as
        it is.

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
    if callable(getattr(value, "to_dict", None)) and not isinstance(value, type):  # after the scalars: the hot path
        return json_ready(value.to_dict())
    return value


class Record:
    """Mixin of the small frozen result dataclasses: ``to_dict()``, their public fields as strict JSON.

    Examples
    --------
    >>> import json
    >>> from risk_core import PlatoonParameters
    >>> json.dumps(PlatoonParameters().to_dict())
    '{"tau": 0.01, "beta": 0.3333333333333333, "g": 1.0, "d": 1.01, "c": 1.21, "eps": 0.1}'
    """

    __slots__ = ()

    def to_dict(self) -> dict:
        """JSON-ready dict of the public fields (nested results through their own ``to_dict``).

        In these records NaN marks a value that was not computed (the interior eigenvalues of a sparse
        steady state, an estimate whose iteration did not converge): it becomes None.
        """
        return json_ready({f.name: _not_computed(getattr(self, f.name))
                           for f in dataclasses.fields(self) if not f.name.startswith("_")})  # type: ignore[arg-type]


def _not_computed(value: object) -> object:
    """NaN entries (floats or float arrays) as None."""
    if isinstance(value, (float, np.floating)) and math.isnan(value):
        return None
    if isinstance(value, np.ndarray) and value.dtype.kind == "f" and np.isnan(value).any():
        return [None if math.isnan(v) else v for v in value.ravel().tolist()] if value.ndim == 1 else \
            [_not_computed(row) for row in value]
    return value
