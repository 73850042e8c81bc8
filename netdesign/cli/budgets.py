"""``netdesign budgets``: the risk-minimal, lambda_2-max and uniform designs across budgets.

``netdesign budgets --budgets 10,20,40,80 [PROBLEM] [options] [--objectives risk,lambda2,uniform]
[--workers N | --scheduler ADDRESS] [--out DIR] [--resume] [--plot budgets.png] [--json]``

A one-axis study (:mod:`netdesign.study.budgets`): with ``--out`` the rows are Parquet and a
rerun skips finished budgets. A budget whose design fails is a row with its status; the
exit status is then 1 (after the full table).
"""

from __future__ import annotations

import argparse
import sys

from netdesign.cli.common import write_output
from netdesign.cli.design import check_candidates, design_options, header_name
from netdesign.cli.study import add_engine_options, connect, sigterm_as_interrupt

__all__ = ["format_budgets", "register"]


def _budget_list(text: str) -> list[float]:
    from risk_core import InvalidParameterError
    from risk_core._validation import parse_number

    out = []
    for item in text.split(","):
        try:
            value = parse_number(item, "--budgets")
        except InvalidParameterError:
            raise argparse.ArgumentTypeError(f"--budgets must be comma-separated positive numbers, got {item!r} "
                                             f"in {text!r}") from None
        if not (value > 0 and value != float("inf")):
            raise argparse.ArgumentTypeError(f"--budgets must be comma-separated positive numbers, got {item!r}")
        out.append(value)
    return out


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``budgets`` to the ``netdesign`` sub-command parser."""
    from netdesign.cli.common import _count, _number, add_platoon_options, nonnegative

    p = sub.add_parser("budgets", help="compare the risk-minimal, lambda_2-max and uniform designs across budgets",
                       description="For each budget: the risk-minimal design (sigma_max, its certified lower bound "
                       "and gap, worst EVaR), the certified max-lambda_2 design (lambda_2, lambda_n, edges used, "
                       "EVaR bounds, worst EVaR, minimal spacing; the SDP compiled once) and uniform weights, side "
                       "by side. Runs as a one-axis study: --workers, --scheduler, --out and --resume as for "
                       "'netdesign study'.")
    add_platoon_options(p, graph=False)
    p.add_argument("--budgets", type=_budget_list, metavar="B1,B2,...",
                   help="comma-separated budgets (default: the problem's design.budgets)")
    design_options(p)
    p.add_argument("--spacing-target", type=nonnegative("--spacing-target"), default=0.0,
                   help="EVaR target delta of the minimal-spacing column (default 0)")
    p.add_argument("--objectives", type=_objectives, default=("risk", "lambda2", "uniform"),
                   metavar="risk,lambda2,uniform", help="designs to compare (default all three; lambda2 required)")
    p.add_argument("--random-starts", type=_count("--random-starts", 0), metavar="K",
                   help="seeded random starts of the risk-minimal design (default 3)")
    p.add_argument("--resilient", type=_number("--resilient"), metavar="1",
                   help="also the resilient (N-1) design of every budget: its sigma_max after the worst single "
                   "link failure (exact), certified bound and gap, the price of resilience and the risk-minimal "
                   "design's own worst failure (in-process after the study; with --out stored in DIR/resilient.parquet "
                   "and reused by a rerun); only 1")
    add_engine_options(p, default_workers="1, in-process")
    p.add_argument("--out", metavar="DIR", help="also write the rows as Parquet in DIR (study.toml, manifest.json); "
                   "a rerun skips finished budgets")
    p.add_argument("--plot", metavar="FILE.png", help="plot the comparison")
    p.set_defaults(func=cmd_budgets)


def _objectives(text: str) -> tuple[str, ...]:
    items = tuple(x.strip() for x in text.split(","))
    allowed = ("risk", "lambda2", "uniform")
    if not items or any(x not in allowed for x in items) or "lambda2" not in items:
        raise argparse.ArgumentTypeError(f"--objectives must be a comma-separated subset of {','.join(allowed)} "
                                         f"containing lambda2, got {text!r}")
    return items


def cmd_budgets(args: argparse.Namespace) -> int:
    import risk_core as rc
    from netdesign.cli.common import _emit, resolve_problem
    from netdesign.cli.limits import check_budgets_scale, check_risk_design_budgets
    from netdesign.design.from_problem import problem_settings
    from netdesign.design.spec import make_spec
    from netdesign.study.budgets import compare_budgets

    problem = resolve_problem(args)
    check_candidates(args)
    if args.random_starts is not None and "risk" not in args.objectives:
        raise rc.InvalidParameterError("--random-starts applies to the risk-minimal design, which --objectives "
                                       f"{','.join(args.objectives)} leaves out: add risk or remove --random-starts")
    if args.resilient is not None and args.resilient != 1:
        raise rc.InvalidParameterError(f"--resilient must be 1 (every single link failure), got {args.resilient:g}")
    if args.resilient is not None and "risk" not in args.objectives:
        raise rc.InvalidParameterError("--resilient 1 compares with the risk-minimal design, which --objectives "
                                       f"{','.join(args.objectives)} leaves out: add risk")
    budgets = args.budgets or problem.design.get("budgets")
    if not budgets:
        raise rc.InvalidParameterError("--budgets is required (the problem file has no design.budgets), "
                                       "e.g. --budgets 10,20,40,80")
    s = problem_settings(problem, candidates=args.candidates, ceiling=args.ceiling, solver=args.solver,
                         min_weight=args.min_weight, max_weight=args.max_weight)
    check_budgets_scale("--budgets" if args.budgets else "design.budgets", [float(b) for b in budgets],
                        s["candidates"], s["params"])
    spec = make_spec(s["candidates"], params=s["params"], ceiling=s["ceiling"] or "stability",
                     min_weight=s["min_weight"], max_weight=s["max_weight"], fixed=s["fixed"])
    if "risk" in args.objectives:
        check_risk_design_budgets("--budgets" if args.budgets else "design.budgets", [float(b) for b in budgets], spec)
    sigterm_as_interrupt()
    client = connect(args.scheduler) if args.scheduler else None
    try:
        cmp = compare_budgets(None, budgets, spec=spec, solver=s["solver"], spacing_target=args.spacing_target,
                              objectives=args.objectives, workers=args.workers or 1, client=client, out=args.out,
                              resume=args.resume, random_starts=3 if args.random_starts is None else args.random_starts,
                              resilient=1 if args.resilient is not None else 0)
    finally:
        if client is not None:
            client.close()
    if args.plot is not None:
        write_output(args.plot, "--plot", cmp.plot)
    _emit({"problem": problem.name, **cmp.to_dict()}, args, format_budgets(cmp, header_name(problem, args)))
    bad = [(r.budget, what, status) for r in cmp.rows for what, status in
           (("risk-minimal", r.risk_status), ("lambda_2-max", r.status), ("uniform", r.uniform_status),
            ("resilient", r.resilient_status))
           if status is not None and status not in _GOOD]
    if bad:
        sys.stderr.write(f"netdesign: solver error: {len(bad)} design(s) not certified: "
                         f"{', '.join(f'budget {b:g} {what} design {st}' for b, what, st in bad)}\n")
        return 1
    return 0


#: Statuses of a budget's designs that need no warning (the risk design's statuses are netdesign.minimize_risk's).
_GOOD = ("optimal", "evaluated", "certified", "local")


def format_budgets(cmp, name: str = "") -> str:
    """Readable tables of a :class:`netdesign.BudgetComparison`: the three designs side by side,
    then the lambda_2 design's certificate columns."""
    from netdesign.cli.common import _params_line, num, table

    def f(x) -> str:
        return "-" if x is None else num(float(x))

    spec = cmp.spec
    objs = cmp.objectives
    head, rows = ["budget"], [[r.budget] for r in cmp.rows]
    if "risk" in objs:
        head += ["sigma risk", "sigma lower", "gap", "EVaR risk"]
        for out, r in zip(rows, cmp.rows):
            out += [f(r.risk_sigma_max), f(r.risk_sigma_lower), f(r.risk_gap), f(r.risk_worst_evar)]
    head += ["sigma lambda2", "EVaR lambda2"]
    for out, r in zip(rows, cmp.rows):
        out += [f(r.sigma_max), f(r.worst_evar)]
    if "uniform" in objs:
        head += ["sigma uniform", "EVaR uniform"]
        for out, r in zip(rows, cmp.rows):
            out += [f(r.uniform_sigma_max), f(r.uniform_worst_evar)]
    head += ["status"]
    for out, r in zip(rows, cmp.rows):
        out.append("/".join(st for st in (r.risk_status, r.status, r.uniform_status) if st is not None))
    detail = [[r.budget, f(r.lambda2), f(r.lambda_max), "-" if r.edges_used is None else str(r.edges_used),
               (f(r.evar_upper) if r.theorem_valid else f(r.spectrum_upper) + "*") if r.theorem_valid is not None
               else "-", f(r.evar_lower) if r.theorem_valid else "-", f(r.worst_evar), f(r.d_min),
               f(r.risk_d_min) if "risk" in objs else "-", r.status] for r in cmp.rows]
    what = {"risk": "risk-minimal", "lambda2": "lambda_2-max", "uniform": "uniform"}
    lines = [
        (f"budget comparison{f' ({name})' if name else ''}: {', '.join(what[o] for o in objs)} designs on "
         f"candidates {spec.label}"),
        _params_line(spec.params),
        f"ceiling: lambda_n <= {num(spec.ceiling)} ({spec.ceiling_mode})",
        "",
        table(head, rows),
        "",
        ("sigma = max_j sigma_j (exact, from the weights); sigma lower = certified lower bound on the optimal "
         "sigma over all feasible weights, gap = 1 - lower/sigma; EVaR = worst-pair EVaR (exact). Status: "
         + "/".join(o for o in ("risk", "lambda2", "uniform") if o in objs) + "."),
        "",
        "lambda_2-max design (certified):",
        table(["budget", "lambda_2 (max)", "lambda_n", "edges", "EVaR upper", "EVaR lower", "worst EVaR",
               f"d_min(EVaR<={num(cmp.spacing_target)})", "d_min risk", "status"], detail),
        "",
        ("EVaR upper/lower: Theorem 2 (corrected) from lambda_2 and lambda_n; * = lambda_n above the monotone "
         "ceiling, so the always-valid spectrum bound is shown and no lower bound."),
    ]
    if cmp.resilient:
        lines += ["", "resilient (N-1) design: the worst pair's sigma over no failure and every single link failure:",
                  table(["budget", "sigma after failure", "lower bound", "gap", "sigma (no failure)",
                         "price of resilience", "risk-min after failure", "status"],
                        [[r.budget, f(r.resilient_sigma_after_failure), f(r.resilient_lower), f(r.resilient_gap),
                          f(r.resilient_sigma_max), f(r.price_of_resilience), f(r.risk_sigma_after_failure),
                          r.resilient_status or "-"] for r in cmp.rows]),
                  "",
                  ("sigma after failure: max over every single link failure (exact, each recomputed); price of "
                   "resilience = its sigma without failure / the risk-minimal design's; risk-min after failure = "
                   "the risk-minimal design's sigma after its own worst failure (exact).")]
    lines += [f"budget {r.budget:g}: {r.message}" for r in cmp.rows if r.message]
    lines.append(f"total {cmp.seconds:.2f} s")
    return "\n".join(lines)
