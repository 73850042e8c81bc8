"""Load and validate problem files (TOML).

A problem file has up to four tables; every key is optional and defaults to the
paper's case study::

    name = "paper-case-study"          # required, text
    description = "..."                # text
    source = "..."                     # citation of the problem or its optimum

    [platoon]                          # dynamics and risk parameters
    tau = 0.01; beta = 0.3333; g = 1.0; d = 1.01; c = 1.21; eps = 0.1

    [graph]                            # the network assessed by risk/simulate
    spec = "pcycle:11:4"               # a graph SPEC or a CSV path (relative to the file)
    weights = 1.0                      # a number, or "random:LO:HI:SEED"

    [design]                           # the design problem (netdesign design/budgets)
    candidates = "complete:11"
    budget = 55.0                      # or target_lambda2 = ..., or target_risk = ...
    ceiling = "stability"              # "stability", "monotone" or a number
    max_weight = 10.0                  # per-edge upper bound (optional)
    fixed = [[0, 1, 1.0]]              # edges with fixed weights (optional)
    budgets = [10.0, 20.0, 40.0]       # for budget comparison (optional)

    [expected]                         # known answers, with their source
    lambda2 = 10.0
    source = "analytic: uniform weights on the complete graph"

Unknown keys, wrong types and out-of-range values raise :class:`ProblemFileError`
naming the file, the key and what is allowed.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from risk_core import PlatoonGraph, PlatoonParameters, ProblemFileError, is_family_spec
from risk_core.exceptions import InvalidParameterError

__all__ = ["DATA_DIR", "Problem", "available_problems", "load_problem", "parse_weights", "weighted_graph"]

DATA_DIR = Path(__file__).with_name("data")

_NUMBER = (int, float)
_SCHEMA: dict[str, dict[str, tuple[tuple[type, ...], str]]] = {
    "platoon": {k: (_NUMBER, "a number") for k in ("tau", "beta", "g", "d", "c", "eps")},
    "graph": {"spec": ((str,), "a graph SPEC or CSV path"), "weights": ((str, int, float), "a number or 'random:LO:HI:SEED'")},
    "design": {
        "candidates": ((str,), "a graph SPEC or CSV path"),
        "budget": (_NUMBER, "a positive number"),
        "target_lambda2": (_NUMBER, "a positive number"),
        "target_risk": (_NUMBER, "a number >= 0"),
        "ceiling": ((str, int, float), "'stability', 'monotone' or a positive number"),
        "max_weight": (_NUMBER, "a positive number"),
        "min_weight": (_NUMBER, "a number >= 0"),
        "fixed": ((list,), "a list of [u, v, weight]"),
        "budgets": ((list,), "a list of positive numbers"),
        "solver": ((str,), "'clarabel' or 'scs'"),
    },
    "expected": {
        "lambda2": (_NUMBER, "a number"),
        "budget": (_NUMBER, "a number"),
        "worst_evar": (_NUMBER, "a number"),
        "source": ((str,), "text"),
    },
}
_TOP = {"name": (str,), "description": (str,), "source": (str,)}


@dataclass(frozen=True)
class Problem:
    """A validated problem definition.

    Attributes
    ----------
    name, description, source : str
    path : Path or None
        The file it was read from.
    params : PlatoonParameters
    graph_spec : str or None
        SPEC (CSV paths made absolute) of the network to assess.
    weights : float or str
        Edge weight of a named family, or ``"random:LO:HI:SEED"``.
    design : dict
        The validated ``[design]`` table (may be empty).
    expected : dict
        Known answers with their source (may be empty).
    """

    name: str
    description: str = ""
    source: str = ""
    path: Path | None = None
    params: PlatoonParameters = field(default_factory=PlatoonParameters)
    graph_spec: str | None = None
    weights: float | str = 1.0
    design: dict[str, Any] = field(default_factory=dict)
    expected: dict[str, Any] = field(default_factory=dict)


def parse_weights(text: float | str, *, where: str = "--weights") -> tuple[str, tuple[float, ...]]:
    """Parse a weights option: a positive number, or ``random:LO:HI:SEED``.

    Returns ``("uniform", (w,))`` or ``("random", (lo, hi, seed))``. The seed is required (a
    ``random:LO:HI`` without one is an error, not a silent seed 0), and numbers are read by
    the strict parser of the command line (:func:`risk_core._validation.parse_number`).

    Examples
    --------
    >>> parse_weights(2.0), parse_weights("random:0.8:1.2:7")
    (('uniform', (2.0,)), ('random', (0.8, 1.2, 7)))
    """
    from risk_core._validation import parse_integer, parse_number

    if isinstance(text, (int, float)) and not isinstance(text, bool):
        w = float(text)
        if not (math.isfinite(w) and w > 0):
            raise InvalidParameterError(f"{where} must be a positive finite number or 'random:LO:HI:SEED', got {text!r}")
        return "uniform", (w,)
    parts = str(text).split(":")
    if parts[0] == "random" and len(parts) == 3:
        raise InvalidParameterError(f"{where} {text!r} needs a seed: random:LO:HI:SEED (e.g. {text}:0), so that "
                                    "the weights can be drawn again")
    try:
        if parts[0] == "random" and len(parts) == 4:
            lo, hi = parse_number(parts[1], "LO"), parse_number(parts[2], "HI")
            seed = parse_integer(parts[3], "SEED")
            if math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi and seed >= 0:
                return "random", (lo, hi, seed)
        elif len(parts) == 1:
            return parse_weights(parse_number(parts[0], where), where=where)
    except InvalidParameterError:
        pass
    raise InvalidParameterError(f"{where} must be a positive number or 'random:LO:HI:SEED' with 0 < LO <= HI and "
                                f"an integer SEED >= 0, got {text!r}")


def weighted_graph(spec: str, weights: float | str = 1.0, *, where: str = "--weights") -> PlatoonGraph:
    """The graph of a SPEC with a weights option applied: the one builder of the CLI and the studies.

    Parameters
    ----------
    spec : str
        A family SPEC (``complete:N``, ``band:N:R``, ...) or the path of a CSV edge list.
    weights : float or str, default 1.0
        For a family: every edge ``w``, or ``random:LO:HI:SEED`` (U[LO, HI], seeded). A CSV edge list
        carries its own weights: only the default (1, "no option") is allowed with it.
    where : str
        The option's name in messages (``--weights`` on the command line, ``graph.weights`` in a file).

    Raises
    ------
    InvalidParameterError
        A bad weights option, or any weights option other than 1 with a CSV edge list.

    Examples
    --------
    >>> weighted_graph("path:3", 2.5).weights.tolist()
    [2.5, 2.5]
    >>> w = weighted_graph("complete:3", "random:0.8:1.2:7").weights
    >>> bool(((0.8 <= w) & (w <= 1.2)).all())
    True
    """
    from risk_core import graph_from_spec, with_random_weights

    spec = str(spec) if isinstance(spec, Path) else spec
    if not isinstance(spec, str):
        raise InvalidParameterError(f"spec must be a graph SPEC or the path of a CSV edge list (a string), got "
                                    f"{type(spec).__name__}")
    kind, values = parse_weights(weights, where=where)
    if not is_family_spec(spec):
        if (kind, values) != ("uniform", (1.0,)):
            raise InvalidParameterError(
                f"{where} {weights!r}: the CSV edge list {spec!r} carries its own weights; {where} applies to the "
                "named families (complete:N, ..., geometric:N:D:SEED): remove it or edit the file")
        return graph_from_spec(spec)
    graph = graph_from_spec(spec, weight=values[0] if kind == "uniform" else 1.0)
    if kind == "random":
        graph = with_random_weights(graph, values[0], values[1], seed=int(values[2]))
    return graph


def _fail(path: Path, key: str, what: str) -> ProblemFileError:
    return ProblemFileError(f"{path}: key '{key}': {what}")


def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem file.

    Parameters
    ----------
    path : str or Path
        A TOML file, or the name of a canned problem (see :func:`available_problems`; ``-`` and ``_``
        are the same in a name, so ``paper-case-study`` loads ``paper_case_study``).

    Raises
    ------
    ProblemFileError
        Unreadable file, bad TOML, unknown key, wrong type or out-of-range value.

    Examples
    --------
    >>> problem = load_problem("paper_case_study")  # a canned name, a title or a path
    >>> problem.graph_spec, problem.design["candidates"], problem.design["budget"]
    ('pcycle:11:4', 'complete:11', 55.0)
    """
    from risk_core._validation import check_path

    p = Path(check_path("problem", path))
    canned = DATA_DIR / f"{str(path).replace('-', '_')}.toml"  # the file's name uses '_', its title '-'
    if not p.exists() and canned.exists():
        p = canned
    elif not p.exists() and p.suffix.lower() != ".toml" and len(p.parts) == 1:
        raise ProblemFileError(f"unknown problem {str(path)!r}: not a file and not a canned problem; the canned "
                               f"problems are {', '.join(available_problems())} (`netdesign problems` describes them)")
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ProblemFileError(f"cannot read problem file {str(p)!r}: {exc.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ProblemFileError(f"{p}: not valid TOML: {exc}") from None
    for key, value in raw.items():
        if key in _TOP:
            if not isinstance(value, _TOP[key]):
                raise _fail(p, key, f"must be text, got {value!r}")
        elif key in _SCHEMA:
            if not isinstance(value, dict):
                raise _fail(p, key, "must be a table")
            for sub, item in value.items():
                if sub not in _SCHEMA[key]:
                    raise _fail(p, f"{key}.{sub}", f"unknown key; allowed: {', '.join(sorted(_SCHEMA[key]))}")
                types, what = _SCHEMA[key][sub]
                if isinstance(item, bool) or not isinstance(item, types):
                    raise _fail(p, f"{key}.{sub}", f"must be {what}, got {item!r}")
        else:
            raise _fail(p, key, f"unknown key; allowed: {', '.join(sorted([*_TOP, *_SCHEMA]))}")
    if "name" not in raw:
        raise _fail(p, "name", "is required (text)")
    platoon = raw.get("platoon", {})
    try:
        params = PlatoonParameters(**{k: float(v) for k, v in platoon.items()})
    except InvalidParameterError as exc:
        key = str(exc).split(" ", 1)[0]
        raise _fail(p, f"platoon.{key}", str(exc)) from None
    graph = raw.get("graph", {})
    spec = graph.get("spec")
    spec = _resolve(p, spec) if spec is not None else None
    weights = graph.get("weights", 1.0)
    if "weights" in graph and spec is not None and not is_family_spec(spec):
        raise _fail(p, "graph.weights", "a CSV edge list carries its own weights; graph.weights applies to the named "
                    "families (complete:N, path:N, ...): remove it or edit the CSV file")
    try:
        parse_weights(weights, where="graph.weights")
    except InvalidParameterError as exc:
        raise _fail(p, "graph.weights", str(exc)) from None
    design = dict(raw.get("design", {}))
    _check_design(p, design)
    if "candidates" in design:
        design["candidates"] = _resolve(p, design["candidates"])
    _check_design_values(p, design, params)
    _check_same_platoon(p, spec, design.get("candidates"))
    return Problem(name=raw["name"], description=raw.get("description", ""), source=raw.get("source", ""), path=p,
                   params=params, graph_spec=spec, weights=weights, design=design, expected=dict(raw.get("expected", {})))


def _resolve(p: Path, spec: str) -> str:
    """Make a CSV path relative to the problem file absolute; leave named families alone."""
    if spec.lower().endswith(".csv") and not Path(spec).is_absolute():
        return str((p.parent / spec).resolve())
    return spec


def _check_design(p: Path, design: dict[str, Any]) -> None:
    def positive(key: str) -> None:
        v = design.get(key)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise _fail(p, f"design.{key}", f"must be a positive finite number, got {v!r}")

    for key in ("budget", "target_lambda2", "max_weight"):
        positive(key)
    for key in ("target_risk", "min_weight"):
        v = design.get(key)
        if v is not None and not (math.isfinite(v) and v >= 0):
            raise _fail(p, f"design.{key}", f"must be a finite number >= 0, got {v!r}")
    goals = [k for k in ("budget", "target_lambda2", "target_risk") if k in design]
    if len(goals) > 1:
        raise _fail(p, "design", f"give at most one of budget, target_lambda2, target_risk; got {', '.join(goals)}")
    ceiling = design.get("ceiling")
    if ceiling is not None:
        if isinstance(ceiling, str) and ceiling not in ("stability", "monotone"):
            raise _fail(p, "design.ceiling", f"must be 'stability', 'monotone' or a positive number, got {ceiling!r}")
        if not isinstance(ceiling, str) and not (math.isfinite(ceiling) and ceiling > 0):
            raise _fail(p, "design.ceiling", f"must be 'stability', 'monotone' or a positive number, got {ceiling!r}")
    if design.get("solver", "clarabel") not in ("clarabel", "scs"):
        raise _fail(p, "design.solver", f"must be 'clarabel' or 'scs', got {design['solver']!r}")
    if design.get("budgets", None) == []:
        raise _fail(p, "design.budgets", "must be a non-empty list of positive numbers (or leave it out), got []")
    for i, b in enumerate(design.get("budgets", [])):
        if isinstance(b, bool) or not isinstance(b, _NUMBER) or not (math.isfinite(b) and b > 0):
            raise _fail(p, f"design.budgets[{i}]", f"must be a positive number, got {b!r}")
    for i, item in enumerate(design.get("fixed", [])):
        ok = (isinstance(item, list) and len(item) == 3 and all(isinstance(x, int) and not isinstance(x, bool) for x in item[:2])
              and isinstance(item[2], _NUMBER) and not isinstance(item[2], bool) and math.isfinite(item[2]) and item[2] >= 0)
        if not ok:
            raise _fail(p, f"design.fixed[{i}]", f"must be [u, v, weight] with integer nodes and weight >= 0, got {item!r}")
    seen: dict[tuple[int, int], int] = {}
    for i, (u, v, _) in enumerate(design.get("fixed", [])):  # before: 'fixed[1]: edge (0, 1) is fixed twice' at design
        key = (min(u, v), max(u, v))
        if key in seen:
            raise _fail(p, f"design.fixed[{i}]", f"edge {key} is already fixed by design.fixed[{seen[key]}]; each "
                        "edge may be fixed once")
        seen[key] = i


def _check_design_values(p: Path, design: dict[str, Any], params: PlatoonParameters) -> None:
    """Checks that need the candidate graph or the platoon parameters."""
    from risk_core import graph_from_spec, stability_ceiling
    from risk_core.exceptions import GraphError

    lo, hi = design.get("min_weight"), design.get("max_weight")
    if lo is not None and hi is not None and lo > hi:
        raise _fail(p, "design.min_weight", f"must not exceed design.max_weight = {hi!r}, got {lo!r}")
    ceiling = design.get("ceiling")
    if ceiling is not None and not isinstance(ceiling, str):
        bar = stability_ceiling(params.beta, params.tau)
        if ceiling >= bar:
            raise _fail(p, "design.ceiling", f"must be below the stability ceiling {bar:.6g} for "
                        f"beta = {params.beta:g}, tau = {params.tau:g} (or 'stability' / 'monotone'), got {ceiling!r}")
    if "candidates" not in design:
        return
    try:
        n = graph_from_spec(design["candidates"]).n
    except (GraphError, ProblemFileError) as exc:
        raise _fail(p, "design.candidates", str(exc)) from None
    for i, (u, v, _) in enumerate(design.get("fixed", [])):
        if not (0 <= u < n and 0 <= v < n) or u == v:
            raise _fail(p, f"design.fixed[{i}]", f"nodes must be two different integers in 0..{n - 1} "
                        f"(the candidates have {n} vehicles), got {[u, v]!r}")


def _check_same_platoon(p: Path, spec: str | None, candidates: str | None) -> None:
    """``graph.spec`` and ``design.candidates`` describe one platoon: the same number of vehicles.

    Before, ``spec = "path:5"`` with ``candidates = "band:6:2"`` was accepted, and ``risk`` and ``design``
    silently answered for platoons of different sizes from one file.
    """
    if spec is None or candidates is None:
        return
    from risk_core import graph_from_spec
    from risk_core.exceptions import GraphError

    try:
        n_graph = graph_from_spec(spec).n
    except (GraphError, ProblemFileError) as exc:
        raise _fail(p, "graph.spec", str(exc)) from None
    n_candidates = graph_from_spec(candidates).n  # parsed already by _check_design_values
    if n_graph != n_candidates:
        raise _fail(p, "graph.spec", f"{spec!r} has {n_graph} vehicles but design.candidates {candidates!r} has "
                    f"{n_candidates}; one problem file describes one platoon: give both the same number of vehicles")


def available_problems() -> list[str]:
    """Names of the canned problems shipped in ``problems/data``.

    Examples
    --------
    >>> "paper_case_study" in available_problems()
    True
    """
    return sorted(f.stem for f in DATA_DIR.glob("*.toml"))
