"""``netdesign design --resilient 1``: the design that survives any single link failure, and its report.

Exit status as for ``netdesign design``: 0 for a ``certified`` or ``local`` design, 1 for an infeasible
problem (a candidate link is a bridge) or an ``unconverged`` design, 2 for invalid input (``--resilient``
other than 1, options the resilient design does not take).
"""

from __future__ import annotations

import argparse
import sys

from netdesign.cli.common import num

__all__ = ["check_resilient_options", "cmd_resilient", "format_resilient_design"]

_FAILURE_ROWS = 10


def check_resilient_options(args: argparse.Namespace, objective: str) -> None:
    """``--resilient`` must be 1 and comes with ``--objective risk``, a budget and the worst-pair objective."""
    import risk_core as rc

    value = args.resilient
    if value != 1:
        raise rc.InvalidParameterError(f"--resilient must be 1 (every single link failure), got {num(value)}")
    clashes = [name for name, given in (("--objective lambda2", objective == "lambda2"),
                                        ("--target-lambda2", args.target_lambda2 is not None),
                                        ("--target-risk", args.target_risk is not None),
                                        ("--risk-objective mean", args.risk_objective == "mean"),
                                        ("--random-starts", args.random_starts is not None),
                                        ("--plot", args.plot is not None)) if given]
    if clashes:
        raise rc.InvalidParameterError(f"--resilient 1 designs for a budget with the worst-pair objective and its own "
                                       f"starts; it does not take {', '.join(clashes)}")


def cmd_resilient(args: argparse.Namespace, problem, robust, name: str) -> int:
    """Run the resilient design of ``problem`` with the command-line overrides and print its report."""
    import risk_core as rc
    from netdesign.cli.common import _emit, write_output
    from netdesign.design.from_problem import problem_settings
    from netdesign.design.resilient import minimize_resilient_risk

    settings = problem_settings(problem, candidates=args.candidates, ceiling=args.ceiling, solver=args.solver,
                                min_weight=args.min_weight, max_weight=args.max_weight)
    budget = args.budget if args.budget is not None else problem.design.get("budget")
    if budget is None:
        raise rc.InvalidParameterError(f"--resilient 1 needs a budget: give --budget B (problem {problem.name!r} "
                                       "has none)")
    ceiling = robust.value if robust is not None else (settings["ceiling"] or "stability")
    spec = _gate(args, settings, ceiling, budget)
    result = minimize_resilient_risk(spec, budget=budget, solver=settings["solver"], seed=args.seed or 0)
    if args.out is not None:
        write_output(args.out, "--out", lambda path: rc.write_edge_csv(result.graph, path))
    margin = rc.report_delay_margin(result.risk)
    data = {"problem": problem.name, **result.to_dict(), "delay_margin": margin.to_dict(),
            "ceiling_constraints": None if robust is None else robust.to_dict()}
    from netdesign.cli.robust_text import label_robust_ceiling, robust_line

    text = label_robust_ceiling(format_resilient_design(result, name), robust)  # the text says what the JSON says
    _emit(data, args, text + "\n" + margin.describe() + robust_line(robust))
    if result.status == "unconverged":
        sys.stderr.write(f"netdesign: solver error: the resilient design is unconverged ({result.message}); "
                         "use it with its reported (exact) values\n")
        return 1
    return 0


def _gate(args: argparse.Namespace, settings: dict, ceiling, budget: float):
    """The spec, after the run-time estimate passed the long-run rule (``--yes``, ``--time-limit``)."""
    from netdesign.cli.common import run_time_limit
    from netdesign.design.resilient.design import estimate_resilient_seconds
    from netdesign.design.riskmin.result import check_budget
    from netdesign.design.spec import make_spec
    from risk_core._validation import check_run_time, duration_text

    spec = make_spec(settings["candidates"], params=settings["params"], ceiling=ceiling,
                     min_weight=settings["min_weight"], max_weight=settings["max_weight"], fixed=settings["fixed"])
    seconds = estimate_resilient_seconds(spec, check_budget(spec, budget))
    check_run_time("design --resilient 1", seconds, run_time_limit(args))
    if seconds >= 10:
        sys.stderr.write(f"netdesign: resilient design of {spec.n} vehicles, {spec.m} candidate links "
                         f"({spec.m + 1} scenarios): estimated run time {duration_text(seconds)}\n")
    return spec


def _failure_text(f) -> str:
    pair = "" if f.worst_pair is None else f", pair {f.worst_pair}"
    return f"link {f.edge[0]}-{f.edge[1]}{pair}"


def format_resilient_design(result, name: str = "") -> str:
    """Readable report of a :class:`netdesign.design.resilient.ResilientDesignResult`."""
    from netdesign.cli.common import _params_line, table, weight_lines
    from netdesign.design.riskmin.result import CERTIFIED_GAP

    spec = result.spec
    gap = "" if result.gap is None else f": gap {100 * result.gap:.3g} % to the certified lower bound"
    status = {"certified": f"certified: within {100 * CERTIFIED_GAP:g} % of the global optimum (certified lower bound)",
              "local": "local optimum of the resilient objective; NOT proven optimal" + gap,
              "unconverged": "unconverged: the engine's value disagrees with the exact recomputation"}[result.status]
    rm, rmw = result.riskmin, result.riskmin_worst_failure
    lines = [
        f"resilient design{f' ({name})' if name else ''}: minimise the worst pair's sigma over no failure and every "
        f"single link failure, budget {num(result.budget)}",
        f"candidates {spec.label}: {spec.m} free edges"
        + (f", {spec.fixed_edges.shape[0]} fixed" if spec.fixed_edges.size else "")
        + f"; {1 + spec.m + int((spec.fixed_weights > 0).sum())} scenarios (no failure, each link failing)",
        _params_line(spec.params),
        f"ceiling: lambda_n <= {num(spec.ceiling)} ({spec.ceiling_mode}), on the network without failure",
        f"status: {status}  ({result.seconds:.2f} s)",
        f"sigma_max = {num(result.sigma_max, 10)}  (no failure; exact)",
        f"sigma_max_after_failure = {num(result.sigma_max_after_failure, 10)}  (worst single failure: "
        f"{_failure_text(result.worst_failure)}; exact: every failure recomputed from scratch)",
    ]
    if result.lower_bound is not None and result.lower_bound.status == "certified":
        lines.append("certified lower bound on the optimal worst over all scenarios: "
                     f"{num(result.lower_bound.value, 10)}  (gap {100 * result.gap:.3g} %)")
    else:
        lines.append("certified lower bound: none")
    lines += [
        f"price of resilience = {num(result.price_of_resilience)}: sigma_max {num(result.sigma_max)} against "
        f"{num(rm.sigma_max)} for the risk-minimal design at the same budget (a local optimum)",
        f"the risk-minimal design after its worst failure ({_failure_text(rmw)}): sigma_max {num(rmw.sigma_max)}"
        + (f" ({rmw.note})" if rmw.note else ""),
        f"worst-pair EVaR = {num(result.risk.worst('evar'))} without failure, {num(result.worst_failure.evar_max)} "
        f"after the worst failure (exact); lambda_2 = {num(result.lambda2)}, lambda_n = {num(result.lambda_max)}; "
        f"{result.graph.edges.shape[0]} edges used",
        "",
        "most critical links of the resilient design (sigma_max after the link fails; "
        f"{len(result.contingency.failures)} in all):",
        table(["link", "weight", "sigma_max", "EVaR", "worst pair"],
              [[f"{f.edge[0]}-{f.edge[1]}", f.weight, f.sigma_max, f.evar_max, "-" if f.worst_pair is None
                else str(f.worst_pair)] for f in result.contingency.failures[:_FAILURE_ROWS]]),
        "",
        *weight_lines(result.edge_list()),
    ]
    return "\n".join(lines)
