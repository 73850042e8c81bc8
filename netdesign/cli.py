"""The ``netdesign`` command line: a thin layer over library calls.

Exit status: 0 success; 1 an infeasible design problem or a failed solve;
2 invalid input (one line on stderr containing ``error``). Never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import asdict, replace

import risk_core as rc
from netdesign._format import num, table
from netdesign.exceptions import InfeasibleDesignError, SolverFailedError
from problems import Problem, load_problem, parse_weights

__all__ = ["build_parser", "main"]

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


def cmd_risk(args: argparse.Namespace) -> int:
    problem = resolve_problem(args)
    spec = problem.graph_spec or DEFAULT_GRAPH
    report = rc.assess_risk(build_graph(spec, problem.weights), problem.params)
    _emit({"graph": spec, **report.to_dict()}, args, format_risk(report, spec))
    return 0


def cmd_spacing(args: argparse.Namespace) -> int:
    problem = resolve_problem(args)
    spec = problem.graph_spec or DEFAULT_GRAPH
    p = problem.params
    ss = rc.steady_state(build_graph(spec, problem.weights), tau=p.tau, beta=p.beta, g=p.g)
    cert = rc.minimal_spacing(ss.sigma, target=args.target, eps=p.eps, c=p.c, measure=args.measure)
    eps_min = rc.minimal_eps(ss.sigma, d=p.d, target=args.target, c=p.c, measure=args.measure)
    text = "\n".join([
        f"platoon of {ss.eigenvalues.size} vehicles, graph {spec}",
        _params_line(p),
        ss.stability.message,
        f"largest sigma_j = {num(cert.sigma_max)}",
        f"smallest spacing with max_j {args.measure.upper()}_j <= {num(args.target)} at eps = {num(p.eps)}: d_min = {num(cert.d_min)}",
        f"at d = {num(p.d)}, the target is certified for every eps in [{num(eps_min)}, 1)"
        if eps_min < 1 else f"at d = {num(p.d)}, no eps in (0, 1) certifies the target",
    ])
    _emit({"graph": spec, "measure": args.measure, "target": args.target, "eps": p.eps, "c": p.c,
           "sigma_max": cert.sigma_max, "d_min": cert.d_min, "d": p.d, "eps_min": eps_min,
           "stable": ss.stability.stable}, args, text)
    return 0


def cmd_stability(args: argparse.Namespace) -> int:
    beta = rc._validation.check_positive("--beta", args.beta)
    tau = rc._validation.check_positive("--tau", args.tau)
    ceiling = rc.stability_ceiling(beta, tau)
    mono = rc.monotone_ceiling(beta, tau)
    if beta * tau >= 1:
        text = f"beta*tau = {num(beta * tau)} >= 1: no Laplacian eigenvalue is stable (ceiling 0)"
    else:
        s1, fmin = rc.monotone_ceiling_s1(beta * tau)
        text = "\n".join([
            f"beta = {num(beta)}, tau = {num(tau)}, beta*tau = {num(beta * tau)}",
            f"stability ceiling:  every lambda_k (k >= 2) must lie in (0, {num(ceiling, 10)})",
            f"monotone ceiling:   f(lambda tau, beta tau) decreases in lambda up to lambda* = {num(mono, 10)} "
            f"(minimum f = {num(fmin, 10)} at lambda tau = {num(s1, 10)})",
        ])
    _emit({"beta": beta, "tau": tau, "ceiling": ceiling, "monotone_ceiling": mono}, args, text)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (sub-commands register themselves here)."""
    parser = _Parser(prog="netdesign", description="Collision risk and network design for delayed stochastic platoons.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("risk", help="exact steady-state risk (VaR, CVaR, EVaR) of every pair, with spectral bounds")
    add_platoon_options(p)
    p.set_defaults(func=cmd_risk)

    p = sub.add_parser("spacing", help="smallest spacing d that certifies a risk target")
    add_platoon_options(p)
    p.add_argument("--target", type=_number("--target"), required=True, help="risk target delta >= 0")
    p.add_argument("--measure", choices=rc.MEASURES, default="evar", help="risk measure (default evar)")
    p.set_defaults(func=cmd_spacing)

    p = sub.add_parser("stability", help="stability and monotone ceilings for beta and tau")
    p.add_argument("--beta", type=_number("--beta"), default=1 / 3, help="position gain (default 1/3)")
    p.add_argument("--tau", type=_number("--tau"), default=0.01, help="communication delay (default 0.01)")
    p.add_argument("--json", action="store_true", help="print one strict JSON object on stdout")
    p.set_defaults(func=cmd_stability)

    for register in _EXTRA_COMMANDS:
        register(sub)
    return parser


from netdesign import cli_design  # noqa: E402  (imports netdesign.cli lazily, so no cycle)

_EXTRA_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [cli_design.register]


def _register_simulate(sub: argparse._SubParsersAction) -> None:
    from netdesign.cli_simulate import register  # imported late: cli_simulate builds on this module

    register(sub)


_EXTRA_COMMANDS.append(_register_simulate)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``netdesign`` console script."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return int(args.func(args))
    except InfeasibleDesignError as exc:
        sys.stderr.write(f"netdesign: infeasible: {exc}\n")
        return 1
    except SolverFailedError as exc:
        sys.stderr.write(f"netdesign: solver error: {exc}\n")
        return 1
    except rc.NetdesignError as exc:
        sys.stderr.write(f"netdesign: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("netdesign: error: interrupted\n")
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
