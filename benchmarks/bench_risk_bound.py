"""Benchmark: the certified lower bound on the risk-minimal worst-pair sigma (issue 7, section 2).

For each case, in the same run:

* ``uniform``: ``max_j sigma_j`` of equal weights spending the budget (the simple local design,
  an upper bound on the optimum) and the bound with ``reference_weights=None`` (fitted at the
  uniform design, then cutting-plane rounds with the SDP);
* ``local`` (when :func:`netdesign.design.riskmin.minimize_risk` is available, i.e. after the
  riskmin branch is merged): its design's ``sigma_max`` and the bound with that design as the
  reference -- the way ``minimize_risk`` calls it;
* the gap ``1 - sigma_lower / sigma_max``: the larger of the two bounds against the better of the two designs.

The proof grid of ``F`` is built once per process (cached), before the timings.

Usage::

    python3 benchmarks/bench_risk_bound.py            # all cases
    python3 benchmarks/bench_risk_bound.py --quick    # n <= 20 only
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import risk_core as rc
from netdesign.design.riskmin.lower_bound import _uniform_weights, risk_lower_bound
from netdesign.design.spec import make_spec
from risk_core.minorants import minorant_grid

CASES = [("complete:11", 22.0), ("band:20:3", 60.0), ("band:20:3", 200.0), ("band:50:4", 300.0),
         ("band:100:5", 1000.0)]


def _local_design(candidates: str, budget: float):
    try:
        from netdesign.design.riskmin.minimize import minimize_risk
    except ImportError:
        return None
    start = time.perf_counter()
    r = minimize_risk(candidates, budget=budget, lower_bound=False)
    return np.asarray(r.weights, dtype=float), float(r.sigma_max), time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only the cases with n <= 20")
    parser.add_argument("--time-limit", type=float, default=60.0, help="time_limit of risk_lower_bound (s)")
    args = parser.parse_args()
    cases = [c for c in CASES if not args.quick or int(c[0].split(":")[1]) <= 20]
    header = (f"{'case':<13}{'B':>7}  {'sigma uniform':>13} {'bound(unif)':>11} {'s':>6}  "
              f"{'sigma local':>11} {'bound(local)':>12} {'s':>6}  {'gap':>7}")
    print(header)
    print("-" * len(header))
    for candidates, budget in cases:
        spec = make_spec(candidates)
        minorant_grid(spec.params.tau, spec.params.beta, spec.ceiling)  # cached proof grid, not timed
        w_unif = _uniform_weights(spec, budget)
        sig_unif = float(rc.steady_state(spec.graph(w_unif)).sigma.max())
        t0 = time.perf_counter()
        b_unif = risk_lower_bound(spec, budget, time_limit=args.time_limit)
        t_unif = time.perf_counter() - t0
        best_upper, best_lower = sig_unif, b_unif.value
        local = _local_design(candidates, budget)
        loc_text = f"{'n/a':>11} {'n/a':>12} {'':>6}"
        if local is not None:
            w_loc, sig_loc, _ = local
            t0 = time.perf_counter()
            b_loc = risk_lower_bound(spec, budget, reference_weights=w_loc, time_limit=args.time_limit)
            t_loc = time.perf_counter() - t0
            best_upper, best_lower = min(best_upper, sig_loc), max(best_lower, b_loc.value)
            loc_text = f"{sig_loc:>11.6f} {b_loc.value:>12.6f} {t_loc:>6.1f}"
        gap = 1.0 - best_lower / best_upper
        print(f"{candidates:<13}{budget:>7g}  {sig_unif:>13.6f} {b_unif.value:>11.6f} {t_unif:>6.1f}  "
              f"{loc_text}  {100 * gap:>6.3f}%", flush=True)


if __name__ == "__main__":
    main()
