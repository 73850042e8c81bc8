"""STUDY.toml: a base problem, sweep axes and what to compute, validated before any work.

A study file is a problem file (the tables of :mod:`netdesign.problems.loader`, optionally
starting from another problem file with ``problem = "NAME-or-PATH"``) plus two tables::

    name = "range-limited-budgets"
    problem = "band20_range_limited"     # optional base problem (canned name or path)

    [platoon]                            # overrides of the base problem
    tau = 0.01

    [design]                             # base values of the design inputs
    candidates = "band:20:3"
    objective = "risk"                   # "risk", "lambda2", "uniform" or "given" (no design)
    random_starts = 3                    # risk objective: seeded random starts
    time_limit = 60.0                    # risk objective: seconds per design (optional)
    risk_objective = "worst"             # risk objective: "worst" (max_j sigma_j) or "mean"
    lower_bound = true                   # risk objective: the certified global lower bound (an SDP)

    [sweep]                              # the axes; each a list or {start, stop, num, scale}
    grid = "product"                     # or "zip" (all axes the same length)
    budget = {start = 10, stop = 200, num = 6, scale = "log"}
    candidates = ["band:20:2", "band:20:3", "complete:20"]
    objective = ["risk", "lambda2", "uniform"]

    [compute]
    risk = true                          # worst-pair VaR, CVaR, EVaR columns (default true)
    spacing_target = 0.1                 # certified d_min with max_j EVaR_j <= 0.1 (optional)
    weights = false                      # the designed weights as a JSON column (default false)

Sweepable axes: ``candidates``, ``budget``, ``tau``, ``beta``, ``g``, ``d``, ``c``, ``eps``,
``ceiling``, ``objective``, ``weights_seed``. An axis overrides the base value of the same
key. ``weights_seed`` is the seed of the paper's random weights U[0.8, 1.2] on the given
graph (objective ``given``) and the seed of the random starts of the risk design; it does
not apply to ``lambda2`` and ``uniform``, whose points are then de-duplicated.

Every error is a :class:`risk_core.ProblemFileError` naming the file, the key and what is
allowed; the CLI turns it into exit status 2 before any point is computed.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import risk_core as rc
from netdesign.study.grid import (
    code_version,
    combinations,
    package_version,
    point_key,
    product_size,
    range_values,
)
from risk_core import ProblemFileError
from risk_core._validation import check_path

__all__ = ["AXES", "OBJECTIVES", "RANGE_AXES", "Study", "load_study_file", "parse_study"]

#: Objectives of a point: risk-minimal, lambda_2-maximal, uniform weights, or no design (the graph as given).
OBJECTIVES = ("risk", "lambda2", "uniform", "given")
#: Keys that may be swept.
AXES = ("candidates", "budget", "tau", "beta", "g", "d", "c", "eps", "ceiling", "objective", "weights_seed")
#: Axes that may be given as ``{start, stop, num, scale}``.
RANGE_AXES = ("budget", "tau", "beta", "g", "d", "c", "eps")
_PLATOON = ("tau", "beta", "g", "d", "c", "eps")
_TOP = ("name", "description", "source", "problem", "platoon", "graph", "design", "sweep", "compute", "expected")
_DESIGN = ("candidates", "budget", "ceiling", "objective", "min_weight", "max_weight", "fixed", "solver",
           "random_starts", "time_limit", "risk_objective", "lower_bound", "weights_seed")
_COMPUTE = ("risk", "spacing_target", "weights")
_RANGE_KEYS = ("start", "stop", "num", "scale")
#: The most points a study may have (each point is a task and a row: 100 000 rows take ~0.3 GB).
_MAX_POINTS = 100_000


@dataclass(frozen=True)
class Study:
    """A validated study: its points and where it came from.

    Attributes
    ----------
    name : str
    points : tuple of dict
        Canonical parameters of every grid point (JSON-ready; inapplicable inputs are None),
        de-duplicated, in grid order.
    keys : tuple of str
        :func:`point_key` of each point, same order.
    axes : dict
        Axis name -> the swept values.
    grid : {"product", "zip"}
    text : str
        The study file as written (copied into the results directory).
    path : Path or None
    hash : str
        Hash of the canonical points (identifies the study, whatever its formatting).
    """

    name: str
    points: tuple[dict[str, Any], ...]
    keys: tuple[str, ...]
    axes: dict[str, tuple] = field(default_factory=dict)
    grid: str = "product"
    text: str = ""
    path: Path | None = None
    hash: str = ""

    def __len__(self) -> int:
        return len(self.points)


class _Where:
    """Builds the ``file: key 'x': what`` errors."""

    def __init__(self, path: Path | None) -> None:
        self.label = str(path) if path is not None else "study"

    def __call__(self, key: str, what: str) -> ProblemFileError:
        return ProblemFileError(f"{self.label}: key '{key}': {what}")


def _is_number(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _number(fail: _Where, key: str, x: object, *, positive: bool = False, nonneg: bool = False) -> float:
    what = "a positive finite number" if positive else "a finite number >= 0" if nonneg else "a finite number"
    if not _is_number(x) or not math.isfinite(x) or (positive and x <= 0) or (nonneg and x < 0):
        raise fail(key, f"must be {what}, got {x!r}")
    return float(x)


def _integer(fail: _Where, key: str, x: object, *, low: int = 0) -> int:
    if isinstance(x, bool) or not isinstance(x, int) or x < low:
        raise fail(key, f"must be an integer >= {low}, got {x!r}")
    return int(x)


def _candidates(fail: _Where, key: str, x: object, base_dir: Path | None) -> str:
    if not isinstance(x, str) or not x.strip():
        raise fail(key, "must be a graph SPEC (complete:N, band:N:R, pcycle:N:P, path:N, cycle:N, "
                   f"geometric:N:D:SEED, communities:N:B:SEED) or a CSV path, "
                   f"got {x!r}")
    spec = x.strip()
    if spec.lower().endswith(".csv") and not Path(spec).is_absolute() and base_dir is not None:
        spec = str((base_dir / spec).resolve())
    try:
        rc.graph_from_spec(spec)
    except (rc.GraphError, rc.InvalidParameterError, OSError) as exc:
        raise fail(key, str(exc)) from None
    return spec


def _ceiling(fail: _Where, key: str, x: object) -> str | float:
    if x in ("stability", "monotone"):
        return str(x)
    if _is_number(x) and math.isfinite(x) and x > 0:
        return float(x)
    raise fail(key, f"must be 'stability', 'monotone' or a positive number, got {x!r}")


def _objective(fail: _Where, key: str, x: object) -> str:
    if x not in OBJECTIVES:
        raise fail(key, f"must be one of {', '.join(repr(o) for o in OBJECTIVES)}, got {x!r}")
    return str(x)


def _axis_value(fail: _Where, axis: str, key: str, x: object, base_dir: Path | None) -> object:
    """One validated value of an axis (or of its base key)."""
    if axis == "candidates":
        return _candidates(fail, key, x, base_dir)
    if axis == "budget":
        return _number(fail, key, x, positive=True)
    if axis == "ceiling":
        return _ceiling(fail, key, x)
    if axis == "objective":
        return _objective(fail, key, x)
    if axis == "weights_seed":
        return _integer(fail, key, x)
    if axis == "c":
        v = _number(fail, key, x)
        if v < 1:
            raise fail(key, f"must be a number >= 1, got {x!r}")
        return v
    if axis == "eps":
        v = _number(fail, key, x)
        if not 0 < v < 1:
            raise fail(key, f"must be a number in (0, 1), got {x!r}")
        return v
    return _number(fail, key, x, positive=True)  # tau, beta, g, d


def _axis(fail: _Where, name: str, raw: object, base_dir: Path | None) -> tuple:
    key = f"sweep.{name}"
    if name not in AXES:
        raise fail(key, f"unknown axis; allowed: grid, {', '.join(AXES)}")
    if isinstance(raw, dict):
        if name not in RANGE_AXES:
            raise fail(key, f"must be a list (a range {{start, stop, num, scale}} is allowed only for "
                       f"{', '.join(RANGE_AXES)}), got {raw!r}")
        unknown = sorted(set(raw) - set(_RANGE_KEYS))
        if unknown:
            raise fail(f"{key}.{unknown[0]}", f"unknown key; allowed: {', '.join(_RANGE_KEYS)}")
        for k in ("start", "stop", "num"):
            if k not in raw:
                raise fail(f"{key}.{k}", "is required in a range {start, stop, num, scale}")
        start = _axis_value(fail, name, f"{key}.start", raw["start"], base_dir)
        stop = _axis_value(fail, name, f"{key}.stop", raw["stop"], base_dir)
        num = _integer(fail, f"{key}.num", raw["num"], low=1)
        if num > _MAX_POINTS:  # refused before a single value is made
            raise fail(f"{key}.num", f"must be at most {_MAX_POINTS} (the limit of points of a study), got {num}")
        scale = raw.get("scale", "linear")
        if scale not in ("linear", "log"):
            raise fail(f"{key}.scale", f"must be 'linear' or 'log', got {scale!r}")
        out = range_values(start, stop, num, scale)
        return tuple(_axis_value(fail, name, f"{key}[{i}]", v, base_dir) for i, v in enumerate(out))
    if not isinstance(raw, list) or not raw:
        raise fail(key, f"must be a non-empty list or a range {{start, stop, num, scale}}, got {raw!r}")
    return tuple(_axis_value(fail, name, f"{key}[{i}]", v, base_dir) for i, v in enumerate(raw))


def _table(fail: _Where, raw: dict, name: str, allowed: tuple[str, ...]) -> dict:
    table = raw.get(name, {})
    if not isinstance(table, dict):
        raise fail(name, "must be a table")
    for k in table:
        if k not in allowed:
            raise fail(f"{name}.{k}", f"unknown key; allowed: {', '.join(allowed)}")
    return dict(table)


def _fixed(fail: _Where, items: object) -> list[list]:
    if not isinstance(items, list):
        raise fail("design.fixed", f"must be a list of [u, v, weight], got {items!r}")
    out = []
    for i, item in enumerate(items):
        ok = (isinstance(item, (list, tuple)) and len(item) == 3
              and all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in item[:2]) and item[0] != item[1]
              and _is_number(item[2]) and math.isfinite(item[2]) and item[2] >= 0)
        if not ok:
            raise fail(f"design.fixed[{i}]", f"must be [u, v, weight] with two different integer nodes >= 0 and "
                       f"weight >= 0, got {item!r}")
        out.append([int(item[0]), int(item[1]), float(item[2])])
    return out


def load_study_file(path: str | Path) -> Study:
    """Read and validate a STUDY.toml (see the module docstring).

    Raises
    ------
    ProblemFileError
        Unreadable file, bad TOML, unknown key, wrong type or out-of-range value; the
        message names the file, the key and what is allowed.
    """
    p = Path(check_path("study file", path))
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ProblemFileError(f"cannot read study file {str(p)!r}: {exc.strerror}") from None
    try:
        raw = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ProblemFileError(f"{p}: not valid TOML: {exc}") from None
    return parse_study(raw, path=p, text=text)


def parse_study(raw: dict[str, Any], *, path: Path | None = None, text: str = "") -> Study:
    """Validate a study given as a dict (the parsed TOML), relative paths against ``path``'s folder."""
    fail = _Where(path)
    base_dir = path.parent if path is not None else Path.cwd()
    if not isinstance(raw, dict):
        raise ProblemFileError(f"a study must be a table (dict), got {type(raw).__name__}")
    for key in raw:
        if key not in _TOP:
            raise fail(key, f"unknown key; allowed: {', '.join(_TOP)}")
    for key in ("name", "description", "source", "problem"):
        if key in raw and not isinstance(raw[key], str):
            raise fail(key, f"must be text, got {raw[key]!r}")
    if "name" not in raw:
        raise fail("name", "is required (text)")
    base = _base(fail, raw, base_dir)
    sweep = _table(fail, raw, "sweep", ("grid", *AXES))
    grid = sweep.pop("grid", "product")
    if grid not in ("product", "zip"):
        raise fail("sweep.grid", f"must be 'product' or 'zip', got {grid!r}")
    axes = {name: _axis(fail, name, value, base_dir) for name, value in sweep.items()}
    compute = _table(fail, raw, "compute", _COMPUTE)
    for k in ("risk", "weights"):
        if k in compute and not isinstance(compute[k], bool):
            raise fail(f"compute.{k}", f"must be true or false, got {compute[k]!r}")
    spacing = compute.get("spacing_target")
    if spacing is not None:
        spacing = _number(fail, "compute.spacing_target", spacing, nonneg=True)
    settings = {"compute_risk": compute.get("risk", True), "spacing_target": spacing,
                "keep_weights": compute.get("weights", False)}
    if grid == "zip" and any(len(v) > _MAX_POINTS for v in axes.values()):
        raise fail("sweep", f"an axis has more than {_MAX_POINTS} values (the limit of points of a study)")
    if grid == "zip" and len({len(v) for v in axes.values()}) > 1:
        lengths = ", ".join(f"{k}: {len(v)}" for k, v in axes.items())
        raise fail("sweep.grid", f"'zip' needs every axis to have the same length, got {lengths}")
    combos = _combinations(fail, axes, grid)
    points, keys, seen = [], [], set()
    version = code_version()
    for combo in combos:
        point = _canonical(fail, {**base, **combo}, settings, combo)
        key = point_key(point, version)
        if key not in seen:
            seen.add(key)
            points.append(point)
            keys.append(key)
    # The hash names the study (its points and the release), not the code: a development checkout edited between
    # two runs reruns the same study into the same --out (its points get new keys and are computed again).
    study_hash = hashlib.sha256(json.dumps([points, package_version()], sort_keys=True).encode()).hexdigest()[:16]
    return Study(raw["name"], tuple(points), tuple(keys), axes, grid, text, path, study_hash)


def _base(fail: _Where, raw: dict, base_dir: Path) -> dict[str, Any]:
    """The base point: the base problem file, then this file's [platoon], [graph], [design]."""
    base: dict[str, Any] = {"objective": "risk", "ceiling": "stability", "budget": None, "weights": 1.0,
                            "min_weight": 0.0, "max_weight": None, "fixed": [], "solver": None, "random_starts": 3,
                            "time_limit": None, "risk_objective": "worst", "lower_bound": True, "weights_seed": None,
                            **{k: getattr(rc.PlatoonParameters(), k) for k in _PLATOON}}
    graph_spec = None
    if "problem" in raw:
        from netdesign.problems import load_problem

        where = raw["problem"]
        target = base_dir / where if (base_dir / where).exists() else where
        try:
            prob = load_problem(target)
        except ProblemFileError as exc:
            raise fail("problem", f"{exc}") from None
        base.update({k: getattr(prob.params, k) for k in _PLATOON})
        graph_spec, base["weights"] = prob.graph_spec, prob.weights
        d = prob.design
        for k in ("candidates", "budget", "ceiling", "min_weight", "max_weight", "solver"):
            if k in d:
                base[k] = d[k]
        base["fixed"] = [list(x) for x in d.get("fixed", [])]
    platoon = _table(fail, raw, "platoon", _PLATOON)
    for k, v in platoon.items():
        base[k] = _axis_value(fail, k, f"platoon.{k}", v, base_dir)
    graph = _table(fail, raw, "graph", ("spec", "weights"))
    if "spec" in graph:
        graph_spec = _candidates(fail, "graph.spec", graph["spec"], base_dir)
    if "weights" in graph:
        from netdesign.problems import parse_weights

        try:
            parse_weights(graph["weights"], where="graph.weights")
        except rc.InvalidParameterError as exc:
            raise fail("graph.weights", str(exc)) from None
        base["weights"] = graph["weights"]
    design = _table(fail, raw, "design", _DESIGN)
    for k, v in design.items():
        key = f"design.{k}"
        if k in AXES:
            base[k] = _axis_value(fail, k, key, v, base_dir)
        elif k in ("min_weight", "max_weight", "time_limit"):
            base[k] = _number(fail, key, v, positive=k != "min_weight", nonneg=k == "min_weight")
        elif k == "fixed":
            base[k] = _fixed(fail, v)
        elif k == "solver":
            if v not in ("clarabel", "scs"):
                raise fail(key, f"must be 'clarabel' or 'scs', got {v!r}")
            base[k] = v
        elif k == "random_starts":
            base[k] = _integer(fail, key, v)
        elif k == "lower_bound":
            if not isinstance(v, bool):
                raise fail(key, f"must be true or false, got {v!r}")
            base[k] = v
        elif k == "risk_objective":
            if v not in ("worst", "mean"):
                raise fail(key, f"must be 'worst' or 'mean', got {v!r}")
            base[k] = v
    if base.get("candidates") is None and graph_spec is not None:
        base["candidates"] = graph_spec
    if base["min_weight"] and base["max_weight"] is not None and base["min_weight"] > base["max_weight"]:
        raise fail("design.min_weight", f"must not exceed design.max_weight = {base['max_weight']!r}, "
                   f"got {base['min_weight']!r}")
    _table(fail, raw, "expected", ("lambda2", "budget", "worst_evar", "source"))
    return base


def _combinations(fail: _Where, axes: dict[str, tuple], grid: str) -> list[dict[str, Any]]:
    if grid == "product" and product_size(axes) > _MAX_POINTS:
        raise fail("sweep", f"the product grid has {product_size(axes)} points, more than the limit {_MAX_POINTS}; "
                   "use fewer values or grid = 'zip'")
    return combinations(axes, grid)


def _canonical(fail: _Where, values: dict[str, Any], settings: dict[str, Any], combo: dict[str, Any]) -> dict:
    """The JSON-ready parameters of one point; inputs that do not apply are None."""
    def where(k: str) -> str:
        return f"sweep.{k}" if k in combo else f"design.{k}" if k not in _PLATOON else f"platoon.{k}"

    try:
        rc.PlatoonParameters(**{k: values[k] for k in _PLATOON})
    except rc.InvalidParameterError as exc:
        bad = next((k for k in _PLATOON if str(exc).startswith(k)), "tau")
        raise fail(where(bad), f"{exc} (at the point {json.dumps({k: values[k] for k in combo})})") from None
    objective = values["objective"]
    if values.get("candidates") is None:
        raise fail("design.candidates", "is required (a graph SPEC or CSV path), in [design], [graph] spec, the "
                   "base problem or as a sweep axis")
    design = objective != "given"
    if design and values.get("budget") is None:
        raise fail("design.budget", f"is required for objective {objective!r} (a positive number or a sweep axis)")
    ceiling = values["ceiling"]
    point = {
        "candidates": values["candidates"], "objective": objective,
        **{k: float(values[k]) for k in _PLATOON},
        "budget": float(values["budget"]) if design else None,
        "ceiling": (ceiling if isinstance(ceiling, str) else float(ceiling)) if design else None,
        "min_weight": float(values["min_weight"]) if design else None,
        "max_weight": values["max_weight"] if design else None,
        "fixed": values["fixed"] if design else None,
        "solver": values["solver"] if objective in ("risk", "lambda2") else None,
        "random_starts": values["random_starts"] if objective == "risk" else None,
        "time_limit": values["time_limit"] if objective == "risk" else None,
        "risk_objective": values["risk_objective"] if objective == "risk" else None,
        "lower_bound": values["lower_bound"] if objective == "risk" else None,
        "weights": (str(values["weights"]) if values["weights_seed"] is None else None) if not design else None,
        "weights_seed": values["weights_seed"] if objective in ("risk", "given") else None,
        **settings,
    }
    if not design and not rc.is_family_spec(point["candidates"]):
        _csv_keeps_its_weights(fail, point, combo)
    return point


def _csv_keeps_its_weights(fail: _Where, point: dict[str, Any], combo: dict[str, Any]) -> None:
    """A CSV edge list carries its own weights (as on the command line): no weights option with it."""
    from netdesign.problems import parse_weights

    if point["weights_seed"] is not None:
        key = "sweep.weights_seed" if "weights_seed" in combo else "design.weights_seed"
        raise fail(key, f"the CSV edge list {point['candidates']!r} carries its own weights; weights_seed (random "
                   "weights U[0.8, 1.2]) applies to the named families (complete:N, ...): remove it or edit the file")
    if parse_weights(point["weights"], where="graph.weights") != ("uniform", (1.0,)):
        raise fail("graph.weights", f"{point['weights']!r}: the CSV edge list {point['candidates']!r} carries its own "
                   "weights; graph.weights applies to the named families (complete:N, ...): remove it or edit the file")
