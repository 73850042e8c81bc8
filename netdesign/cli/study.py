"""``netdesign study``: a grid of designs on Dask, with tidy Parquet results, resume and progress.

``netdesign study STUDY.toml [--workers N | --scheduler tcp://HOST:PORT] [--out DIR] [--resume]
[--plot [FILE.png]] [--heatmap X,Y] [--json]``

Exit status: 0 when every point has a result; 1 when some points failed (they are rows with
their status and message); 2 for an invalid study file or option (before any work); 130
when interrupted (finished points are kept, ``--resume`` continues).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path

__all__ = ["add_engine_options", "available_cores", "connect", "format_study", "register", "sigterm_as_interrupt"]

_TABLE_ROWS = 60
#: How long ``--scheduler`` waits for the scheduler to answer.
CONNECT_TIMEOUT = "10s"


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the system reports it)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _positive_int(name: str, *, cores: bool = False):
    def parse(text: str) -> int:
        from risk_core._validation import parse_integer  # ASCII digits: int() also reads '1_0' and '١'

        try:
            value = parse_integer(text, name)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a positive integer, got {text!r}") from None
        if value < 1:
            raise argparse.ArgumentTypeError(f"{name} must be a positive integer, got {text!r}")
        if cores and value > available_cores():
            raise argparse.ArgumentTypeError(
                f"{name} {value}: this machine has {available_cores()} core(s) and each worker process uses one; give "
                f"at most {available_cores()} (more processes only compete for the cores), or --scheduler for a "
                "cluster")
        return value
    return parse


def _scheduler_address(text: str) -> str:
    """``--scheduler``: an address; '' used to mean a local cluster, silently (for ``study`` and ``budgets``)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("--scheduler must not be empty: give the scheduler's address "
                                         "(tcp://HOST:PORT), or leave the option out for a local cluster")
    return text


def _axes_pair(text: str) -> tuple[str, str]:
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 2 or not all(parts):
        raise argparse.ArgumentTypeError(f"--heatmap must be two axes X,Y (e.g. budget,tau), got {text!r}")
    return parts[0], parts[1]


def add_engine_options(p: argparse.ArgumentParser, *, default_workers: str) -> None:
    """``--workers``, ``--scheduler``, ``--out`` and ``--resume`` (shared by ``study`` and ``budgets``)."""
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_positive_int("--workers", cores=True), metavar="N",
                       help=f"worker processes of an embedded Dask LocalCluster, one thread each; 1 runs in-process "
                       f"(default: {default_workers})")
    where.add_argument("--scheduler", type=_scheduler_address, metavar="tcp://HOST:PORT",
                       help="run on an existing Dask cluster (dask scheduler + dask worker, dask-jobqueue, Kubernetes)")
    p.add_argument("--resume", action="store_true",
                   help="reuse the finished points in --out even if it holds another study (a rerun of the same "
                   "study always skips finished points)")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``study`` to the ``netdesign`` sub-command parser."""
    p = sub.add_parser("study", help="run a grid of designs (STUDY.toml) on Dask; tidy Parquet results, resume",
                       description="Run every point of a study file (a base problem plus sweep axes) as one Dask "
                       "task, store one tidy row per point as Parquet in --out as tasks finish, and skip finished "
                       "points when run again.")
    p.add_argument("study", help="the study file (TOML)")
    add_engine_options(p, default_workers="one per core")
    p.add_argument("--out", metavar="DIR", default="study-results",
                   help="results directory: Parquet parts, study.toml, manifest.json (default: study-results)")
    p.add_argument("--plot", nargs="?", const="", metavar="FILE.png",
                   help="summary figures (default file: DIR/study.png)")
    p.add_argument("--heatmap", type=_axes_pair, metavar="X,Y", help="axes of the sigma_max heat map of --plot")
    p.add_argument("--json", action="store_true", help="print one strict JSON object on stdout")
    p.set_defaults(func=cmd_study)


def sigterm_as_interrupt() -> None:
    """Make SIGTERM behave like Ctrl-C (finished points are already on disk)."""
    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        pass


def connect(address: str):
    """A Dask client of the scheduler at ``address`` (exit 2 with one line if it does not answer)."""
    import risk_core as rc

    try:
        from distributed import Client

        return Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as exc:
        raise rc.InvalidParameterError(f"--scheduler: cannot connect to {address!r}: {exc}") from None


#: Sweep axes a heat map can show (numbers; ``candidates`` is a set of graphs).
_HEAT_AXES = ("budget", "tau", "beta", "g", "d", "c", "eps", "weights_seed")


def _check_heatmap(heatmap: tuple[str, str] | None, study) -> None:
    """``--heatmap X,Y`` must name two different numeric axes the study sweeps (before any work)."""
    import risk_core as rc

    if heatmap is None:
        return
    swept = [a for a in study.axes if a in _HEAT_AXES]
    bad = [a for a in heatmap if a not in swept]
    if bad or heatmap[0] == heatmap[1]:
        raise rc.InvalidParameterError(f"--heatmap {','.join(heatmap)}: give two different numeric axes that "
                                       f"{study.name!r} sweeps ({', '.join(swept) or 'none'})")


def cmd_study(args: argparse.Namespace) -> int:
    from netdesign.cli.common import _emit
    from netdesign.study.engine import run_study
    from netdesign.study.spec import load_study_file
    from netdesign.study.task import FAILED

    study = load_study_file(args.study)  # the whole file is validated before any work
    _check_heatmap(args.heatmap, study)
    if args.heatmap is not None and args.plot is None:  # before: accepted, and no figure was drawn
        import risk_core as rc

        raise rc.InvalidParameterError(f"--heatmap {','.join(args.heatmap)} is a panel of the --plot figure: add "
                                       "--plot [FILE.png] (default DIR/study.png), or leave --heatmap out")
    sigterm_as_interrupt()
    client = connect(args.scheduler) if args.scheduler else None
    lines: list[str] = []
    try:
        df = run_study(study, client, workers=args.workers, out=args.out, resume=args.resume, summary=lines.append)
    finally:
        if client is not None:
            client.close()
    for line in lines:
        sys.stderr.write(f"{line}\n")
    if args.plot is not None:
        from netdesign.cli.common import write_output
        from netdesign.plots.study import plot_study

        target = args.plot or str(Path(args.out) / "study.png")  # the folder was checked with --out
        write_output(target, "--plot", lambda path: plot_study(df, path, heatmap=args.heatmap))
    records = [{k: (None if _missing(v) else v) for k, v in r.items()} for r in df.astype(object).to_dict("records")]
    counts = df["status"].value_counts().to_dict()
    _emit({"study": study.name, "out": str(Path(args.out).resolve()), "points": len(df),
           "counts": {str(k): int(v) for k, v in sorted(counts.items())}, "rows": records}, args,
          format_study(df, study.name, args.out))
    failed = df[df["status"].isin(FAILED)]
    if len(failed):
        first = failed.iloc[0]
        sys.stderr.write(f"netdesign: {len(failed)} of {len(df)} point(s) failed; first: {first['status']}: "
                         f"{first['message']}\n")
        return 1
    return 0


def _missing(v: object) -> bool:
    import pandas as pd

    return v is None or v is pd.NA


def format_study(df, name: str, out: str) -> str:
    """Readable summary table of a study's rows (the first rows when there are many)."""
    from netdesign.cli.common import table

    cols = ["candidates", "objective", "budget", "tau", "status", "lambda2", "sigma_max", "sigma_lower_bound", "gap",
            "worst_evar", "d_min", "seconds"]
    shown = df.head(_TABLE_ROWS)
    rows = [[("-" if _missing(r[c]) else r[c] if not isinstance(r[c], float) else float(r[c])) for c in cols]
            for _, r in shown.astype(object).iterrows()]
    from netdesign.cli.common import display_path

    out = display_path(out)
    lines = [f"study {name}: {len(df)} points, results in {out} (netdesign.load_study({out!r}))", "",
             table(["candidates", "objective", "budget", "tau", "status", "lambda_2", "sigma_max", "sigma_lower",
                    "gap", "worst EVaR", "d_min", "s"], rows)]
    if len(df) > _TABLE_ROWS:
        lines.append(f"... {len(df) - _TABLE_ROWS} more rows in the Parquet results")
    return "\n".join(lines)
