"""Benchmark of the risk core (a script, not a timed test).

1. f(s1, s2) on N points spread over S (a tenth of them within 1e-5, relative, of the
   stability boundary): the exact delay-Lyapunov method against per-point
   ``scipy.integrate.quad`` on [0, inf), timed in the same run; the largest relative
   error of each against the independent careful quadrature of
   ``tests/reference_quadrature.py`` on a random subset plus the points nearest the
   boundary (40-digit mpmath quadrature where float64 quadrature is ill-conditioned).
2. A full risk evaluation (`assess_risk`) of a 2000-vehicle platoon (band:2000:5),
   against the dense symmetric eigendecomposition of its Laplacian alone (the
   unavoidable part), timed in the same run.

Run: ``python benchmarks/bench_risk_core.py [--points 10000] [--check 300]``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.integrate import quad

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from reference_quadrature import reference_f, reference_f_mp  # noqa: E402

import risk_core as rc  # noqa: E402


def _points(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    s2 = rng.uniform(1e-3, 0.999, n)
    frac = rng.uniform(0.0, 1.0, n)
    near = rng.random(n) < 0.1
    frac[near] = 1.0 - 10.0 ** rng.uniform(-5, -3, near.sum())  # within 1e-5..1e-3 of the boundary
    frac[near][:: 4] = 1.0 - 1e-5
    frac = np.clip(frac, 1e-3, None)
    return frac * rc.stability_limit_s1_array(s2), s2


def _quad_f(s1: float, s2: float) -> float:
    integrand = lambda r: 1.0 / ((s1 * s2 - r * r * math.cos(r)) ** 2 + r * r * (s1 - r * math.sin(r)) ** 2)  # noqa: E731
    return 2.0 * quad(integrand, 0.0, math.inf, limit=200)[0]


def bench_f(n: int, n_check: int) -> None:
    rng = np.random.default_rng(0)
    s1, s2 = _points(n, rng)
    rc.delay_integral(s1[:10], s2[:10])  # warm up
    ours = []
    for _ in range(3):
        t0 = time.perf_counter()
        f = rc.delay_integral(s1, s2)
        ours.append(time.perf_counter() - t0)
    t_ours = min(ours)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        f_quad = np.array([_quad_f(a, b) for a, b in zip(s1, s2)])
        t_quad = time.perf_counter() - t0
    idx = rng.choice(n, size=min(n_check, n), replace=False)
    near = np.flatnonzero(s1 / rc.stability_limit_s1_array(s2) > 1 - 2e-5)[:20]
    idx = np.unique(np.concatenate([idx, near]))
    # float64 quadrature is itself limited by the conditioning ~1/((1 - s1/limit)(1 - s2)): use 40 digits there
    closeness = (1 - s1 / rc.stability_limit_s1_array(s2)) * (1 - s2)
    ref = np.array([reference_f_mp(s1[i], s2[i]) if closeness[i] < 1e-6 else reference_f(s1[i], s2[i]) for i in idx])
    err_ours = np.abs(f[idx] - ref) / ref
    err_quad = np.abs(f_quad[idx] - ref) / ref
    print(f"f(s1, s2) on {n} points over S ({int((s1 / rc.stability_limit_s1_array(s2) > 1 - 1e-3).sum())} within 1e-3 of the boundary)")
    print(f"  exact (delay Lyapunov) : {t_ours:8.3f} s   ({1e6 * t_ours / n:.1f} us/point)")
    print(f"  scipy quad per point   : {t_quad:8.3f} s   ({1e6 * t_quad / n:.1f} us/point)")
    print(f"  speed ratio quad/exact : {t_quad / t_ours:8.1f}x   (target >= 50x)")
    print(f"  max relative error vs independent reference on {idx.size} points "
          f"({near.size} within 2e-5 of the boundary):")
    print(f"    exact: {err_ours.max():.2e}   (target <= 1e-9)")
    print(f"    quad : {err_quad.max():.2e}")


def bench_platoon(n: int) -> None:
    graph = rc.graph_from_spec(f"band:{n}:5")
    lap = graph.laplacian()
    t0 = time.perf_counter()
    np.linalg.eigh(lap)
    t_eig = time.perf_counter() - t0
    t0 = time.perf_counter()
    report = rc.assess_risk(graph)
    t_risk = time.perf_counter() - t0
    print(f"full risk evaluation, band:{n}:5 ({len(graph.weights)} edges)")
    print(f"  assess_risk            : {t_risk:8.3f} s   (target: a few seconds on 2 cores)")
    print(f"  numpy eigh alone       : {t_eig:8.3f} s   (ratio {t_risk / t_eig:.2f}x)")
    print(f"  worst EVaR {report.worst('evar'):.4g}, stable {report.stable}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--points", type=int, default=10_000)
    parser.add_argument("--check", type=int, default=300, help="points checked against the slow reference")
    parser.add_argument("--vehicles", type=int, default=2000)
    args = parser.parse_args()
    bench_f(args.points, args.check)
    bench_platoon(args.vehicles)


if __name__ == "__main__":
    main()
