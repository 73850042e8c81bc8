"""``netdesign simulate``: Monte Carlo check of the exact steady-state statistics and risks."""

from __future__ import annotations

import argparse

from netdesign.cli.common import (
    _count,
    _emit,
    _params_line,
    add_long_run_options,
    add_platoon_options,
    build_graph,
    estimate_gate,
    graph_spec,
    nonnegative,
    num,
    positive,
    resolve_problem,
    table,
)
from risk_core.simulation import DEFAULT_HORIZON, DEFAULT_PATHS, METHODS, SimulationResult, simulate

__all__ = ["format_simulation", "register"]


def _ci(lo_hi: tuple[float, float], digits: int = 4) -> str:
    return f"[{num(lo_hi[0], digits)}, {num(lo_hi[1], digits)}]"


def format_simulation(result: SimulationResult, spec: str) -> str:
    """Readable report of a :class:`risk_core.simulation.SimulationResult`."""
    r = result
    ks = sorted(set(r.mode_steps_per_delay)) or [r.steps_per_delay]
    grid = (f"dt = {num(r.dt)} = tau/{r.steps_per_delay}" if ks == [r.steps_per_delay] else
            f"output dt = {num(r.dt)} = tau/{r.steps_per_delay}, modes stepped at tau/{ks[0]}..tau/{ks[-1]}")
    lines = [
        f"Monte Carlo ({r.method} scheme): platoon of {r.n} vehicles, graph {spec}",
        _params_line(r.parameters),
        (f"{r.paths} paths x {num(r.horizon)} time units after a burn-in of {num(r.burn_in)} "
        f"({num(r.burn_in / r.time_constant, 3)} x the slowest time constant {num(r.time_constant, 4)}), "
        f"{grid}, seed {r.seed}"),
        (f"{num(r.vehicle_steps_per_second, 3)} vehicle-steps/s, {num(r.elapsed, 3)} s; "
        f"{r.samples_per_pair} recorded samples per pair (every {num(r.sample_interval, 4)})"),
        "",
        table(["pair", "sigma_mc", "95% CI", "sigma_exact", "rel.err", "scheme bias",
               "VaR mc", "exact", "CVaR mc", "exact", "EVaR mc", "95% CI", "exact"],
              [[p.pair, num(p.sigma_mc, 5), _ci(p.sigma_ci, 5), num(p.sigma_exact, 5),
                f"{100 * p.sigma_rel_error:+.2f}%",
                f"{100 * (p.sigma_scheme / p.sigma_exact - 1):+.3f}%"]
               + [num(x, 4) for x in (p.var_mc, p.var_exact, p.cvar_mc, p.cvar_exact, p.evar_mc)]
               + [_ci(p.evar_ci, 3), num(p.evar_exact, 4)] for p in r.pairs]),
        "",
        "P(d_j <= x): Monte Carlo / Chernoff certificate exp(-(d-x)^2 / (2 sigma_exact^2))",
        table(["pair"] + [t.label for t in r.pairs[0].tail],
              [[p.pair] + [f"{num(t.p_mc, 3)} / {num(t.chernoff, 3)}" for t in p.tail] for p in r.pairs]),
        "",
        f"largest |sigma_mc / sigma_exact - 1| = {100 * r.max_rel_error:.2f}%",
    ]
    lines += [f"note: {n}" for n in r.notes]
    return "\n".join(lines)


def cmd_simulate(args: argparse.Namespace) -> int:
    problem = resolve_problem(args)
    spec = graph_spec(problem, args)
    result = simulate(build_graph(spec, problem.weights), problem.params, paths=args.paths, horizon=args.horizon,
                      dt=args.dt, seed=args.seed, burn_in=args.burn_in, method=args.method,
                      on_plan=estimate_gate(args, "simulate"))
    _emit({"graph": spec, **result.to_dict()}, args, format_simulation(result, spec))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``simulate`` sub-command."""
    p = sub.add_parser("simulate", help="Monte Carlo simulation of the delayed platoon against the exact statistics")
    add_platoon_options(p)
    p.add_argument("--paths", type=_count("--paths", 1), default=DEFAULT_PATHS,
                   help=f"independent paths (default {DEFAULT_PATHS})")
    p.add_argument("--horizon", type=positive("--horizon"), default=DEFAULT_HORIZON,
                   help=f"measured time per path after the burn-in (default {DEFAULT_HORIZON:g})")
    p.add_argument("--method", choices=METHODS, default="modal",
                   help="modal: each mode of L with its own step (default; any stable network); euler: "
                        "Euler-Maruyama on the whole network (the check without the decoupling; fails near "
                        "the stability boundary)")
    p.add_argument("--dt", type=positive("--dt"), default=None,
                   help="time step tau/k (default: per mode, the coarsest tau/2^i keeping the exact "
                        "discretisation bias of every sigma below 0.25%%)")
    p.add_argument("--burn-in", type=nonnegative("--burn-in"), default=None,
                   help="discarded time per path (default: 7 slowest time constants)")
    p.add_argument("--seed", type=_count("--seed", 0), default=0, help="random seed (default 0)")
    add_long_run_options(p)
    p.set_defaults(func=cmd_simulate)
