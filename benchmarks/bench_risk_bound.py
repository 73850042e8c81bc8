"""Benchmark: the certified lower bound on the risk-minimal worst-pair sigma (issues 7 and 14).

Each case and method runs in a fresh process (so the peak RSS is the method's own). For each case, in
the same run:

* the local design: :func:`netdesign.design.riskmin.minimize_risk` (``lower_bound=False``), or a
  cached design (``--cache DIR``: ``SPEC_B.json``, or ``SPEC_B_cC.json`` for a case with a ceiling,
  with ``weights`` (free weights, or the ``[u, v, w]`` triples of ``netdesign design --json``) and
  optionally ``pair_weights``, the optimiser's multipliers); its ``sigma_max`` is the upper end of the gap;
* the baseline: the bound of ``--baseline-rev`` (default ``main``; the packages at that revision,
  exported by ``git archive`` and put first on ``PYTHONPATH``), with the local design as reference (and the cached ``pair_weights``, if any); skipped above ``--baseline-max-n`` vehicles;
* the bound of this checkout, with the same reference (and the cached ``pair_weights``, if any);
* for both: bound value, gap ``1 - bound / sigma_max``, seconds (the proof grid of ``F`` is built
  before the timings), peak RSS of the process.

A case is ``SPEC:BUDGET`` or ``SPEC:BUDGET@CEILING`` (a numeric eigenvalue ceiling; default the
stability ceiling). ``CEILING_CASES`` (``--ceiling``) are the cases where the ceiling binds at the
reference: ``band:80:4`` with ceiling 12 (a local design of ``minimize_risk``, about 100 s, cached) and
``geometric:500:8:10`` at budget 5000 (cached only: the design takes minutes).

The machine is shared: set ``OPENBLAS_NUM_THREADS=1`` (two BLAS threads on two busy cores made one
1000 x 1000 eigendecomposition 13 s instead of 1.2 s) and quote the load average.

Usage::

    python3 benchmarks/bench_risk_bound.py                      # every case (local designs take minutes)
    python3 benchmarks/bench_risk_bound.py --cases band:100:5:1000 geometric:30:6:1:180
    python3 benchmarks/bench_risk_bound.py --cache /tmp/designs  # reuse local designs
    python3 benchmarks/bench_risk_bound.py --large --cache /tmp/designs --baseline-max-n 2000
    python3 benchmarks/bench_risk_bound.py --ceiling --cache /tmp/designs --baseline-max-n 2000

``--whole`` times what a user runs, ``netdesign design --candidates SPEC --budget B --json`` (design and bound,
in a fresh process each, the baseline revision first), on ``WHOLE_CASES`` (``geometric:30:6:S``, issue 14's row
"at most 10 s each") or ``--cases``; it prints sigma, gap and status of both and the seconds the result reports
(design and bound) besides the process's wall time and CPU time (imports and the report included; on a loaded
machine the CPU time is the better estimate of the quiet machine's wall time, the numerics being single-threaded)::

    python3 benchmarks/bench_risk_bound.py --whole
    python3 benchmarks/bench_risk_bound.py --whole --cases geometric:60:6:1:360
    python3 benchmarks/bench_risk_bound.py --whole --large      # WHOLE_LARGE_CASES: geometric:60:6:S at budget 360

``--large`` runs the cases ``LARGE`` (band:300:5, band:1000:5, band:2000:5 at B = 10 N) from cached designs
only (``SPEC_B.json`` as above; write them with ``minimize_risk(..., lower_bound=False)``: ``weights``,
``sigma_max`` and, as ``minimize_risk`` passes them, ``pair_weights`` =
:func:`netdesign.design.riskmin.bound_multipliers.kkt_pair_weights` at the design); a case without a cached
design is reported as ``n/a``.
"""

from __future__ import annotations

import argparse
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
#: ``--ceiling``: references on the eigenvalue ceiling above ``XSDP_MAX_N`` vehicles (issue 14).
CEILING_CASES = ("band:80:4:400@12", "geometric:500:8:10:5000")
#: ``--whole``: the whole design of the CLI (issue 14: at most 10 s each on a quiet machine, gap at most 5 %).
WHOLE_CASES = tuple(f"geometric:30:6:{s}:180" for s in range(1, 6))
#: ``--whole --large``: the whole CLI design at 60 vehicles (issue 14: gap at most 5 %; the saddle stage's SCS master).
WHOLE_LARGE_CASES = tuple(f"geometric:60:6:{s}:360" for s in range(1, 6))
ROOT = Path(__file__).resolve().parents[1]


def _split(case: str) -> tuple[str, float, float | None]:
    case, _, ceiling = case.partition("@")
    spec, budget = case.rsplit(":", 1)
    return spec, float(budget), float(ceiling) if ceiling else None


def _free_weights(spec, weights: list) -> list[float]:
    """Free weights from a list of floats, or from ``[u, v, w]`` triples (``netdesign design --json``)."""
    if not weights or not isinstance(weights[0], list):
        return [float(x) for x in weights]
    index = {(int(u), int(v)): e for e, (u, v) in enumerate(spec.edges)}
    out = [0.0] * spec.m
    for u, v, x in weights:
        out[index.get((int(u), int(v)), index.get((int(v), int(u))))] = float(x)
    return out


def _local(spec, spec_text: str, budget: float, ceiling: float | None, cache: str | None,
           cache_only: bool = False) -> dict | None:
    tail = "" if ceiling is None else f"_c{ceiling:g}"
    path = None if cache is None else Path(cache) / f"{spec_text.replace(':', '_')}_{budget:g}{tail}.json"
    if path is not None and path.is_file():
        out = json.loads(path.read_text())
        out["weights"] = _free_weights(spec, out["weights"])
        return out
    if int(spec_text.split(":")[1]) > 200 or cache_only:
        return None  # minimize_risk before issue 14 needs O(n^3 m) per step: days at n = 1000
    from netdesign.design.riskmin.minimize import minimize_risk

    t0 = time.perf_counter()
    r = minimize_risk(spec, budget=budget, lower_bound=False, random_starts=0)
    out = {"weights": [float(x) for x in r.weights], "sigma_max": float(r.sigma_max), "seconds": time.perf_counter() - t0}
    if path is not None:
        path.write_text(json.dumps(out))
    return out


def _baseline_tree(rev: str) -> str | None:
    """The packages at ``rev`` exported (``git archive``) into a temporary directory, for ``PYTHONPATH``."""
    out = Path(tempfile.mkdtemp(prefix="bench_baseline_"))
    try:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(out)], input=archive, check=True, capture_output=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return str(out)


def _child(case: str, method: str, args: argparse.Namespace) -> None:
    """One method (``base`` or ``new``) on one case, in this process; prints one JSON line."""
    from netdesign.design.riskmin.lower_bound import risk_lower_bound
    from netdesign.design.spec import make_spec
    from risk_core.minorants import minorant_grid

    spec_text, budget, ceiling = _split(case)
    spec = make_spec(spec_text, ceiling="stability" if ceiling is None else ceiling)
    minorant_grid(spec.params.tau, spec.params.beta, spec.ceiling)  # cached proof grid, not timed
    local = _local(spec, spec_text, budget, ceiling, args.cache, args.large)
    row: dict = {"case": case, "n": spec.n, "sigma": None if local is None else local["sigma_max"]}
    if local is None:
        print(json.dumps(row), flush=True)
        return
    if method == "base" and spec.n > args.baseline_max_n:
        print(json.dumps(row), flush=True)
        return
    w = np.asarray(local["weights"], dtype=float)
    t0 = time.perf_counter()
    b = risk_lower_bound(spec, budget, reference_weights=w, pair_weights=local.get("pair_weights"), time_limit=args.time_limit)
    row.update({method: b.value, f"{method}_s": time.perf_counter() - t0,
                f"{method}_rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024})
    print(json.dumps(row), flush=True)


def _run_child(case: str, method: str, args: argparse.Namespace, baseline: str | None) -> dict | str:
    """``method`` on ``case`` in a fresh process; ``base`` imports the packages exported at ``baseline``."""
    env = dict(os.environ)
    if method == "base":
        if baseline is None:
            return {"case": case}
        env["PYTHONPATH"] = os.pathsep.join([baseline, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    cmd = [sys.executable, __file__, "--child", case, "--method", method, "--baseline-rev", args.baseline_rev,
           "--baseline-max-n", str(args.baseline_max_n), "--time-limit", str(args.time_limit)]
    if args.cache:
        cmd += ["--cache", args.cache]
    if args.large or args.ceiling:
        cmd.append("--large")
    out = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env, cwd=tempfile.gettempdir())
    try:
        return json.loads(out.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError):
        return f"failed: {out.stderr.strip().splitlines()[-1:]}"


def _whole(case: str, baseline: str | None) -> dict | str:
    """``netdesign design`` on ``case`` in a fresh process (``baseline``: the exported packages first on the path)."""
    spec_text, budget, ceiling = _split(case)
    env = dict(os.environ)
    if baseline is not None:
        env["PYTHONPATH"] = os.pathsep.join([baseline, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    code = "import sys; from netdesign.cli import main; sys.exit(main(sys.argv[1:]))"
    cmd = [sys.executable, "-c", code, "design", "--candidates", spec_text, "--budget", f"{budget:g}", "--json"]
    if ceiling is not None:
        cmd += ["--ceiling", f"{ceiling:g}"]
    t0, cpu0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env, cwd=tempfile.gettempdir())
    wall, cpu1 = time.perf_counter() - t0, resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = cpu1.ru_utime + cpu1.ru_stime - cpu0.ru_utime - cpu0.ru_stime
    try:
        data = json.loads(out.stdout)
    except json.JSONDecodeError:
        return f"failed: {out.stderr.strip().splitlines()[-1:]}"
    bound = data.get("lower_bound") or {}
    return {"sigma": data["sigma_max"], "gap": data.get("gap"), "status": data["status"], "seconds": data["seconds"],
            "bound_s": bound.get("seconds"), "wall": wall, "cpu": cpu}


def _whole_main(args: argparse.Namespace) -> None:
    """``--whole``: baseline and this checkout, one case after the other (module notes)."""
    print(f"load average {os.getloadavg()[0]:.1f} (1 min), OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    print(f"{'case':<24}{'method':<10}{'sigma':>10} {'gap':>7} {'status':<10}{'design+bound s':>15}{'bound s':>9}"
          f"{'wall s':>8}{'CPU s':>7}")
    baseline = _baseline_tree(args.baseline_rev)
    for case in args.cases:
        for name, tree in (("baseline", baseline), ("new", None)):
            if name == "baseline" and baseline is None:
                continue
            r = _whole(case, tree)
            if isinstance(r, str):
                print(f"{case:<24}{name:<10}{r}")
                continue
            gap = "n/a" if r["gap"] is None else f"{100 * r['gap']:.2f}%"
            bound = "" if r["bound_s"] is None else f"{r['bound_s']:.1f}"
            print(f"{case:<24}{name:<10}{r['sigma']:>10.6f} {gap:>7} {r['status']:<10}{r['seconds']:>15.1f}{bound:>9}"
                  f"{r['wall']:>8.1f}{r['cpu']:>7.1f}", flush=True)


def _fmt(row: dict, key: str) -> str:
    if row.get(key) is None or row.get("sigma") is None:
        return f"{'n/a':>10} {'':>7} {'':>6} {'':>6}"
    gap = 100 * (1 - row[key] / row["sigma"])
    return f"{row[key]:>10.6f} {gap:>6.2f}% {row[key + '_s']:>6.1f} {row[key + '_rss']:>6.0f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="*", default=None, help="SPEC:BUDGET items (default: CASES, or LARGE)")
    parser.add_argument("--large", action="store_true", help="the cases at scale, from cached designs only")
    parser.add_argument("--ceiling", action="store_true", help="the ceiling-binding cases (CEILING_CASES)")
    parser.add_argument("--whole", action="store_true", help="the whole CLI design (WHOLE_CASES), baseline and new")
    parser.add_argument("--cache", help="directory of cached local designs (written when missing)")
    parser.add_argument("--baseline-rev", default="main", help="git revision of the baseline bound (default: main)")
    parser.add_argument("--baseline-max-n", type=int, default=200, help="largest n for the baseline")
    parser.add_argument("--time-limit", type=float, default=60.0, help="time_limit of risk_lower_bound (s)")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("--method", choices=("base", "new"), default="new", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.cases is None:
        args.cases = list((WHOLE_LARGE_CASES if args.large else WHOLE_CASES) if args.whole
                          else CEILING_CASES if args.ceiling else LARGE if args.large else CASES)
    if args.whole:
        _whole_main(args)
        return
    if args.child:
        _child(args.child, args.method, args)
        return
    print(f"load average {os.getloadavg()[0]:.1f} (1 min), OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    header = (f"{'case':<24}{'sigma local':>12}  {'baseline':>10} {'gap':>7} {'s':>6} {'MB':>6}"
              f"  {'new':>10} {'gap':>7} {'s':>6} {'MB':>6}")
    print(header)
    print("-" * len(header))
    baseline = _baseline_tree(args.baseline_rev)
    for case in args.cases:
        rows = [_run_child(case, method, args, baseline) for method in ("base", "new")]
        failed = [r for r in rows if isinstance(r, str)]
        if failed:
            print(f"{case:<24} {failed[0]}")
            continue
        row = {**rows[0], **rows[1]}
        sigma = f"{row['sigma']:>12.6f}" if row.get("sigma") is not None else f"{'n/a':>12}"
        print(f"{case:<24}{sigma}  {_fmt(row, 'base')}  {_fmt(row, 'new')}", flush=True)


if __name__ == "__main__":
    main()
