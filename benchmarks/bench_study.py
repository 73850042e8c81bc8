"""Benchmark of the study engine (issue 10): scaling, per-task overhead and resume time.

A study of ``--points`` risk-minimal designs (default 40, band:N:3 candidates at n = 20,
budgets log-spaced, one random start, without the global lower bound: the local designs
alone) is run, in the same process and on the same machine:

1. directly: :func:`netdesign.minimize_risk` in a loop (the baseline of the overhead);
2. by the engine in-process (``workers=1``) with the Parquet store;
3. on a LocalCluster with 1 worker and with 2 workers (clusters started and warmed up
   before the clock starts; their start-up time is reported separately);
4. a rerun of the finished study (resume: nothing to compute).

Targets: speed-up 2 workers vs 1 worker >= 1.7; engine overhead per task vs the direct
call <= 5 %; resume of a finished study <= 2 s.

Usage::

    OMP_NUM_THREADS=1 python3 benchmarks/bench_study.py [--points 40] [--n 20] [--out DIR]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path


def study(points: int, n: int) -> dict:
    return {"name": f"bench-{points}x-n{n}",
            "design": {"candidates": f"band:{n}:3", "objective": "risk", "random_starts": 1, "lower_bound": False},
            "sweep": {"budget": {"start": 1.5 * n, "stop": 30.0 * n, "num": points, "scale": "log"}}}


def _spin(seconds: float) -> int:
    end, k = time.perf_counter() + seconds, 0
    while time.perf_counter() < end:
        k += 1
    return k


def machine_parallelism(seconds: float = 3.0) -> float:
    """How many cores this process can get now: busy-loop throughput of 2 processes over 1.

    On a shared machine the speed-up of the engine cannot exceed this ratio.
    """
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(2) as pool:
        one = pool.submit(_spin, seconds).result()
        two = sum(f.result() for f in [pool.submit(_spin, seconds) for _ in range(2)])
    return two / one


def warm_cluster(workers: int):
    from netdesign.study.engine import _local_cluster

    t0 = time.perf_counter()
    cluster, client = _local_cluster(workers)
    client.run(lambda: __import__("netdesign.design.riskmin.minimize"))  # the import every worker pays once
    return cluster, client, time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--points", type=int, default=40)
    p.add_argument("--n", type=int, default=20)
    p.add_argument("--out", type=Path, default=None, help="results directory (default: a temporary one)")
    args = p.parse_args()

    from netdesign import minimize_risk, run_study
    from netdesign.study.spec import parse_study
    from netdesign.study.task import _params, _spec

    st = parse_study(study(args.points, args.n))
    capacity = machine_parallelism()
    out = args.out or Path(tempfile.mkdtemp(prefix="bench-study-"))
    print(f"study: {len(st)} risk-minimal designs on band:{args.n}:3, budgets "
          f"{st.points[0]['budget']:g}..{st.points[-1]['budget']:g} (log); machine shared with other work")

    t0 = time.perf_counter()
    direct = []
    for point in st.points:
        spec = _spec(point, _params(point))
        s = time.perf_counter()
        r = minimize_risk(spec, budget=point["budget"], random_starts=1, seed=0, lower_bound=False)
        direct.append((time.perf_counter() - s, r.sigma_max))
    t_direct = time.perf_counter() - t0

    shutil.rmtree(out / "inproc", ignore_errors=True)
    t0 = time.perf_counter()
    df1 = run_study(st, workers=1, out=out / "inproc")
    t_inproc = time.perf_counter() - t0
    t0 = time.perf_counter()
    again = run_study(st, workers=1, out=out / "inproc")
    t_resume = time.perf_counter() - t0
    assert len(again) == len(st)

    times = {}
    for workers in (1, 2):
        cluster, client, start = warm_cluster(workers)
        try:
            t0 = time.perf_counter()
            df = run_study(st, client)
            times[workers] = (time.perf_counter() - t0, start)
        finally:
            client.close()
            cluster.close()
        assert (df["status"].isin(["certified", "local"])).all(), df["status"].value_counts()
        diff = abs(df["sigma_max"].astype(float).to_numpy() / df1["sigma_max"].astype(float).to_numpy() - 1).max()
        print(f"LocalCluster({workers}) vs in-process: max relative difference of sigma_max {diff:.1e}")

    same = max(abs(a - b) for (_, a), b in zip(direct, df1["sigma_max"].astype(float)))
    overhead = (t_inproc - t_direct) / t_direct
    speedup = times[1][0] / times[2][0]
    print(f"{'run':44s} {'wall s':>9s} {'per task s':>11s}")
    print(f"{'direct minimize_risk loop (baseline)':44s} {t_direct:9.2f} {t_direct / len(st):11.3f}")
    print(f"{'engine in-process, Parquet store':44s} {t_inproc:9.2f} {t_inproc / len(st):11.3f}")
    for w in (1, 2):
        print(f"{f'LocalCluster, {w} worker(s) (start-up {times[w][1]:.1f} s excluded)':44s} {times[w][0]:9.2f} "
              f"{times[w][0] / len(st):11.3f}")
    print(f"{'resume of the finished study':44s} {t_resume:9.2f}")
    print()
    print(f"speed-up 2 workers vs 1 worker: {speedup:.2f}x (target >= 1.7); the machine offered "
          f"{capacity:.2f}x to 2 busy processes vs 1 at the start of this run")
    print(f"speed-up 2 workers vs the direct loop: {t_direct / times[2][0]:.2f}x")
    print(f"engine overhead per task vs the direct call: {100 * overhead:+.1f} % (target <= 5 %)")
    print(f"resume time of a finished study: {t_resume:.2f} s (target <= 2 s)")
    print(f"same designs: max |sigma_max(engine) - sigma_max(direct)| = {same:.2e}")


if __name__ == "__main__":
    main()
