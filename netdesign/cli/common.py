"""What the subcommands share: argument types, the platoon options, problem resolution, output.

Every subcommand module imports this one and nothing else of the CLI, so the modules
form a star around it and the entry point (:mod:`netdesign.cli.main`) imports them all.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from dataclasses import asdict, replace

import risk_core as rc
from netdesign.problems import Problem, load_problem, parse_weights


def num(x: float, digits: int = 6) -> str:
    """A number for a table: ``inf`` spelled out, otherwise ``digits`` significant digits."""
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}g}"


def table(headers: list[str], rows: list[list[object]]) -> str:
    """Right-aligned columns under a header line."""
    cells = [headers] + [[c if isinstance(c, str) else num(c) if isinstance(c, float) else str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


DEFAULT_GRAPH = "pcycle:11:4"


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line and exit with status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _number(name: str) -> Callable[[str], float]:
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        return value
    return parse


def add_platoon_options(p: argparse.ArgumentParser, *, graph: bool = True) -> None:
    """The options shared by ``risk``, ``spacing``, ``design``, ``budgets`` and ``simulate``."""
    p.add_argument("problem", nargs="?", help="problem file (TOML) or canned problem name; default: the paper's case study")
    if graph:
        p.add_argument("--graph", metavar="SPEC", help="complete:N, path:N, cycle:N, pcycle:N:P, band:N:R or a CSV edge "
                       f"list with header u,v,weight (default: the problem's graph, else {DEFAULT_GRAPH})")
        p.add_argument("--weights", metavar="W", help="edge weight of a named family: a number or random:LO:HI:SEED")
    for name, help_ in (("tau", "communication delay (default 0.01)"), ("beta", "position gain (default 1/3)"),
                        ("g", "disturbance intensity (default 1)"), ("d", "desired spacing (default 1.01)"),
                        ("c", "extreme-event offset, >= 1 (default 1.21)"), ("eps", "level in (0, 1) (default 0.1)")):
        p.add_argument(f"--{name}", type=_number(f"--{name}"), help=help_)
    p.add_argument("--json", action="store_true", help="print one strict JSON object on stdout")


def resolve_problem(args: argparse.Namespace) -> Problem:
    """The problem file (or the default case study) with command-line overrides applied."""
    problem = load_problem(args.problem) if args.problem else load_problem("paper_case_study")
    overrides = {k: getattr(args, k) for k in ("tau", "beta", "g", "d", "c", "eps") if getattr(args, k, None) is not None}
    try:
        params = rc.PlatoonParameters(**{**asdict(problem.params), **overrides})
    except rc.InvalidParameterError as exc:
        raise rc.InvalidParameterError(f"--{exc}") from None
    changes = {"params": params}
    if getattr(args, "graph", None):
        changes["graph_spec"] = args.graph
    if getattr(args, "weights", None):
        changes["weights"] = args.weights
    return replace(problem, **changes)


def build_graph(spec: str, weights: float | str) -> rc.PlatoonGraph:
    """The graph of ``spec`` with the weights option applied (CSV files keep their own weights)."""
    kind, values = parse_weights(weights)
    graph = rc.graph_from_spec(spec, weight=values[0] if kind == "uniform" else 1.0)
    if kind == "random":
        graph = rc.with_random_weights(graph, values[0], values[1], seed=int(values[2]))
    return graph


def _emit(obj: dict, args: argparse.Namespace, text: str) -> None:
    if args.json:
        sys.stdout.write(json.dumps(rc.json_ready(obj), allow_nan=False) + "\n")
    else:
        sys.stdout.write(text.rstrip("\n") + "\n")


def _params_line(p: rc.PlatoonParameters) -> str:
    return f"tau={num(p.tau)}  beta={num(p.beta)}  g={num(p.g)}  d={num(p.d)}  c={num(p.c)}  eps={num(p.eps)}"


def format_risk(report: rc.RiskReport, spec: str) -> str:
    """Readable table of a :class:`risk_core.RiskReport`."""
    lam = report.eigenvalues
    b = report.bounds
    rows = [[p.pair, p.sigma, p.var, p.cvar, p.evar] for p in report.pairs]
    lines = [
        f"platoon of {lam.size} vehicles, graph {spec}",
        _params_line(report.parameters),
        f"lambda_2 = {num(lam[1])}, lambda_n = {num(lam[-1])}; stability ceiling {num(report.stability_ceiling)}, "
        f"monotone ceiling {num(report.monotone_ceiling)}",
        report.stability_message,
        "",
        table(["pair", "sigma", "VaR", "CVaR", "EVaR"], rows),
        "",
        f"EVaR bounds from lambda_2, lambda_n (Theorem 2, corrected): {num(b.lower)} <= EVaR_j <= {num(b.upper)}  "
        + ("[valid: lambda_n <= monotone ceiling]" if b.theorem_valid else "[NOT valid: lambda_n above the monotone ceiling]"),
        f"EVaR bounds from min/max f over the spectrum (always valid): {num(b.spectrum_lower)} <= EVaR_j <= {num(b.spectrum_upper)}",
    ]
    notes = sorted({p.note for p in report.pairs if p.note})
    lines += [f"note: {n}" for n in notes]
    return "\n".join(lines)
