"""The ``design`` and ``budgets`` commands: the CLI contract of issue 3."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from helpers import run_cli, strict_json

import risk_core as rc

DESIGN_KEYS = {"status", "lambda2", "lambda_max", "lambda2_upper_bound", "budget_used", "ceiling", "weights", "pairs",
               "bounds"}


@pytest.mark.slow
def test_design_without_arguments_solves_the_case_study_console_script():
    proc = subprocess.run([sys.executable, "-m", "netdesign.cli", "design", "--objective", "lambda2", "--json"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    d = strict_json(proc.stdout)
    assert DESIGN_KEYS <= set(d)
    assert d["status"] == "optimal" and d["problem"] == "paper-case-study"
    np.testing.assert_allclose(d["lambda2"], 11.0, rtol=1e-6, atol=0)  # 2 * 55 / 10
    assert len(d["weights"]) == 55 and all(len(e) == 3 and e[0] < e[1] for e in d["weights"])
    np.testing.assert_allclose([w for *_, w in d["weights"]], 1.0, rtol=1e-4, atol=0)
    assert len(d["pairs"]) == 10 and {"evar_upper", "evar_lower", "theorem_valid"} <= set(d["bounds"])


def test_design_json_matches_risk_json_of_the_design(capsys, tmp_path):
    csv = tmp_path / "w.csv"
    code, out, _ = run_cli(
        capsys, "design", "--objective", "lambda2", "--candidates", "band:8:3", "--budget", "40", "--json",
        "--out", str(csv))
    assert code == 0
    d = strict_json(out)
    # weights file == JSON weights; and `netdesign risk` of that file gives the same pairs and bounds
    g = rc.read_edge_csv(csv)
    assert [[u, v, w] for u, v, w in g.edge_list()] == d["weights"]
    code, out, _ = run_cli(capsys, "risk", "--graph", str(csv), "--json")
    r = strict_json(out)
    assert code == 0 and r["pairs"] == d["pairs"] and r["bounds"] == d["bounds"]
    np.testing.assert_allclose(d["budget_used"], sum(w for *_, w in d["weights"]), rtol=1e-12, atol=0)
    assert d["budget_used"] <= 40.0 * (1 + 1e-9)
    assert d["lambda2"] <= d["lambda2_upper_bound"] <= d["lambda2"] * (1 + 1e-4)
    lam = np.linalg.eigvalsh(g.laplacian())
    np.testing.assert_allclose([d["lambda2"], d["lambda_max"]], [lam[1], lam[-1]], rtol=1e-10, atol=0)


def test_design_text_table_and_plot(capsys, tmp_path):
    png = tmp_path / "design.png"
    code, out, err = run_cli(capsys, "design", "--objective", "lambda2", "--candidates", "complete:6", "--budget", "15",
                         "--plot", str(png))
    assert code == 0 and err == ""
    assert "status: optimal" in out and "lambda_2 = 6 (independent eigendecomposition)" in out
    header = next(line for line in out.splitlines() if line.split() == ["u", "v", "weight"])
    assert header and out.count("\n") > 15 + 10
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_target_lambda2_and_target_risk(capsys):
    code, out, _ = run_cli(capsys, "design", "--candidates", "complete:6", "--target-lambda2", "6", "--json")
    d = strict_json(out)
    assert code == 0 and d["kind"] == "min_budget"
    np.testing.assert_allclose(d["budget_used"], 15.0, rtol=1e-5, atol=0)
    assert d["lambda2_upper_bound"] is None and d["budget_lower_bound"] <= d["budget_used"]
    code, out, _ = run_cli(
        capsys, "design", "--objective", "lambda2", "--candidates", "complete:6", "--target-risk", "0.1",
        "--json")
    d = strict_json(out)
    assert code == 0 and d["kind"] == "min_budget_risk" and d["ceiling_mode"] == "monotone"
    assert d["bounds"]["theorem_valid"] and d["bounds"]["evar_upper"] <= 0.1 * (1 + 1e-9)


@pytest.mark.parametrize("argv, message", [
    (["design", "--candidates", "complete:6", "--target-lambda2", "500"], "above the stability ceiling"),
    (["design", "--candidates", "path:6", "--target-lambda2", "2", "--max-weight", "1"], "allow at most lambda_2"),
    (["design", "--objective", "lambda2", "--candidates", "complete:6", "--target-risk", "1", "--d", "0.03"],
     "cannot be certified"),
    (["design", "--candidates", "complete:6", "--budget", "1", "--min-weight", "1"], "smaller than the fixed"),
])
def test_infeasible_exit_1(capsys, argv, message):
    code, out, err = run_cli(capsys, *argv)
    assert code == 1 and out == ""
    assert err.startswith("netdesign: infeasible: ") and message in err and err.count("\n") == 1
    assert "Traceback" not in err


@pytest.mark.parametrize("argv, message", [
    (["design", "--budget", "-3"], "budget must be positive"),
    (["design", "--budget", "abc"], "--budget must be a number, got 'abc'"),
    (["design", "--budget", "3", "--target-lambda2", "2"], "not allowed with argument"),
    (["design", "--ceiling", "sky"], "--ceiling must be 'stability', 'monotone' or a positive number"),
    (["design", "--ceiling", "400"], "ceiling must be below the stability ceiling"),
    (["design", "--candidates", "ring:5"], "unknown graph SPEC 'ring:5'"),
    (["design", "--solver", "mosek"], "invalid choice: 'mosek'"),
    (["design", "--tau", "-1"], "--tau must be positive"),
    (["design", "no_such_problem.toml"], "cannot read problem file"),
    (["budgets", "--budgets", "1,x"], "--budgets must be comma-separated positive numbers"),
    (["budgets", "--budgets", "1,-2"], "--budgets must be comma-separated positive numbers"),
])
def test_invalid_input_exit_2(capsys, argv, message):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2 and out == ""
    assert "error" in err and message in err and err.count("\n") == 1 and "Traceback" not in err


def test_out_unwritable_is_exit_2(capsys, tmp_path):
    (tmp_path / "a-file").write_text("x")
    code, _, err = run_cli(capsys, "design", "--candidates", "complete:5", "--budget", "5", "--out",
                       str(tmp_path / "a-file" / "w.csv"))
    assert code == 2 and "--out: cannot write" in err and err.count("\n") == 1


@pytest.mark.slow
@pytest.mark.parametrize("option", ["--out", "--plot"])
def test_out_and_plot_both_create_missing_directories(capsys, tmp_path, option):
    target = tmp_path / "new" / "dir" / ("w.csv" if option == "--out" else "w.png")
    code, _, err = run_cli(capsys, "design", "--candidates", "complete:5", "--budget", "5", option, str(target))
    assert code == 0, err
    assert target.is_file() and target.stat().st_size > 0


@pytest.mark.slow
def test_budgets_command(capsys, tmp_path):
    png = tmp_path / "b.png"
    code, out, err = run_cli(capsys, "budgets", "--candidates", "complete:6", "--budgets", "5,10,20", "--json",
                         "--plot", str(png))
    assert code == 0
    d = strict_json(out)
    np.testing.assert_allclose([r["lambda2"] for r in d["rows"]], [2.0, 4.0, 8.0], rtol=1e-4, atol=0)
    assert png.read_bytes()[:4] == b"\x89PNG"
    code, out, _ = run_cli(capsys, "budgets", "pcycle_ring")  # budgets from the problem file
    assert code == 0 and "budget comparison (pcycle-ring)" in out
    for b in ("12", "24", "48", "96"):
        assert any(line.split()[0] == b for line in out.splitlines() if line.strip())


def test_budgets_without_budgets(capsys, tmp_path):
    path = tmp_path / "p.toml"
    path.write_text('name = "p"\n[design]\nbudget = 3.0\n', encoding="utf-8")
    code, _, err = run_cli(capsys, "budgets", str(path))
    assert code == 2 and "--budgets is required" in err


def test_problem_file_design(capsys):
    code, out, _ = run_cli(capsys, "design", "--objective", "lambda2", "stability_ceiling_binds", "--json")
    d = strict_json(out)
    assert code == 0 and d["problem"] == "stability-ceiling-binds"
    np.testing.assert_allclose(d["lambda2"], 0.999 * rc.stability_ceiling(1 / 3, 0.05), rtol=1e-6, atol=0)


def test_inaccurate_design_is_printed_and_exits_1(capsys, monkeypatch):
    import dataclasses

    from netdesign.design.lambda2.sdp import MaxLambda2Program

    original = MaxLambda2Program.solve

    def short(self, budget, *, solver, tight=False):
        out = original(self, budget, solver=solver, tight=tight)
        return dataclasses.replace(out, weights=out.weights * 0.98)

    monkeypatch.setattr(MaxLambda2Program, "solve", short)
    code, out, err = run_cli(
        capsys, "design", "--objective", "lambda2", "--candidates", "complete:5", "--budget", "10", "--json")
    assert code == 1 and strict_json(out)["status"] == "inaccurate"
    assert err.startswith("netdesign: solver error: the design is only inaccurate") and "dual_gap" in err
    assert err.count("\n") == 1


def test_help_lists_the_design_commands(capsys):
    code, out, _ = run_cli(capsys, "--help")
    assert code == 0 and "design" in out and "budgets" in out


@pytest.mark.parametrize("extra", [[], ["--objective", "lambda2"]])
def test_design_refuses_a_long_estimate_before_any_work(capsys, extra):
    """Like simulate: an estimate above --time-limit is one error line (exit 2) carrying the estimate, and the
    refusal comes before the design starts (band:1500:5 runs for minutes; its refusal takes no solve)."""
    import time

    from netdesign.design.riskmin.starts import estimate_risk_seconds
    from netdesign.design.spec import make_spec

    assert estimate_risk_seconds(make_spec("band:1500:5"), 3) > 5.0  # what the gate compares
    t0 = time.perf_counter()
    code, out, err = run_cli(
        capsys, "design", "--candidates", "band:1500:5", "--budget", "15000", "--time-limit", "0.01",
        *extra)
    assert time.perf_counter() - t0 < 30
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "design: estimated run time about" in err and "pass --yes" in err, err


def test_design_time_limit_must_be_positive(capsys):
    code, _, err = run_cli(capsys, "design", "--budget", "10", "--time-limit", "-1")
    assert code == 2 and "--time-limit must be a positive number" in err


@pytest.mark.parametrize("objective", ["lambda2", "risk"])
def test_run_time_gate_and_design_share_one_spec(capsys, monkeypatch, objective):
    """The estimate of the long-run rule and the design used to build (and validate) the spec twice."""
    from netdesign.design import spec as spec_module

    calls = []
    original = spec_module._check_static  # run once by every make_spec

    def counting(spec):
        calls.append(spec.label)
        return original(spec)

    monkeypatch.setattr(spec_module, "_check_static", counting)
    argv = ["design", "--objective", objective, "--candidates", "band:4:2", "--budget", "6", "--json",
            *(["--random-starts", "0"] if objective == "risk" else [])]
    code, gated, _ = run_cli(capsys, *argv)
    assert code == 0 and calls == ["band:4:2"]
    if objective == "lambda2":  # the same design as without the gate (--yes: no estimate, the design builds it)
        code, ungated, _ = run_cli(capsys, *argv, "--yes")
        assert code == 0 and len(calls) == 2
        assert strict_json(gated)["weights"] == strict_json(ungated)["weights"]
        assert strict_json(gated)["ceiling"] == strict_json(ungated)["ceiling"]
