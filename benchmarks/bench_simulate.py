"""Benchmark of the Monte Carlo simulator (a script, not a timed test).

1. Throughput in vehicle-steps per second of the vectorised Euler--Maruyama kernel
   (:func:`risk_core.simulation.simulate_distances`) for several platoon sizes and path
   counts, against a naive implementation written straight from eq. (dyn_platoon)
   (one path at a time, a Python loop over steps), timed in the same run on the
   4-cycle and checked to produce the same trajectories. Best of several repeats.
2. The default run of ``netdesign simulate`` on the paper's 4-cycle (``pcycle:11:4``,
   case-study parameters) with unit and random weights: wall time, the largest
   relative error of sigma_j against the exact :func:`risk_core.steady_state`, the
   largest 95 % half-width, and the Euler bias.

Run: ``python benchmarks/bench_simulate.py [--quick]``.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

import risk_core as rc
from risk_core.simulation import euler_stationary_sigma, simulate, simulate_distances


def naive_paths(lap: np.ndarray, *, tau: float, beta: float, g: float, steps: int, paths: int,
                seed: int) -> np.ndarray:
    """Per-path Python loop from the formula (dt = tau, so the delay is one step)."""
    n = lap.shape[0]
    h = tau
    noise = np.random.default_rng(seed).standard_normal((steps, n, paths))
    out = np.empty((steps, paths, n - 1))
    for p in range(paths):
        x = np.zeros(n)
        v = np.zeros(n)
        x_old = np.zeros(n)
        v_old = np.zeros(n)
        for i in range(steps):
            x_new = x + h * v
            v_new = v - h * (lap @ v_old) - h * beta * (lap @ x_old) + g * math.sqrt(h) * noise[i, :, p]
            x_old, v_old = x, v
            x, v = x_new, v_new
            out[i, p] = x[1:] - x[:-1]
    return out


def bench_throughput(quick: bool) -> None:
    p = rc.PlatoonParameters()
    lap = rc.graph_from_spec("pcycle:11:4").laplacian()
    steps_naive = 2000 if quick else 10000
    t_naive = math.inf
    for _ in range(2):
        t0 = time.perf_counter()
        slow = naive_paths(lap, tau=p.tau, beta=p.beta, g=p.g, steps=steps_naive, paths=2, seed=1)
        t_naive = min(t_naive, time.perf_counter() - t0)
    fast = simulate_distances("pcycle:11:4", steps=steps_naive, paths=2, seed=1)
    assert np.allclose(fast, slow, rtol=1e-10, atol=1e-12), "kernel and naive loop disagree"
    naive_rate = 11 * 2 * steps_naive / t_naive
    print("1. Throughput (vehicle-steps per second; one core, float64)")
    print(f"   naive per-path loop, pcycle:11:4, 2 paths x {steps_naive} steps: {naive_rate:10.3g}  (baseline)")
    cases = [("pcycle:11:4", 1, 4000), ("pcycle:11:4", 200, 2000), ("pcycle:11:4", 2000, 1000),
             ("pcycle:11:4", 5000, 400), ("band:100:3", 500, 400), ("band:1000:3", 50, 400)]
    if quick:
        cases = [(s, pa, max(50, st // 10)) for s, pa, st in cases]
    for spec, paths, steps in cases:
        n = rc.graph_from_spec(spec).n
        best = math.inf
        for _ in range(3):  # best of three: the machine may be shared
            t0 = time.perf_counter()
            simulate_distances(spec, steps=steps, paths=paths, seed=0, record_every=steps)
            best = min(best, time.perf_counter() - t0)
        rate = n * paths * steps / best
        print(f"   vectorised, {spec:12s} {paths:5d} paths x {steps:5d} steps: {rate:10.3g}  "
              f"({rate / naive_rate:7.1f} x naive)")


def bench_default_run(quick: bool) -> None:
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(f"\n2. Default `netdesign simulate` on the paper's 4-cycle ({cpus} CPUs available; the kernel uses one)")
    kwargs = {"paths": 200, "horizon": 20.0} if quick else {}
    for label, graph in (("unit weights", rc.graph_from_spec("pcycle:11:4")),
                         ("weights U[0.8, 1.2], seed 0", rc.with_random_weights(rc.graph_from_spec("pcycle:11:4"),
                                                                                 0.8, 1.2, seed=0))):
        t0 = time.perf_counter()
        r = simulate(graph, seed=0, progress=False, **kwargs)
        wall = time.perf_counter() - t0
        exact = np.array([q.sigma_exact for q in r.pairs])
        half = max(0.5 * (q.sigma_ci[1] - q.sigma_ci[0]) / q.sigma_exact for q in r.pairs)
        bias = np.max(np.abs(euler_stationary_sigma(graph, dt=r.dt) / exact - 1))
        covered = sum(q.sigma_ci[0] <= q.sigma_scheme <= q.sigma_ci[1] for q in r.pairs)
        print(f"   {label}: {r.paths} paths x {r.horizon:g} s (+ {r.burn_in:.3g} s burn-in), dt = {r.dt:g}")
        print(f"      wall {wall:6.2f} s, {r.vehicle_steps_per_second:.3g} vehicle-steps/s; "
              f"max |sigma_mc/sigma_exact - 1| = {100 * r.max_rel_error:.2f} %, "
              f"max 95 % half-width = {100 * half:.2f} %, Euler bias = {100 * bias:.3f} %, "
              f"CI covers the chain's sigma for {covered}/{len(r.pairs)} pairs")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (a smoke run)")
    args = ap.parse_args()
    bench_throughput(args.quick)
    bench_default_run(args.quick)


if __name__ == "__main__":
    main()
