"""Benchmark of the Monte Carlo simulator (a script, not a timed test).

1. Throughput in vehicle-steps per second of the vectorised Euler--Maruyama kernel
   (:func:`risk_core.simulation.simulate_distances`) for several platoon sizes and path
   counts, against a naive implementation written straight from eq. (dyn_platoon)
   (one path at a time, a Python loop over steps), timed in the same run on the
   4-cycle and checked to produce the same trajectories. Best of several repeats.
2. The default run of ``netdesign simulate`` on the paper's 4-cycle (``pcycle:11:4``,
   case-study parameters) with unit and random weights, with the modal scheme (default) and
   full-network Euler: wall time, the largest relative error of sigma_j against the exact
   :func:`risk_core.steady_state`, the largest 95 % half-width, and the scheme's exact bias.
3. The stiff designed network of issue 9 (band:20:3, lambda_2 maximised at budget 600, lambda_n
   0.1 % below the stability ceiling): the default modal run (wall and CPU time, max sigma error
   with its 95 % half-width) against the baseline, full-network Euler at the dt it needs (the
   smallest tau/2^i whose damping of the stiff modes keeps the sigma bias below 0.25 %, from the
   Euler chain's characteristic root), run for at most ``--cap`` seconds and projected from its
   measured throughput.

Run: ``python benchmarks/bench_simulate.py [--quick] [--cap SECONDS]``.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

import netdesign
import risk_core as rc
from risk_core.characteristic_roots import rightmost_roots
from risk_core.simulation import BIAS_TOL, simulate, simulate_distances
from risk_core.simulation.constants import _KERNEL_BYTES
from risk_core.simulation.scheme import _Euler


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


def _summary(r) -> str:
    half = max(0.5 * (q.sigma_ci[1] - q.sigma_ci[0]) / q.sigma_exact for q in r.pairs)
    bias = max(abs(q.sigma_scheme / q.sigma_exact - 1) for q in r.pairs)
    covered = sum(q.sigma_ci[0] <= q.sigma_scheme <= q.sigma_ci[1] for q in r.pairs)
    return (f"max |sigma_mc/sigma_exact - 1| = {100 * r.max_rel_error:.2f} %, max 95 % half-width = "
            f"{100 * half:.2f} %, exact scheme bias = {100 * bias:.3f} %, CI covers the chain's sigma for "
            f"{covered}/{len(r.pairs)} pairs")


def _timed(graph, **kwargs):
    t0, c0 = time.perf_counter(), time.process_time()
    r = simulate(graph, seed=0, progress=False, **kwargs)
    return r, time.perf_counter() - t0, time.process_time() - c0


def bench_default_run(quick: bool) -> None:
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(f"\n2. Default `netdesign simulate` on the paper's 4-cycle ({cpus} CPUs available; the kernel uses one; "
          f"load average {os.getloadavg()[0]:.1f})")
    kwargs = {"paths": 200, "horizon": 20.0} if quick else {}
    for label, graph in (("unit weights", rc.graph_from_spec("pcycle:11:4")),
                         ("weights U[0.8, 1.2], seed 0", rc.with_random_weights(rc.graph_from_spec("pcycle:11:4"),
                                                                                 0.8, 1.2, seed=0))):
        for method in ("modal", "euler"):
            r, wall, cpu = _timed(graph, method=method, **kwargs)
            print(f"   {label}, {method}: {r.paths} paths x {r.horizon:g} (+ {r.burn_in:.3g} burn-in), dt = {r.dt:g}")
            print(f"      wall {wall:6.2f} s (CPU {cpu:6.2f} s); {_summary(r)}")


def _euler_dt_needed(ss: rc.SteadyState, tau: float, beta: float) -> tuple[int, float]:
    """Smallest tau/2^i at which Euler's damping of every mode keeps the sigma bias below BIAS_TOL (estimate).

    The Euler root of mode k is Newton's from exp(s h) on (zeta - 1)^2 zeta^K + h lam (zeta - 1 + beta h) = 0;
    for a lightly damped mode the variance scales like 1 / decay rate, so the sigma bias of pair j is about
    sum_k share_jk (r_k / r_E,k - 1) / 2.
    """
    lam = ss.eigenvalues[1:]
    share = ss._c1 * (ss._modes[:, 1:] ** 2) * ss.f_values[1:] / ss.sigma[:, None] ** 2
    s = rightmost_roots(lam, tau=tau, beta=beta)
    for i in range(20):
        k = 2**i
        h = tau / k
        zeta = np.exp(s * h)
        for _ in range(200):
            f = (zeta - 1) ** 2 * zeta**k + h * lam * (zeta - 1 + beta * h)
            zeta = zeta - f / (2 * (zeta - 1) * zeta**k + k * (zeta - 1) ** 2 * zeta ** (k - 1) + h * lam)
        r_e = -np.log(np.abs(zeta)) / h
        if np.all(r_e > 0):
            bias = np.max(share @ (s.real / -r_e - 1)) / 2
            if abs(bias) <= BIAS_TOL:
                return k, float(bias)
    raise RuntimeError("no Euler step found")


def bench_stiff_design(quick: bool, cap: float) -> None:
    p = rc.PlatoonParameters()
    graph = netdesign.maximize_lambda2("band:20:3", budget=600.0).graph
    ss = rc.steady_state(graph)
    ceiling = rc.stability_ceiling(p.beta, p.tau)
    print(f"\n3. Designed stiff network: band:20:3, lambda_2 maximised at budget 600 (n = 20, lambda_n = "
          f"{ss.eigenvalues[-1]:.6g}, {100 * (1 - ss.eigenvalues[-1] / ceiling):.3f} % below the ceiling "
          f"{ceiling:.6g}; load average {os.getloadavg()[0]:.1f})")
    try:
        simulate(graph, paths=20, horizon=1.0, progress=False, method="euler")
    except rc.InvalidParameterError as exc:
        print(f"   euler, default dt: refused: {exc}")
    kwargs = {"paths": 200, "horizon": 20.0} if quick else {}
    r, wall, cpu = _timed(graph, **kwargs)
    steps = sorted(set(zip(r.mode_steps_per_delay, r.mode_normals)))
    print(f"   modal (default): {r.paths} paths x {r.horizon:g} (+ burn-in up to {r.burn_in:.4g}), output dt = "
          f"{r.dt:g}, (steps per delay, normals) per mode: {steps}")
    print(f"      wall {wall:6.2f} s (CPU {cpu:6.2f} s); {_summary(r)}")
    k, bias = _euler_dt_needed(ss, p.tau, p.beta)
    n = ss.eigenvalues.size
    per_path = 8 * (k + 4) * n
    chunk = max(1, min(r.paths, _KERNEL_BYTES // per_path))
    steps_total = math.ceil((r.burn_in + r.horizon) * k / p.tau)
    kern = _Euler(graph.laplacian(), k=k, h=p.tau / k, beta=p.beta, g=p.g, paths=chunk, rng=np.random.default_rng(0))
    t0 = time.perf_counter()
    done = 0
    while done < steps_total and time.perf_counter() - t0 < cap:
        kern.advance(min(1000, steps_total - done))
        done += min(1000, steps_total - done)
    spent = time.perf_counter() - t0
    rate = n * chunk * done / spent
    projected = n * r.paths * float(steps_total) / rate
    print(f"   baseline, full-network Euler at dt = tau/{k} (estimated sigma bias {100 * bias:.2f} %), same paths and "
          f"horizon: {steps_total:.3g} steps per path, {chunk} paths per chunk (history {per_path / 2**20:.3g} MiB/path)")
    status = (f"did not finish in {spent:.0f} s ({done / steps_total:.2e} of one chunk of {chunk} paths done); "
              if done < steps_total else f"one chunk finished in {spent:.0f} s; ")
    print(f"      {status}{rate:.3g} vehicle-steps/s, projected {projected:.3g} s ({projected / 86400:.3g} days) for "
          f"the run, {projected / wall:.3g} x the modal run's wall time")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (a smoke run)")
    ap.add_argument("--cap", type=float, default=180.0, help="seconds for the Euler baseline (default 180)")
    args = ap.parse_args()
    bench_throughput(args.quick)
    bench_default_run(args.quick)
    bench_stiff_design(args.quick, 10.0 if args.quick else args.cap)


if __name__ == "__main__":
    main()
