"""Start-up time of the command line against a bare interpreter (issue 9, item 1.8).

Runs ``python -c pass`` (the baseline), ``python -c "import netdesign"``, ``netdesign stability``,
``netdesign risk`` and ``netdesign problems`` as fresh processes, several repetitions each,
interleaved so that machine load affects all alike, and prints median wall times and the ratio
to the baseline measured in the same run.

With ``--other DIR`` the same commands also run from another source tree (``PYTHONPATH=DIR``), e.g.
an export of main (``git archive main | tar -x -C DIR; ln -s DIR/problems DIR/netdesign/problems``),
interleaved with this one.

Usage::

    python benchmarks/bench_startup.py [--repeat 7] [--other DIR]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

CASES = {
    "python -c pass (baseline)": ["-c", "pass"],
    "import netdesign": ["-c", "import netdesign"],
    "import risk_core": ["-c", "import risk_core"],
    "netdesign stability": ["-m", "netdesign.cli", "stability"],
    "netdesign risk": ["-m", "netdesign.cli", "risk"],
    "netdesign problems": ["-m", "netdesign.cli", "problems"],
}


def _wall(args: list[str], env: dict | None = None) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, *args], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
                   cwd=tempfile.gettempdir())  # not the repository: sys.path[0] would shadow --other
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=7, help="repetitions of each case (default 7)")
    p.add_argument("--other", metavar="DIR", help="also run the commands from this source tree (PYTHONPATH=DIR)")
    args = p.parse_args(argv)
    cases = {name: (case, None) for name, case in CASES.items()}
    if args.other:
        env = {**os.environ, "PYTHONPATH": args.other}
        cases.update({f"other: {name}": (case, env) for name, case in CASES.items()
                      if name not in ("python -c pass (baseline)", "netdesign problems")})
    times: dict[str, list[float]] = {name: [] for name in cases}
    for case, env in cases.values():  # warm the file cache
        _wall(case, env)
    for _ in range(args.repeat):
        for name, (case, env) in cases.items():
            times[name].append(_wall(case, env))
    base = statistics.median(times["python -c pass (baseline)"])
    print(f"{'case':<34} {'median s':>9} {'min s':>7} {'max s':>7} {'ratio':>7}   ({args.repeat} runs each)")
    for name, values in times.items():
        med = statistics.median(values)
        print(f"{name:<34} {med:9.3f} {min(values):7.3f} {max(values):7.3f} {med / base:7.1f}")


if __name__ == "__main__":
    main()
