"""Output paths are checked before any work; results directories of other programs are never overwritten."""

from __future__ import annotations

import json

import pytest
from helpers import run_cli

from netdesign.cli import study as cli_study
from netdesign.study import engine

TINY = """
name = "tiny"
[design]
candidates = "complete:4"
objective = "uniform"
[sweep]
budget = [1.0, 2.0]
"""


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "st.toml"
    path.write_text(TINY, encoding="utf-8")
    return path


@pytest.fixture
def no_work(monkeypatch):
    """Any computed point fails the test: the command must stop before the first one."""
    def refuse(*args, **kwargs):
        raise AssertionError("a point was computed before the output paths were checked")

    monkeypatch.setattr(engine, "run_point", refuse)
    monkeypatch.setattr(engine, "execute", refuse)


def one_error(code, out, err, *needles):
    assert code == 2 and out == "" and err.count("\n") == 1 and "error" in err and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err


@pytest.mark.parametrize("plot, needle", [
    ("/proc/s.png", "--plot: cannot write '/proc/s.png'"),
    ("out.xyz", "--plot 'out.xyz': cannot write a figure as '.xyz'"),
])
def test_study_plot_path_is_checked_before_any_point(tiny, tmp_path, capsys, no_work, plot, needle):
    code, out, err = run_cli(capsys, "study", tiny, "--workers", "1", "--out", tmp_path / "res", "--plot", plot)
    one_error(code, out, err, needle)
    assert not (tmp_path / "res").exists()  # nothing was written either


def test_plot_below_a_file_is_refused_before_work(tiny, tmp_path, capsys, no_work):
    (tmp_path / "a-file").write_text("x")
    code, out, err = run_cli(capsys, "study", tiny, "--workers", "1", "--out", tmp_path / "res",
                         "--plot", tmp_path / "a-file" / "s.png")
    one_error(code, out, err, "is a file, not a directory")


def test_study_out_that_is_a_file_is_refused(tiny, tmp_path, capsys, no_work):
    (tmp_path / "res").write_text("x")
    code, out, err = run_cli(capsys, "study", tiny, "--workers", "1", "--out", tmp_path / "res")
    one_error(code, out, err, "--out", "is not a directory")


def test_budgets_outputs_and_resume_are_checked_before_work(tmp_path, capsys, monkeypatch):
    from netdesign.study import budgets

    monkeypatch.setattr(budgets, "make_spec", lambda *a, **k: pytest.fail("work started"))
    code, out, err = run_cli(capsys, "budgets", "--budgets", "1,2", "--plot", "/proc/b.png")
    one_error(code, out, err, "--plot: cannot write '/proc/b.png'")
    code, out, err = run_cli(capsys, "budgets", "--budgets", "1,2", "--resume")
    one_error(code, out, err, "--resume needs --out")


def test_design_plot_is_checked_before_the_design(tmp_path, capsys, monkeypatch):
    import netdesign.design.from_problem as fp

    monkeypatch.setattr(fp, "design_from_problem", lambda *a, **k: pytest.fail("the design ran"))
    code, out, err = run_cli(
        capsys, "design", "--candidates", "complete:4", "--budget", "2", "--plot", tmp_path / "d.xyz")
    one_error(code, out, err, "cannot write a figure as '.xyz'")


@pytest.mark.parametrize("resume", [False, True])
def test_foreign_results_directory_is_never_overwritten(tiny, tmp_path, capsys, no_work, resume):
    res = tmp_path / "res"
    res.mkdir()
    (res / "study.toml").write_text("title = 'another program'\n")
    (res / "manifest.json").write_text(json.dumps({"tool": "another program", "files": 3}))
    before = {p.name: p.read_bytes() for p in res.iterdir()}
    code, out, err = run_cli(capsys, "study", tiny, "--workers", "1", "--out", res, *(["--resume"] if resume else []))
    one_error(code, out, err, "manifest.json that netdesign did not write")
    assert "None" not in err
    assert {p.name: p.read_bytes() for p in res.iterdir()} == before


def test_study_toml_without_manifest_is_never_overwritten(tiny, tmp_path, capsys, no_work):
    res = tmp_path / "res"
    res.mkdir()
    (res / "study.toml").write_text("mine = true\n")
    code, out, err = run_cli(capsys, "study", tiny, "--workers", "1", "--out", res, "--resume")
    one_error(code, out, err, "study.toml but no manifest.json")
    assert (res / "study.toml").read_text() == "mine = true\n"


def test_workers_beyond_the_cores_is_an_error(tiny, tmp_path, capsys, no_work, monkeypatch):
    monkeypatch.setattr(cli_study, "available_cores", lambda: 2)
    code, _, err = run_cli(capsys, "study", tiny, "--workers", "64", "--out", tmp_path / "res")  # argparse's error
    assert code == 2 and err.count("\n") == 1
    assert "--workers 64: this machine has 2 core(s)" in err and "at most 2" in err


def test_printed_results_directory_has_no_double_slash(tiny, tmp_path, capsys):
    code, out, err = run_cli(capsys, "study", tiny, "--workers", "1", "--out", f"{tmp_path}/res/")
    assert code == 0 and f"results in {tmp_path}/res (netdesign.load_study('{tmp_path}/res'))" in out
    assert "//" not in out


def test_heatmap_axes_must_be_swept_before_any_point(tiny, tmp_path, capsys, no_work):
    """``--heatmap foo,bar`` was silently ignored (a placeholder panel); now one line before any work."""
    code, out, err = run_cli(capsys, "study", tiny, "--workers", "1", "--out", tmp_path / "res", "--plot",
                         tmp_path / "s.png", "--heatmap", "foo,bar")
    one_error(code, out, err, "--heatmap foo,bar", "give two different numeric axes")
    assert not (tmp_path / "res").exists()
