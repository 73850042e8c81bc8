"""Benchmark: delay margins, N-1 link failures and the weight-error bracket (issue 15, section 5).

In one run, each against its baseline measured in the same process:

* **delay margins of 1000 networks** (random weights U[0.8, 1.2] on ``pcycle:11:p`` and ``band:20:3``): the
  closed form ``tau*(lambda_n)``, vectorised over the 1000 ``lambda_n``, against bisection on ``tau`` with
  the spectrum check (``check_spectrum``) per network, which needs no closed form; the eigenvalues are
  computed once for both and timed separately; the largest relative difference is printed.
* **``risk --failures 1`` on band:200:5** (985 links): ``risk_core.contingency`` (``rank-one``: low-rank
  corrections with the certified expansion; and ``secular``) against ``method="full"`` (one dense
  eigendecomposition and exact ``f`` per failure); the ratios, the number of failures the checks sent to
  recomputation, the largest relative difference of the 985 ``sigma_max``, where the rank-one time goes;
  then band:1000:5 (4985 links) with ``rank-one`` alone.
* **worst-case sigma bracket** at rho = 0.2 on complete:11 and band:20:3: the certified upper bound, the
  worst found by the local search, and the bracket width ``upper / found - 1``; beside it the width with
  the LP majorant alone (the earlier certificate) and with the whole-box inverse-square certificate.
* **resilient (N-1) design** of band:20:3 at budget 60 (and band:12:3 / 36, cycle:12 / 24, band:50:4 / 150)
  beside the risk-minimal design of the same budget: seconds of both, the resilient design's exact sigma after
  the worst failure, its certified bound and gap, the risk-minimal design's own worst failure, the price of
  resilience; each case in a fresh interpreter, and with ``--baseline CHECKOUT`` on that version too (same
  run); then the cost of one engine evaluation on band:50:4 and band:100:5 on both.

* **the tangent sandwich on failure Laplacians** (``--only sandwich``, minutes; not in the default run): the
  certified bound of :func:`netdesign.design.resilient.sandwich.scenario_box_bound` on the orthants
  ``w >= theta w*`` of the resilient design of band:20:3 at budget 60, as a fraction of ``R*``, beside the
  certified bound of the whole polytope (``resilient_lower_bound``, the baseline) of the same run.

* **the row family's limit** (``--only limit``, a few minutes; not in the default run): on the resilient design
  of band:20:3 at budget 60, the certified bound with 0 (the baseline, same run) and ``--rounds`` best-row
  rounds, and :func:`netdesign.design.resilient.best_rows.family_upper` (no certificate of the row family can
  exceed it) at every design the rounds visit: the family's best lies in the bracket.

Usage::

    python3 benchmarks/bench_robust.py            # everything
    python3 benchmarks/bench_robust.py --quick    # band:100:5 instead of band:200:5, 200 networks
    python3 benchmarks/bench_robust.py --only resilient --baseline /work/main   # against another checkout
    python3 benchmarks/bench_robust.py --only sandwich    # orthant bounds of band:20:3 / 60 (several minutes)
    python3 benchmarks/bench_robust.py --only limit --rounds 6   # the row family's bracket on band:20:3 / 60
    python3 benchmarks/bench_robust.py --only resilient --case band:20:3=60 --case cycle:12=24 --baseline /work/main
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import risk_core as rc


def _load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "unknown"


def bench_margins(count: int) -> None:
    p = rc.PlatoonParameters()
    specs = ["pcycle:11:2", "pcycle:11:4", "pcycle:11:6", "pcycle:11:10", "band:20:3"]
    graphs = [rc.with_random_weights(rc.graph_from_spec(specs[i % len(specs)]), seed=i) for i in range(count)]
    t0 = time.perf_counter()
    lam_n = np.array([np.linalg.eigvalsh(g.laplacian())[-1] for g in graphs])
    t_eig = time.perf_counter() - t0
    t0 = time.perf_counter()
    closed = rc.mode_delay_margin(lam_n, p.beta)
    t_closed = time.perf_counter() - t0
    t0 = time.perf_counter()
    bisect = np.empty(count)
    for i, lam in enumerate(lam_n):  # baseline: bisection on tau of "is the spectrum stable at tau?"
        lo, hi = 0.0, 1.0 / p.beta
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if rc.check_spectrum(np.array([0.0, lam]), beta=p.beta, tau=mid).stable else (lo, mid)
        bisect[i] = 0.5 * (lo + hi)
    t_bisect = time.perf_counter() - t0
    diff = float(np.max(np.abs(closed - bisect) / closed))
    print(f"delay margins of {count} networks: eigenvalues {t_eig:.3f} s; closed form {1e3 * t_closed:.2f} ms "
          f"(vectorised); bisection with the spectrum check {t_bisect:.2f} s; ratio {t_bisect / t_closed:.0f}x; "
          f"max relative difference {diff:.1e}")


def bench_failures(spec: str, large: str | None = None) -> None:
    """rank-one against the secular path and m full recomputations, same run; then one large case alone."""
    from threadpoolctl import threadpool_limits

    import risk_core._downdate_variances as dvar
    import risk_core.link_failures as lf

    g = rc.graph_from_spec(spec)
    rc.contingency("band:12:3")  # imports and first-call costs out of the timings
    times, reports = {}, {}
    for method in ("rank-one", "secular", "full"):
        t0 = time.perf_counter()
        reports[method] = rc.contingency(g, method=method)
        times[method] = time.perf_counter() - t0
    b = {f.edge: f.sigma_max for f in reports["full"].failures}
    for method in ("rank-one", "secular"):
        a = {f.edge: f.sigma_max for f in reports[method].failures}
        diff = max(abs(a[k] - b[k]) / b[k] for k in b if np.isfinite(b[k]))
        print(f"risk --failures 1 on {spec} ({len(g.weights)} links): {method} {times[method]:.3f} s "
              f"({reports[method].recomputed} recomputed after the checks), {len(g.weights)} full recomputations "
              f"{times['full']:.2f} s; ratio {times['full'] / times[method]:.1f}x; max relative difference of "
              f"sigma_max {diff:.1e}")
    fast = reports["rank-one"]
    print(f"  worst link {fast.worst.edge} sigma_max {fast.worst.sigma_max:.6g} (no failure "
          f"{fast.nominal_sigma_max:.6g})")
    # where the rank-one time goes (one BLAS thread, as contingency runs)
    p = rc.PlatoonParameters()
    with threadpool_limits(limits=1):
        t0 = time.perf_counter()
        lam, q = np.linalg.eigh(g.laplacian())
        t_eigh = time.perf_counter() - t0
        d, q_nz = lam[1:], q[:, 1:]
        z = np.sqrt(g.weights)[:, None] * (q_nz[g.edges[:, 0]] - q_nz[g.edges[:, 1]])
        _, floor = dvar.spectrum_floor(d, z)
        lf._expansion.cache_clear()
        t0 = time.perf_counter()
        expansion = lf._covering_expansion(float(floor.min()), float(d[-1]) * (1 + 1e-12), p.tau, p.beta)
        t_exp = time.perf_counter() - t0
        t0 = time.perf_counter()
        dvar.downdate_variances(d, q_nz, g.edges, g.weights, expansion, rc.variance_constant(tau=p.tau, g=p.g))
        t_down = time.perf_counter() - t0
        t0 = time.perf_counter()
        lf._bridge_notes(g)
        t_bridges = time.perf_counter() - t0
    print(f"  rank-one breakdown: one eigh {1e3 * t_eigh:.1f} ms, certified expansion (degree {expansion.degree}, "
          f"eta {expansion.eta:.1e}) {1e3 * t_exp:.1f} ms, all {len(g.weights)} downdates {1e3 * t_down:.1f} ms, "
          f"bridges (networkx) {1e3 * t_bridges:.1f} ms; the full method per failure: "
          f"{1e3 * times['full'] / len(g.weights):.2f} ms")
    if large:
        gl = rc.graph_from_spec(large)
        t0 = time.perf_counter()
        rl = rc.contingency(gl)
        print(f"risk --failures 1 on {large} ({len(gl.weights)} links): rank-one {time.perf_counter() - t0:.2f} s "
              f"({rl.recomputed} recomputed); worst link {rl.worst.edge} sigma_max {rl.worst.sigma_max:.6g}")


def bench_bracket(rho: float) -> None:
    """The bracket with each certificate: the LP majorant alone (the previous bound), the whole-box
    inverse-square certificate, and after the branch and bound (the default), same run."""
    for spec in ("complete:11", "band:20:3"):
        t0 = time.perf_counter()
        r0 = rc.worst_case_sigma(spec, rho, refine=0)
        dt0 = time.perf_counter() - t0
        t0 = time.perf_counter()
        r = rc.worst_case_sigma(spec, rho)
        dt = time.perf_counter() - t0
        lp, inv = r.majorant["pair_bound_majorant"], r.majorant["pair_bound_inverse_square"]
        print(f"worst-case sigma_max on {spec} at rho = {rho:g}: found {r.sigma_found:.6g} <= max <= "
              f"{r.sigma_upper:.6g} (certified); bracket width {100 * r.width:.2f} % "
              f"({r.majorant['branch_and_bound_leaves']} sub-boxes, {dt:.2f} s); nominal {r.sigma_nominal:.6g}; "
              f"{r.evaluations} exact evaluations")
        print(f"  same run, per certificate: LP majorant alone {lp:.6g} (width {100 * (lp / r.sigma_found - 1):.2f} %), "
              f"whole-box inverse square {inv if inv is None else f'{inv:.6g}'} (refine=0: width "
              f"{100 * r0.width:.2f} %, {dt0:.2f} s)")


def _resilient_case(spec: str, budget: float) -> dict:
    """One resilient design beside the risk-minimal design of the same budget, in this process (JSON-ready)."""
    from netdesign import minimize_resilient_risk, minimize_risk

    t0 = time.perf_counter()
    base = minimize_risk(spec, budget=budget, progress=False)
    t_base = time.perf_counter() - t0
    t0 = time.perf_counter()
    r = minimize_resilient_risk(spec, budget=budget, riskmin=base)
    t_res = time.perf_counter() - t0
    b = r.lower_bound
    return {"spec": spec, "budget": budget, "seconds": t_res, "riskmin_seconds": t_base, "R": r.resilient_value,
            "after": r.sigma_max_after_failure, "worst": list(r.worst_failure.edge), "bound": b.value,
            "gap": r.gap, "status": r.status, "bound_seconds": b.seconds, "sigma_max": r.sigma_max,
            "riskmin_sigma_max": base.sigma_max, "riskmin_gap": base.gap,
            "riskmin_after": r.riskmin_worst_failure.sigma_max, "riskmin_worst": list(r.riskmin_worst_failure.edge),
            "price": r.price_of_resilience}


def _evaluation_case(spec: str, budget: float) -> dict:
    """Seconds of one evaluation of the resilient engine (values and gradient of the smoothed objective)."""
    from netdesign import make_spec
    from netdesign.design.resilient import engine
    from netdesign.design.resilient.scenarios import failure_scenarios
    from netdesign.design.riskmin.uniform import uniform_weights

    sp = make_spec(spec)
    model = engine.ResilientModel(sp, failure_scenarios(sp), budget)
    w = uniform_weights(sp, budget) * np.random.default_rng(0).uniform(0.8, 1.2, sp.m)
    fun = engine._Smoothed(model, engine.evaluate(model, w).value, engine.TEMPERATURES[1])
    x = model.to_x(w)
    fun(x)  # first-call costs (the expansion's certification) out of the timing
    t0 = time.perf_counter()
    for _ in range(3):
        fun(x)
    return {"spec": spec, "budget": budget, "evaluation_seconds": (time.perf_counter() - t0) / 3}


def _in_subprocess(kind: str, spec: str, budget: float, checkout: str | None) -> dict:
    """Run one case in a fresh interpreter, on this checkout or on ``checkout`` (e.g. ``/work/main``)."""
    import json
    import subprocess
    import sys

    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    root = checkout or os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = root
    here = os.path.dirname(os.path.abspath(__file__))  # the case functions: public API and engine internals
    code = (f"import json, sys; sys.path.append({here!r}); import bench_robust as b; "
            f"print(json.dumps(b._{kind}_case({spec!r}, {budget!r})))")
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=root, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _resilient_line(d: dict, who: str) -> str:
    return (f"  {who}: {d['seconds']:.1f} s ({d['seconds'] / d['riskmin_seconds']:.1f}x the risk-minimal design's "
            f"{d['riskmin_seconds']:.1f} s); R = sigma_max_after_failure {d['after']:.6g} (worst link "
            f"{tuple(d['worst'])}), certified lower bound {d['bound']:.6g}, gap {100 * d['gap']:.1f} % "
            f"({d['status']}; bound {d['bound_seconds']:.1f} s); sigma_max without failure {d['sigma_max']:.6g}; "
            f"risk-minimal design: sigma_max {d['riskmin_sigma_max']:.6g} (gap {100 * d['riskmin_gap']:.2f} %), "
            f"after its worst failure {tuple(d['riskmin_worst'])} {d['riskmin_after']:.6g}; price of resilience "
            f"{d['price']:.4f}")


def bench_resilient(cases: tuple[tuple[str, float], ...], baseline: str | None,
                    evaluations: tuple[tuple[str, float], ...] = ()) -> None:
    """The resilient (N-1) design beside the risk-minimal design of the same budget (issue 15, section 5).

    Every case runs in a fresh interpreter; with ``baseline`` (a checkout, e.g. ``/work/main``) the same case
    runs on that version first, in the same run, and the ratios are printed. ``evaluations``: only the cost of
    one engine evaluation (the design itself would take minutes on the baseline). Targets on band:20:3 at
    budget 60: at most 60 s, gap at most 5 %.
    """
    for spec, budget in cases:
        print(f"resilient design of {spec}, budget {budget:g}:")
        base = _in_subprocess("resilient", spec, budget, baseline) if baseline else None
        this = _in_subprocess("resilient", spec, budget, None)
        if base:
            print(_resilient_line(base, f"baseline {baseline}"))
        print(_resilient_line(this, "this version"))
        if base:
            print(f"  this version / baseline: time {this['seconds'] / base['seconds']:.2f}x, gap "
                  f"{100 * base['gap']:.1f} % -> {100 * this['gap']:.1f} %, R {this['R'] / base['R']:.6f}x")
    for spec, budget in evaluations:
        base = _in_subprocess("evaluation", spec, budget, baseline) if baseline else None
        this = _in_subprocess("evaluation", spec, budget, None)
        ratio = (f"; baseline {base['evaluation_seconds']:.3f} s, ratio "
                 f"{base['evaluation_seconds'] / this['evaluation_seconds']:.2f}x") if base else ""
        print(f"one resilient engine evaluation on {spec} (budget {budget:g}): {this['evaluation_seconds']:.3f} s"
              + ratio)


def bench_sandwich(spec: str, budget: float, thetas: tuple[float, ...], rounds: int) -> None:
    """Orthant bounds ``w >= theta w*`` of the resilient design against the polytope's bound, same run."""
    from netdesign import make_spec, minimize_resilient_risk
    from netdesign.design.resilient.sandwich import scenario_box_bound
    from netdesign.design.resilient.scenarios import failure_scenarios

    sp = make_spec(spec)
    sc = failure_scenarios(sp)
    t0 = time.perf_counter()
    r = minimize_resilient_risk(sp, budget=budget)
    big_r = r.resilient_value
    print(f"resilient design of {spec}, budget {budget:g}: R* = {big_r:.6g} ({time.perf_counter() - t0:.1f} s); "
          f"certified bound on the whole polytope {r.lower_bound.value:.6g} = {r.lower_bound.value / big_r:.4f} R* "
          f"(gap {100 * r.gap:.1f} %, {r.lower_bound.seconds:.1f} s)")
    for theta in thetas:
        b = scenario_box_bound(sp, budget, sc, theta * r.weights, sp.implied_upper(budget), reference=r.weights,
                               rounds=rounds)
        hist = ", ".join(f"{h / big_r:.4f}" for h in b.history)
        print(f"  orthant w >= {theta:g} w*: certified {b.value / big_r:.4f} R* (rounds: {hist}; {b.scenarios} "
              f"scenarios, {b.pairs} pairs, {b.seconds:.1f} s); 5 % needs 0.95")


def bench_limit(spec: str, budget: float, rounds: int) -> None:
    """The certified bound and the row family's upper bound (:func:`.best_rows.family_upper`) on one design."""
    import math

    from netdesign import make_spec, minimize_resilient_risk
    from netdesign.design.resilient import best_rows as br
    from netdesign.design.resilient.bound import _choose_ell, resilient_lower_bound
    from netdesign.design.resilient.scenarios import failure_scenarios, scenario_spectra
    from netdesign.design.riskmin.lower_bound import implied_ceiling
    from risk_core.minorants import minorant_grid

    sp = make_spec(spec)
    sc = failure_scenarios(sp)
    t0 = time.perf_counter()
    r = minimize_resilient_risk(sp, budget=budget, lower_bound=False)
    big_r, w = r.resilient_value, r.weights
    print(f"resilient design of {spec}, budget {budget:g}: R* = {big_r:.6g} ({time.perf_counter() - t0:.1f} s)")
    for k in (0, rounds):
        b = resilient_lower_bound(sp, budget, sc, w, best_rows=k)  # KKT multipliers fitted at w
        print(f"  certified with {k} best-row rounds: {b.value:.6g} = {b.value / big_r:.4f} R* (gap "
              f"{100 * (1 - b.value / big_r):.2f} %, {b.seconds:.1f} s)")
    ispec = implied_ceiling(sp, budget)
    ss = scenario_spectra(ispec, w, sc)
    p = ispec.params
    grid = minorant_grid(p.tau, p.beta, ispec.ceiling)
    ell = _choose_ell(ispec, ss, np.arange(len(sc)), grid, ss.worst / ss.c1)
    mu = min(max(2.0 * budget / (ispec.n - 1), 1e-12), ispec.ceiling)
    t0 = time.perf_counter()
    _, points = br.best_row_rounds(ispec, budget, w, ss, grid, ell, mu, rounds=rounds)
    best = math.inf
    for i, x in enumerate(points):
        up = br.family_upper(ispec, budget, sc, x)
        if up.feasible and up.lambda2_min >= ell:
            best = min(best, up.value)
        print(f"  design {i} (R = {up.design_value / big_r:.4f} R*): no certificate of the family exceeds "
              f"{up.value / big_r:.4f} R* (worst scenario {up.worst_scenario}, least lambda_2 {up.lambda2_min:.3g} against ell {ell:.3g}"
              f"{'' if up.feasible else ', INFEASIBLE'})")
    print(f"  the family's limit is at most {best / big_r:.4f} R* (5 % needs 0.95); {time.perf_counter() - t0:.1f} s")


def _case(text: str) -> tuple[str, float]:
    spec, _, budget = text.rpartition("=")
    return spec, float(budget)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller cases")
    parser.add_argument("--baseline", metavar="CHECKOUT", help="also run the resilient section on this checkout "
                        "(e.g. /work/main), case by case in the same run")
    parser.add_argument("--only", choices=("margins", "failures", "bracket", "resilient", "sandwich", "limit"),
                        help="one section (sandwich and limit run only when asked for)")
    parser.add_argument("--case", action="append", type=_case, metavar="SPEC=BUDGET",
                        help="resilient cases instead of the default ones (repeatable), e.g. band:20:3=60")
    parser.add_argument("--rounds", type=int, default=6, help="best-row rounds of --only limit")
    args = parser.parse_args()
    print(f"load average at start: {_load()}")
    if args.only in (None, "margins"):
        bench_margins(200 if args.quick else 1000)
    if args.only in (None, "failures"):
        bench_failures("band:100:5" if args.quick else "band:200:5", None if args.quick else "band:1000:5")
    if args.only in (None, "bracket"):
        bench_bracket(0.2)
    if args.only in (None, "resilient"):
        cases = (("band:12:3", 36.0),) if args.quick else (("band:20:3", 60.0), ("band:12:3", 36.0),
                                                           ("cycle:12", 24.0), ("band:50:4", 150.0))
        evaluations = (("band:50:4", 150.0), ("band:100:5", 300.0)) if not args.case else ()
        bench_resilient(tuple(args.case) if args.case else cases, args.baseline, evaluations)
    if args.only == "sandwich":
        bench_sandwich("band:20:3", 60.0, (0.5,) if args.quick else (0.5, 0.3, 0.1), 0)
    if args.only == "limit":
        bench_limit("band:20:3", 60.0, args.rounds)
    print(f"load average at end: {_load()}")


if __name__ == "__main__":
    main()
