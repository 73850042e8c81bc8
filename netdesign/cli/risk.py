"""``netdesign risk``, ``netdesign spacing`` and ``netdesign stability``: the risk core on the command line."""

from __future__ import annotations

import argparse
from dataclasses import asdict

import risk_core as rc
from netdesign.cli.common import (
    _NAMES,
    _count,
    _emit,
    _number,
    _params_line,
    add_long_run_options,
    add_platoon_options,
    build_graph,
    estimate_gate,
    format_risk,
    graph_option,
    graph_spec,
    nonnegative,
    num,
    resolve_problem,
    table,
)
from risk_core.delay_integral import _SMALL_S2


def cmd_risk(args: argparse.Namespace) -> int:
    problem = resolve_problem(args)
    spec = graph_spec(problem, args)
    failures = _failures_option(args.failures)
    rho = None if args.weight_error is None else rc.weight_errors.check_rho(args.weight_error, "--weight-error")
    if args.weight_draws == 1:
        raise rc.InvalidParameterError("--weight-draws must be 0 (none) or at least 2 (a Monte Carlo interval needs "
                                       "two draws), got 1")
    if args.weight_draws and rho is None:
        raise rc.InvalidParameterError(f"--weight-draws {args.weight_draws} needs --weight-error RHO (the box of the draws)")
    if args.seed is not None and rho is None:
        raise rc.InvalidParameterError(f"--seed {args.seed} needs --weight-error RHO (it seeds the weight-error search "
                                       "and draws; the exact risk has no randomness)")
    graph = build_graph(spec, problem.weights)
    report = rc.assess_risk(graph, problem.params, method=args.method)
    margin = rc.report_delay_margin(report)
    data = {"graph": spec, **report.to_dict(), "delay_margin": margin.to_dict()}
    text = format_risk(report, spec) + "\n" + rc.report.method_line(report.steady) + "\n" + margin.describe()
    if failures:
        cont = rc.contingency(graph, problem.params, on_plan=estimate_gate(args, "risk --failures"))
        data.update(cont.to_dict())
        text += "\n\n" + _format_failures(cont)
    if rho is not None:
        robust, extra = _weight_error_report(graph, problem.params, rho, args.weight_draws,
                                             0 if args.seed is None else args.seed)
        data["weight_error"] = robust
        text += "\n\n" + extra
    _emit(data, args, text)
    return 0


def _failures_option(value: int | None) -> int:
    """``--failures``: only 1 (N-1 contingency) is implemented; absent means none."""
    if value is None:
        return 0
    if value != 1:
        raise rc.InvalidParameterError(f"--failures must be 1 (every single link failure), got {value}")
    return 1


_FAILURE_ROWS = 15


def _format_failures(cont: rc.ContingencyReport) -> str:
    """The N-1 table, critical links first (the first ``_FAILURE_ROWS``; the JSON has them all)."""
    rows = [[f"{f.edge[0]}-{f.edge[1]}", f.weight, f.sigma_max, f.evar_max, f.worst_pair or "-",
             f.note.split(":")[0] if f.note else ""] for f in cont.failures[:_FAILURE_ROWS]]
    lines = [(f"N-1 link failures: {len(cont.failures)} links, {cont.bridges} bridges (their failure disconnects "
              f"the platoon), ranked by sigma_max after the failure (exact; {cont.recomputed} recomputed from scratch "
              f"after the residual check; {cont.seconds:.2f} s)"),
             f"no failure: sigma_max = {num(cont.nominal_sigma_max)}, EVaR = {num(cont.nominal_evar_max)}",
             table(["link", "weight", "sigma_max", "EVaR", "worst pair", "note"], rows)]
    if len(cont.failures) > _FAILURE_ROWS:
        lines.append(f"... {len(cont.failures) - _FAILURE_ROWS} more links (all in --json)")
    worst = cont.worst
    if worst is not None and worst.note:
        lines.append(f"worst failure {worst.edge[0]}-{worst.edge[1]}: {worst.note}")
    lines.append("a failure only lowers eigenvalues, so it cannot push a mode above the stability ceiling; "
                 "it makes the platoon unstable only by disconnecting it")
    return "\n".join(lines)


def _weight_error_report(graph: rc.PlatoonGraph, p: rc.PlatoonParameters, rho: float, draws: int,
                         seed: int) -> tuple[dict, str]:
    """Robust stability, the worst-case bracket and (with draws) the Monte Carlo quantiles."""
    rs = rc.robust_stability(graph, rho, beta=p.beta, tau=p.tau)
    wc = rc.worst_case_sigma(graph, rho, p, seed=seed)
    data = {**rs.to_dict(), "robustly_stable": rs.stable, "worst_case_sigma_upper": wc.sigma_upper,
            "worst_case_sigma_found": wc.sigma_found, "worst_case": wc.to_dict()}
    lines = [f"weight errors |delta_e| <= {num(rho)} (weights w_e (1 + delta_e)): {rs.message}",
             f"robust delay margin (every delta): tau_max >= {num(rs.delay_margin)}",
             (f"worst-case sigma_max over the box: {num(wc.sigma_found)} (found, exact at a local maximum) <= max "
              f"<= {num(wc.sigma_upper)} (certified upper bound); nominal {num(wc.sigma_nominal)}")]
    if draws:
        mc = rc.weight_error_distribution(graph, rho, p, draws=draws, seed=seed)
        data["monte_carlo"] = mc.to_dict()
        qs = ", ".join(f"q{100 * q:g} = {num(e, 4)} [{num(lo, 4)}, {num(hi, 4)}]"
                       for q, (e, lo, hi) in mc.quantiles.items())
        lines.append(f"random errors delta_e ~ U[-{num(rho)}, {num(rho)}], {draws} draws (seed {seed}, exact sigma "
                     f"per draw): mean {num(mc.mean, 4)} [{num(mc.mean_low, 4)}, {num(mc.mean_high, 4)}], {qs} "
                     "(95 % intervals)")
    return data, "\n".join(lines)


def cmd_spacing(args: argparse.Namespace) -> int:
    problem = resolve_problem(args)
    spec = graph_spec(problem, args)
    p = problem.params
    ss = rc.steady_state(build_graph(spec, problem.weights), tau=p.tau, beta=p.beta, g=p.g)
    cert = rc.minimal_spacing(ss.sigma, target=args.target, eps=p.eps, c=p.c, measure=args.measure)
    eps_min = rc.minimal_eps(ss.sigma, d=p.d, target=args.target, c=p.c, measure=args.measure)
    text = "\n".join([
        f"platoon of {ss.eigenvalues.size} vehicles, graph {spec}",
        _params_line(p),
        ss.stability.message,
        f"largest sigma_j = {num(cert.sigma_max)}",
        f"smallest spacing with max_j {_NAMES[args.measure]}_j <= {num(args.target)} at eps = {num(p.eps)}: d_min = {num(cert.d_min)}",
        f"at d = {num(p.d)}, the target is certified for every eps in [{num(eps_min)}, 1)"
        if eps_min < 1 else f"at d = {num(p.d)}, no eps in (0, 1) certifies the target",
    ])
    _emit({"graph": spec, "measure": args.measure, "target": args.target, "eps": p.eps, "c": p.c,
           "sigma_max": cert.sigma_max, "d_min": cert.d_min, "d": p.d, "eps_min": eps_min,
           "stable": ss.stability.stable, "stability_message": ss.stability.message,  # the text's lines, too
           "parameters": asdict(p)}, args, text)
    return 0


def cmd_stability(args: argparse.Namespace) -> int:
    beta = rc._validation.check_positive("--beta", args.beta)
    tau = rc._validation.check_positive("--tau", args.tau)
    ceiling = rc.stability_ceiling(beta, tau)
    extra, data = _network_margin(args, beta, tau)
    base = {"beta": beta, "tau": tau, "beta_tau": beta * tau, "ceiling": ceiling}
    if beta * tau >= 1:  # the network's delay margin (below tau) is still the answer to "up to which delay"
        note = f"beta*tau = {num(beta * tau)} >= 1: no Laplacian eigenvalue is stable (ceiling 0)"
        _emit({**base, "monotone_ceiling": 0.0, "monotone_s1": None, "monotone_min_f": None, "note": note, **data},
              args, f"{note}{extra}")
        return 0
    lines = [
        f"beta = {num(beta)}, tau = {num(tau)}, beta*tau = {num(beta * tau)}"
        + (" (below the smallest floating-point number)" if beta * tau == 0 else ""),
        f"stability ceiling:  every lambda_k (k >= 2) must lie in (0, {num(ceiling, 10)})",
    ]
    s1 = fmin = note = None  # the JSON carries what the text shows: the minimum of f, or why it is missing
    try:
        mono = rc.monotone_ceiling(beta, tau)
        s1, fmin = rc.monotone_ceiling_s1(beta * tau)
    except rc.InvalidParameterError as exc:  # f beyond floating point: the ceiling above still holds
        mono = None
        note = f"monotone ceiling not computed: {exc}"
        lines.append(f"monotone ceiling:   not computed: {exc}")
    else:
        lines.append(f"monotone ceiling:   f(lambda tau, beta tau) decreases in lambda up to lambda* = {num(mono, 10)} "
                     f"(minimum f = {num(fmin, 10)} at lambda tau = {num(s1, 10)})")
        if beta * tau < _SMALL_S2:
            note = (f"beta*tau < {_SMALL_S2:g}: lambda* and the minimum of f from their small-beta*tau "
                    "expansion, relative error about beta*tau")
            lines.append(f"({note})")
    _emit({**base, "monotone_ceiling": mono, "monotone_s1": s1, "monotone_min_f": fmin, "note": note, **data}, args,
          "\n".join(lines) + extra)
    return 0


def _network_margin(args: argparse.Namespace, beta: float, tau: float) -> tuple[str, dict]:
    """With ``--graph``: the network's delay margin (text to append, JSON keys)."""
    if args.graph is None:
        if args.weights is not None:
            raise rc.InvalidParameterError(f"--weights {args.weights!r} needs --graph SPEC (the network whose delay "
                                           "margin is computed); the ceilings alone have no weights")
        return "", {}
    graph = build_graph(args.graph, args.weights if args.weights is not None else 1.0)
    margin = rc.delay_margin(graph, beta=beta, tau=tau)
    return f"\ngraph {args.graph}: {margin.describe()}", {"graph": args.graph, "delay_margin": margin.to_dict()}


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``risk``, ``spacing`` and ``stability`` to the sub-command parser ``sub``."""
    p = sub.add_parser("risk", help="exact steady-state risk (VaR, CVaR, EVaR) of every pair, with spectral bounds")
    add_platoon_options(p)
    p.add_argument("--method", choices=("auto", "dense", "sparse"), default="auto",
                   help="dense eigendecomposition, or the sparse method for large sparse graphs (proven error "
                        "bound, reported); default auto: sparse from 1500 vehicles where it applies")
    p.add_argument("--failures", type=_count("--failures", 0), metavar="K", help="1: the risk after every single link failure (N-1), "
                   "ranked critical first")
    p.add_argument("--weight-error", type=_number("--weight-error"), metavar="RHO", help="relative weight errors "
                   "|delta_e| <= RHO in [0, 1): robust stability and the worst-case sigma, bracketed")
    p.add_argument("--weight-draws", type=_count("--weight-draws", 0), default=0, metavar="N", help="with --weight-error: N Monte Carlo "
                   "draws delta_e ~ U[-RHO, RHO] for the quantiles of sigma_max (default 0: none)")
    p.add_argument("--seed", type=_count("--seed", 0), help="with --weight-error: seed of the worst-case search and "
                   "the draws (default 0)")
    add_long_run_options(p)  # --failures on long rings recomputes every failure densely (estimated first)
    p.set_defaults(func=cmd_risk)

    p = sub.add_parser("spacing", help="smallest spacing d that certifies a risk target")
    add_platoon_options(p)
    p.add_argument("--target", type=nonnegative("--target"), required=True, help="risk target delta >= 0")
    p.add_argument("--measure", choices=rc.MEASURES, default="evar", help="risk measure (default evar)")
    p.set_defaults(func=cmd_spacing)

    p = sub.add_parser("stability", help="stability and monotone ceilings for beta and tau")
    p.add_argument("--beta", type=_number("--beta"), default=1 / 3, help="position gain (default 1/3)")
    p.add_argument("--tau", type=_number("--tau"), default=0.01, help="communication delay (default 0.01)")
    p.add_argument("--graph", type=graph_option, metavar="SPEC", help="also the delay margin of this network (a SPEC or CSV edge list)")
    p.add_argument("--weights", metavar="W", help="with --graph: edge weight of a named family")
    p.add_argument("--json", action="store_true", help="print one strict JSON object on stdout")
    p.set_defaults(func=cmd_stability)
