"""Benchmark: wall time to a certified max-lambda_2 design on complete candidate sets.

Compares, in the same run and each in a fresh worker process (imports excluded),

* ``ours``: :func:`netdesign.maximize_lambda2` -- the sparse rank-one-shifted SDP
  (``vec L(w) = A w``) with its ceiling LMI, solver chosen automatically (SCS above
  40 vehicles; Clarabel also timed up to ``--ours-clarabel-up-to``), including the
  restoration and the full independent certificate (eigendecomposition, Lagrangian
  dual bound, risk report of every pair);
* ``projected``: the straightforward cvxpy formulation
  ``maximise t s.t. Bp @ diag(w) @ Bp.T >> t I, sum(w) <= B, w >= 0`` with the dense
  projected incidence matrix ``Bp``, with SCS and with Clarabel, followed by an
  ``eigvalsh`` check of its weights. It has no ceiling LMI (the ceiling is inactive
  here), so it solves a smaller problem than ours: the comparison favours it.

The budget is ``B = 25 (n - 1)``: the optimum is uniform with ``lambda_2* = 2B/(n-1) = 50``,
below the stability and monotone ceilings (~157, ~151) at every n.

A worker that exceeds ``--memory-gb`` (address-space limit) or ``--timeout`` is reported
as failed, with the time it had used; the speed-up is then a lower bound.

Usage::

    python3 benchmarks/bench_design.py                 # n = 60, 100, 200
    python3 benchmarks/bench_design.py --quick         # n = 60 only
    python3 benchmarks/bench_design.py --skip-baseline-above 60

Targets (issue 3): n = 100 at least 5x faster than the fastest straightforward
formulation; n = 200 within 60 s on 2 cores; lambda_2 within 1e-4 relative of the optimum.

Issue 8 (``--sparse``): sparse candidate sets, B = 10 N, each design in a fresh worker
(peak RSS from ``resource.getrusage``): the automatic choice (sparse formulation on
sparse candidates) against the dense formulation (today's implementation, SCS) as
baseline, alternated, with ``--baseline-timeout`` on the baseline (a timed-out baseline
gives a lower bound on the ratio). Cases: band:100:5, band:200:5, band:1000:5, a
seeded random geometric graph of 500 vehicles with mean degree ~8 (``geometric:500:8:10``), and
complete:400 / complete:800 (dense candidates: the automatic choice is the dense one).
Targets: band:200:5 <= 5 s and band:1000:5 <= 60 s certified (gap <= 1e-4), geometric:500:8:10 <= 60 s,
band:100:5 >= 50x faster than the baseline with the same lambda_2 within 1e-4,
complete:400 <= 14 s, peak RSS of band:1000:5 < 2 GiB.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

LAMBDA2 = 50.0


def budget(n: int) -> float:
    return LAMBDA2 * (n - 1) / 2.0


def sparse_worker(task: dict) -> dict:
    from netdesign.design import Designer, make_spec

    start = time.perf_counter()
    spec = make_spec(task["candidates"])
    r = Designer(spec, formulation=task["formulation"], progress=False).maximize(task["budget"])
    seconds = time.perf_counter() - start
    return {"seconds": seconds, "lambda2": r.lambda2, "status": r.status, "solver": r.solver,
            "formulation": r.formulation, "gap": r.certificate.gap, "m": spec.m, "n": spec.n,
            "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def worker(task: dict) -> dict:
    import warnings

    if task.get("method") == "issue8":
        return sparse_worker(task)

    import numpy as np

    import risk_core as rc
    from netdesign import maximize_lambda2
    from netdesign.design.lambda2.sdp import projected_max_lambda2_problem
    from netdesign.design.solvers import SCS_EPS

    n, solver = task["n"], task["solver"]
    if task["method"] == "ours":
        start = time.perf_counter()
        r = maximize_lambda2(f"complete:{n}", budget=budget(n), solver=solver)
        return {"seconds": time.perf_counter() - start, "lambda2": r.lambda2, "status": r.status,
                "solver": r.solver, "gap": r.certificate.gap}
    graph = rc.graph_from_spec(f"complete:{n}")
    start = time.perf_counter()
    problem, w, _t = projected_max_lambda2_problem(n, graph.edges, budget=budget(n), ceiling=None)
    opts = {"eps_abs": SCS_EPS, "eps_rel": SCS_EPS, "max_iters": 200_000} if solver == "scs" else {}
    if task.get("backend"):
        opts["canon_backend"] = task["backend"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        problem.solve(solver=solver.upper(), **opts)
    weights = np.clip(np.asarray(w.value, dtype=float), 0, None)
    lam = np.linalg.eigvalsh(rc.PlatoonGraph(n, graph.edges, weights).laplacian())
    return {"seconds": time.perf_counter() - start, "lambda2": float(lam[1]), "status": str(problem.status),
            "solver": solver, "gap": None, "solve_seconds": problem.solver_stats.solve_time}


def run_task(task: dict, *, memory_gb: float, timeout: float) -> dict:
    def limit() -> None:
        cap = int(memory_gb * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))

    start = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, __file__, "--worker", json.dumps(task)], capture_output=True, text=True,
                              timeout=timeout, preexec_fn=limit)
    except subprocess.TimeoutExpired:
        return {"failed": f"timeout after {timeout:.0f} s", "seconds": time.perf_counter() - start}
    elapsed = time.perf_counter() - start
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
        why = "out of memory" if ("MemoryError" in proc.stderr or "bad_alloc" in proc.stderr or proc.returncode < 0) \
            else "error"
        return {"failed": f"{why} (limit {memory_gb:g} GB): {tail[:80]}", "seconds": elapsed}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="only n = 60")
    parser.add_argument("--sizes", type=lambda s: [int(x) for x in s.split(",")], help="comma-separated n")
    parser.add_argument("--skip-baseline-above", type=int, default=100, metavar="N",
                        help="skip the projected formulation for n > N (default 100)")
    parser.add_argument("--ours-clarabel-up-to", type=int, default=60, metavar="N",
                        help="also time our formulation with Clarabel for n <= N (default 60)")
    parser.add_argument("--baseline-backend", default=None,
                        help="cvxpy canon_backend of the baseline (default: cvxpy's)")
    parser.add_argument("--memory-gb", type=float, default=None, help="address-space limit per worker "
                        "(default: 80%% of physical memory)")
    parser.add_argument("--timeout", type=float, default=1800.0, help="seconds per worker (default 1800)")
    parser.add_argument("--sparse", action="store_true", help="issue 8: sparse candidate sets (see the notes)")
    parser.add_argument("--cases", help="--sparse: comma-separated candidate sets (default: all of issue 8)")
    parser.add_argument("--baseline-timeout", type=float, default=300.0,
                        help="--sparse: seconds for the dense baseline (default 300)")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.worker:
        print(json.dumps(worker(json.loads(args.worker))))
        return 0
    memory = args.memory_gb or 0.8 * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    if args.sparse:
        return sparse_main(args, memory)
    sizes = [60] if args.quick else (args.sizes or [60, 100, 200])
    import cvxpy

    from netdesign.design.solvers import SCS_EPS
    print(f"# bench_design: complete candidates, B = 25 (n-1), lambda_2* = {LAMBDA2:g}; cores {os.cpu_count()}; "
          f"cvxpy {cvxpy.__version__}; SCS eps {SCS_EPS:g}; worker limits {memory:.1f} GB, {args.timeout:.0f} s",
          flush=True)
    rows = _dense_table(args, sizes, memory)
    print()
    return _dense_summary(rows, sizes)


def _dense_table(args, sizes: list[int], memory: float) -> list[dict]:
    """Run our formulation and the projected baseline at every size; print one row per run."""
    header = (f"{'n':>4} {'m':>6}  {'formulation':<26} {'solver':<9} {'seconds':>9} {'lambda_2':>15} {'rel.err':>8} "
              f"{'cert.gap':>8}  status")
    print(header)
    print("-" * len(header), flush=True)
    rows = []
    for n in sizes:
        tasks = [{"n": n, "method": "ours", "solver": None}]
        if n <= args.ours_clarabel_up_to:
            tasks.append({"n": n, "method": "ours", "solver": "clarabel"})
        if n <= args.skip_baseline_above:
            tasks += [{"n": n, "method": "projected", "solver": s, "backend": args.baseline_backend}
                      for s in ("scs", "clarabel")]
        for task in tasks:
            r = {**run_task(task, memory_gb=memory, timeout=args.timeout), "task": task, "n": n,
                 "method": task["method"]}
            rows.append(r)
            name = "ours (sparse shift)" if task["method"] == "ours" else "projected Bp diag(w) Bp^T"
            m = n * (n - 1) // 2
            if "failed" in r:
                print(f"{n:>4} {m:>6}  {name:<26} {task['solver'] or 'auto':<9} {r['seconds']:>9.2f}  FAILED: "
                      f"{r['failed']}",
                      flush=True)
                continue
            r["rel_err"] = abs(r["lambda2"] - LAMBDA2) / LAMBDA2
            gap = f"{r['gap']:>8.1e}" if r["gap"] is not None else f"{'-':>8}"
            print(f"{n:>4} {m:>6}  {name:<26} {r['solver']:<9} {r['seconds']:>9.2f} {r['lambda2']:>15.10f} "
                  f"{r['rel_err']:>8.1e} {gap}  {r['status']}", flush=True)
    return rows


def _dense_summary(rows: list[dict], sizes: list[int]) -> int:
    """The speed-up per size against the fastest baseline of the same run, and the targets (exit status)."""
    ok, unverified = True, []
    for n in sizes:
        ours = [r for r in rows if r["n"] == n and r["method"] == "ours" and r["task"]["solver"] is None][0]
        if "failed" in ours:
            print(f"n = {n}: ours FAILED")
            ok = False
            continue
        line = (f"n = {n}: ours {ours['seconds']:.2f} s ({ours['solver']}, {ours['status']}, "
                f"rel. error {ours['rel_err']:.1e})")
        base = [r for r in rows if r["n"] == n and r["method"] == "projected"]
        for r in base:
            if "failed" in r:
                line += f"; projected+{r['task']['solver']} failed after {r['seconds']:.1f} s"
            else:
                ratio = r["seconds"] / ours["seconds"]
                line += f"; projected+{r['task']['solver']} {r['seconds']:.2f} s = {ratio:.0f}x"
        done = [r for r in base if "failed" not in r]
        if done:
            fastest = min(r["seconds"] for r in done)
            line += f"; speed-up vs fastest projected {fastest / ours['seconds']:.0f}x"
            ok &= fastest >= 5 * ours["seconds"]
        elif base:
            unverified.append(n)
        print(line)
        ok &= ours["rel_err"] <= 1e-4 and ours["status"] == "optimal"
        if n == 200:
            ok &= ours["seconds"] <= 60
    if unverified:
        print(f"speed-up not measurable for n = {', '.join(map(str, unverified))}: every projected run failed")
    print("targets met" if ok else "TARGETS NOT MET")
    return 0 if ok else 1


SPARSE_CASES = ["band:100:5", "band:200:5", "band:1000:5", "geometric:500:8:10", "complete:400", "complete:800"]
_BASELINE_UP_TO = {"band:100:5", "band:200:5"}  # complete: the automatic choice is the dense one itself


def sparse_main(args, memory: float) -> int:
    import cvxpy

    cases = args.cases.split(",") if args.cases else SPARSE_CASES
    print(f"# bench_design --sparse: B = 10 N; cores {os.cpu_count()} (shared); cvxpy {cvxpy.__version__}; "
          f"worker limits {memory:.1f} GB, {args.timeout:.0f} s (baseline {args.baseline_timeout:.0f} s)", flush=True)
    header = (f"{'candidates':<17} {'n':>5} {'m':>6}  {'formulation':<11} {'solver':<9} {'seconds':>9} "
              f"{'lambda_2':>14} {'cert.gap':>8} {'RSS MB':>7}  status")
    print(header)
    print("-" * len(header), flush=True)
    results: dict[tuple[str, str], dict] = {}
    for name in cases:
        n = int(name.split(":")[1])
        budget = 10.0 * n
        runs = [("auto", args.timeout)]
        if name in _BASELINE_UP_TO:
            runs.append(("dense", args.baseline_timeout))
        for formulation, timeout in runs:
            task = {"method": "issue8", "candidates": name, "budget": budget,
                    "formulation": None if formulation == "auto" else formulation}
            r = run_task(task, memory_gb=memory, timeout=timeout)
            results[(name, formulation)] = r
            label = "auto" if formulation == "auto" else "dense (base)"
            if "failed" in r:
                print(f"{name:<17} {n:>5} {'':>6}  {label:<11} {'':<9} {r['seconds']:>9.2f}  FAILED: {r['failed']}",
                      flush=True)
                continue
            label = r["formulation"] + ("" if formulation == "auto" else " (base)")
            print(f"{name:<17} {r['n']:>5} {r['m']:>6}  {label:<11} {r['solver']:<9} {r['seconds']:>9.2f} "
                  f"{r['lambda2']:>14.9f} {r['gap']:>8.1e} {r['rss_mb']:>7.0f}  {r['status']}", flush=True)
    print()
    ok = True
    limits = {"band:200:5": 5.0, "band:1000:5": 60.0, "geometric:500:8:10": 60.0, "complete:400": 14.0}
    for name in cases:
        new, base = results.get((name, "auto")), results.get((name, "dense"))
        if new is None or "failed" in new:
            print(f"{name}: FAILED")
            ok = False
            continue
        line = f"{name}: {new['seconds']:.2f} s ({new['formulation']}, {new['status']}, gap {new['gap']:.1e})"
        good = new["status"] == "optimal" and new["gap"] <= 1e-4
        if name in limits:
            good &= new["seconds"] <= limits[name]
            line += f", limit {limits[name]:g} s"
        if base is not None:
            if "failed" in base:
                line += f"; baseline failed after {base['seconds']:.0f} s ({base['failed']}): >= " \
                        f"{base['seconds'] / new['seconds']:.0f}x"
            else:
                ratio = base["seconds"] / new["seconds"]
                diff = abs(base["lambda2"] - new["lambda2"]) / new["lambda2"]
                line += f"; baseline {base['seconds']:.2f} s ({base['status']}) = {ratio:.1f}x, lambda_2 diff {diff:.1e}"
                if name == "band:100:5":
                    good &= ratio >= 50 and diff <= 1e-4
        if name == "band:1000:5":
            good &= new["rss_mb"] < 2048
            line += f", peak RSS {new['rss_mb']:.0f} MB"
        print(line + ("" if good else "  <- TARGET NOT MET"))
        ok &= good
    print("targets met" if ok else "TARGETS NOT MET")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
