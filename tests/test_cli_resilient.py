"""CLI of the resilient design: netdesign design --resilient 1 (text, JSON, exit codes) and budgets --resilient 1."""

import json

import numpy as np
import pytest

import risk_core as rc
from netdesign.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def _strict(text):
    def reject(token):
        raise ValueError(f"non-strict JSON token {token}")
    return json.loads(text, parse_constant=reject)


def test_design_resilient_json_keys_and_exact_values(capsys):
    code, out, err = run(capsys, "design", "--candidates", "cycle:5", "--budget", "10", "--resilient", "1", "--json")
    assert code == 0, err
    data = _strict(out)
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
    code, out, err = run(capsys, "design", "--candidates", "cycle:5", "--budget", "10", "--resilient", "1")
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
    code, out, err = run(capsys, "design", "--candidates", "cycle:5", "--budget", "10", *argv)
    assert code == 2 and out == ""
    assert what in err and err.count("\n") == 1


def test_design_resilient_with_a_target_is_refused(capsys):
    code, out, err = run(capsys, "design", "--candidates", "cycle:5", "--target-risk", "1", "--resilient", "1")
    assert code == 2 and out == ""
    assert "--target-risk" in err and err.count("\n") == 1


def test_design_resilient_bridge_is_infeasible(capsys):
    code, out, err = run(capsys, "design", "--candidates", "band:6:1", "--budget", "10", "--resilient", "1")
    assert code == 1 and out == ""
    assert "bridge" in err and "(0, 1)" in err and err.count("\n") == 1
