"""The study engine without surprises: a solver panic is a row, Ctrl-C is one line, a plain script works."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
import types
from pathlib import Path

import pytest

from netdesign import run_study
from netdesign.cli.study import available_cores
from netdesign.study import engine, task
from netdesign.study.spec import parse_study
from risk_core import ProblemFileError

ROOT = Path(__file__).resolve().parents[1]


class FakePanic(BaseException):
    """What pyo3 raises for a Rust panic (pyo3_runtime.PanicException derives from BaseException)."""


def test_a_panicking_point_is_an_error_row_in_process(monkeypatch):
    real = task._compute

    def compute(point, row, spec):
        if point["budget"] == 2.0:
            raise FakePanic("index out of bounds: the len is 86\nstack backtrace:\n 0: rust_begin_unwind")
        return real(point, row, spec)

    monkeypatch.setattr(task, "_compute", compute)
    df = run_study({"name": "p", "design": {"candidates": "complete:4", "objective": "uniform"},
                    "sweep": {"budget": [1.0, 2.0, 3.0]}}, workers=1)
    assert list(df["status"]) == ["evaluated", "error", "evaluated"]
    assert df["message"].iloc[1] == "FakePanic: index out of bounds: the len is 86"  # one line, no backtrace


def test_budget_1e300_does_not_stop_an_in_process_study():
    """The lambda_2 SDP at budget 1e300 made Clarabel panic (a BaseException) and killed the whole study.

    A budget beyond the binding one is now solved as the binding budget (the same problem), so the point
    is a design: lambda_2 at the stability ceiling's limit, the same as at a budget far above it. (A
    panicking point is an error row: the test above.)
    """
    df = run_study({"name": "big", "design": {"candidates": "band:8:2", "objective": "lambda2"},
                    "sweep": {"budget": [1.0, 1e300, 1e6]}}, workers=1)
    assert list(df["status"]) == ["optimal", "optimal", "optimal"]
    assert df["lambda2"].iloc[1] == pytest.approx(df["lambda2"].iloc[2], rel=1e-6)


def test_keyboard_interrupt_still_stops_a_point(monkeypatch):
    monkeypatch.setattr(task, "_compute", lambda *a: (_ for _ in ()).throw(KeyboardInterrupt))
    with pytest.raises(KeyboardInterrupt):
        task.run_point({"budget": 1.0}, "k")


def test_a_huge_range_is_refused_before_it_is_made():
    raw = {"name": "huge", "design": {"candidates": "complete:4", "objective": "uniform"},
           "sweep": {"budget": {"start": 1, "stop": 1000, "num": 100_000_000}}}
    start = time.perf_counter()
    with pytest.raises(ProblemFileError, match=r"sweep.budget.num': must be at most 100000 .* got 100000000"):
        parse_study(raw)
    assert time.perf_counter() - start < 1.0


SCRIPT_LINES = {
    "unguarded": "probe()\n",
    "guarded": 'if __name__ == "__main__":\n    probe()\n',
    "reversed guard, in a function": 'def main():\n    probe()\n\nif "__main__" == __name__:\n    main()\n',
    "function called unguarded": "def main():\n    probe()\n\nmain()\n",
}


@pytest.mark.parametrize("case", list(SCRIPT_LINES))
def test_unguarded_script_detection(case, tmp_path, monkeypatch):
    script = tmp_path / "user_script.py"
    script.write_text("import os\n" + SCRIPT_LINES[case], encoding="utf-8")
    main = types.ModuleType("__main__")
    main.__file__ = str(script)
    monkeypatch.setitem(sys.modules, "__main__", main)
    seen = []
    code = compile(script.read_text(encoding="utf-8"), str(script), "exec")
    probe = lambda: seen.append(engine._unguarded_script())  # noqa: E731
    exec(code, {"__name__": "__main__", "__file__": str(script), "probe": probe})
    expected = str(script) if case in ("unguarded", "function called unguarded") else None
    assert seen == [expected]


@pytest.mark.slow
def test_run_study_in_a_plain_script_runs_without_bootstrapping_errors(tmp_path):
    """The README's one-liner at the top level of a script: no multiprocessing tracebacks, the right result."""
    script = tmp_path / "plain.py"
    script.write_text(textwrap.dedent("""
        import netdesign as nd
        df = nd.run_study({"name": "s", "design": {"candidates": "complete:5", "objective": "lambda2"},
                           "sweep": {"budget": [2.0, 4.0]}})
        print([round(float(x), 6) for x in df["lambda2"]])
    """), encoding="utf-8")
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[1.0, 2.0]"  # 2B/(n-1) on complete:5
    assert "bootstrapping" not in proc.stderr and "Traceback" not in proc.stderr
    assert 'without `if __name__ == "__main__":`' in proc.stderr and "running its points in this process" in proc.stderr


SLOW_STUDY = """
name = "slow"
[design]
candidates = "band:10:3"
objective = "risk"
random_starts = 6
[sweep]
budget = [10.0, 11.0, 12.0, 13.0, 14.0, 15.0, 16.0, 17.0]
"""


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(os, "killpg"), reason="POSIX process groups")
@pytest.mark.skipif(available_cores() < 2, reason="--workers 2 needs two cores")
@pytest.mark.parametrize("command", ["study", "budgets"])
def test_ctrl_c_with_workers_is_one_line(tmp_path, command):
    """SIGINT to the whole process group (what a terminal's Ctrl-C does): one 'interrupted' line, exit 130."""
    (tmp_path / "st.toml").write_text(SLOW_STUDY, encoding="utf-8")
    out = tmp_path / "res"
    argv = (["study", str(tmp_path / "st.toml")] if command == "study" else
            ["budgets", "--candidates", "band:10:3", "--budgets", "10,11,12,13,14,15,16,17", "--random-starts", "6"])
    exe = [sys.executable, "-c", "import sys; from netdesign.cli import main; sys.exit(main())"]
    proc = subprocess.Popen(exe + argv + ["--workers", "2", "--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and not list((out / "parts").glob("*.parquet")) and proc.poll() is None:
        time.sleep(0.5)  # the first finished point: the cluster is up and the workers are busy
    assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert err == "netdesign: error: interrupted\n"
