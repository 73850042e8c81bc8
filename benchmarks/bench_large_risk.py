"""Benchmark of the exact risk of large sparse platoons (a script, not a timed test).

1. ``netdesign risk --graph SPEC --json`` for ``path:N`` and ``band:N:5``, N = 2000, 4000, 10000, each in a
   fresh process, by the sparse method and, up to ``--dense-max`` vehicles (default 4000), by the dense
   eigendecomposition as the baseline of the same run. The dense method is not run at 10000 vehicles: it
   needs a dense 10^4 x 10^4 eigendecomposition (3.2 GB, about a quarter of an hour on 2 cores).
   Reported: seconds, peak RSS, the stated error bound and the measured largest relative difference of
   sigma_j^2 to the dense values (where run) and, for the path, to the closed form
   ``sigma_p^2 = c1 sum_k (8/N) sin^2(pi k (p+1)/N) sin^2(pi k/2N) f(4 sin^2(pi k/2N) tau, beta tau)``.
2. ``delay_integral`` on 10^6 points in one call, in a fresh process: peak RSS with the default chunking
   and with one batch (the former behaviour; ``--before-points`` sets its size, default 10^6, about 4 GB).

Run: ``python benchmarks/bench_large_risk.py [--sizes 2000,4000,10000] [--dense-max 4000]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile

import numpy as np

TAU, BETA = 0.01, 1 / 3


def _timed(cmd: list[str]) -> tuple[float, float, str]:
    """Run ``cmd`` under /usr/bin/time: (seconds, peak RSS in MB, stdout)."""
    with tempfile.NamedTemporaryFile("r", suffix=".time") as log:
        out = subprocess.run(["/usr/bin/time", "-f", "%e %M", "-o", log.name, *cmd], capture_output=True,
                             text=True, check=True)
        seconds, kb = log.read().split()[-2:]
    return float(seconds), float(kb) / 1e3, out.stdout


def _path_closed_form(n: int) -> np.ndarray:
    import risk_core as rc

    k = np.arange(1, n)
    lam = 4 * np.sin(np.pi * k / (2 * n)) ** 2
    weight = (8.0 / n) * np.sin(np.pi * k / (2 * n)) ** 2 * rc.delay_integral(lam * TAU, BETA * TAU)
    out = np.empty(n - 1)
    for start in range(0, n - 1, 500):
        p = np.arange(start, min(start + 500, n - 1))
        out[p] = TAU**3 / (2 * math.pi) * (np.sin(np.pi * np.outer(p + 1, k) / n) ** 2) @ weight
    return out


def _risk(spec: str, method: str) -> tuple[float, float, dict]:
    seconds, mb, stdout = _timed([sys.executable, "-m", "netdesign.cli", "risk", "--graph", spec, "--json",
                                  "--method", method])
    return seconds, mb, json.loads(stdout)


def bench_risk(sizes: list[int], dense_max: int) -> None:
    print(f"load average before: {os.getloadavg()}")
    print(f"{'graph':>14} {'method':>7} {'seconds':>8} {'peak MB':>8} {'bound':>9} {'rounding':>9} "
          f"{'vs dense':>9} {'vs closed':>9}")
    for n in sizes:
        for spec in (f"path:{n}", f"band:{n}:5"):
            sparse = _risk(spec, "sparse")
            var = np.array([p["sigma"] for p in sparse[2]["pairs"]]) ** 2
            dense_txt = "not run"
            if n <= dense_max:
                dense = _risk(spec, "dense")
                dvar = np.array([p["sigma"] for p in dense[2]["pairs"]]) ** 2
                dense_txt = f"{np.max(np.abs(var / dvar - 1)):.1e}"
                print(f"{spec:>14} {'dense':>7} {dense[0]:8.2f} {dense[1]:8.0f} {'exact':>9} {'':>9} {'':>9} "
                      f"{'':>9}")
            closed = f"{np.max(np.abs(var / _path_closed_form(n) - 1)):.1e}" if spec.startswith("path") else "-"
            m = sparse[2]["method"]
            print(f"{spec:>14} {'sparse':>7} {sparse[0]:8.2f} {sparse[1]:8.0f} {m['error_bound_variance']:9.1e} "
                  f"{m['rounding_check']:9.1e} {dense_txt:>9} {closed:>9}")
    print("bound: proven relative bound on every sigma_j^2 (the certified expansion of f); rounding: "
          "difference to an independent solve at 8 pairs; dense at 10000 vehicles not run (3.2 GB, ~15 min)")
    print(f"load average after: {os.getloadavg()}")


_DI = ("import sys, numpy as np, risk_core.delay_integral; di = sys.modules['risk_core.delay_integral']; n = {n}; di.CHUNK_SIZE = {chunk}; "
       "s2 = np.random.default_rng(0).uniform(1e-3, 0.99, n); "
       "s1 = np.random.default_rng(1).uniform(0.01, 0.99, n) * di.stability_limit_s1_array(s2); "
       "f = di.delay_integral(s1, s2); print(np.isfinite(f).all())")


def bench_delay_integral(before_points: int) -> None:
    n = 10**6
    after = _timed([sys.executable, "-c", _DI.format(n=n, chunk=8192)])
    print(f"delay_integral on {n} points, chunks of 8192: {after[0]:.1f} s, peak RSS {after[1]:.0f} MB")
    before = _timed([sys.executable, "-c", _DI.format(n=before_points, chunk=10**9)])
    print(f"delay_integral on {before_points} points in one batch (before): {before[0]:.1f} s, "
          f"peak RSS {before[1]:.0f} MB")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="2000,4000,10000")
    parser.add_argument("--dense-max", type=int, default=4000)
    parser.add_argument("--before-points", type=int, default=10**6)
    parser.add_argument("--skip-delay-integral", action="store_true")
    args = parser.parse_args()
    bench_risk([int(x) for x in args.sizes.split(",")], args.dense_max)
    if not args.skip_delay_integral:
        bench_delay_integral(args.before_points)


if __name__ == "__main__":
    main()
