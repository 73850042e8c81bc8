"""``netdesign risk``, ``netdesign spacing`` and ``netdesign stability``: the risk core on the command line."""

from __future__ import annotations

import argparse

import risk_core as rc
from netdesign.cli.common import (
    _NAMES,
    _emit,
    _number,
    _params_line,
    add_platoon_options,
    build_graph,
    format_risk,
    graph_spec,
    num,
    resolve_problem,
)
from risk_core.delay_integral import _SMALL_S2


def cmd_risk(args: argparse.Namespace) -> int:
    problem = resolve_problem(args)
    spec = graph_spec(problem, args)
    report = rc.assess_risk(build_graph(spec, problem.weights), problem.params, method=args.method)
    text = format_risk(report, spec) + "\n" + rc.report.method_line(report.steady)
    _emit({"graph": spec, **report.to_dict()}, args, text)
    return 0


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
           "stable": ss.stability.stable}, args, text)
    return 0


def cmd_stability(args: argparse.Namespace) -> int:
    beta = rc._validation.check_positive("--beta", args.beta)
    tau = rc._validation.check_positive("--tau", args.tau)
    ceiling = rc.stability_ceiling(beta, tau)
    if beta * tau >= 1:
        _emit({"beta": beta, "tau": tau, "ceiling": ceiling, "monotone_ceiling": 0.0}, args,
              f"beta*tau = {num(beta * tau)} >= 1: no Laplacian eigenvalue is stable (ceiling 0)")
        return 0
    lines = [
        f"beta = {num(beta)}, tau = {num(tau)}, beta*tau = {num(beta * tau)}"
        + (" (below the smallest floating-point number)" if beta * tau == 0 else ""),
        f"stability ceiling:  every lambda_k (k >= 2) must lie in (0, {num(ceiling, 10)})",
    ]
    try:
        mono = rc.monotone_ceiling(beta, tau)
        s1, fmin = rc.monotone_ceiling_s1(beta * tau)
    except rc.InvalidParameterError as exc:  # f beyond floating point: the ceiling above still holds
        mono = None
        lines.append(f"monotone ceiling:   not computed: {exc}")
    else:
        lines.append(f"monotone ceiling:   f(lambda tau, beta tau) decreases in lambda up to lambda* = {num(mono, 10)} "
                     f"(minimum f = {num(fmin, 10)} at lambda tau = {num(s1, 10)})")
        if beta * tau < _SMALL_S2:
            lines.append(f"(beta*tau < {_SMALL_S2:g}: lambda* and the minimum of f from their small-beta*tau "
                         "expansion, relative error about beta*tau)")
    _emit({"beta": beta, "tau": tau, "ceiling": ceiling, "monotone_ceiling": mono}, args, "\n".join(lines))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``risk``, ``spacing`` and ``stability`` to the sub-command parser ``sub``."""
    p = sub.add_parser("risk", help="exact steady-state risk (VaR, CVaR, EVaR) of every pair, with spectral bounds")
    add_platoon_options(p)
    p.add_argument("--method", choices=("auto", "dense", "sparse"), default="auto",
                   help="dense eigendecomposition, or the sparse method for large sparse graphs (proven error "
                        "bound, reported); default auto: sparse from 1500 vehicles where it applies")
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
