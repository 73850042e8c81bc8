"""The ``design`` sub-command of the ``netdesign`` command line.

``netdesign design [PROBLEM] [--objective risk|lambda2] [--risk-objective worst|mean]
[--candidates SPEC] [--budget B | --target-lambda2 X | --target-risk DELTA]
[--spacing-target DELTA] [--ceiling stability|monotone|VALUE] [--solver clarabel|scs]
[platoon options] [--out weights.csv] [--plot design.png] [--json]``

Without a problem file it uses the paper's case study (``problems/data/paper_case_study.toml``).
``--objective risk`` (the default) minimises the exact worst-pair sigma (or the total
variance) and reports a certified lower bound and the gap; ``--objective lambda2`` is the
certified lambda_2 SDP of the paper. ``--target-lambda2`` is always a lambda_2 goal.
Exit status: 0 for a design certified ``optimal`` (lambda2) or a ``certified``/``local``
risk design; 1 for an infeasible problem, a failed solve or a design that is only
``inaccurate``/``unconverged`` (it is still printed); 2 for invalid input.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from netdesign.cli.common import add_long_run_options, num, weight_lines, write_output
from netdesign.cli.robust_text import label_robust_ceiling, robust_line

__all__ = ["design_options", "format_design", "format_risk_design", "register"]

_REMEDY = "or a design with smaller sigma (a larger budget)"


def _ceiling(text: str) -> str | float:
    if text in ("stability", "monotone"):
        return text
    import risk_core as rc

    try:
        value = rc._validation.parse_number(text, "--ceiling")
    except rc.InvalidParameterError:
        raise argparse.ArgumentTypeError(f"--ceiling must be 'stability', 'monotone' or a positive number, "
                                         f"got {text!r}") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(
            f"--ceiling must be 'stability', 'monotone' or a positive number, got {text!r}")
    return value


def design_options(p: argparse.ArgumentParser) -> None:
    """``--candidates``, ``--ceiling``, ``--min-weight``, ``--max-weight`` and ``--solver`` (``design`` and ``budgets``)."""
    from netdesign.cli.common import nonnegative, positive

    p.add_argument("--candidates", metavar="SPEC", help="candidate edges: complete:N, band:N:R, "
                   "geometric:N:D:SEED, communities:N:B:SEED, ... or a "
                   "CSV edge list (default: the problem's, else the complete graph)")
    p.add_argument("--ceiling", type=_ceiling, metavar="stability|monotone|VALUE",
                   help="eigenvalue ceiling L(w) <= ceiling I (default: the problem's, else 'stability': the stability "
                   "ceiling minus 0.1%%; 'monotone': Theorem 2's bounds hold)")
    p.add_argument("--min-weight", type=nonnegative("--min-weight"),
                   help="lower bound on every candidate weight (default 0)")
    p.add_argument("--max-weight", type=positive("--max-weight"),
                   help="upper bound on every candidate weight (default none)")
    p.add_argument("--solver", choices=("clarabel", "scs"),
                   help="SDP solver (default: clarabel up to 40 vehicles, scs above); the other is tried if needed")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``design`` to the ``netdesign`` sub-command parser."""
    from netdesign.cli.common import _count, _number, add_platoon_options, nonnegative, positive

    p = sub.add_parser("design", help="risk-minimal edge weights (or lambda_2-max), or the minimum budget for a "
                       "target", description="Minimise the exact worst-pair collision risk (default) or maximise "
                       "lambda_2 under a budget and an eigenvalue ceiling, or find the minimum budget for a target; "
                       "every number is re-evaluated independently of the optimiser, with a certified bound and gap.")
    add_platoon_options(p, graph=False)
    p.add_argument("--objective", choices=("risk", "lambda2"),
                   help="risk (default): minimise the exact worst-pair risk; lambda2: maximise lambda_2 (the "
                   "paper's proxy, a certified SDP); --target-lambda2 implies lambda2")
    p.add_argument("--risk-objective", choices=("worst", "mean"),
                   help="with --objective risk: minimise max_j sigma_j (worst, default; minimises VaR, CVaR and "
                   "EVaR of the worst pair at once) or sum_j sigma_j^2 (mean)")
    goal = p.add_mutually_exclusive_group()
    goal.add_argument("--budget", type=positive("--budget"),
                      help="the budget sum(w) <= B (default: the problem's)")
    goal.add_argument("--target-lambda2", type=positive("--target-lambda2"),
                      help="minimise the budget subject to lambda_2 >= X (lambda_2 SDP)")
    goal.add_argument("--target-risk", type=nonnegative("--target-risk"),
                      help="risk: the smallest budget whose design has exact worst-pair EVaR <= DELTA (bisection, "
                      "certified bracket); lambda2: the budget for Theorem 2's EVaR bound <= DELTA (monotone ceiling)")
    p.add_argument("--spacing-target", type=nonnegative("--spacing-target"), metavar="DELTA",
                   help="also report d_min, the smallest spacing with worst-pair EVaR <= DELTA for the design")
    p.add_argument("--random-starts", type=_count("--random-starts", 0), metavar="N",
                   help="risk objective: seeded random starts besides the lambda_2 and uniform ones (default 3; "
                   "0 for each design of a --target-risk bisection)")
    p.add_argument("--seed", type=_count("--seed", 0), help="risk objective: seed of the random starts (default 0)")
    design_options(p)
    p.add_argument("--min-delay-margin", type=_number("--min-delay-margin"), metavar="T",
                   help="the design stays stable for every delay tau < T (ceiling lambda_bar(beta, T), combined with "
                   "--ceiling: the smaller binds)")
    p.add_argument("--weight-error", type=_number("--weight-error"), metavar="RHO",
                   help="the ceiling holds for weight errors |delta_e| <= RHO in [0, 1): (1 + RHO) lambda_n <= ceiling")
    p.add_argument("--resilient", type=_number("--resilient"), metavar="1",
                   help="risk objective: the design that minimises the worst pair's sigma over no failure and every "
                   "single link failure (N-1), with a certified lower bound and the price of resilience; only 1")
    p.add_argument("--out", metavar="FILE.csv", help="write the designed weights as an edge list u,v,weight "
                   "(missing directories are created)")
    p.add_argument("--plot", metavar="FILE.png", help="draw the designed network and its spectrum (missing "
                   "directories are created; the extension chooses the format: .png, .pdf, .svg, ...)")
    add_long_run_options(p)
    p.set_defaults(func=cmd_design)



def header_name(problem, args: argparse.Namespace) -> str:
    """What the report's header names: the problem, or only its parameters when ``--candidates`` replaces its network."""
    return problem.name if args.candidates is None else f"parameters of {problem.name}"


def check_candidates(args: argparse.Namespace) -> None:
    """``--candidates ''`` is an error (it used to fall back to the complete graph without a word)."""
    import risk_core as rc

    if args.candidates is not None and not args.candidates.strip():
        raise rc.InvalidParameterError(f"--candidates must not be empty; {rc.graphs._SPEC_HELP} (leave the option out "
                                       "for the problem's candidates, else the complete graph)")


def _max_random_starts() -> int:
    from netdesign.design.riskmin.starts import MAX_RANDOM_STARTS

    return MAX_RANDOM_STARTS


def check_design_options(args: argparse.Namespace, objective: str) -> None:
    """Refuse options that the chosen objective would ignore, naming them."""
    import risk_core as rc

    check_candidates(args)  # (the output paths were checked before any work: common.check_outputs)
    if objective == "lambda2":
        given = [name for name, value in (("--risk-objective", args.risk_objective), ("--random-starts",
                 args.random_starts), ("--seed", args.seed)) if value is not None]
        if given:
            raise rc.InvalidParameterError(f"{', '.join(given)} {'applies' if len(given) == 1 else 'apply'} to "
                                           "--objective risk only; the lambda_2 SDP has no such option: remove "
                                           f"{'it' if len(given) == 1 else 'them'} or use --objective risk")
    elif args.random_starts is not None and args.random_starts > _max_random_starts():
        raise rc.InvalidParameterError(f"--random-starts must be at most {_max_random_starts()} (each start costs a "
                                       f"warm-up of the risk design), got {args.random_starts}")
    elif args.target_risk is not None and args.risk_objective == "mean":
        raise rc.InvalidParameterError("--risk-objective mean with --target-risk: the target bounds the worst pair's "
                                       "EVaR, so the budget search minimises the worst pair (drop --risk-objective)")
    if objective == "risk" and args.seed is not None and getattr(args, "resilient", None) is None:
        starts = args.random_starts if args.random_starts is not None else (0 if args.target_risk is not None else 3)
        if starts == 0:  # before: accepted and ignored (the resilient design's own starts do use it)
            default = " (the default with --target-risk)" if args.random_starts is None else ""
            raise rc.InvalidParameterError(f"--seed {args.seed} seeds the random starts, and there are none: "
                                           f"--random-starts 0{default}; add --random-starts N or remove --seed")


def cmd_design(args: argparse.Namespace) -> int:
    import risk_core as rc
    from netdesign.cli.common import _emit, resolve_problem
    from netdesign.cli.limits import check_design_goal
    from netdesign.design.from_problem import design_from_problem

    problem = resolve_problem(args)
    goals = ("budget", "target_lambda2", "target_risk")
    if all(getattr(args, k) is None for k in goals) and not any(k in problem.design for k in goals):
        # before: the library's 'give a budget, a target_lambda2 or a target_risk' (keywords, not options)
        raise rc.InvalidParameterError(f"problem {problem.name!r} has no design goal: give --budget B, --target-risk "
                                       "DELTA or --target-lambda2 X (or design.budget, design.target_risk or "
                                       "design.target_lambda2 in the problem file)")
    objective = args.objective or ("lambda2" if args.target_lambda2 is not None else "risk")
    if objective == "risk" and args.target_lambda2 is not None:
        raise rc.InvalidParameterError("--target-lambda2 is a lambda_2 goal: use it with --objective lambda2 "
                                       "(or give --budget / --target-risk for the risk objective)")
    check_design_options(args, objective)
    check_design_goal(problem, args)
    if args.spacing_target is not None and args.spacing_target < 0:
        raise rc.InvalidParameterError(f"--spacing-target must be >= 0, got {args.spacing_target:g}")
    robust = _robust_ceiling(args, problem, objective)
    if args.resilient is not None:
        from netdesign.cli.resilient import check_resilient_options, cmd_resilient

        check_resilient_options(args, objective)
        return cmd_resilient(args, problem, robust, header_name(problem, args))
    ceiling = args.ceiling if robust is None else robust.value
    spec = _check_run_time(args, problem, objective, ceiling)  # the design's spec, built once (or None)
    result = design_from_problem(problem, candidates=args.candidates if spec is None else spec, budget=args.budget,
                                 target_lambda2=args.target_lambda2, target_risk=args.target_risk,
                                 ceiling=ceiling,
                                 solver=args.solver, min_weight=args.min_weight,
                                 max_weight=args.max_weight, objective=objective,
                                 risk_objective=args.risk_objective or "worst", random_starts=args.random_starts,
                                 seed=args.seed or 0)
    search = None
    if hasattr(result, "probes"):  # RiskBudgetResult: the design at the upper end of the bracket
        search, result = result, result.design
    d_min = None
    if args.spacing_target is not None:
        p = result.spec.params
        d_min = rc.minimal_spacing(result.risk.sigma, target=args.spacing_target, eps=p.eps, c=p.c).d_min
    if args.out is not None:
        write_output(args.out, "--out", lambda path: rc.write_edge_csv(result.graph, path))
    if args.plot is not None:
        from netdesign.plots import plot_design  # matplotlib: only when a figure is asked for

        write_output(args.plot, "--plot", lambda path: plot_design(result, path))
    data = {"problem": problem.name, **result.to_dict()}
    if objective == "lambda2":
        data.update({"objective": "lambda2", "sigma_max": float(np.max(result.risk.sigma)),
                     "sigma_lower_bound": None, "kkt_residual": None})
    if search is not None:
        data["budget_search"] = search.to_dict()
    data["d_min"] = d_min
    data["spacing_target"] = args.spacing_target
    margin = rc.report_delay_margin(result.risk)
    data["delay_margin"] = margin.to_dict()
    data["ceiling_constraints"] = None if robust is None else robust.to_dict()
    text = format_design(result, header_name(problem, args)) if objective == "lambda2" else format_risk_design(
        result, header_name(problem, args), search)
    text = label_robust_ceiling(text, robust) + "\n" + margin.describe() + robust_line(robust)
    if d_min is not None:
        text += (f"\nd_min = {num(d_min)}: the smallest spacing d with worst-pair EVaR <= {num(args.spacing_target)} "
                 "for this design (exact, from sigma_max)")
    _emit(data, args, text)
    if objective == "lambda2" and result.status != "optimal":
        failed = "; ".join(f"{c.name}: {c.detail}" for c in result.certificate.failed())
        sys.stderr.write(f"netdesign: solver error: the design is only {result.status} ({failed}); "
                         "try the other --solver, fewer vehicles or candidate edges, or use the design with its "
                         "certified gap\n")
        return 1
    if objective == "risk" and result.status not in ("certified", "local"):
        sys.stderr.write(f"netdesign: solver error: the risk design is only {result.status} (KKT residual "
                         f"{result.kkt_residual:.2g}); try --random-starts, or use it with its reported values\n")
        return 1
    return 0


def _check_run_time(args: argparse.Namespace, problem, objective: str, ceiling):
    """Refuse a design estimated beyond the long-run limit (``--yes``, ``--time-limit``), before it starts.

    Only a budget goal has an estimate (a target's bisection solves an unknown number of designs).
    Returns the design's spec that the estimate was made on, for the design to use (None when there
    is no estimate: the design then builds it).
    """
    from netdesign.cli.common import run_time_limit
    from netdesign.design.from_problem import budget_spec
    from risk_core._validation import check_run_time

    limit = run_time_limit(args)
    budget_goal = args.budget is not None or (args.target_lambda2 is None and args.target_risk is None
                                              and "budget" in problem.design)
    if limit is None or not budget_goal:
        return None
    spec = budget_spec(problem, candidates=args.candidates, ceiling=ceiling, min_weight=args.min_weight,
                       max_weight=args.max_weight)
    if objective == "risk":
        from netdesign.design.riskmin.starts import estimate_risk_seconds

        seconds = estimate_risk_seconds(spec, 3 if args.random_starts is None else args.random_starts)
    else:
        from netdesign.design.lambda2.designer import choose_formulation, estimate_seconds

        seconds = estimate_seconds(spec, choose_formulation(spec))
    check_run_time("design", seconds, limit)
    return spec


def _robust_ceiling(args: argparse.Namespace, problem, objective: str):
    """The ceiling for ``--min-delay-margin`` / ``--weight-error`` (None when neither is given)."""
    if args.min_delay_margin is None and args.weight_error is None:
        return None
    import risk_core as rc
    from netdesign.design.spec import robust_ceiling

    if args.min_delay_margin is not None and args.min_delay_margin <= 0:
        raise rc.InvalidParameterError(
            f"--min-delay-margin must be a positive delay, got {args.min_delay_margin:g}")
    rho = 0.0 if args.weight_error is None else rc.weight_errors.check_rho(args.weight_error, "--weight-error")
    default = "monotone" if objective == "lambda2" and args.target_risk is not None else "stability"
    base = args.ceiling if args.ceiling is not None else problem.design.get("ceiling", default)
    return robust_ceiling(base, problem.params, min_delay_margin=args.min_delay_margin, weight_error=rho)


def format_risk_design(result, name: str = "", search=None) -> str:
    """Readable report of a :class:`netdesign.RiskDesignResult` (and of the budget search that found it)."""
    from netdesign.cli.common import _NAMES, _params_line, format_risk, table
    from netdesign.design.riskmin.minimize import CERTIFIED_GAP, KKT_TOL

    spec = result.spec
    what = "max_j sigma_j (worst pair)" if result.objective == "worst" else "sum_j sigma_j^2 (all pairs)"
    goal = (f"minimise {what} with budget {num(result.budget)}" if search is None else
            f"smallest budget with exact worst-pair {_NAMES.get(search.measure, search.measure)} <= {num(search.target_risk)} "
            f"(sigma_max <= {num(search.sigma_target)})")
    status = {"certified": f"certified: within {100 * CERTIFIED_GAP:g} % of the global optimum (certified lower bound)",
              "local": "local optimum (KKT point); NOT proven optimal"
              + ("" if result.gap is None else f": gap {100 * result.gap:.3g} % to the certified lower bound"),
              "unconverged": "unconverged: the best point found, KKT residual above tolerance"}.get(result.status,
                                                                                                 result.status)
    lines = [
        f"risk design{f' ({name})' if name else ''}: {goal}",
        f"candidates {spec.label}: {spec.m} free edges"
        + (f", {spec.fixed_edges.shape[0]} fixed" if spec.fixed_edges.size else ""),
        _params_line(spec.params),
        f"ceiling: lambda_n <= {num(spec.ceiling)} ({spec.ceiling_mode})",
        f"status: {status}  ({result.seconds:.2f} s)",
        f"sigma_max = {num(result.sigma_max, 10)}  (exact: every sigma_j re-evaluated by risk_core from the weights)",
    ]
    if result.objective == "mean":
        lines.append(f"sum_j sigma_j^2 = {num(result.objective_value, 10)} (exact)")
    if result.objective_lower_bound is not None:
        which = "sigma_max" if result.objective == "worst" else "sum_j sigma_j^2"
        lines.append(f"certified lower bound on the optimal {which} over all feasible weights: "
                     f"{num(result.objective_lower_bound, 10)}  (gap {100 * result.gap:.3g} %)")
    else:
        reason = (result.bound or {}).get("message", "not computed")
        what = "a local optimum" if result.status == "local" else f"{result.status}, not a proven local optimum"
        lines.append(f"certified lower bound: none ({reason}); the design is {what}, without a gap")
    lines.append(f"KKT residual {result.kkt_residual:.2g} (relative; at most {KKT_TOL:g} certifies a local optimum)"
                 if result.kkt_residual is not None else "KKT residual: none")
    lines.append(f"worst-pair EVaR = {num(result.risk.worst('evar'))}, CVaR = {num(result.risk.worst('cvar'))}, "
                 f"VaR = {num(result.risk.worst('var'))} (exact); lambda_2 = {num(result.lambda2)}, lambda_n = "
                 f"{num(result.lambda_max)}; budget used {num(result.budget_used, 10)} of {num(result.budget, 10)}; "
                 f"{result.graph.edges.shape[0]} edges used")
    if search is not None:
        lo = "none proven" if search.budget_lower_bound is None else num(search.budget_lower_bound, 8)
        lines.append(f"budget bracket: proven insufficient <= {lo} < minimum budget <= {num(search.budget, 8)} "
                     f"(achieved by this design; {len(search.probes)} budgets tried)")
    if result.starts:
        rows = [[s.name, "-" if s.start_sigma_max is None else s.start_sigma_max,
                 "-" if s.sigma_max is None else s.sigma_max, s.iterations, f"{s.seconds:.2f}"] for s in result.starts]
        lines += ["", "starts (exact sigma_max before and after the local search):",
                  table(["start", "sigma_max start", "sigma_max end", "iterations", "seconds"], rows)]
    lines += ["", *weight_lines(result.edge_list())]
    lines += ["", format_risk(result.risk, f"designed on {spec.label}", remedy=_REMEDY)]
    return "\n".join(lines)


def format_design(result, name: str = "") -> str:
    """Readable report of a :class:`netdesign.DesignResult`."""
    from netdesign.cli.common import _params_line, format_risk, num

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
                     f"{num(result.budget, 10)}; "
                     f"{c.edges_used} edges used")
    else:
        lines.append(f"budget = {num(c.budget_used, 10)}; certified lower bound on the minimum "
                     f"{num(c.budget_lower_bound, 10) if c.budget_lower_bound is not None else 'none'} "
                     f"(relative gap {c.gap:.2g})")
        lines.append(f"lambda_2 = {num(c.lambda2, 10)} (target {num(result.target_lambda2, 10)}), lambda_n = "
                     f"{num(c.lambda_max, 10)}; {c.edges_used} edges used")
    for chk in c.failed():
        lines.append(f"FAILED check {chk.name}: {chk.detail}")
    lines += ["", *weight_lines(result.edge_list())]
    lines += ["", format_risk(c.risk, f"designed on {spec.label}", remedy=_REMEDY)]
    return "\n".join(lines)
