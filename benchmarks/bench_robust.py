"""Benchmark: delay margins, N-1 link failures and the weight-error bracket (issue 15, section 5).

In one run, each against its baseline measured in the same process:

* **delay margins of 1000 networks** (random weights U[0.8, 1.2] on ``pcycle:11:p`` and ``band:20:3``): the
  closed form ``tau*(lambda_n)``, vectorised over the 1000 ``lambda_n``, against bisection on ``tau`` with
  the spectrum check (``check_spectrum``) per network, which needs no closed form; the eigenvalues are
  computed once for both and timed separately; the largest relative difference is printed.
* **``risk --failures 1`` on band:200:5** (985 links): ``risk_core.contingency`` (rank-one downdates)
  against ``method="full"`` (one dense eigendecomposition and exact ``f`` per failure); the ratio, the
  number of failures the residual check sent to recomputation, and the largest relative difference of
  the 985 ``sigma_max``.
* **worst-case sigma bracket** at rho = 0.2 on complete:11 and band:20:3: the certified upper bound, the
  worst found by the local search, and the bracket width ``upper / found - 1``.
* **resilient (N-1) design** of band:20:3 at budget 60 (and band:12:3 / 36, cycle:12 / 24) beside the
  risk-minimal design of the same budget: seconds of both, the resilient design's exact sigma after the worst
  failure, its certified bound and gap, the risk-minimal design's own worst failure, the price of resilience.

Usage::

    python3 benchmarks/bench_robust.py            # everything
    python3 benchmarks/bench_robust.py --quick    # band:100:5 instead of band:200:5, 200 networks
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


def bench_failures(spec: str) -> None:
    g = rc.graph_from_spec(spec)
    t0 = time.perf_counter()
    fast = rc.contingency(g)
    t_fast = time.perf_counter() - t0
    t0 = time.perf_counter()
    full = rc.contingency(g, method="full")
    t_full = time.perf_counter() - t0
    a = {f.edge: f.sigma_max for f in fast.failures}
    b = {f.edge: f.sigma_max for f in full.failures}
    diff = max(abs(a[k] - b[k]) / b[k] for k in b if np.isfinite(b[k]))
    p = rc.PlatoonParameters()
    lap = g.laplacian()
    t0 = time.perf_counter()
    for _ in range(10):
        lam = np.linalg.eigh(lap)[0]
    t_eigh = (time.perf_counter() - t0) / 10
    t0 = time.perf_counter()
    for _ in range(10):
        rc.delay_integral(lam[1:] * p.tau, p.beta * p.tau)
    t_f = (time.perf_counter() - t0) / 10
    print(f"  per failure, the floor of both methods: dense eigh {1e3 * t_eigh:.1f} ms, exact f at the "
          f"{g.n - 1} eigenvalues {1e3 * t_f:.1f} ms (the rank-one path saves the eigh only)")
    print(f"risk --failures 1 on {spec} ({len(g.weights)} links): rank-one {t_fast:.2f} s "
          f"({fast.recomputed} recomputed after the residual check), {len(g.weights)} full recomputations "
          f"{t_full:.2f} s; ratio {t_full / t_fast:.1f}x; max relative difference of sigma_max {diff:.1e}; "
          f"worst link {fast.worst.edge} sigma_max {fast.worst.sigma_max:.6g} "
          f"(no failure {fast.nominal_sigma_max:.6g})")


def bench_bracket(rho: float) -> None:
    for spec in ("complete:11", "band:20:3"):
        t0 = time.perf_counter()
        r = rc.worst_case_sigma(spec, rho)
        dt = time.perf_counter() - t0
        print(f"worst-case sigma_max on {spec} at rho = {rho:g}: found {r.sigma_found:.6g} <= max <= "
              f"{r.sigma_upper:.6g} (certified); bracket width {100 * r.width:.2f} %; nominal {r.sigma_nominal:.6g}; "
              f"{r.evaluations} exact evaluations, {dt:.2f} s")


def bench_resilient(cases: tuple[tuple[str, float], ...]) -> None:
    """The resilient (N-1) design beside the risk-minimal design of the same budget (issue 15, section 5).

    Baseline: the risk-minimal design (``netdesign.minimize_risk`` with its bound), timed in the same run.
    Targets on band:20:3 at budget 60: at most 60 s, gap at most 5 %.
    """
    from netdesign import minimize_resilient_risk, minimize_risk

    for spec, budget in cases:
        t0 = time.perf_counter()
        base = minimize_risk(spec, budget=budget, progress=False)
        t_base = time.perf_counter() - t0
        t0 = time.perf_counter()
        r = minimize_resilient_risk(spec, budget=budget, riskmin=base)
        t_res = time.perf_counter() - t0
        b = r.lower_bound
        print(f"resilient design of {spec}, budget {budget:g}: {t_res:.1f} s ({t_res / t_base:.1f}x the risk-minimal "
              f"design's {t_base:.1f} s); sigma_max_after_failure {r.sigma_max_after_failure:.6g} (worst link "
              f"{r.worst_failure.edge}), certified lower bound {b.value:.6g}, gap {100 * r.gap:.1f} % ({r.status}; "
              f"bound {b.seconds:.1f} s); sigma_max without failure {r.sigma_max:.6g}; risk-minimal design: "
              f"sigma_max {base.sigma_max:.6g} (gap {100 * base.gap:.2f} %), after its worst failure "
              f"{r.riskmin_worst_failure.edge} {r.riskmin_worst_failure.sigma_max:.6g}; price of resilience "
              f"{r.price_of_resilience:.4f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller cases")
    args = parser.parse_args()
    print(f"load average at start: {_load()}")
    bench_margins(200 if args.quick else 1000)
    bench_failures("band:100:5" if args.quick else "band:200:5")
    bench_bracket(0.2)
    bench_resilient((("band:12:3", 36.0),) if args.quick else (("band:20:3", 60.0), ("band:12:3", 36.0),
                                                              ("cycle:12", 24.0)))
    print(f"load average at end: {_load()}")


if __name__ == "__main__":
    main()
