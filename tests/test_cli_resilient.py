"""CLI of the resilient design: netdesign design --resilient 1 (text, JSON, exit codes) and budgets --resilient 1."""

import numpy as np
import pytest
from helpers import run_cli, strict_json

import risk_core as rc


@pytest.mark.slow
def test_design_resilient_json_keys_and_exact_values(capsys):
    code, out, err = run_cli(capsys, "design", "--candidates", "cycle:5", "--budget", "10", "--resilient", "1", "--json")
    assert code == 0, err
    data = strict_json(out)
    for key in ("sigma_max", "sigma_max_after_failure", "worst_failure", "lower_bound", "gap",
                "price_of_resilience", "riskmin_worst_failure", "failures", "delay_margin"):
        assert key in data
    edges = np.array([[u, v] for u, v, _ in data["weights"]])
    graph = rc.PlatoonGraph(5, edges, np.array([w for _, _, w in data["weights"]]))
    ref = rc.contingency(graph, method="full")
    assert data["sigma_max_after_failure"] == pytest.approx(ref.worst.sigma_max, rel=1e-12)
    assert data["sigma_max"] == pytest.approx(float(np.max(rc.steady_state(graph).sigma)), rel=1e-12)
    assert data["price_of_resilience"] == pytest.approx(data["sigma_max"] / data["riskmin_sigma_max"], rel=1e-12)
    assert 0 < data["lower_bound"] <= data["sigma_max_after_failure"]
    assert data["worst_failure"]["edge"] == list(ref.worst.edge)


@pytest.mark.slow
def test_design_resilient_text(capsys):
    code, out, err = run_cli(capsys, "design", "--candidates", "cycle:5", "--budget", "10", "--resilient", "1")
    assert code == 0, err
    assert "sigma_max_after_failure = " in out and "price of resilience = " in out
    assert "certified lower bound on the optimal worst over all scenarios" in out


@pytest.mark.parametrize("argv, what", [
    (("--resilient", "2"), "--resilient must be 1"),
    (("--resilient", "0"), "--resilient must be 1"),
    (("--resilient", "1.5"), "--resilient must be 1"),
    (("--resilient", "1", "--objective", "lambda2"), "--objective lambda2"),
    (("--resilient", "1", "--risk-objective", "mean"), "--risk-objective mean"),
    (("--resilient", "1", "--random-starts", "2"), "--random-starts"),
])
def test_design_resilient_bad_input_exit_2(capsys, argv, what):
    code, out, err = run_cli(capsys, "design", "--candidates", "cycle:5", "--budget", "10", *argv)
    assert code == 2 and out == ""
    assert what in err and err.count("\n") == 1


def test_design_resilient_with_a_target_is_refused(capsys):
    code, out, err = run_cli(capsys, "design", "--candidates", "cycle:5", "--target-risk", "1", "--resilient", "1")
    assert code == 2 and out == ""
    assert "--target-risk" in err and err.count("\n") == 1


def test_design_resilient_bridge_is_infeasible(capsys):
    code, out, err = run_cli(capsys, "design", "--candidates", "band:6:1", "--budget", "10", "--resilient", "1")
    assert code == 1 and out == ""
    assert "bridge" in err and "(0, 1)" in err and err.count("\n") == 1


@pytest.mark.slow
def test_compare_budgets_resilient_columns():
    from netdesign import compare_budgets
    from netdesign.design.resilient import minimize_resilient_risk

    cmp = compare_budgets("cycle:5", [10.0], objectives=["risk", "lambda2"], resilient=1, random_starts=0)
    row = cmp.rows[0]
    ref = minimize_resilient_risk("cycle:5", budget=10.0, random_starts=0)
    assert row.resilient_sigma_after_failure == pytest.approx(ref.sigma_max_after_failure, rel=1e-9)
    assert row.price_of_resilience == pytest.approx(row.resilient_sigma_max / ref.riskmin.sigma_max, rel=1e-9)
    assert row.risk_sigma_after_failure == pytest.approx(
        rc.contingency(ref.riskmin.graph, method="full").worst.sigma_max, rel=1e-12)
    assert row.resilient_lower <= row.resilient_sigma_after_failure
    assert cmp.to_dict()["resilient"] == 1 and "price_of_resilience" in cmp.to_dict()["rows"][0]


@pytest.mark.parametrize("kwargs, what", [({"resilient": 2}, "resilient must be"),
                                          ({"resilient": 1, "objectives": ["lambda2"]}, "objectives must contain")])
def test_compare_budgets_resilient_bad_input(kwargs, what):
    from netdesign import compare_budgets

    with pytest.raises(rc.InvalidParameterError, match=what):
        compare_budgets("cycle:5", [10.0], **kwargs)


def test_compare_budgets_resilient_bridge_before_any_design():
    from netdesign import InfeasibleDesignError, compare_budgets

    with pytest.raises(InfeasibleDesignError, match="bridge"):
        compare_budgets("path:5", [10.0], resilient=1)


def test_budgets_cli_resilient_exit_codes(capsys):
    code, out, err = run_cli(capsys, "budgets", "--candidates", "cycle:5", "--budgets", "10", "--resilient", "2")
    assert code == 2 and "--resilient must be 1" in err and err.count("\n") == 1
    code, out, err = run_cli(capsys, "budgets", "--candidates", "cycle:5", "--budgets", "10", "--resilient", "1",
                         "--objectives", "lambda2,uniform")
    assert code == 2 and "add risk" in err


@pytest.mark.slow
def test_budgets_cli_resilient_json(capsys):
    code, out, err = run_cli(capsys, "budgets", "--candidates", "cycle:5", "--budgets", "10", "--resilient", "1",
                         "--random-starts", "0", "--json")
    assert code == 0, err
    row = strict_json(out)["rows"][0]
    for key in ("resilient_sigma_after_failure", "resilient_lower", "resilient_gap", "price_of_resilience",
                "risk_sigma_after_failure", "resilient_status"):
        assert row[key] is not None


def test_resilient_design_refuses_a_long_estimate_before_it_starts(capsys):
    """The estimate comes from one measured evaluation of every scenario; above --time-limit the run is refused in
    one line (exit 2), as for simulate and the risk-minimal design."""
    import time

    from netdesign import make_spec
    from netdesign.design.resilient.design import estimate_resilient_seconds

    assert estimate_resilient_seconds(make_spec("band:40:4"), 160.0) > 2.0
    t0 = time.perf_counter()
    code, out, err = run_cli(capsys, "design", "--resilient", "1", "--candidates", "band:40:4", "--budget", "160",
                         "--time-limit", "1")
    assert time.perf_counter() - t0 < 20
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "design --resilient 1: estimated run time about" in err and "pass --yes" in err, err


@pytest.mark.slow
def test_compare_budgets_resilient_columns_round_trip_through_out(tmp_path, monkeypatch):
    """--out stores the resilient columns (DIR/resilient.parquet); a rerun reuses them, None included, and a new
    budget alone is designed. The design is replaced by a counting stand-in (the real one: the slow CLI test)."""
    import netdesign.study.budgets as nb
    from netdesign import compare_budgets

    calls = []

    def fake(spec, budget, solver, random_starts):
        calls.append(budget)
        return {"resilient_status": "local", "resilient_sigma_max": 0.1 * budget, "resilient_sigma_after_failure":
                0.2 * budget, "resilient_lower": 0.15 * budget, "resilient_gap": None, "price_of_resilience": 1.25,
                "risk_sigma_after_failure": 0.3 * budget, "resilient_seconds": 2.5, "message": None}

    monkeypatch.setattr(nb, "_resilient_columns", fake)
    kw = {"objectives": ["risk", "lambda2"], "resilient": 1, "random_starts": 0, "out": tmp_path}
    first = compare_budgets("cycle:5", [10.0], **kw)
    assert calls == [10.0] and (tmp_path / nb.RESILIENT_FILE).is_file()
    again = compare_budgets("cycle:5", [10.0, 12.0], resume=True, **kw)
    assert calls == [10.0, 12.0]  # 10 was read back
    for field in nb.RESILIENT_FIELDS:
        assert getattr(first.rows[0], field) == getattr(again.rows[0], field), field
    row = again.rows[0]
    assert row.resilient_sigma_after_failure == pytest.approx(2.0, rel=1e-15) and row.resilient_gap is None
    assert row.resilient_status == "local" and again.rows[1].resilient_lower == pytest.approx(1.8, rel=1e-15)
    strict_json(__import__("json").dumps(again.to_dict()))


@pytest.mark.slow
def test_budgets_cli_resilient_out_and_rerun(capsys, tmp_path):
    """The real resilient design through the CLI: --out, then a rerun that reads the same numbers back."""
    argv = ("budgets", "--candidates", "cycle:5", "--budgets", "10", "--resilient", "1", "--random-starts", "0",
            "--objectives", "risk,lambda2", "--out", str(tmp_path), "--json")
    code, out, err = run_cli(capsys, *argv)
    assert code == 0, err
    first = strict_json(out)["rows"][0]
    code, out, err = run_cli(capsys, *argv)
    assert code == 0, err
    second = strict_json(out)["rows"][0]
    for key in ("resilient_sigma_after_failure", "resilient_lower", "resilient_gap", "price_of_resilience",
                "risk_sigma_after_failure", "resilient_status", "resilient_seconds"):
        assert first[key] == second[key], key
    assert second["resilient_seconds"] > 0 and first["resilient_lower"] <= first["resilient_sigma_after_failure"]
