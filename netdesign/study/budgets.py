"""Budget comparison: a one-axis study (budget) of the risk-minimal, lambda_2-max and uniform designs.

Each (budget, objective) is one task of :mod:`netdesign.study.engine`, so a comparison runs
in-process (the default), on a LocalCluster or on any Dask cluster, and with ``out=DIR``
writes Parquet, resumes and skips finished budgets like any study. In-process, the
lambda_2 SDP is compiled once and re-solved for every budget (the task keeps compiled
programmes per process). A budget whose design fails is a row with its status.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import risk_core as rc
from netdesign.design.certify import DEFAULT_RTOL
from netdesign.design.lambda2.designer import DesignResult
from netdesign.design.spec import DesignSpec, make_spec
from netdesign.study.grid import code_version, package_version, point_key
from netdesign.study.spec import Study
from netdesign.study.task import FAILED, spec_hash
from risk_core._validation import check_nonnegative, check_positive
from risk_core.serialization import Record

__all__ = ["BUDGET_OBJECTIVES", "BudgetComparison", "BudgetRow", "compare_budgets"]

#: The designs compared per budget, in table order.
BUDGET_OBJECTIVES = ("risk", "lambda2", "uniform")


@dataclass(frozen=True)
class BudgetRow(Record):
    """One budget of a comparison.

    The first fields are the certified max-``lambda_2`` design (as before the risk-minimal
    design existed); ``risk_*`` and ``uniform_*`` are the risk-minimal and the uniform
    design of the same budget. A field is None when its design failed (see the status).

    Attributes
    ----------
    budget : float
    status : str
        The lambda_2 design's certificate status (or its failure status).
    lambda2, lambda_max : float or None
        Independently computed ``lambda_2`` and ``lambda_n`` of the lambda_2 design.
    lambda2_upper_bound : float or None
        Certified upper bound on the optimal ``lambda_2`` at this budget.
    edges_used : int or None
    evar_upper, evar_lower : float or None
        Theorem 2's bounds (corrected) from ``lambda_2`` and ``lambda_n``.
    theorem_valid : bool or None
        ``lambda_n <= lambda*``: the two bounds hold.
    spectrum_upper : float or None
        The always-valid upper bound from ``max_k f(lambda_k tau, beta tau)``.
    worst_evar : float or None
        ``max_j EVaR_j`` of the lambda_2 design (exact).
    d_min : float or None
        Smallest spacing with ``max_j EVaR_j <= spacing_target`` (:func:`risk_core.minimal_spacing`).
    seconds : float
        Time of this budget's lambda_2 design.
    sigma_max : float or None
        ``max_j sigma_j`` of the lambda_2 design.
    risk_status : str or None
        Status of the risk-minimal design (None when not compared).
    risk_sigma_max, risk_sigma_lower, risk_gap : float or None
        Its ``max_j sigma_j`` (a local optimum, re-evaluated by risk_core), the certified lower
        bound on the optimum over all feasible weights, and ``1 - lower / sigma_max``.
    risk_worst_evar, risk_d_min, risk_seconds : float or None
    uniform_status : str or None
    uniform_sigma_max, uniform_worst_evar, uniform_d_min : float or None
        Equal weights on the candidates, scaled into budget and ceiling (exact values).
    message : str
        Why a design of this budget failed (empty when none did).
    resilient_status : str or None
        Status of the resilient (N-1) design (None when not compared, ``compare_budgets(resilient=1)``).
    resilient_sigma_max, resilient_sigma_after_failure : float or None
        Its ``max_j sigma_j`` without failure and after its worst single link failure (both exact).
    resilient_lower, resilient_gap : float or None
        Certified lower bound on the optimal worst over all scenarios, and ``1 - lower / value``.
    price_of_resilience : float or None
        ``resilient_sigma_max`` over the risk-minimal design's ``sigma_max`` (same budget).
    risk_sigma_after_failure : float or None
        The risk-minimal design's ``sigma_max`` after its own worst single link failure (exact).
    resilient_seconds : float or None
    """

    budget: float
    status: str
    lambda2: float | None
    lambda_max: float | None
    lambda2_upper_bound: float | None
    edges_used: int | None
    evar_upper: float | None
    evar_lower: float | None
    theorem_valid: bool | None
    spectrum_upper: float | None
    worst_evar: float | None
    d_min: float | None
    seconds: float
    sigma_max: float | None = None
    risk_status: str | None = None
    risk_sigma_max: float | None = None
    risk_sigma_lower: float | None = None
    risk_gap: float | None = None
    risk_worst_evar: float | None = None
    risk_d_min: float | None = None
    risk_seconds: float | None = None
    uniform_status: str | None = None
    uniform_sigma_max: float | None = None
    uniform_worst_evar: float | None = None
    uniform_d_min: float | None = None
    message: str = ""
    resilient_status: str | None = None
    resilient_sigma_max: float | None = None
    resilient_sigma_after_failure: float | None = None
    resilient_lower: float | None = None
    resilient_gap: float | None = None
    price_of_resilience: float | None = None
    risk_sigma_after_failure: float | None = None
    resilient_seconds: float | None = None


@dataclass(frozen=True, eq=False)
class BudgetComparison:
    """Designs for several budgets on one candidate set.

    Attributes
    ----------
    rows : tuple of BudgetRow
        One per budget, ascending.
    results : tuple of DesignResult or None
        The lambda_2 designs, same order (None where it failed or ran on another process
        without ``keep_results``).
    spec : DesignSpec
    spacing_target : float
        The EVaR target of the ``d_min`` columns.
    seconds : float
        Total wall time.
    objectives : tuple of str
        The designs compared.
    frame : pandas.DataFrame
        The study rows (one per budget and objective; columns of :mod:`netdesign.study.task`).
    resilient : int
        1 when the rows carry the resilient (N-1) columns, else 0.
    """

    rows: tuple[BudgetRow, ...]
    results: tuple[DesignResult | None, ...]
    spec: DesignSpec
    spacing_target: float
    seconds: float
    objectives: tuple[str, ...] = BUDGET_OBJECTIVES
    frame: pd.DataFrame = field(default_factory=pd.DataFrame, repr=False)
    resilient: int = 0

    def to_dict(self) -> dict:
        """JSON-ready dict: the table as a list of row dicts plus the setting."""
        return rc.json_ready({
            "candidates": self.spec.label, "ceiling": self.spec.ceiling, "ceiling_mode": self.spec.ceiling_mode,
            "spacing_target": self.spacing_target, "seconds": self.seconds, "objectives": list(self.objectives),
            "resilient": self.resilient, "rows": [asdict(r) for r in self.rows],
        })

    def plot(self, path: str | Path) -> Path:
        """Write the comparison as a PNG (see :func:`netdesign.plots.plot_budgets`)."""
        from netdesign.plots import plot_budgets

        return plot_budgets(self, path)


def _check_budgets(budgets: Sequence[float]) -> list[float]:
    try:
        items = list(budgets)
    except TypeError:
        raise rc.InvalidParameterError(f"budgets must be a sequence of positive numbers, got {budgets!r}") from None
    if not items:
        raise rc.InvalidParameterError("budgets must contain at least one budget")
    values = [check_positive(f"budgets[{i}]", b) for i, b in enumerate(items)]
    return sorted(set(values))


def _check_objectives(objectives: Sequence[str]) -> tuple[str, ...]:
    items = tuple(objectives)
    bad = [o for o in items if o not in BUDGET_OBJECTIVES]
    if bad or not items or "lambda2" not in items:
        raise rc.InvalidParameterError(f"objectives must be a subset of {', '.join(BUDGET_OBJECTIVES)} containing "
                                       f"lambda2, got {', '.join(map(str, items)) or 'none'}")
    return tuple(o for o in BUDGET_OBJECTIVES if o in items)


def _points(spec: DesignSpec, budgets: list[float], objectives: tuple[str, ...], solver: str | None,
            spacing_target: float, rtol: float, random_starts: int, time_limit: float | None) -> list[tuple]:
    """One (key, point) per budget and objective; the spec's content hash identifies the candidates."""
    p = asdict(spec.params)
    ceiling = spec.ceiling_mode if spec.ceiling_mode != "value" else float(spec.ceiling)
    sid = spec_hash(spec)
    version = code_version()
    out = []
    for b in budgets:
        for obj in objectives:
            point = {"candidates": spec.label, "objective": obj, **p, "budget": b, "ceiling": ceiling,
                     "min_weight": float(spec.lower.min(initial=0.0)),
                     "max_weight": float(spec.upper.max()) if spec.m and np.isfinite(spec.upper.max()) else None,
                     "fixed": [[int(u), int(v), float(w)] for (u, v), w in zip(spec.fixed_edges, spec.fixed_weights)],
                     "solver": solver if obj != "uniform" else None,
                     "random_starts": random_starts if obj == "risk" else None,
                     "time_limit": time_limit if obj == "risk" else None,
                     "risk_objective": "worst" if obj == "risk" else None,
                     "lower_bound": True if obj == "risk" else None, "weights": None, "weights_seed": None,
                     "compute_risk": True, "spacing_target": spacing_target, "keep_weights": True,
                     "rtol": rtol if obj == "lambda2" else None}
            out.append((point_key({**point, "spec": sid}, version), point))
    return out


def _study_text(spec: DesignSpec, budgets: list[float], objectives: tuple[str, ...], spacing_target: float) -> str:
    p = spec.params
    ceiling = json.dumps(spec.ceiling_mode if spec.ceiling_mode != "value" else spec.ceiling)
    lines = [f"# netdesign budgets on {spec.label}: the same comparison as a study", "name = \"budgets\"",
             "", "[platoon]", *(f"{k} = {v!r}" for k, v in asdict(p).items()), "", "[design]",
             f"candidates = {json.dumps(spec.label)}", f"ceiling = {ceiling}", "", "[sweep]",
             f"budget = {json.dumps(budgets)}", f"objective = {json.dumps(list(objectives))}", "", "[compute]",
             f"spacing_target = {spacing_target!r}", ""]
    if spec.label == "custom" or spec.fixed_edges.size or np.any(spec.lower > 0) or np.any(np.isfinite(spec.upper)):
        lines.insert(1, "# (the candidate set or per-edge bounds were given in Python; see manifest.json for the keys)")
    return "\n".join(lines)


def _value(row: dict | None, key: str):
    return None if row is None else row.get(key)


def compare_budgets(candidates: object, budgets: Sequence[float], *, params: rc.PlatoonParameters | None = None,
                    ceiling: str | float = "stability", min_weight: float | np.ndarray = 0.0,
                    max_weight: float | np.ndarray | None = None, fixed: object = (), solver: str | None = None,
                    spacing_target: float = 0.0, rtol: float = DEFAULT_RTOL, progress: bool | None = None,
                    spec: DesignSpec | None = None, objectives: Sequence[str] = BUDGET_OBJECTIVES,
                    workers: int | None = 1, client=None, out: str | Path | None = None, resume: bool = False,
                    random_starts: int = 3, time_limit: float | None = None, resilient: int = 0) -> BudgetComparison:
    """The risk-minimal, lambda_2-max and uniform designs and their risk for each budget.

    Parameters
    ----------
    candidates : str or graph-like
        Candidate edges (ignored when ``spec`` is given).
    budgets : sequence of float
        Positive budgets (sorted ascending, duplicates dropped).
    params, ceiling, min_weight, max_weight, fixed, solver, rtol
        As in :func:`netdesign.maximize_lambda2`.
    spacing_target : float, default 0.0
        EVaR target delta >= 0 of the certified minimal spacing columns (0: no risk at all).
    progress : bool, optional
        One line per finished budget on stderr (and a bar on a terminal); default: when
        stderr is a terminal.
    spec : DesignSpec, optional
        A ready spec instead of ``candidates`` and the constraint keywords.
    objectives : sequence of {"risk", "lambda2", "uniform"}, default all three
        The designs compared (``lambda2`` is required: it is the table's reference).
    workers, client : optional
        Where the tasks run (see :func:`netdesign.run_study`); default in-process.
    out : str or Path, optional
        Results directory: Parquet rows, ``study.toml``, ``manifest.json``; finished budgets
        of an earlier run are reused (their design objects are then not in ``results``).
    resume : bool, default False
        Allow ``out`` to hold another study.
    random_starts, time_limit
        Passed to :func:`netdesign.minimize_risk`.
    resilient : {0, 1}, default 0
        1: also the resilient (N-1) design of every budget
        (:func:`netdesign.design.resilient.minimize_resilient_risk`, in-process after the study): its exact
        after-failure sigma, bound and gap, the price of resilience and the risk-minimal design's own worst
        failure. With ``out`` they are stored in ``out/resilient.parquet`` (one row per budget, keyed by
        content like the study's rows) and reused by a later run. Needs ``risk`` among the objectives and a
        candidate set without bridges.

    Returns
    -------
    BudgetComparison

    Examples
    --------
    >>> cmp = compare_budgets("complete:5", [2.0, 4.0], objectives=["lambda2", "uniform"])
    >>> [round(r.lambda2, 6) for r in cmp.rows]  # 2B/(n-1)
    [1.0, 2.0]
    """
    from netdesign.study.engine import execute_into_store
    from netdesign.study.store import ResultStore, frame

    values = _check_budgets(budgets)
    spacing_target = check_nonnegative("spacing_target", spacing_target)
    objectives = _check_objectives(objectives)
    rtol = check_positive("rtol", rtol)
    if spec is None:
        spec = make_spec(candidates, params=params, ceiling=ceiling, min_weight=min_weight, max_weight=max_weight,
                         fixed=fixed)
    from netdesign.design.solvers import check_solver

    check_solver(solver, spec.n)
    resilient = _check_resilient(resilient, objectives, spec)
    start = time.perf_counter()
    pairs = _points(spec, values, objectives, solver, spacing_target, rtol, random_starts, time_limit)
    study = _study(spec, values, objectives, spacing_target, pairs)
    store = ResultStore(out, study, resume=resume) if out is not None else None
    done = store.done() if store is not None else frame([])
    show = sys.stderr.isatty() if progress is None else bool(progress)
    prog = _Progress(values, pairs, {k: r for k, r in zip(done["key"], _records(done))}, store, show)
    tasks = [(k, p, spec) for k, p in pairs if k not in prog.rows]
    prog.report()
    execute_into_store(tasks, store, prog.bar, lambda: _counts(prog.rows.values()), client=client, workers=workers,
                       keep_result=True, on_done=prog.on_done)
    table, kept = prog.table()
    if resilient:
        table = _resilient_rows(spec, table, solver, random_starts, show, out)
    df = frame([prog.rows[k] for k, _ in pairs])
    return BudgetComparison(tuple(table), tuple(kept), spec, spacing_target, time.perf_counter() - start, objectives,
                            df, resilient)


def _check_resilient(resilient: object, objectives: tuple[str, ...], spec: DesignSpec) -> int:
    """0 or 1; with 1, ``risk`` among the objectives and no bridge in the candidates (before any design runs)."""
    from netdesign.design.resilient.scenarios import check_resilient, failure_scenarios

    value = check_resilient(resilient)
    if value and "risk" not in objectives:
        raise rc.InvalidParameterError("resilient=1 compares the resilient design with the risk-minimal one: "
                                       "objectives must contain risk")
    if value:
        failure_scenarios(spec)
    return value


def _study(spec: DesignSpec, values: list[float], objectives: tuple[str, ...], spacing_target: float,
           pairs: list[tuple]) -> Study:
    """The one-axis study of a comparison (its points keyed by content)."""
    keys = tuple(k for k, _ in pairs)
    return Study(f"budgets {spec.label}", tuple(p for _, p in pairs), keys,
                 {"budget": tuple(values), "objective": objectives}, "product",
                 _study_text(spec, values, objectives, spacing_target), None,
                 point_key({"points": [p for _, p in pairs], "spec": spec_hash(spec)}, package_version()))


class _Progress:
    """The finished rows of a comparison, its progress bar and one line per finished budget."""

    def __init__(self, values: list[float], pairs: list[tuple], rows: dict[str, dict], store, show: bool) -> None:
        from tqdm.auto import tqdm

        self.values, self.rows, self.store, self.show = values, rows, store, show
        self.results: dict[str, Any] = {}
        self.by_budget = {b: [k for k, p in pairs if p["budget"] == b] for b in values}
        self.reported: set[float] = set()
        self.bar = tqdm(total=len(values), desc="budgets", unit="budget", file=sys.stderr, leave=False,
                        disable=not (show and sys.stderr.isatty()))

    def report(self) -> None:
        for b in self.values:
            if b in self.reported or not all(k in self.rows for k in self.by_budget[b]):
                continue
            self.reported.add(b)
            self.bar.update(1)
            if self.show:
                got = {self.rows[k]["objective"]: self.rows[k] for k in self.by_budget[b]}
                lam = got["lambda2"]
                parts = [f"lambda_2 = {_fmt(lam['lambda2'])} ({lam['status']}, {lam['seconds']:.2f} s)"]
                for obj in ("risk", "uniform"):
                    if obj in got:
                        parts.append(f"{obj} sigma_max = {_fmt(got[obj]['sigma_max'])} ({got[obj]['status']})")
                self.bar.write(f"[{len(self.reported)}/{len(self.values)}] budget {b:g}: " + "; ".join(parts),
                               file=sys.stderr)

    def table(self) -> tuple[list[BudgetRow], list[Any]]:
        """The comparison's rows (ascending budgets) and the lambda_2 designs kept; closes the bar."""
        table, kept = [], []
        for b in self.values:
            got = {self.rows[k]["objective"]: self.rows[k] for k in self.by_budget[b]}
            table.append(_row(b, got))
            kept.append(next((self.results[k] for k in self.by_budget[b] if k in self.results), None))
        self.bar.close()
        return table, kept

    def on_done(self, batch: list[tuple[dict, Any]]) -> None:
        if self.store is not None:
            self.store.write([r for r, _ in batch])
        for r, res in batch:
            self.rows[r["key"]] = r
            if res is not None and r["objective"] == "lambda2":
                self.results[r["key"]] = res
        self.report()


#: The resilient columns of :class:`BudgetRow` stored in ``DIR/resilient.parquet`` (with ``key`` and ``budget``).
RESILIENT_FIELDS = ("resilient_status", "resilient_sigma_max", "resilient_sigma_after_failure", "resilient_lower",
                    "resilient_gap", "price_of_resilience", "risk_sigma_after_failure", "resilient_seconds")
#: File of the resilient rows in a results directory (beside ``parts/``, which holds the study's own rows).
RESILIENT_FILE = "resilient.parquet"


def _resilient_key(spec: DesignSpec, budget: float, solver: str | None, random_starts: int) -> str:
    """Content key of one budget's resilient design (spec, budget, options, code version), as the study's keys."""
    point = {"objective": "resilient", "resilient": 1, "budget": budget, "solver": solver,
             "random_starts": random_starts, "spec": spec_hash(spec)}
    return point_key(point, code_version())


def _stored_resilient(out: str | Path | None) -> dict[str, dict]:
    """The resilient rows of an earlier run in ``out`` by key (empty without ``out`` or file)."""
    path = None if out is None else Path(out) / RESILIENT_FILE
    if path is None or not path.is_file():
        return {}
    try:
        df = pd.read_parquet(path)
    except (OSError, ValueError) as exc:
        raise rc.InvalidParameterError(f"results directory {str(out)!r}: unreadable {RESILIENT_FILE}: {exc}") from None
    return {r["key"]: {k: _plain(v) for k, v in r.items()} for r in _records(df)}


def _plain(value: object) -> object:
    """Parquet's NaN (a missing float) as None, numpy scalars as Python numbers."""
    if isinstance(value, np.generic):
        value = value.item()
    return None if isinstance(value, float) and np.isnan(value) else value


def _write_resilient(out: str | Path, rows: dict[str, dict]) -> None:
    """Every resilient row (this run's and the earlier ones) to ``out/resilient.parquet``, atomically."""
    path = Path(out) / RESILIENT_FILE
    tmp = path.with_suffix(".tmp")
    columns = ("key", "budget", *RESILIENT_FIELDS, "message")
    pd.DataFrame([{c: r.get(c) for c in columns} for r in rows.values()], columns=list(columns)).to_parquet(
        tmp, index=False)
    tmp.replace(path)


def _resilient_rows(spec: DesignSpec, table: list[BudgetRow], solver: str | None, random_starts: int,
                    show: bool, out: str | Path | None = None) -> list[BudgetRow]:
    """The resilient (N-1) columns of every budget (in-process, after the study's designs).

    With ``out``, the columns of every budget are stored in ``out/resilient.parquet`` as soon as they are
    computed, and a budget whose key (spec, budget, options, code version) is there already is reused.
    """
    from dataclasses import replace

    stored = _stored_resilient(out)
    out_rows = []
    for i, row in enumerate(table):
        key = _resilient_key(spec, row.budget, solver, random_starts)
        if key not in stored:
            stored[key] = {"key": key, "budget": row.budget, **_resilient_columns(spec, row.budget, solver,
                                                                                     random_starts)}
            if out is not None:
                _write_resilient(out, stored)
            if show:
                got = stored[key]
                sys.stderr.write(f"[{i + 1}/{len(table)}] budget {row.budget:g}: resilient sigma_max_after_failure = "
                                 f"{_fmt(got['resilient_sigma_after_failure'])} ({got['resilient_status']}, "
                                 f"{got['resilient_seconds'] or 0.0:.2f} s)\n")
        got = stored[key]
        message = "; ".join(m for m in (row.message, got.get("message")) if m)
        out_rows.append(replace(row, **{f: got.get(f) for f in RESILIENT_FIELDS}, message=message))
    return out_rows


def _resilient_columns(spec: DesignSpec, budget: float, solver: str | None, random_starts: int) -> dict:
    """One budget's resilient columns (``resilient_status`` ``failed`` with the reason in ``message``)."""
    from netdesign.design.resilient import minimize_resilient_risk

    try:
        r = minimize_resilient_risk(spec, budget=budget, solver=solver, random_starts=random_starts)
    except (rc.NetdesignError, ValueError) as exc:
        return {**dict.fromkeys(RESILIENT_FIELDS), "resilient_status": "failed", "message": f"resilient: {exc}"}
    return {"resilient_status": r.status, "resilient_sigma_max": r.sigma_max,
            "resilient_sigma_after_failure": r.sigma_max_after_failure,
            "resilient_lower": None if r.lower_bound is None else r.lower_bound.value, "resilient_gap": r.gap,
            "price_of_resilience": r.price_of_resilience, "risk_sigma_after_failure": r.riskmin_worst_failure.sigma_max,
            "resilient_seconds": r.seconds, "message": None}


def _records(df: pd.DataFrame) -> list[dict]:
    """DataFrame rows as dicts with None for missing values."""
    return [{k: (None if v is pd.NA else v) for k, v in r.items()} for r in df.astype(object).to_dict("records")]


def _counts(rows) -> dict[str, int]:
    out: dict[str, int] = {}
    for r in rows:
        out[r["status"]] = out.get(r["status"], 0) + 1
    return out


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.6g}"


def _row(budget: float, got: dict[str, dict]) -> BudgetRow:
    lam, risk, uni = got.get("lambda2"), got.get("risk"), got.get("uniform")
    messages = [f"{o}: {r['message']}" for o, r in got.items() if r["status"] in FAILED and r.get("message")]
    edges = _value(lam, "edges_used")
    return BudgetRow(
        budget, lam["status"], _value(lam, "lambda2"), _value(lam, "lambda_max"), _value(lam, "lambda2_upper_bound"),
        None if edges is None else int(edges), _value(lam, "evar_upper"), _value(lam, "evar_lower"),
        _value(lam, "theorem_valid"), _value(lam, "spectrum_upper"), _value(lam, "worst_evar"), _value(lam, "d_min"),
        float(lam["seconds"]), _value(lam, "sigma_max"),
        _value(risk, "status"), _value(risk, "sigma_max"), _value(risk, "sigma_lower_bound"), _value(risk, "gap"),
        _value(risk, "worst_evar"), _value(risk, "d_min"), _value(risk, "seconds"),
        _value(uni, "status"), _value(uni, "sigma_max"), _value(uni, "worst_evar"), _value(uni, "d_min"),
        "; ".join(messages))
