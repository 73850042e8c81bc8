"""CLI of the robustness options: risk --failures / --weight-error, stability --graph, design --min-delay-margin."""

import math

import pytest
from helpers import naive_delay_margin, run_cli, strict_json

import risk_core as rc


def test_risk_reports_the_delay_margin(capsys):
    """The default network pcycle:11:4 is circulant with offsets 1, 2: lambda_k = sum_s 2 (1 - cos(2 pi k s / n));
    its delay margin is tau*(lambda_n) of PAPER-NOTES item 11 (it was compared with rc.delay_margin, the function
    that printed it, and with a value pasted from a run)."""
    code, out, _ = run_cli(capsys, "risk", "--json")
    assert code == 0
    data = strict_json(out)
    n = 11
    lam_n = max(sum(2 * (1 - math.cos(2 * math.pi * k * s / n)) for s in (1, 2)) for k in range(1, n))
    tau_max, omega = naive_delay_margin(lam_n, 1 / 3)
    assert data["delay_margin"]["tau_max"] == pytest.approx(tau_max, rel=1e-12)
    assert data["delay_margin"]["crossing_frequency"] == pytest.approx(omega, rel=1e-12)
    code, out, _ = run_cli(capsys, "risk")
    assert f"delay margin: tau_max = {tau_max:.6g}" in out


def test_risk_failures_json(capsys):
    code, out, err = run_cli(capsys, "risk", "--graph", "band:9:2", "--failures", "1", "--json")
    assert code == 0, err
    data = strict_json(out)
    ref = rc.contingency("band:9:2")
    assert len(data["failures"]) == len(ref.failures) == 15
    assert [f["edge"] for f in data["failures"]] == [list(f.edge) for f in ref.failures]
    assert data["worst_failure"] == data["failures"][0]
    assert set(data["failures"][0]) >= {"edge", "sigma_max", "evar_max", "note"}
    code, out, err = run_cli(capsys, "risk", "--graph", "path:4", "--failures", "1")
    assert code == 0 and "bridge" in out


@pytest.mark.slow
def test_risk_weight_error_json(capsys):
    code, out, err = run_cli(capsys, "risk", "--graph", "band:7:2", "--weight-error", "0.2", "--weight-draws", "20",
                         "--json")
    assert code == 0, err
    w = strict_json(out)["weight_error"]
    assert w["robustly_stable"] is True
    assert w["worst_case_sigma_found"] <= w["worst_case_sigma_upper"]
    assert w["monte_carlo"]["draws"] == 20


def test_stability_graph_gives_the_margin(capsys):
    code, out, err = run_cli(capsys, "stability", "--graph", "complete:11", "--json")
    assert code == 0, err
    data = strict_json(out)
    assert data["delay_margin"]["tau_max"] == pytest.approx(rc.mode_delay_margin(11.0, 1 / 3), rel=1e-12)
    code, out, err = run_cli(capsys, "stability", "--graph", "cycle:5", "--beta", "2", "--tau", "0.1")
    assert code == 0 and "delay margin" in out


@pytest.mark.parametrize("argv, needle", [
    (("risk", "--failures", "3"), "--failures must be 1"),
    (("risk", "--failures", "2"), "got 2"),
    (("risk", "--failures", "0"), "got 0"),
    (("risk", "--weight-draws", "10"), "needs --weight-error"),
    (("risk", "--weight-error", "1"), "--weight-error must be in [0, 1)"),
    (("risk", "--weight-error", "-0.5"), "got -0.5"),
    (("risk", "--weight-error", "0.1", "--weight-draws", "-3"), "--weight-draws"),
    (("design", "--min-delay-margin", "0"), "--min-delay-margin must be a positive delay, got 0"),
    (("design", "--min-delay-margin", "-1"), "got -1"),
    (("design", "--weight-error", "1.5"), "--weight-error must be in [0, 1)"),
    (("stability", "--graph", ""), "--graph"),
])
def test_bad_input_is_one_line(capsys, argv, needle):
    code, _, err = run_cli(capsys, *argv)
    assert code == 2
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err


def test_design_min_delay_margin_binds(capsys):
    code, out, err = run_cli(capsys, "design", "--objective", "lambda2", "--candidates", "band:8:2", "--budget", "12",
                         "--min-delay-margin", "0.4", "--weight-error", "0.1", "--json")
    assert code == 0, err
    data = strict_json(out)
    c = data["ceiling_constraints"]
    assert c["binding"] == "delay_margin" and c["weight_error"] == 0.1
    assert c["value"] == pytest.approx(rc.stability_ceiling(1 / 3, 0.4) / 1.1, rel=1e-12)
    lam_n = data["delay_margin"]["lambda_max"]
    assert lam_n <= c["value"] * (1 + 1e-6)
    assert rc.mode_delay_margin(1.1 * lam_n, 1 / 3) >= 0.4 * (1 - 1e-6)  # margin kept under every weight error
    code, out, err = run_cli(capsys, "design", "--min-delay-margin", "3.5")
    assert code == 1 and "infeasible" in err


@pytest.mark.parametrize("graph", ["disconnected", "unstable"])
def test_degenerate_networks_give_strict_json(capsys, tmp_path, graph):
    if graph == "disconnected":
        path = tmp_path / "two.csv"
        path.write_text("u,v,weight\n0,1,1\n2,3,1\n")
        argv = ["--graph", str(path)]
    else:
        argv = ["--graph", "complete:5", "--weights", "40"]  # lambda_n = 200 above the ceiling 156.9
    code, out, err = run_cli(capsys, "risk", *argv, "--failures", "1", "--weight-error", "0.1", "--weight-draws", "4",
                         "--json")
    assert code == 0, err
    data = strict_json(out)
    assert data["delay_margin"]["stable_at_tau"] is False
    assert data["weight_error"]["robustly_stable"] is False
    assert data["weight_error"]["worst_case_sigma_upper"] == "inf"
