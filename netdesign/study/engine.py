"""The study engine on Dask distributed: one task per grid point, rows stored as they finish.

* ``client`` given: the tasks run on that Dask cluster (a ``dask scheduler`` with
  ``dask worker`` processes, dask-jobqueue on SLURM, Kubernetes, ...).
* ``workers=1``: in-process, one point after the other (easy to debug, no Dask).
* otherwise: an embedded :class:`distributed.LocalCluster` with ``workers`` single-threaded
  worker processes (default: one per core), closed at the end.

Each worker pins its BLAS/OpenMP thread pools to one thread (threadpoolctl), so that
``workers`` processes use ``workers`` cores. The task of a worker that dies is rescheduled
by Dask on another worker, up to the scheduler's ``allowed-failures`` (2 on the embedded
cluster), after which the point is a row with status ``worker_lost``.
"""

from __future__ import annotations

import ast
import logging
import os
import signal
import sys
import threading
import uuid
import warnings
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd

import risk_core as rc
from netdesign.study.spec import Study, load_study_file, parse_study
from netdesign.study.store import ResultStore, frame
from netdesign.study.task import failed_row, run_point

__all__ = ["Task", "as_study", "execute", "run_study"]

#: One unit of work: (key, point, spec or None).
Task = tuple[str, dict[str, Any], Any]
_PINNED = False


def as_study(study: Study | str | Path | dict) -> Study:
    """A :class:`Study` from a Study, a STUDY.toml path or a dict (the parsed TOML)."""
    if isinstance(study, Study):
        return study
    if isinstance(study, dict):
        return parse_study(study)
    if isinstance(study, (str, Path)):
        return load_study_file(study)
    raise rc.InvalidParameterError(f"study must be a Study, a STUDY.toml path or a dict, got {type(study).__name__}")


def _pin_blas() -> None:
    """Limit BLAS/OpenMP to one thread in this (worker) process, once."""
    global _PINNED
    if not _PINNED:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=1)
        _PINNED = True


def _remote(point: dict[str, Any], key: str, spec: Any, keep_result: bool):
    """The task a Dask worker runs."""
    _pin_blas()
    return run_point(point, key, spec=spec, keep_result=keep_result)


_WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _ignore_sigint() -> Callable[[], None]:
    """Ignore SIGINT while the embedded cluster starts its worker processes; returns the restoring call.

    A process started meanwhile inherits the ignored SIGINT (an ignored signal stays ignored
    across ``exec``, and Python then installs no KeyboardInterrupt handler), so Ctrl-C reaches
    only this process, which stops the study once with "interrupted" instead of a
    KeyboardInterrupt traceback from every worker. A Ctrl-C during the start-up itself (a few
    seconds) is ignored; the workers are stopped by the cluster's close.
    """
    if threading.current_thread() is not threading.main_thread():  # pragma: no cover - signal needs the main thread
        return lambda: None
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    return lambda: signal.signal(signal.SIGINT, old)


def _unguarded_script() -> str | None:
    """The script whose unguarded top-level code is calling us, if any.

    Worker processes are started with the ``spawn`` method, which re-imports the main script in
    each of them: a call of :func:`run_study` at the top level of a script, outside
    ``if __name__ == "__main__":``, would start the study again in every worker. Returns the
    script's path when the script's own top-level frame is at a line outside such a block.
    """
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if not path or not str(path).endswith(".py"):
        return None  # an interactive session, a notebook, python -c: nothing to re-import
    frame, line = sys._getframe(1), None
    while frame is not None:
        if frame.f_code.co_name == "<module>" and os.path.abspath(frame.f_code.co_filename) == os.path.abspath(path):
            line = frame.f_lineno
        frame = frame.f_back
    if line is None:
        return None
    try:
        tree = ast.parse(Path(path).read_text(encoding="utf-8"))
    except (OSError, SyntaxError, UnicodeDecodeError, ValueError):
        return None
    for node in tree.body:
        if isinstance(node, ast.If) and _is_main_test(node.test) and node.lineno <= line <= node.end_lineno:
            return None
    return str(path)


def _is_main_test(test: ast.expr) -> bool:
    """``__name__ == "__main__"`` (either order)."""
    if not (isinstance(test, ast.Compare) and len(test.ops) == 1 and isinstance(test.ops[0], ast.Eq)):
        return False
    sides = [test.left, test.comparators[0]]
    return (any(isinstance(x, ast.Name) and x.id == "__name__" for x in sides)
            and any(isinstance(x, ast.Constant) and x.value == "__main__" for x in sides))


#: ``-W`` option for the multiprocessing resource tracker that starts with the worker processes: after
#: Ctrl-C it reports the killed workers' semaphores ("resource_tracker: There appear to be 2 leaked
#: semaphore objects") on stderr while it cleans them up, a second line after "interrupted".
_QUIET_TRACKER = "ignore:resource_tracker:UserWarning"


def _local_cluster(workers: int):
    import dask
    from distributed import Client, LocalCluster

    if _QUIET_TRACKER not in sys.warnoptions:  # child interpreters take their -W options from here
        sys.warnoptions.append(_QUIET_TRACKER)

    quiet = {"distributed.worker.daemon": False, "distributed.scheduler.allowed-failures": 2,
             "distributed.admin.system-monitor.gil.enabled": False,  # no GIL sampling thread
             "distributed.worker.profile.enabled": False}  # no 10 ms stack sampler stealing CPU from designs
    with dask.config.set(quiet):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               env=_WORKER_ENV, silence_logs=logging.CRITICAL)
        return cluster, Client(cluster)


def execute(tasks: list[Task], *, client=None, workers: int | None = None, keep_result: bool = False,
            on_done: Callable[[list[tuple[dict, Any]]], None] | None = None) -> None:
    """Run ``tasks`` and hand every batch of finished ``(row, result)`` pairs to ``on_done``.

    Parameters
    ----------
    tasks : list of (key, point, spec)
    client : distributed.Client, optional
        Run on this cluster; otherwise ``workers`` decides (1: in-process; default: a
        LocalCluster with one worker per core).
    keep_result : bool
        Ship the design result objects back with the rows.
    on_done : callable
        Called in the calling process with each batch, as soon as it is finished.

    Notes
    -----
    A task never raises (every failure of a design is a row), so Dask's ``retries`` are not
    used; a task whose worker dies is rescheduled by Dask until the scheduler's
    ``allowed-failures`` (2 on the embedded cluster, 3 by default elsewhere) is exhausted,
    then it is a ``worker_lost`` row.

    The embedded cluster's worker processes start with SIGINT ignored, so Ctrl-C interrupts
    only the calling process (one "interrupted", no traceback per worker). Called from the
    unguarded top level of a script (no ``if __name__ == "__main__":``), which worker processes
    would re-import and run again, the tasks run in-process instead, with a ``RuntimeWarning``.
    """
    if not tasks:
        return
    done = on_done or (lambda batch: None)
    if client is None and workers is not None and int(workers) < 1:
        raise rc.InvalidParameterError(f"--workers must be a positive integer, got {workers!r}")
    if client is None and (workers == 1 or (workers is None and (os.cpu_count() or 1) == 1)):
        return _in_process(tasks, keep_result, done)
    own = None
    if client is None:
        script = _unguarded_script()
        if script is not None:
            warnings.warn(f"netdesign: the study is run at the top level of {script} without "
                          "`if __name__ == \"__main__\":`, so worker processes (which re-import the script) cannot be "
                          "used: running its points in this process; put the call under that guard to use the cores",
                          RuntimeWarning, stacklevel=3)
            return _in_process(tasks, keep_result, done)
        restore = _ignore_sigint()
        try:
            own = _local_cluster(int(workers or os.cpu_count() or 1))
        finally:
            restore()
        client = own[1]
    try:
        _run_dask(client, tasks, keep_result, done)
    finally:
        if own is not None:
            cluster, own_client = own
            own_client.close()
            cluster.close()


def _in_process(tasks: list[Task], keep_result: bool, done) -> None:
    """Every task in this process, one after the other (BLAS pinned to one thread, as on a worker)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        for key, point, spec in tasks:
            out = run_point(point, key, spec=spec, keep_result=keep_result)
            done([out if keep_result else (out, None)])


def _run_dask(client, tasks: list[Task], keep_result: bool, done) -> None:
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    pending = {}
    for key, point, spec in tasks:
        f = client.submit(_remote, point, key, spec, keep_result, key=f"netdesign-point-{key}-{token}", pure=False)
        pending[f.key] = (f, key, point)
    try:
        for batch in as_completed([f for f, _, _ in pending.values()], with_results=False).batches():
            out = []
            for f in batch:
                _, key, point = pending.pop(f.key)
                if f.status == "finished":
                    res = f.result()
                    out.append(res if keep_result else (res, None))
                else:
                    exc = f.exception()
                    status = "worker_lost" if type(exc).__name__ == "KilledWorker" else "error"
                    out.append((failed_row(point, key, status, f"{type(exc).__name__}: {exc}"), None))
                f.release()
            done(out)
    finally:
        if pending:  # interrupted: the tasks in flight are lost, nothing else
            client.cancel([f for f, _, _ in pending.values()], force=True)


def _summary(counts: Counter, reused: int) -> list[str]:
    lines = [f"{status}: {n}" for status, n in sorted(counts.items())]
    if reused:
        lines.append(f"reused from earlier runs: {reused}")
    return lines


def execute_into_store(tasks: list, store, bar, counts, *, client=None, workers: int | None = None,
                       on_done, keep_result: bool = False) -> None:
    """:func:`execute` the tasks, then close the progress bar and finish the store.

    The store (if any) is compacted when every task finished, and its manifest written either way
    (``counts()`` gives the counts by status), so an interrupted run keeps what it finished.
    """
    complete = False
    try:
        execute(tasks, client=client, workers=workers, keep_result=keep_result, on_done=on_done)
        complete = True
    finally:
        bar.close()
        if store is not None:
            if complete:
                store.compact()
            store.write_manifest(complete=complete, counts=counts())


def run_study(study: Study | str | Path | dict, client=None, *, workers: int | None = None,
              out: str | Path | None = None, resume: bool = False, progress: bool | None = None,
              summary: Callable[[str], None] | None = None) -> pd.DataFrame:
    """Run every point of a study and return the tidy results.

    Parameters
    ----------
    study : Study, str, Path or dict
        A validated :class:`Study`, a STUDY.toml path or the parsed TOML as a dict.
    client : distributed.Client, optional
        An existing Dask client (any cluster); default: ``workers`` decides.
    workers : int, optional
        1: in-process; N > 1: an embedded LocalCluster with N single-threaded worker
        processes; default: one per core. Ignored when ``client`` is given.
    out : str or Path, optional
        Results directory (Parquet parts, ``study.toml``, ``manifest.json``). Without it the
        results are only returned.
    resume : bool, default False
        Allow ``out`` to hold another study's results (points with the same key are reused).
        Finished points of the same study are always reused.
    progress : bool, optional
        A tqdm progress bar on stderr; default: when stderr is a terminal.
    summary : callable, optional
        Receives one line per status when the study is done.

    Returns
    -------
    pandas.DataFrame
        One row per point in grid order; columns of :data:`netdesign.study.task.COLUMNS`
        with nullable dtypes (``<NA>`` where a value does not apply).

    Examples
    --------
    >>> df = run_study({"name": "doc", "design": {"candidates": "complete:5", "objective": "lambda2"},
    ...                 "sweep": {"budget": [2.0, 4.0]}}, workers=1)
    >>> [round(float(x), 6) for x in df["lambda2"]]  # 2B/(n-1)
    [1.0, 2.0]
    """
    from tqdm.auto import tqdm

    # before: workers=1.5 or "2" started a Dask cluster (and failed in it), out=3 was a TypeError, and
    # resume=True without out was ignored
    if workers is not None:
        workers = rc._validation.check_count("workers", workers, 1)
    if out is not None:
        out = rc._validation.check_path("out", out)
    elif resume:
        raise rc.InvalidParameterError("resume=True needs out (the results directory whose finished points are reused)")
    st = as_study(study)
    store = ResultStore(out, st, resume=resume) if out is not None else None
    done_df = store.done() if store is not None else frame([])
    finished = set(done_df["key"])
    tasks = [(k, p, None) for k, p in zip(st.keys, st.points) if k not in finished]
    counts = Counter(done_df["status"].astype(str))
    rows: list[dict] = []
    show = sys.stderr.isatty() if progress is None else bool(progress)
    bar = tqdm(total=len(tasks), desc=st.name, unit="pt", file=sys.stderr, disable=not show, dynamic_ncols=True,
               smoothing=0.1)

    def on_done(batch: list[tuple[dict, Any]]) -> None:
        new = [r for r, _ in batch]
        if store is not None:
            store.write(new)
        rows.extend(new)
        counts.update(r["status"] for r in new)
        bar.update(len(new))
        bar.set_postfix_str(", ".join(f"{s} {n}" for s, n in sorted(counts.items())), refresh=False)

    execute_into_store(tasks, store, bar, lambda: dict(counts), client=client, workers=workers, on_done=on_done)
    if summary is not None:
        for line in _summary(counts, len(done_df)):
            summary(line)
    df = pd.concat([done_df, frame(rows)], ignore_index=True) if len(done_df) else frame(rows)
    order = {k: i for i, k in enumerate(st.keys)}
    df = df.drop_duplicates("key", keep="last")
    return df.iloc[df["key"].map(order).argsort()].reset_index(drop=True)
