"""Studies on real Dask clusters: an embedded LocalCluster, an external ``dask scheduler`` with two
``dask worker`` processes on 127.0.0.1, and a study killed mid-way and resumed."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from netdesign import load_study, run_study
from netdesign.cli import main
from netdesign.cli.study import available_cores
from netdesign.study.spec import load_study_file

STUDY = """
name = "dask-small"
[design]
candidates = "band:8:2"
[sweep]
budget = [4.0, 8.0, 16.0]
objective = ["lambda2", "uniform"]
[compute]
spacing_target = 0.1
"""
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
WAIT = 60.0  # seconds: every wait on a process or a cluster is bounded


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def compare(df, reference) -> None:
    assert list(df["key"]) == list(reference["key"])
    for col in ("lambda2", "sigma_max", "worst_evar", "d_min"):
        np.testing.assert_allclose(df[col].astype(float), reference[col].astype(float), rtol=1e-6, err_msg=col)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    path = tmp_path_factory.mktemp("ref") / "study.toml"
    path.write_text(STUDY, encoding="utf-8")
    return path, run_study(path, workers=1)


@pytest.mark.slow
def test_local_cluster_matches_in_process(reference, tmp_path):
    path, ref = reference
    df = run_study(load_study_file(path), workers=2, out=tmp_path / "res")
    compare(df, ref)
    pids = {w.rsplit(":", 1)[1] for w in df["worker"]}
    assert str(os.getpid()) not in pids and len(pids) >= 1  # computed in worker processes
    compare(load_study(tmp_path / "res"), ref)


@pytest.fixture
def external_cluster(tmp_path):
    """``dask scheduler`` and two ``dask worker`` processes on random free ports, torn down after."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": ENV}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--dashboard-address", ":0", "--no-show"], **quiet)]
    for i in range(2):
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads",
                                       "1", "--no-nanny", "--host", "127.0.0.1", "--no-dashboard",
                                       "--name", f"w{i}"], **quiet))
    try:
        from distributed import Client

        deadline = time.monotonic() + WAIT
        while True:
            try:
                with Client(address, timeout="5s") as client:
                    client.wait_for_workers(2, timeout=max(1.0, deadline - time.monotonic()))
                break
            except OSError:
                if time.monotonic() > deadline or procs[0].poll() is not None:
                    raise
                time.sleep(0.5)
        yield address, [p.pid for p in procs[1:]]
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)


@pytest.mark.slow
def test_external_scheduler_and_two_workers(reference, external_cluster, tmp_path, capsys):
    path, ref = reference
    address, pids = external_cluster
    out = tmp_path / "res"
    code = main(["study", str(path), "--scheduler", address, "--out", str(out)])
    _, err = capsys.readouterr()
    assert code == 0, err
    df = load_study(out)
    compare(df, ref)
    used = {int(w.rsplit(":", 1)[1]) for w in df["worker"]}
    assert used <= set(pids) and used  # every row came from one of the two dask workers
    # the budgets command runs on the same cluster and gives the in-process table
    code = main(["budgets", "--candidates", "band:8:2", "--budgets", "4,8", "--objectives", "lambda2,uniform",
                 "--scheduler", address, "--json"])
    stdout, _ = capsys.readouterr()
    assert code == 0 and '"lambda2"' in stdout


def test_unreachable_scheduler_is_exit_2(reference, capsys, monkeypatch):
    from netdesign.cli import study

    monkeypatch.setattr(study, "CONNECT_TIMEOUT", "1s")
    path, _ = reference
    code = main(["study", str(path), "--scheduler", f"tcp://127.0.0.1:{free_port()}", "--out", "unused"])
    _, err = capsys.readouterr()
    assert code == 2 and "--scheduler: cannot connect" in err and err.count("\n") == 1
    assert not Path("unused").exists()


KILL_STUDY = """
name = "killed"
[design]
candidates = "band:14:3"
objective = "lambda2"
[sweep]
budget = {start = 10, stop = 200, num = 24, scale = "log"}
"""


def _parts(out: Path) -> int:
    return len(list((out / "parts").glob("*.parquet"))) if (out / "parts").exists() else 0


@pytest.mark.slow
@pytest.mark.skipif(available_cores() < 2, reason="netdesign study --workers 2 needs two cores")
def test_killed_study_resumes_every_row_once(tmp_path):
    """SIGTERM to a study on a LocalCluster of 2 workers, resumed in-process (Ctrl-C in-process: test_study.py)."""
    sig, workers = signal.SIGTERM, "2"
    path = tmp_path / "study.toml"
    path.write_text(KILL_STUDY, encoding="utf-8")
    out = tmp_path / "res"
    cmd = [sys.executable, "-m", "netdesign.cli", "study", str(path), "--workers", workers, "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV, cwd=tmp_path)
    deadline = time.monotonic() + WAIT
    while _parts(out) < 3 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the study finished before it could be killed"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=WAIT)
    assert proc.returncode == 130, err
    assert "interrupted" in err.decode()
    partial = pq.read_table(out / "parts").to_pandas()
    assert 3 <= len(partial) < 24 and partial["key"].is_unique
    assert not list((out / "parts").glob("*.tmp"))  # no half-written part
    cmd[cmd.index("--workers") + 1] = "1"
    proc = subprocess.run(cmd + ["--resume"], check=False, capture_output=True, env=ENV, cwd=tmp_path, timeout=4 * WAIT)
    assert proc.returncode == 0, proc.stderr
    assert f"reused from earlier runs: {len(partial)}" in proc.stderr.decode()
    raw = pq.read_table(out / "parts").to_pandas()
    study = load_study_file(path)
    assert sorted(raw["key"]) == sorted(study.keys)  # every row exactly once
    assert (raw["status"] == "optimal").all()


def _die(*args, **kwargs):  # a task that kills its worker process
    os._exit(3)


@pytest.mark.slow
def test_dead_worker_is_retried_then_a_row(tmp_path, monkeypatch):
    import cloudpickle

    from netdesign.study import engine

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import this test module
    try:
        path = tmp_path / "study.toml"
        path.write_text(STUDY.replace("budget = [4.0, 8.0, 16.0]", "budget = [4.0]").replace(
            'objective = ["lambda2", "uniform"]', 'objective = ["lambda2"]'), encoding="utf-8")
        study = load_study_file(path)
        cluster, client = engine._local_cluster(1)
        try:
            monkeypatch.setattr(engine, "_remote", _die)
            df = run_study(study, client, out=tmp_path / "res")
        finally:
            client.close()
            cluster.close()
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert list(df["status"]) == ["worker_lost"]  # after 1 + allowed-failures (2) deaths
    assert df["message"].str.startswith("KilledWorker").all()
    monkeypatch.undo()
    again = run_study(study, workers=1, out=tmp_path / "res")  # lost points are re-run on resume
    assert list(again["status"]) == ["optimal"]
