"""``netdesign budgets``: certified designs and their risk across budgets.

``netdesign budgets --budgets 10,20,40,80 [PROBLEM] [options] [--plot budgets.png] [--json]``
"""

from __future__ import annotations

import argparse
import sys

from netdesign.cli.design import design_options, write_output

__all__ = ["format_budgets", "register"]


def _budget_list(text: str) -> list[float]:
    out = []
    for item in text.split(","):
        try:
            value = float(item)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--budgets must be comma-separated positive numbers, got {item!r} "
                                             f"in {text!r}") from None
        if not (value > 0 and value != float("inf")):
            raise argparse.ArgumentTypeError(f"--budgets must be comma-separated positive numbers, got {item!r}")
        out.append(value)
    return out


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``budgets`` to the ``netdesign`` sub-command parser."""
    from netdesign.cli.common import _number, add_platoon_options

    p = sub.add_parser("budgets", help="compare certified designs and their risk across budgets",
                       description="Solve the max-lambda_2 design for each budget (compiled once) and tabulate "
                       "lambda_2, lambda_n, edges used, EVaR bounds, actual worst-case EVaR and the certified "
                       "minimal spacing.")
    add_platoon_options(p, graph=False)
    p.add_argument("--budgets", type=_budget_list, metavar="B1,B2,...",
                   help="comma-separated budgets (default: the problem's design.budgets)")
    design_options(p, _number)
    p.add_argument("--spacing-target", type=_number("--spacing-target"), default=0.0,
                   help="EVaR target delta of the minimal-spacing column (default 0)")
    p.add_argument("--plot", metavar="FILE.png", help="plot the comparison")
    p.set_defaults(func=cmd_budgets)


def cmd_budgets(args: argparse.Namespace) -> int:
    import risk_core as rc
    from netdesign.cli.common import _emit, resolve_problem
    from netdesign.design.budgets import compare_budgets
    from netdesign.design.designer import problem_settings
    from netdesign.design.spec import make_spec

    problem = resolve_problem(args)
    budgets = args.budgets or problem.design.get("budgets")
    if not budgets:
        raise rc.InvalidParameterError("--budgets is required (the problem file has no design.budgets), "
                                       "e.g. --budgets 10,20,40,80")
    s = problem_settings(problem, candidates=args.candidates, ceiling=args.ceiling, solver=args.solver,
                         min_weight=args.min_weight, max_weight=args.max_weight)
    spec = make_spec(s["candidates"], params=s["params"], ceiling=s["ceiling"] or "stability",
                     min_weight=s["min_weight"], max_weight=s["max_weight"], fixed=s["fixed"])
    cmp = compare_budgets(None, budgets, spec=spec, solver=s["solver"], spacing_target=args.spacing_target)
    if args.plot:
        write_output(args.plot, "--plot", cmp.plot)
    _emit({"problem": problem.name, **cmp.to_dict()}, args, format_budgets(cmp, problem.name))
    bad = [r for r in cmp.rows if r.status != "optimal"]
    if bad:
        sys.stderr.write(f"netdesign: solver error: {len(bad)} budget(s) only {bad[0].status}: "
                         f"{', '.join(f'{r.budget:g}' for r in bad)}\n")
        return 1
    return 0


def format_budgets(cmp, name: str = "") -> str:
    """Readable table of a :class:`netdesign.BudgetComparison`."""
    from netdesign.cli.common import _params_line, num, table

    spec = cmp.spec
    rows = [[r.budget, r.lambda2, r.lambda_max, r.edges_used,
             num(r.evar_upper) if r.theorem_valid else num(r.spectrum_upper) + "*",
             num(r.evar_lower) if r.theorem_valid else "-", r.worst_evar, r.d_min, r.status] for r in cmp.rows]
    body = table(["budget", "lambda_2 (max)", "lambda_n", "edges", "EVaR upper", "EVaR lower", "worst EVaR",
                  f"d_min(EVaR<={num(cmp.spacing_target)})", "status"], rows)
    lines = [
        f"budget comparison{f' ({name})' if name else ''}: maximise lambda_2 on candidates {spec.label}",
        _params_line(spec.params),
        f"ceiling: lambda_n <= {num(spec.ceiling)} ({spec.ceiling_mode})",
        "",
        body,
        "",
        "EVaR upper/lower: Theorem 2 (corrected) from lambda_2 and lambda_n; * = lambda_n above the monotone "
        "ceiling, so the always-valid spectrum bound is shown and no lower bound.",
        f"total {cmp.seconds:.2f} s",
    ]
    return "\n".join(lines)
