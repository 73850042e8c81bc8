"""The ``design`` sub-command of the ``netdesign`` command line.

``netdesign design [PROBLEM] [--candidates SPEC] [--budget B | --target-lambda2 X |
--target-risk DELTA] [--ceiling stability|monotone|VALUE] [--solver clarabel|scs]
[platoon options] [--out weights.csv] [--plot design.png] [--json]``

Without a problem file it uses the paper's case study (``problems/data/paper_case_study.toml``).
Exit status: 0 for a design certified ``optimal``; 1 for an infeasible problem, a
failed solve or a design that is only ``inaccurate`` (it is still printed); 2 for
invalid input.
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["design_options", "format_design", "register", "write_output"]

_MAX_WEIGHT_ROWS = 40


def _ceiling(text: str) -> str | float:
    if text in ("stability", "monotone"):
        return text
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--ceiling must be 'stability', 'monotone' or a positive number, "
                                         f"got {text!r}") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(
            f"--ceiling must be 'stability', 'monotone' or a positive number, got {text!r}")
    return value


def design_options(p: argparse.ArgumentParser, number) -> None:
    p.add_argument("--candidates", metavar="SPEC", help="candidate edges: complete:N, band:N:R, pcycle:N:P, ... or a "
                   "CSV edge list (default: the problem's, else the complete graph)")
    p.add_argument("--ceiling", type=_ceiling, metavar="stability|monotone|VALUE",
                   help="eigenvalue ceiling L(w) <= ceiling I (default: the problem's, else 'stability': the stability "
                   "ceiling minus 0.1%%; 'monotone': Theorem 2's bounds hold)")
    p.add_argument("--min-weight", type=number("--min-weight"),
                   help="lower bound on every candidate weight (default 0)")
    p.add_argument("--max-weight", type=number("--max-weight"),
                   help="upper bound on every candidate weight (default none)")
    p.add_argument("--solver", choices=("clarabel", "scs"),
                   help="SDP solver (default: clarabel up to 40 vehicles, scs above); the other is tried if needed")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``design`` to the ``netdesign`` sub-command parser."""
    from netdesign.cli.common import _number, add_platoon_options

    p = sub.add_parser("design", help="certified edge weights maximising lambda_2, or the minimum budget for a target",
                       description="Maximise lambda_2 under a budget, or find the minimum budget for a target lambda_2 "
                       "or a certified worst-case EVaR, under an eigenvalue ceiling; every design is certified "
                       "independently of the solver.")
    add_platoon_options(p, graph=False)
    goal = p.add_mutually_exclusive_group()
    goal.add_argument("--budget", type=_number("--budget"), help="maximise lambda_2 with sum(w) <= B")
    goal.add_argument("--target-lambda2", type=_number("--target-lambda2"),
                      help="minimise the budget subject to lambda_2 >= X")
    goal.add_argument("--target-risk", type=_number("--target-risk"),
                      help="minimise the budget subject to Theorem 2's worst-case EVaR bound <= DELTA "
                      "(forces the monotone ceiling)")
    design_options(p, _number)
    p.add_argument("--out", metavar="FILE.csv", help="write the designed weights as an edge list u,v,weight "
                   "(missing directories are created)")
    p.add_argument("--plot", metavar="FILE.png", help="draw the designed network and its spectrum (missing "
                   "directories are created)")
    p.set_defaults(func=cmd_design)



def write_output(path: str, what: str, action) -> None:
    from pathlib import Path

    import risk_core as rc

    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)  # like --plot, --out creates missing directories
        action(path)
    except OSError as exc:
        raise rc.InvalidParameterError(f"{what}: cannot write {path!r}: {exc.strerror or exc}") from None


def cmd_design(args: argparse.Namespace) -> int:
    import risk_core as rc
    from netdesign.cli.common import _emit, resolve_problem
    from netdesign.design.designer import design_from_problem
    from netdesign.plots import plot_design

    problem = resolve_problem(args)
    result = design_from_problem(problem, candidates=args.candidates, budget=args.budget,
                                 target_lambda2=args.target_lambda2, target_risk=args.target_risk,
                                 ceiling=args.ceiling, solver=args.solver, min_weight=args.min_weight,
                                 max_weight=args.max_weight)
    if args.out:
        write_output(args.out, "--out", lambda path: rc.write_edge_csv(result.graph, path))
    if args.plot:
        write_output(args.plot, "--plot", lambda path: plot_design(result, path))
    _emit({"problem": problem.name, **result.to_dict()}, args, format_design(result, problem.name))
    if result.status != "optimal":
        failed = "; ".join(f"{c.name}: {c.detail}" for c in result.certificate.failed())
        sys.stderr.write(f"netdesign: solver error: the design is only {result.status} ({failed}); "
                         "try the other --solver, fewer vehicles or candidate edges, or use the design with its "
                         "certified gap\n")
        return 1
    return 0


def format_design(result, name: str = "") -> str:
    """Readable report of a :class:`netdesign.DesignResult`."""
    from netdesign.cli.common import _params_line, format_risk, num, table

    c = result.certificate
    spec = result.spec
    if result.kind == "max_lambda2":
        goal = f"maximise lambda_2 with budget {num(result.budget)}"
    elif result.kind == "min_budget":
        goal = f"minimise the budget with lambda_2 >= {num(result.target_lambda2)}"
    else:
        goal = (f"minimise the budget with Theorem 2's worst-case EVaR bound <= {num(result.target_risk)} "
                f"(needs lambda_2 >= {num(result.target_lambda2)})")
    lines = [
        f"design{f' ({name})' if name else ''}: {goal}",
        f"candidates {spec.label}: {spec.m} free edges"
        + (f", {spec.fixed_edges.shape[0]} fixed" if spec.fixed_edges.size else ""),
        _params_line(spec.params),
        f"ceiling: lambda_n <= {num(c.ceiling)} ({c.ceiling_mode}); stability ceiling {num(c.stability_ceiling)}, "
        f"monotone ceiling {num(c.monotone_ceiling)}",
        f"status: {c.status}  (solver {result.solver}, {result.seconds:.2f} s, "
        f"{len(result.attempts)} attempt{'s' if len(result.attempts) > 1 else ''})",
    ]
    if c.kind == "max_lambda2":
        lines.append(f"lambda_2 = {num(c.lambda2, 10)} (independent eigendecomposition); solver t = "
                     f"{num(c.solver_value, 10) if c.solver_value is not None else 'none'}; certified upper bound "
                     f"{num(c.lambda2_upper_bound, 10) if c.lambda2_upper_bound is not None else 'none'} "
                     f"(relative gap {c.gap:.2g})")
        lines.append(f"lambda_n = {num(c.lambda_max, 10)}; budget used {num(c.budget_used, 10)} of "
                     f"{num(result.budget)}; "
                     f"{c.edges_used} edges used")
    else:
        lines.append(f"budget = {num(c.budget_used, 10)}; certified lower bound on the minimum "
                     f"{num(c.budget_lower_bound, 10) if c.budget_lower_bound is not None else 'none'} "
                     f"(relative gap {c.gap:.2g})")
        lines.append(f"lambda_2 = {num(c.lambda2, 10)} (target {num(result.target_lambda2, 10)}), lambda_n = "
                     f"{num(c.lambda_max, 10)}; {c.edges_used} edges used")
    for chk in c.failed():
        lines.append(f"FAILED check {chk.name}: {chk.detail}")
    edges = result.edge_list()
    rows = [[u, v, w] for u, v, w in edges[:_MAX_WEIGHT_ROWS]]
    lines += ["", table(["u", "v", "weight"], rows)]
    if len(edges) > _MAX_WEIGHT_ROWS:
        lines.append(f"... {len(edges) - _MAX_WEIGHT_ROWS} more edges (write them all with --out FILE.csv)")
    lines += ["", format_risk(c.risk, f"designed on {spec.label}", remedy="or a design with smaller sigma "
                              "(a larger budget)")]
    return "\n".join(lines)
