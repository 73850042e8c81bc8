"""Benchmark: the risk-minimal design against the lambda_2-max and uniform designs of the same budget.

For each case (candidates, budget; case-study parameters, ceiling ``stability``) one run
measures, in the same process:

* ``risk``: :func:`netdesign.minimize_risk` (objective ``worst``, default starts: the
  lambda_2-max design, uniform weights, 3 seeded random points), with the certified global
  lower bound of :mod:`netdesign.design.riskmin.lower_bound` when it is available: wall and CPU
  time, exact ``sigma_max`` (re-evaluated by risk_core), ``sigma_lower``, the gap
  ``1 - sigma_lower / sigma_max``, the KKT residual and the time of the bound alone;
* ``lambda2``: :func:`netdesign.maximize_lambda2` (certified SDP), its exact sigma_max;
* ``uniform``: :func:`netdesign.uniform_design`, its exact sigma_max.

The ratios ``lambda2 / risk`` and ``uniform / risk`` of sigma_max say how much the
risk-minimal design gains. The machine is shared: CPU time is the steadier figure.

Usage::

    python3 benchmarks/bench_riskmin.py            # all cases of issue 7
    python3 benchmarks/bench_riskmin.py --quick    # n <= 20 only
    python3 benchmarks/bench_riskmin.py --json

Targets (issue 7): n = 11 in <= 2 s, n = 20 in <= 10 s, n = 100 in <= 120 s with a reported
gap; reference local minima of a prototype: band:20:3 B=60 0.2805, B=200 0.0842,
complete:11 B=22 0.3481.
"""

from __future__ import annotations

import argparse
import json
import time

CASES = [("complete:11", 22.0), ("band:20:3", 60.0), ("band:20:3", 200.0), ("band:50:4", 300.0),
         ("band:100:5", 1000.0)]
REFERENCE = {("band:20:3", 60.0): 0.2805, ("band:20:3", 200.0): 0.0842, ("complete:11", 22.0): 0.3481}


def run_case(candidates: str, budget: float) -> dict:
    import risk_core as rc
    from netdesign import maximize_lambda2, minimize_risk, uniform_design

    wall, cpu = time.perf_counter(), time.process_time()
    r = minimize_risk(candidates, budget=budget)
    row = {"candidates": candidates, "budget": budget, "seconds": time.perf_counter() - wall,
           "cpu_seconds": time.process_time() - cpu, "sigma_max": r.sigma_max, "sigma_lower": r.sigma_lower_bound,
           "gap": r.gap, "kkt_residual": r.kkt_residual, "status": r.status,
           "bound_seconds": (r.bound or {}).get("seconds"), "bound_status": (r.bound or {}).get("status", "none"),
           "reference": REFERENCE.get((candidates, budget))}
    t = time.perf_counter()
    lam2 = maximize_lambda2(candidates, budget=budget)
    row["lambda2_seconds"] = time.perf_counter() - t
    row["lambda2_sigma_max"] = float(rc.assess_risk(lam2.graph).sigma.max())
    row["uniform_sigma_max"] = uniform_design(candidates, budget).sigma_max
    row["starts"] = [(s.name, s.sigma_max) for s in r.starts]
    return row


def fmt(x: float | None, spec: str = ".4g") -> str:
    return "-" if x is None else format(x, spec)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="only the cases with n <= 20")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    ap.add_argument("--case", nargs=2, metavar=("SPEC", "BUDGET"), help="run one case only")
    args = ap.parse_args()
    cases = [c for c in CASES if not args.quick or int(c[0].split(":")[1]) <= 20]
    if args.case:
        cases = [(args.case[0], float(args.case[1]))]
    rows = []
    for cand, budget in cases:
        rows.append(run_case(cand, budget))
        if not args.json:
            r = rows[-1]
            print(f"{cand:>12} B={budget:<6g} risk {fmt(r['sigma_max'], '.5f')} (ref {fmt(r['reference'])}) "
                  f"lower {fmt(r['sigma_lower'], '.5f')} gap {fmt(r['gap'], '.3f')} [{r['status']}] "
                  f"{r['seconds']:.1f} s wall / {r['cpu_seconds']:.1f} s cpu (bound {fmt(r['bound_seconds'], '.1f')} s) "
                  f"| lambda2 {r['lambda2_sigma_max']:.5f} ({r['lambda2_sigma_max'] / r['sigma_max']:.2f}x) "
                  f"| uniform {r['uniform_sigma_max']:.5f} ({r['uniform_sigma_max'] / r['sigma_max']:.2f}x)",
                  flush=True)
    if args.json:
        print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
