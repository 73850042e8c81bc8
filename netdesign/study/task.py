"""One grid point -> one tidy row: the design (or the given graph), its certificate and its risk.

:func:`run_point` never raises: an infeasible design, a solver failure, an unstable
network or an unexpected error is a row with its ``status`` and ``message``. Outputs
that do not apply to a point (a lower bound for uniform weights, ``d_min`` without a
spacing target) are ``None`` (null in Parquet), never NaN. Infinite values are kept
where they are the answer (``sigma = inf`` for an unstable network).

Statuses: the design's own status (``optimal``, ``inaccurate`` for ``lambda2``; the status
of :func:`netdesign.minimize_risk` for ``risk``), ``evaluated`` (uniform weights or the
given graph: nothing to optimise), ``unstable`` (the network is not stable),
``infeasible`` (conflicting constraints), ``solver_failed``, ``invalid`` (a parameter
combination the design layer rejects), ``error`` (an unexpected exception, with its type)
and ``worker_lost`` (set by the engine when Dask gives up on a task).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import socket
import time
from collections import OrderedDict
from dataclasses import asdict
from typing import Any

import numpy as np

import risk_core as rc

__all__ = ["COLUMNS", "FAILED", "RETRY_ON_RESUME", "failed_row", "run_point", "spec_hash"]

#: Column name -> Arrow type name of a study row (inputs first, then outputs).
COLUMNS: dict[str, str] = {
    "key": "string", "candidates": "string", "n": "int64", "objective": "string", "budget": "float64",
    "tau": "float64", "beta": "float64", "g": "float64", "d": "float64", "c": "float64", "eps": "float64",
    "ceiling": "string", "min_weight": "float64", "max_weight": "float64", "fixed": "string",
    "solver_option": "string", "random_starts": "int64", "time_limit": "float64", "risk_objective": "string",
    "lower_bound": "bool",
    "weights": "string", "weights_seed": "int64", "spacing_target": "float64", "compute_risk": "bool",
    "keep_weights": "bool",
    "status": "string", "message": "string", "ceiling_value": "float64", "lambda2": "float64",
    "lambda_max": "float64", "lambda2_upper_bound": "float64", "lambda2_gap": "float64", "sigma_max": "float64",
    "sigma_lower_bound": "float64", "gap": "float64", "kkt_residual": "float64", "worst_var": "float64",
    "worst_cvar": "float64", "worst_evar": "float64", "evar_upper": "float64", "evar_lower": "float64",
    "theorem_valid": "bool", "spectrum_upper": "float64", "d_min": "float64", "edges_used": "int64",
    "budget_used": "float64", "design_weights": "string", "solver": "string", "seconds": "float64",
    "version": "string", "worker": "string",
    "delay_margin": "float64",
}
#: Statuses of a point that did not produce a design or an evaluation.
FAILED = ("infeasible", "solver_failed", "invalid", "error", "worker_lost")
#: Statuses re-run by ``--resume`` (transient: the next attempt may succeed).
RETRY_ON_RESUME = ("error", "worker_lost")

_DESIGNERS: OrderedDict[str, Any] = OrderedDict()  # compiled SDPs per process, so a budget sweep compiles once
_CACHE_SIZE = 16


def _inputs(point: dict[str, Any], key: str) -> dict[str, Any]:
    row = {k: None for k in COLUMNS}
    for k, v in point.items():
        if k == "solver":
            row["solver_option"] = v
        elif k == "fixed":
            row["fixed"] = json.dumps(v) if v is not None else None
        elif k == "ceiling":
            row["ceiling"] = None if v is None else v if isinstance(v, str) else repr(float(v))
        elif k in row:
            row[k] = v
    row["key"] = key
    from netdesign.study.grid import code_version

    row["version"] = code_version()
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return row


def failed_row(point: dict[str, Any], key: str, status: str, message: str) -> dict[str, Any]:
    """The row of a point that produced no result (used by the engine for lost workers)."""
    row = _inputs(point, key)
    row.update(status=status, message=message)
    return row


def _params(point: dict[str, Any]) -> rc.PlatoonParameters:
    return rc.PlatoonParameters(**{k: point[k] for k in ("tau", "beta", "g", "d", "c", "eps")})


def _spec(point: dict[str, Any], params: rc.PlatoonParameters):
    from netdesign.design.spec import make_spec

    return make_spec(point["candidates"], params=params, ceiling=point["ceiling"], min_weight=point["min_weight"],
                     max_weight=point["max_weight"], fixed=[tuple(x) for x in point["fixed"] or ()])


def _designer(spec, solver: str | None, rtol: float | None):
    from netdesign.design.certify import DEFAULT_RTOL
    from netdesign.design.lambda2.designer import Designer

    key = json.dumps([spec_hash(spec), solver, rtol])
    if key not in _DESIGNERS:
        _DESIGNERS[key] = Designer(spec, solver=solver, rtol=rtol or DEFAULT_RTOL)
        while len(_DESIGNERS) > _CACHE_SIZE:
            _DESIGNERS.popitem(last=False)
    _DESIGNERS.move_to_end(key)
    return _DESIGNERS[key]


def spec_hash(spec) -> str:
    """Hash of a DesignSpec's content (edges, bounds, fixed edges, ceiling, parameters)."""
    h = hashlib.sha256()
    for a in (spec.edges, spec.lower, spec.upper, spec.fixed_edges, spec.fixed_weights):
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        h.update(b"|")
    h.update(json.dumps([spec.n, spec.ceiling, spec.ceiling_mode, asdict(spec.params)]).encode())
    return h.hexdigest()[:20]


def _fill_risk(row: dict[str, Any], report: rc.RiskReport, point: dict[str, Any]) -> None:
    sigma = report.sigma
    row["sigma_max"] = float(np.max(sigma))
    lam = report.eigenvalues
    row["lambda2"], row["lambda_max"] = float(lam[1]), float(lam[-1])
    row["delay_margin"] = rc.report_delay_margin(report).tau_max  # exact: stable for every tau below it
    b = report.bounds
    row.update(evar_upper=float(b.upper), evar_lower=float(b.lower), theorem_valid=bool(b.theorem_valid),
               spectrum_upper=float(b.spectrum_upper))
    if point["compute_risk"]:
        for m in ("var", "cvar", "evar"):
            row[f"worst_{m}"] = float(report.worst(m))
    if point["spacing_target"] is not None:
        p = report.parameters
        row["d_min"] = float(rc.minimal_spacing(sigma, target=point["spacing_target"], eps=p.eps, c=p.c,
                                                measure="evar").d_min)


def _fill_graph(row: dict[str, Any], graph: rc.PlatoonGraph, point: dict[str, Any]) -> None:
    row["edges_used"] = int(np.count_nonzero(graph.weights > 0))
    row["budget_used"] = float(graph.weights.sum())
    if point["keep_weights"]:
        row["design_weights"] = json.dumps([[int(u), int(v), float(w)] for u, v, w in graph.edge_list()])


def run_point(point: dict[str, Any], key: str = "", *, spec=None, keep_result: bool = False):
    """Compute one grid point.

    Parameters
    ----------
    point : dict
        Canonical parameters (see :mod:`netdesign.study.spec`).
    key : str
        The point's key (stored in the row).
    spec : DesignSpec, optional
        A ready design spec (then ``point["candidates"]`` is only a label).
    keep_result : bool, default False
        Also return the design result object (for :func:`netdesign.compare_budgets`).

    Returns
    -------
    dict or (dict, object)
        The row (every key of :data:`COLUMNS`), and the result object when asked.
    """
    from netdesign.exceptions import InfeasibleDesignError, SolverFailedError

    row = _inputs(point, key)
    start = time.perf_counter()
    result = None
    try:
        result = _compute(point, row, spec)
    except InfeasibleDesignError as exc:
        row.update(status="infeasible", message=str(exc))
    except SolverFailedError as exc:
        row.update(status="solver_failed", message=str(exc))
    except rc.InvalidParameterError as exc:
        row.update(status="invalid", message=str(exc))
    except (KeyboardInterrupt, SystemExit, GeneratorExit):
        raise
    except BaseException as exc:  # noqa: BLE001 - a task never stops the study; the row says what happened
        # BaseException: a Rust panic in a solver (pyo3's PanicException) is not an Exception.
        row.update(status="error", message=f"{type(exc).__name__}: {_first_line(exc)}")
    row["seconds"] = time.perf_counter() - start
    for k, v in row.items():  # no NaN reaches a row: a NaN here is a bug, said as such
        if isinstance(v, float) and math.isnan(v):
            row[k] = None
            row["message"] = (row["message"] or "") + f" [internal: {k} was NaN]"
    return (row, result) if keep_result else row


def _first_line(exc: BaseException) -> str:
    """The first line of an exception's message (a solver panic can carry a whole backtrace)."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else ""


def _compute(point: dict[str, Any], row: dict[str, Any], spec):
    params = _params(point)
    objective = point["objective"]
    if objective == "given":
        graph = _given_graph(point)
        row["n"] = graph.n
        report = rc.assess_risk(graph, params)
        _fill_risk(row, report, point)
        _fill_graph(row, graph, point)
        row["status"] = "evaluated" if report.stable else "unstable"
        row["message"] = None if report.stable else report.stability_message
        return report
    if spec is None:
        spec = _spec(point, params)
    row["n"], row["ceiling_value"] = spec.n, float(spec.ceiling)
    budget = point["budget"]
    if objective == "lambda2":
        result = _designer(spec, point["solver"], point.get("rtol")).maximize(budget)
        c = result.certificate
        row.update(lambda2_upper_bound=c.lambda2_upper_bound, lambda2_gap=float(c.gap), solver=result.solver)
        _fill_risk(row, c.risk, point)
        _fill_graph(row, result.graph, point)
        row["status"] = c.status
        return result
    if objective == "uniform":
        from netdesign.design.riskmin.minimize import uniform_design

        result = uniform_design(spec, budget)
        _fill_risk(row, result.risk, point)
        _fill_graph(row, result.graph, point)
        row["status"] = "evaluated" if result.risk.stable else "unstable"
        return result
    from netdesign.design.riskmin.minimize import minimize_risk  # the risk-minimal design (issue 7)

    result = minimize_risk(spec, budget=budget, objective=point["risk_objective"], solver=point["solver"],
                           seed=point["weights_seed"] or 0, random_starts=point["random_starts"],
                           time_limit=point["time_limit"], lower_bound=point.get("lower_bound", True),
                           progress=False)
    _fill_risk(row, result.risk, point)  # risk_core's independent re-evaluation of every sigma_j
    _fill_graph(row, result.graph, point)
    row.update(sigma_lower_bound=_opt(result.sigma_lower_bound), gap=_opt(result.gap),
               kkt_residual=_opt(result.kkt_residual), status=str(result.status), solver=_solver(point, spec),
               message=result.message or None)
    return result


def _solver(point: dict[str, Any], spec) -> str:
    """The SDP solver of the lambda_2 start and the lower bound (the default when not given)."""
    from netdesign.design.solvers import check_solver

    return check_solver(point["solver"], spec.n)


def _opt(x: object) -> float | None:
    return None if x is None else float(x)


def _given_graph(point: dict[str, Any]) -> rc.PlatoonGraph:
    """The given graph through :func:`netdesign.problems.weighted_graph`, as on the command line.

    ``weights_seed`` is the paper's random weights U[0.8, 1.2]: the weights option ``random:0.8:1.2:SEED``.
    """
    from netdesign.problems import weighted_graph

    if point["weights_seed"] is not None:
        return weighted_graph(point["candidates"], f"random:0.8:1.2:{int(point['weights_seed'])}",
                              where="design.weights_seed")
    return weighted_graph(point["candidates"], point["weights"], where="graph.weights")
