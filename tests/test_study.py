"""Studies (issue 10): STUDY.toml validation, the grid, one tidy row per point, the Parquet store and resume.

Everything here runs in-process (``workers=1``); the Dask paths are in test_study_dask.py.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import risk_core as rc
from netdesign import load_study, run_study
from netdesign.cli import main
from netdesign.study import engine
from netdesign.study.spec import load_study_file, parse_study

PARAMS = rc.PlatoonParameters()
K = math.sqrt(-2 * math.log(PARAMS.eps))  # EVaR factor of the standard normal at eps


def write(tmp_path, text: str, name: str = "study.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


BASIC = """
name = "basic"
[design]
candidates = "complete:6"
[sweep]
budget = {start = 5, stop = 20, num = 3, scale = "log"}
objective = ["lambda2", "uniform"]
[compute]
spacing_target = 0.2
"""


def no_nan(df: pd.DataFrame) -> None:
    for col in df.columns:
        if str(df[col].dtype) == "Float64":
            values = df[col].to_numpy(dtype=float, na_value=0.0)
            assert not np.any(np.isnan(values)), col


def test_grid_rows_against_closed_forms(tmp_path, capsys):
    df = run_study(load_study_file(write(tmp_path, BASIC)), workers=1)
    assert capsys.readouterr().err == ""  # the progress bar is for terminals only
    assert list(df["budget"]) == [5.0, 5.0, 10.0, 10.0, 20.0, 20.0]  # log range, end points exact
    assert list(df["objective"]) == ["lambda2", "uniform"] * 3
    no_nan(df)
    for _, r in df.iterrows():
        w = r["budget"] / 15  # complete:6 has 15 edges; both designs are uniform here
        report = rc.assess_risk(rc.graph_from_spec("complete:6", weight=w), PARAMS)
        np.testing.assert_allclose(r["lambda2"], 2 * r["budget"] / 5, rtol=1e-6)
        np.testing.assert_allclose(r["sigma_max"], float(report.sigma.max()), rtol=1e-5)
        np.testing.assert_allclose(r["worst_evar"], report.worst("evar"), rtol=1e-4)
        expected_d = (0.2 + PARAMS.c) * K * float(report.sigma.max()) / (0.2 + PARAMS.c - 1)
        np.testing.assert_allclose(r["d_min"], expected_d, rtol=1e-5)
        assert r["status"] == ("optimal" if r["objective"] == "lambda2" else "evaluated")
        # not applicable: null, not NaN
        assert r["sigma_lower_bound"] is pd.NA and r["gap"] is pd.NA and r["weights_seed"] is pd.NA
        assert r["version"] and r["worker"] and r["seconds"] > 0
    assert df["solver"].iloc[0] == "clarabel" and df["solver"].iloc[1] is pd.NA


def test_uniform_ceiling_binds_and_given_random_weights(tmp_path):
    text = """
name = "ceiling"
[design]
candidates = "complete:11"
budget = 55.0
ceiling = 5.0
objective = "uniform"
[sweep]
weights_seed = [3, 4]
objective = ["uniform", "given"]
"""
    df = run_study(load_study_file(write(tmp_path, text)), workers=1)
    uniform = df[df["objective"] == "uniform"]
    assert len(uniform) == 1  # the seed does not apply to uniform weights: one point, not two
    np.testing.assert_allclose(uniform["lambda2"].iloc[0], 5.0, rtol=1e-9)  # every eigenvalue at 5: w = 5/11
    np.testing.assert_allclose(uniform["lambda_max"].iloc[0], 5.0, rtol=1e-9)
    np.testing.assert_allclose(uniform["budget_used"].iloc[0], 55 * 5 / 11, rtol=1e-9)
    given = df[df["objective"] == "given"]
    assert list(given["weights_seed"]) == [3, 4] and given["budget"].isna().all()
    for _, r in given.iterrows():
        g = rc.with_random_weights(rc.graph_from_spec("complete:11"), 0.8, 1.2, seed=int(r["weights_seed"]))
        np.testing.assert_allclose(r["sigma_max"], float(rc.assess_risk(g, PARAMS).sigma.max()), rtol=1e-12)
        np.testing.assert_allclose(r["budget_used"], g.weights.sum(), rtol=1e-12)


def test_failing_point_is_a_row(tmp_path):
    text = """
name = "fail"
[design]
candidates = "band:6:2"
objective = "lambda2"
fixed = [[0, 1, 3.0]]
[sweep]
budget = [1.0, 10.0]
"""
    df = run_study(load_study_file(write(tmp_path, text)), workers=1)
    assert list(df["status"]) == ["infeasible", "optimal"]
    assert "smaller than the fixed edge weights" in df["message"].iloc[0]
    assert df["lambda2"].iloc[0] is pd.NA and df["lambda2"].iloc[1] > 0


def test_unstable_given_graph(tmp_path):
    text = 'name = "u"\n[design]\ncandidates = "complete:6"\nobjective = "given"\n[graph]\nweights = 40.0\n'
    df = run_study(load_study_file(write(tmp_path, text)), workers=1)
    row = df.iloc[0]
    assert row["status"] == "unstable" and "stab" in row["message"].lower()
    assert row["sigma_max"] == math.inf and row["lambda_max"] == pytest.approx(240.0)


@pytest.mark.parametrize("text, message", [
    ('name = "x"\nfoo = 1', "key 'foo': unknown key; allowed: name, description"),
    ('[design]\ncandidates = "complete:5"', "key 'name': is required"),
    ('name = "x"\n[sweep]\nbudgets = [1.0]', "key 'sweep.budgets': unknown key; allowed: grid, candidates, budget"),
    ('name = "x"\n[sweep]\nbudget = [1.0, -2.0]', "key 'sweep.budget[1]': must be a positive finite number, got -2.0"),
    ('name = "x"\n[sweep]\nbudget = {start = 1, stop = 2}', "key 'sweep.budget.num': is required"),
    ('name = "x"\n[sweep]\nbudget = {start = 1, stop = 2, num = 3, scale = "cubic"}',
     "key 'sweep.budget.scale': must be 'linear' or 'log', got 'cubic'"),
    ('name = "x"\n[sweep]\nobjective = ["risk", "fast"]',
     "key 'sweep.objective[1]': must be one of 'risk', 'lambda2', 'uniform', 'given', got 'fast'"),
    ('name = "x"\n[sweep]\ncandidates = {start = 1, stop = 2, num = 2}', "key 'sweep.candidates': must be a list"),
    ('name = "x"\n[sweep]\ncandidates = ["complete:5", "wheel:5"]', "key 'sweep.candidates[1]'"),
    ('name = "x"\n[sweep]\ngrid = "zip"\nbudget = [1.0, 2.0]\ntau = [0.01]',
     "key 'sweep.grid': 'zip' needs every axis to have the same length, got budget: 2, tau: 1"),
    ('name = "x"\n[sweep]\neps = [0.1, 1.5]', "key 'sweep.eps[1]': must be a number in (0, 1), got 1.5"),
    ('name = "x"\n[sweep]\ng = [1.0, 0.0]', "key 'sweep.g[1]': must be a positive finite number, got 0.0"),
    ('name = "x"\n[design]\ncandidates = "complete:5"\nobjective = "risk"', "key 'design.budget': is required"),
    ('name = "x"\n[compute]\nspacing_target = -1', "key 'compute.spacing_target': must be a finite number >= 0"),
    ('name = "x"\n[compute]\nrisk = "yes"', "key 'compute.risk': must be true or false"),
    ('name = "x"\n[design]\nsolver = "mosek"', "key 'design.solver': must be 'clarabel' or 'scs'"),
    ('name = "x"\nproblem = "no_such_problem"', "key 'problem'"),
    ('name = "x"\n[sweep]\nweights_seed = [1, -1]', "key 'sweep.weights_seed[1]': must be an integer >= 0"),
    ('name = "x"\n[sweep', "not valid TOML"),
])
def test_invalid_study_file_names_the_key(tmp_path, capsys, text, message):
    path = write(tmp_path, text)
    with pytest.raises(rc.ProblemFileError) as info:
        load_study_file(path)
    assert message in str(info.value) and str(path) in str(info.value)
    code = main(["study", str(path), "--out", str(tmp_path / "res"), "--workers", "1"])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1 and "error" in err and message in err
    assert not (tmp_path / "res").exists()  # validated before any work


def test_problem_base_and_overrides(tmp_path):
    text = 'name = "b"\nproblem = "pcycle_ring"\n[platoon]\ntau = 0.02\n[design]\nobjective = "lambda2"\n'
    study = load_study_file(write(tmp_path, text))
    (point,) = study.points
    assert point["candidates"] == "pcycle:12:4" and point["budget"] == 48.0 and point["tau"] == 0.02
    again = parse_study({"name": "b", "problem": "pcycle_ring", "platoon": {"tau": 0.02},
                         "design": {"objective": "lambda2"}}, path=tmp_path / "other.toml")
    assert again.keys == study.keys and again.hash == study.hash  # keys depend on the parameters only


def test_store_resume_and_rerun(tmp_path, monkeypatch):
    path = write(tmp_path, BASIC)
    out = tmp_path / "res"
    first = run_study(path, workers=1, out=out)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] and manifest["points"] == 6 and manifest["counts"] == {"evaluated": 3, "optimal": 3}
    assert (out / "study.toml").read_text() == path.read_text()
    assert len(list((out / "parts").glob("*.parquet"))) == 1  # compacted at the end
    calls = []
    monkeypatch.setattr(engine, "run_point", lambda *a, **k: calls.append(a) or pytest.fail("recomputed"))
    lines = []
    again = run_study(path, workers=1, out=out, summary=lines.append)  # a rerun into the same DIR skips all
    assert calls == [] and "reused from earlier runs: 6" in lines
    pd.testing.assert_frame_equal(again, first)
    pd.testing.assert_frame_equal(load_study(out), first)
    monkeypatch.undo()
    # another study into the same directory: refused without --resume, then only the new points run
    other = write(tmp_path, BASIC.replace("num = 3", "num = 4").replace('"basic"', '"bigger"'), "other.toml")
    with pytest.raises(rc.InvalidParameterError, match="holds the results of another study"):
        run_study(other, workers=1, out=out)
    ran = []
    original = engine.run_point
    monkeypatch.setattr(engine, "run_point", lambda p, k, **kw: ran.append(p["budget"]) or original(p, k, **kw))
    bigger = run_study(other, workers=1, out=out, resume=True)
    assert len(bigger) == 8 and len(ran) == 4  # budgets 5 and 20 (both objectives) are reused
    assert set(ran) == set(bigger["budget"]) - {5.0, 20.0}
    assert json.loads((out / "manifest.json").read_text())["name"] == "bigger"


def test_resume_reruns_lost_workers_only(tmp_path, monkeypatch):
    path = write(tmp_path, BASIC)
    out = tmp_path / "res"
    first = run_study(path, workers=1, out=out)
    # mark one point as lost by a dead worker: the next run recomputes it alone and supersedes the row
    from netdesign.study.store import ResultStore

    study = load_study_file(path)
    store = ResultStore(out, study)
    lost = first.iloc[2].to_dict()
    store.write([{**{k: (None if v is pd.NA else v) for k, v in lost.items()}, "status": "worker_lost",
                  "message": "KilledWorker: test"}])
    assert load_study(out)["status"].iloc[2] == "worker_lost"
    ran = []
    original = engine.run_point
    monkeypatch.setattr(engine, "run_point", lambda p, k, **kw: ran.append(k) or original(p, k, **kw))
    df = run_study(path, workers=1, out=out, resume=True)
    assert ran == [lost["key"]] and df["status"].iloc[2] == first["status"].iloc[2]
    raw = pq.read_table(out / "parts").to_pandas()
    assert raw["key"].value_counts().max() == 1  # compacted: every row exactly once


@pytest.mark.slow
def test_study_cli_json_and_plot(tmp_path, capsys):
    path = write(tmp_path, BASIC.replace('budget = {start = 5, stop = 20, num = 3, scale = "log"}',
                                         "budget = [5.0, 20.0]\ntau = [0.01, 0.05]"))
    out = tmp_path / "res"
    code = main(["study", str(path), "--workers", "1", "--out", str(out), "--json", "--plot"])
    stdout, err = capsys.readouterr()
    assert code == 0
    d = json.loads(stdout, parse_constant=lambda c: pytest.fail(f"non-strict JSON {c}"))
    assert d["points"] == 8 and d["counts"] == {"evaluated": 4, "optimal": 4} and len(d["rows"]) == 8
    assert d["rows"][0]["sigma_lower_bound"] is None
    assert "evaluated: 4" in err and "optimal: 4" in err
    png = (out / "study.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    code = main(["study", str(path), "--workers", "1", "--out", str(out)])
    stdout, err = capsys.readouterr()
    assert code == 0 and "study basic: 8 points" in stdout and "reused from earlier runs: 8" in err


def test_progress_bar_when_asked(tmp_path, capsys):
    run_study(load_study_file(write(tmp_path, BASIC)), workers=1, progress=True)
    err = capsys.readouterr().err
    assert "basic: 100%" in err and "6/6" in err and "optimal 3" in err  # counts, rate and ETA by tqdm


def test_plot_study_takes_plain_rows(tmp_path):
    from netdesign.plots import plot_study

    rows = [{"candidates": "c", "objective": o, "budget": b, "tau": t, "worst_evar": 1 / b, "d_min": b * t,
             "sigma_max": b + t, "spacing_target": 0.1} for o in ("risk", "uniform") for b in (1.0, 10.0)
            for t in (0.01, 0.02)]
    path = plot_study(rows, tmp_path / "s.png", heatmap=("budget", "tau"))
    assert path.read_bytes()[:4] == b"\x89PNG"


def test_interrupted_run_keeps_finished_points(tmp_path, monkeypatch):
    path = write(tmp_path, BASIC)
    out = tmp_path / "res"
    original = engine.run_point
    calls = []

    def interrupted(p, k, **kw):
        calls.append(k)
        if len(calls) == 3:
            raise KeyboardInterrupt  # Ctrl-C while the third point is in flight
        return original(p, k, **kw)

    monkeypatch.setattr(engine, "run_point", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_study(path, workers=1, out=out)
    manifest = json.loads((out / "manifest.json").read_text())
    assert not manifest["complete"] and sum(manifest["counts"].values()) == 2
    assert len(load_study(out)) == 2  # the two finished points are on disk, the one in flight is lost
    monkeypatch.setattr(engine, "run_point", original)
    df = run_study(path, workers=1, out=out)
    raw = pq.read_table(out / "parts").to_pandas()
    assert len(df) == 6 and sorted(raw["key"]) == sorted(load_study_file(path).keys)  # every row exactly once


def test_example_study_file_is_valid():
    from pathlib import Path

    study = load_study_file(Path(__file__).resolve().parents[1] / "examples" / "study.toml")
    assert len(study) == 60 and set(study.axes) == {"candidates", "budget", "objective", "tau"}
    assert {p["objective"] for p in study.points} == {"risk", "lambda2", "uniform"}


def test_parts_of_an_older_schema_are_read(tmp_path):
    import pyarrow as pa

    from netdesign.study.store import read_parts

    (tmp_path / "parts").mkdir()
    pq.write_table(pa.table({"key": ["a"], "status": ["optimal"], "sigma_max": [0.5], "gone": [1]}),
                   tmp_path / "parts" / "part-1.parquet")
    df = read_parts(tmp_path)
    assert list(df["key"]) == ["a"] and df["sigma_max"].iloc[0] == 0.5 and df["lambda2"].iloc[0] is pd.NA
    assert "gone" not in df
