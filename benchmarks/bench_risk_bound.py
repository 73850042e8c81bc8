"""Benchmark: the certified lower bound on the risk-minimal worst-pair sigma (issues 7 and 14).

Each case runs in a fresh process. For each case, in the same run:

* the local design: :func:`netdesign.design.riskmin.minimize_risk` (``lower_bound=False``), or a
  cached design (``--cache DIR``: ``SPEC_B.json`` with ``weights`` and optionally ``pair_weights``,
  the optimiser's multipliers); its ``sigma_max`` is the upper end of the gap;
* the baseline: the bound of ``--baseline-rev`` (default ``main``; the module ``lower_bound.py`` at
  that revision, loaded from git, over this checkout's helper modules), with the local design as
  reference (and the cached ``pair_weights``, if any); skipped above ``--baseline-max-n`` vehicles;
* the bound of this checkout, with the same reference (and the cached ``pair_weights``, if any);
* for both: bound value, gap ``1 - bound / sigma_max``, seconds (the proof grid of ``F`` is built
  before the timings).

The machine is shared: set ``OPENBLAS_NUM_THREADS=1`` (two BLAS threads on two busy cores made one
1000 x 1000 eigendecomposition 13 s instead of 1.2 s) and quote the load average.

Usage::

    python3 benchmarks/bench_risk_bound.py                      # every case (local designs take minutes)
    python3 benchmarks/bench_risk_bound.py --cases band:100:5:1000 geometric:30:6:1:180
    python3 benchmarks/bench_risk_bound.py --cache /tmp/designs  # reuse local designs
    python3 benchmarks/bench_risk_bound.py --large --cache /tmp/designs --baseline-max-n 2000

``--large`` runs the cases ``LARGE`` (band:300:5, band:1000:5, band:2000:5 at B = 10 N) from cached designs
only (``SPEC_B.json`` as above; write them with ``minimize_risk(..., lower_bound=False)``: ``weights``,
``sigma_max`` and, as ``minimize_risk`` passes them, ``pair_weights`` =
:func:`netdesign.design.riskmin.bound_multipliers.kkt_pair_weights` at the design); a case without a cached
design is reported as ``n/a``. The peak RSS of each child is printed too.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CASES = (["band:100:5:1000"] + [f"geometric:30:6:{s}:180" for s in range(1, 6)]
         + ["communities:24:3:1:150", "geometric:60:6:1:360"] + [f"pcycle:60:4:{b}" for b in (60, 120, 180, 240, 300)])
#: ``--large``: the bound at scale (issue 14); local designs from ``--cache`` (a design of 1000 vehicles takes minutes).
LARGE = ("band:300:5:3000", "band:1000:5:10000", "band:2000:5:20000")
ROOT = Path(__file__).resolve().parents[1]


def _split(case: str) -> tuple[str, float]:
    spec, budget = case.rsplit(":", 1)
    return spec, float(budget)


def _local(spec: str, budget: float, cache: str | None, cache_only: bool = False) -> dict | None:
    path = None if cache is None else Path(cache) / f"{spec.replace(':', '_')}_{budget:g}.json"
    if path is not None and path.is_file():
        return json.loads(path.read_text())
    if int(spec.split(":")[1]) > 200 or cache_only:
        return None  # minimize_risk before issue 14 needs O(n^3 m) per step: days at n = 1000
    from netdesign.design.riskmin.minimize import minimize_risk

    t0 = time.perf_counter()
    r = minimize_risk(spec, budget=budget, lower_bound=False, random_starts=0)
    out = {"weights": [float(x) for x in r.weights], "sigma_max": float(r.sigma_max), "seconds": time.perf_counter() - t0}
    if path is not None:
        path.write_text(json.dumps(out))
    return out


def _baseline_module(rev: str):
    """The bound module at ``rev``, loaded from git under a private name (None when git cannot show it)."""
    try:
        text = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:netdesign/design/riskmin/lower_bound.py"],
                              check=True, capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    path = Path(tempfile.mkdtemp()) / "baseline_lower_bound.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("baseline_lower_bound", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["baseline_lower_bound"] = mod
    spec.loader.exec_module(mod)
    return mod


def _child(case: str, args: argparse.Namespace) -> None:
    from netdesign.design.riskmin.lower_bound import risk_lower_bound
    from netdesign.design.spec import make_spec
    from risk_core.minorants import minorant_grid

    spec_text, budget = _split(case)
    spec = make_spec(spec_text)
    minorant_grid(spec.params.tau, spec.params.beta, spec.ceiling)  # cached proof grid, not timed
    local = _local(spec_text, budget, args.cache, args.large)
    row: dict = {"case": case, "n": spec.n, "sigma": None if local is None else local["sigma_max"]}
    if local is None:
        print(json.dumps(row), flush=True)
        return
    w = np.asarray(local["weights"], dtype=float)
    pair_weights = local.get("pair_weights")
    if spec.n <= args.baseline_max_n and (old := _baseline_module(args.baseline_rev)) is not None:
        t0 = time.perf_counter()
        b = old.risk_lower_bound(spec, budget, reference_weights=w, pair_weights=pair_weights,
                                 time_limit=args.time_limit)
        row.update(base=b.value, base_s=time.perf_counter() - t0)
    t0 = time.perf_counter()
    b = risk_lower_bound(spec, budget, reference_weights=w, pair_weights=pair_weights, time_limit=args.time_limit)
    row.update(new=b.value, new_s=time.perf_counter() - t0,
               rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    print(json.dumps(row), flush=True)


def _fmt(row: dict, key: str) -> str:
    if row.get(key) is None or row.get("sigma") is None:
        return f"{'n/a':>10} {'':>7} {'':>6}"
    gap = 100 * (1 - row[key] / row["sigma"])
    return f"{row[key]:>10.6f} {gap:>6.2f}% {row[key + '_s']:>6.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="*", default=None, help="SPEC:BUDGET items (default: CASES, or LARGE)")
    parser.add_argument("--large", action="store_true", help="the cases at scale, from cached designs only")
    parser.add_argument("--cache", help="directory of cached local designs (written when missing)")
    parser.add_argument("--baseline-rev", default="main", help="git revision of the baseline bound (default: main)")
    parser.add_argument("--baseline-max-n", type=int, default=200, help="largest n for the baseline")
    parser.add_argument("--time-limit", type=float, default=60.0, help="time_limit of risk_lower_bound (s)")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.cases is None:
        args.cases = list(LARGE if args.large else CASES)
    if args.child:
        _child(args.child, args)
        return
    print(f"load average {os.getloadavg()[0]:.1f} (1 min), OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    header = (f"{'case':<24}{'sigma local':>12}  {'baseline':>10} {'gap':>7} {'s':>6}  {'new':>10} {'gap':>7} {'s':>6}"
              f"  {'RSS MB':>7}")
    print(header)
    print("-" * len(header))
    for case in args.cases:
        cmd = [sys.executable, __file__, "--child", case, "--baseline-rev", args.baseline_rev,
               "--baseline-max-n", str(args.baseline_max_n), "--time-limit", str(args.time_limit)]
        if args.cache:
            cmd += ["--cache", args.cache]
        if args.large:
            cmd.append("--large")
        out = subprocess.run(cmd, capture_output=True, text=True, check=False)
        try:
            row = json.loads(out.stdout.strip().splitlines()[-1])
        except (IndexError, json.JSONDecodeError):
            print(f"{case:<24} failed: {out.stderr.strip().splitlines()[-1:]}")
            continue
        sigma = f"{row['sigma']:>12.6f}" if row.get("sigma") is not None else f"{'n/a':>12}"
        rss = f"{row['rss_mb']:>7.0f}" if row.get("rss_mb") is not None else f"{'':>7}"
        print(f"{case:<24}{sigma}  {_fmt(row, 'base')}  {_fmt(row, 'new')}  {rss}", flush=True)


if __name__ == "__main__":
    main()
