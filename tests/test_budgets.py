"""Budget comparison: one compiled problem, closed-form rows, risk columns, plot and progress."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import run_cli

import risk_core as rc
from netdesign import compare_budgets, make_spec
from netdesign.design.lambda2.sdp import MaxLambda2Program

PARAMS = rc.PlatoonParameters()


@pytest.mark.slow
def test_complete_rows_closed_form_and_risk_columns():
    n = 6
    budgets = [40.0, 5.0, 10.0, 10.0, 20.0]
    cmp = compare_budgets(f"complete:{n}", budgets, spacing_target=0.2)
    assert [r.budget for r in cmp.rows] == [5.0, 10.0, 20.0, 40.0]  # sorted, de-duplicated
    k = math.sqrt(-2 * math.log(PARAMS.eps))
    for row, result in zip(cmp.rows, cmp.results):
        assert row.status == "optimal"
        np.testing.assert_allclose(row.lambda2, 2 * row.budget / (n - 1), rtol=1e-4, atol=0)
        np.testing.assert_allclose(row.lambda_max, row.lambda2, rtol=1e-4, atol=0)  # uniform: one eigenvalue
        assert row.edges_used == n * (n - 1) // 2
        # risk columns, recomputed from the designed graph
        report = rc.assess_risk(rc.graph_from_spec(f"complete:{n}", weight=row.budget / 15), PARAMS)
        np.testing.assert_allclose(row.worst_evar, report.worst("evar"), rtol=1e-3, atol=1e-9)
        np.testing.assert_allclose(row.evar_upper, report.bounds.upper, rtol=1e-3, atol=1e-9)
        np.testing.assert_allclose(row.evar_lower, report.bounds.lower, rtol=1e-3, atol=1e-9)
        # certified minimal spacing: d (delta + c - 1) = (delta + c) k sigma_max
        sigma_max = float(np.max(result.risk.sigma))
        expected_d = (0.2 + PARAMS.c) * k * sigma_max / (0.2 + PARAMS.c - 1)
        np.testing.assert_allclose(row.d_min, expected_d, rtol=1e-12, atol=0)
        assert row.lambda2_upper_bound >= row.lambda2
    # more budget, less risk
    assert all(a.worst_evar >= b.worst_evar for a, b in zip(cmp.rows, cmp.rows[1:]))
    assert all(a.d_min > b.d_min for a, b in zip(cmp.rows, cmp.rows[1:]))


def test_compiles_once(monkeypatch):
    built = []
    original = MaxLambda2Program.__init__

    def counting(self, spec):
        built.append(spec)
        original(self, spec)

    monkeypatch.setattr(MaxLambda2Program, "__init__", counting)
    # the lambda_2 column alone (minimize_risk compiles its own lambda_2 start: see test_risk_column_*)
    cmp = compare_budgets("band:8:2", [4.0, 8.0, 16.0], objectives=["lambda2", "uniform"])
    assert len(built) == 1
    assert all(r.status == "optimal" for r in cmp.rows)
    assert [r.lambda2 for r in cmp.rows] == sorted(r.lambda2 for r in cmp.rows)


def test_resolve_matches_fresh_solves_and_ceiling_saturates():
    spec = make_spec("pcycle:8:4", ceiling=30.0)
    cmp = compare_budgets(None, [10.0, 40.0, 400.0], spec=spec, solver="scs", objectives=["lambda2"])
    fresh = [compare_budgets("pcycle:8:4", [b], ceiling=30.0, solver="clarabel", objectives=["lambda2"]).rows[0]
             for b in (10.0, 40.0, 400.0)]
    np.testing.assert_allclose([r.lambda2 for r in cmp.rows], [r.lambda2 for r in fresh], rtol=1e-4, atol=0)
    assert cmp.rows[-1].lambda_max <= 30.0 * (1 + 1e-12)
    np.testing.assert_allclose(cmp.rows[-1].lambda_max, 30.0, rtol=1e-6, atol=0)


@pytest.mark.slow
def test_plot_json_and_progress(tmp_path, capsys):
    cmp = compare_budgets("complete:5", [2.0, 8.0, 40.0], progress=True)
    err = capsys.readouterr().err
    assert err.count("\n") == 3 and "[3/3] budget 40" in err
    path = cmp.plot(tmp_path / "sub" / "budgets.png")
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    d = json.loads(json.dumps(cmp.to_dict(), allow_nan=False))
    assert [r["budget"] for r in d["rows"]] == [2.0, 8.0, 40.0]
    assert set(d["rows"][0]) >= {"budget", "lambda2", "lambda_max", "edges_used", "evar_upper", "evar_lower",
                                 "worst_evar", "d_min", "status"}
    compare_budgets("complete:5", [2.0], progress=False)
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("budgets, message", [
    ([], "budgets must contain at least one budget"),
    ([1.0, -2.0], r"budgets\[1\] must be positive and finite, got -2.0"),
    (3.0, "budgets must be a sequence of positive numbers"),
])
def test_invalid_budgets(budgets, message):
    with pytest.raises(rc.InvalidParameterError, match=message):
        compare_budgets("complete:5", budgets)


@pytest.mark.slow
def test_three_designs_side_by_side_and_independent():
    cmp = compare_budgets("band:8:2", [4.0, 16.0], spacing_target=0.1, random_starts=1)
    assert cmp.objectives == ("risk", "lambda2", "uniform")
    frame = cmp.frame
    assert len(frame) == 6 and set(frame["objective"]) == {"risk", "lambda2", "uniform"}
    for row in cmp.rows:
        assert row.risk_status in ("certified", "local") and row.uniform_status == "evaluated"
        # never worse than the lambda_2-max and uniform designs of the same budget
        assert row.risk_sigma_max <= min(row.sigma_max, row.uniform_sigma_max) * (1 + 1e-9)
        if row.risk_sigma_lower is not None:
            assert row.risk_sigma_lower <= row.risk_sigma_max * (1 + 1e-9)
        assert row.risk_worst_evar <= row.worst_evar * (1 + 1e-9)
        sub = frame[frame["budget"] == row.budget].set_index("objective")
        for obj, sigma in (("risk", row.risk_sigma_max), ("lambda2", row.sigma_max),
                           ("uniform", row.uniform_sigma_max)):
            # re-evaluate every design from its stored weights with risk_core
            edges = json.loads(sub.loc[obj, "design_weights"])
            report = rc.assess_risk(rc.as_graph(edges, n=8), PARAMS)
            np.testing.assert_allclose(sigma, float(report.sigma.max()), rtol=1e-9)
            assert sum(w for _, _, w in edges) <= row.budget * (1 + 1e-9)
        # uniform: equal weights B/m on the 13 candidate edges of band:8:2 (far below the ceiling)
        uniform = rc.assess_risk(rc.graph_from_spec("band:8:2", weight=row.budget / 13), PARAMS)
        np.testing.assert_allclose(row.uniform_sigma_max, float(uniform.sigma.max()), rtol=1e-9)
    d = json.loads(json.dumps(cmp.to_dict(), allow_nan=False))
    assert {"risk_sigma_max", "risk_sigma_lower", "risk_gap", "risk_worst_evar", "uniform_sigma_max"} <= set(d["rows"][0])


@pytest.mark.slow
def test_risk_column_compiles_the_lambda2_programme_once_per_budget_at_most(monkeypatch):
    built = []
    original = MaxLambda2Program.__init__
    monkeypatch.setattr(MaxLambda2Program, "__init__", lambda self, spec: built.append(spec) or original(self, spec))
    compare_budgets("band:6:2", [4.0, 8.0], random_starts=0)
    assert len(built) <= 1 + 2  # the comparison's own (once) plus minimize_risk's lambda_2 start per budget


def test_failing_budget_is_a_row(tmp_path, capsys):
    from netdesign.cli import main

    cmp = compare_budgets("band:6:2", [1.0, 10.0], fixed=[(0, 1, 3.0)], objectives=["lambda2", "uniform"])
    bad, good = cmp.rows
    assert bad.status == "infeasible" and bad.uniform_status == "infeasible" and bad.lambda2 is None
    assert "smaller than the fixed" in bad.message and cmp.results[0] is None
    assert good.status == "optimal" and good.lambda2 > 0 and cmp.results[1] is not None
    problem = tmp_path / "p.toml"
    problem.write_text('name = "p"\n[design]\ncandidates = "band:6:2"\nfixed = [[0, 1, 3.0]]\n', encoding="utf-8")
    code = main(["budgets", str(problem), "--budgets", "1,10", "--objectives", "lambda2,uniform"])
    out, err = capsys.readouterr()
    assert code == 1 and err.count("\n") == 1 and "budget 1 lambda_2-max design infeasible" in err and "budget 1 uniform design infeasible" in err
    lines = [line.split() for line in out.splitlines() if line.strip()]
    assert any(t[0] == "1" and "infeasible" in t[-1] for t in lines)
    assert any(t[0] == "10" and "optimal" in t[-1] for t in lines)


def test_parquet_output_and_rerun(tmp_path, monkeypatch):
    from netdesign import load_study
    from netdesign.study import engine

    out = tmp_path / "res"
    first = compare_budgets("complete:5", [2.0, 8.0], objectives=["lambda2", "uniform"], out=out)
    stored = load_study(out)
    assert len(stored) == 4 and set(stored["objective"]) == {"lambda2", "uniform"}
    assert (out / "study.toml").read_text().count("budget = [2.0, 8.0]") == 1
    monkeypatch.setattr(engine, "run_point", lambda *a, **k: pytest.fail("recomputed"))
    again = compare_budgets("complete:5", [2.0, 8.0], objectives=["lambda2", "uniform"], out=out)
    assert [dict(vars(r), seconds=0) for r in again.rows] == [dict(vars(r), seconds=0) for r in first.rows]


@pytest.mark.slow
def test_two_workers_give_the_same_table():
    one = compare_budgets("complete:5", [2.0, 8.0], objectives=["lambda2", "uniform"])
    two = compare_budgets("complete:5", [2.0, 8.0], objectives=["lambda2", "uniform"], workers=2)
    for a, b in zip(one.rows, two.rows):
        np.testing.assert_allclose([a.lambda2, a.sigma_max, a.uniform_sigma_max],
                                   [b.lambda2, b.sigma_max, b.uniform_sigma_max], rtol=1e-6)
    assert all(r is not None for r in two.results)  # the design objects come back from the workers


@pytest.mark.parametrize("argv, message", [
    (["--objectives", "risk,fast"], "--objectives must be a comma-separated subset of risk,lambda2,uniform"),
    (["--objectives", "risk,uniform"], "containing lambda2"),
    (["--random-starts", "-1"], "--random-starts must be an integer >= 0"),
    (["--workers", "0"], "--workers must be a positive integer"),
])
def test_budgets_cli_new_options_exit_2(capsys, argv, message):
    code, out, err = run_cli(capsys, "budgets", "--candidates", "complete:5", "--budgets", "2", *argv)
    assert code == 2 and out == "" and message in err and err.count("\n") == 1
