"""Benchmark: the risk-minimal design (issue 14 engine) against the former method and the baselines.

Each case runs in a fresh process (``subprocess``), one after another:

* ``risk``: :func:`netdesign.minimize_risk` (objective ``worst``, default starts: the
  lambda_2-max design, uniform weights, 3 seeded random points; ``method="auto"``), with
  the certified lower bound (``--no-bound``: without): wall and CPU time, peak RSS, exact
  ``sigma_max`` (re-evaluated by risk_core), ``sigma_lower``, the gap
  ``1 - sigma_lower / sigma_max``, the status and the KKT residual;
* ``baseline``: the former method, ``method="auto"`` of the git ref ``--baseline-ref`` (default
  ``main``, exported with ``git archive`` and put first on ``PYTHONPATH``; ``slp``: this tree's
  ``method="slp"``, the full ``O(n^3 m)`` Jacobian at every step), in its own process with a time
  limit (``--baseline-limit``, default 300 s); where it does not finish the row says so (``>limit``);
* ``lambda2`` / ``uniform``: :func:`netdesign.maximize_lambda2` and
  :func:`netdesign.uniform_design` of the same budget: their exact sigma_max, as ratios to the
  risk-minimal one.

The machine is shared: the table prints the load average before each case; CPU time is the
steadier figure. Usage::

    python3 benchmarks/bench_riskmin.py                      # the cases of issue 14
    python3 benchmarks/bench_riskmin.py --quick              # n <= 100
    python3 benchmarks/bench_riskmin.py --case band:100:5 1000
    python3 benchmarks/bench_riskmin.py --json

Targets (issue 14): band:100:5 B=1000 <= 5 s and >= 10x faster than the former method;
band:1000:5 B=10000 <= 120 s, peak RSS <= 4 GiB; band:2000:5 B=20000 <= 10 min;
geometric:500:8:10 B=5000 <= 5 min. Reference local minima of a prototype (issue 7):
band:20:3 B=60 0.2805, B=200 0.0842, complete:11 B=22 0.3481.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import sysconfig
import tempfile

CASES = [("complete:11", 22.0), ("band:20:3", 60.0), ("band:100:5", 1000.0), ("band:1000:5", 10000.0),
         ("geometric:500:8:10", 5000.0), ("band:2000:5", 20000.0)]
REFERENCE = {("band:20:3", 60.0): 0.2805, ("band:20:3", 200.0): 0.0842, ("complete:11", 22.0): 0.3481}

_CHILD = r"""
import json, resource, sys, time
import numpy as np
import risk_core as rc
from netdesign import maximize_lambda2, minimize_risk, uniform_design
cand, budget, method, bound, extras = sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4] == "1", sys.argv[5] == "1"
wall, cpu = time.perf_counter(), time.process_time()
r = minimize_risk(cand, budget=budget, method=method, lower_bound=bound, progress=False)
row = {"seconds": time.perf_counter() - wall, "cpu_seconds": time.process_time() - cpu, "sigma_max": r.sigma_max,
       "sigma_lower": r.sigma_lower_bound, "gap": r.gap, "kkt_residual": r.kkt_residual, "status": r.status,
       "n": r.spec.n, "m": r.spec.m, "bound_seconds": (r.bound or {}).get("seconds"),
       "bound_message": (r.bound or {}).get("message"), "message": r.message,
       "starts": [(s.name, s.sigma_max, s.iterations) for s in r.starts]}
if extras:
    t = time.perf_counter()
    lam2 = maximize_lambda2(cand, budget=budget)
    row["lambda2_seconds"] = time.perf_counter() - t
    row["lambda2_sigma_max"] = float(rc.assess_risk(lam2.graph).sigma.max())
    row["uniform_sigma_max"] = uniform_design(cand, budget).sigma_max
row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print("ROW " + json.dumps(row))
"""


def export_ref(ref: str) -> str:
    """The packages of the git ``ref`` (e.g. ``main``) exported to a temporary directory (for PYTHONPATH)."""
    root = subprocess.run(["git", "rev-parse", "--show-toplevel"], capture_output=True, text=True, check=True,
                          cwd=os.path.dirname(os.path.abspath(__file__))).stdout.strip()
    dest = tempfile.mkdtemp(prefix=f"bench-riskmin-{ref.replace('/', '_')}-")
    archive = subprocess.run(["git", "archive", ref, "risk_core", "netdesign", "problems"], cwd=root,
                             capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", dest], input=archive, check=True)
    os.rename(os.path.join(dest, "problems"), os.path.join(dest, "netdesign", "problems"))  # package-dir of pyproject
    return dest


def run_child(candidates: str, budget: float, method: str, bound: bool, extras: bool, limit: float | None,
              path: str | None = None) -> dict:
    """One measurement in a fresh interpreter (``path`` first on PYTHONPATH); ``{"timeout": limit}`` if too slow."""
    argv = [sys.executable, "-c", _CHILD, candidates, repr(budget), method, "1" if bound else "0",
            "1" if extras else "0"]
    env = dict(os.environ)
    if path is not None:  # without site (-S) the editable install's finder is not loaded: path first, then the libraries
        argv.insert(1, "-S")
        env["PYTHONPATH"] = os.pathsep.join([path, sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]])
    try:
        out = subprocess.run(argv, capture_output=True, text=True, timeout=limit, check=False, env=env, cwd=path)
    except subprocess.TimeoutExpired:
        return {"timeout": limit}
    for line in out.stdout.splitlines():
        if line.startswith("ROW "):
            return json.loads(line[4:])
    return {"error": (out.stderr.strip().splitlines() or ["no output"])[-1]}


def fmt(x: float | None, spec: str = ".4g") -> str:
    return "-" if x is None else format(x, spec)


def _line(cand: str, budget: float, load: float, r: dict, base: dict) -> str:
    if "sigma_max" not in r:
        return f"{cand:>18} B={budget:<7g} new engine failed: {r}"
    if "timeout" in base:
        old = f">{base['timeout']:.0f} s (did not finish)"
    elif "sigma_max" in base:
        old = (f"{base['seconds']:.1f} s / {base['cpu_seconds']:.1f} cpu, sigma {base['sigma_max']:.6f} "
               f"({base['seconds'] / r['seconds']:.1f}x slower)")
    else:
        old = base.get("error", "not run")
    ratios = ""
    if "lambda2_sigma_max" in r:
        ratios = (f" | lambda2 {r['lambda2_sigma_max'] / r['sigma_max']:.2f}x, "
                  f"uniform {r['uniform_sigma_max'] / r['sigma_max']:.2f}x")
    return (f"{cand:>18} n={r['n']:<5} m={r['m']:<6} B={budget:<7g} load {load:4.1f} | {r['seconds']:7.1f} s "
            f"({r['cpu_seconds']:.1f} cpu) sigma {r['sigma_max']:.6f} lower {fmt(r['sigma_lower'], '.6f')} "
            f"gap {fmt(r['gap'], '.4f')} [{r['status']}, KKT {fmt(r['kkt_residual'], '.1e')}] "
            f"RSS {r['peak_rss_mb']:.0f} MB | former method: {old}{ratios}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="only the cases with n <= 100")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    ap.add_argument("--case", nargs=2, metavar=("SPEC", "BUDGET"), help="run one case only")
    ap.add_argument("--no-bound", action="store_true", help="skip the certified lower bound (lower_bound=False)")
    ap.add_argument("--baseline-limit", type=float, default=300.0, metavar="S",
                    help="wall-time limit of the former method per case (default 300 s; 0: do not run it)")
    ap.add_argument("--baseline-ref", default="main", metavar="REF",
                    help="git ref whose method='auto' is the baseline (default main; 'slp': this tree's method='slp')")
    args = ap.parse_args()
    base_path = None if args.baseline_ref == "slp" or args.baseline_limit <= 0 else export_ref(args.baseline_ref)
    base_method = "slp" if args.baseline_ref == "slp" else "auto"
    cases = [c for c in CASES if not args.quick or int(c[0].split(":")[1]) <= 100]
    if args.case:
        cases = [(args.case[0], float(args.case[1]))]
    rows = []
    for cand, budget in cases:
        load = os.getloadavg()[0]
        r = run_child(cand, budget, "auto", not args.no_bound, True, None)
        base = (run_child(cand, budget, base_method, not args.no_bound, False, args.baseline_limit, base_path)
                if args.baseline_limit > 0 else {"error": "not run (--baseline-limit 0)"})
        rows.append({"candidates": cand, "budget": budget, "load": load, "new": r, "former": base,
                     "reference": REFERENCE.get((cand, budget))})
        if not args.json:
            print(_line(cand, budget, load, r, base), flush=True)
    if args.json:
        print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
