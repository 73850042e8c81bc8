"""A first hour without surprises (issue 16, section 3): each finding of a new user, with its class.

Every test here failed on main before the fix (checked once against the parent commit). The
numbers are checked against closed forms: the s2 -> 0 limit of the stability ceiling, the
spacing certificate's formula, a non-binding budget solved as posed.
"""

from __future__ import annotations

import inspect
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from helpers import run_cli
from hypothesis import given
from hypothesis import strategies as st

import netdesign as nd
import risk_core as rc


def assert_error(code, out, err, *fragments):
    assert code == 2, (code, out, err)
    assert out == "" and err.count("\n") == 1 and "error" in err and "Traceback" not in err, err
    assert "internal error" not in err, err
    for fragment in fragments:
        assert fragment in err, (fragment, err)


# --- silent fallbacks and wrong answers ------------------------------------------------------------

@pytest.mark.parametrize("command", [["design", "--budget", "5"], ["budgets", "--budgets", "5"]])
def test_empty_candidates_are_an_error_not_complete_11(capsys, command):
    assert_error(*run_cli(capsys, *command, "--candidates", ""), "--candidates must not be empty", "complete:N")
    with pytest.raises(rc.InvalidParameterError, match="candidates must not be empty"):
        nd.design_from_problem("paper_case_study", candidates=" ", budget=5.0)


@pytest.mark.parametrize(("beta", "tau"), [(1e-200, 1e-200), (1e-160, 1e-160), (1.0, 1e-300)])
def test_stability_ceiling_when_beta_tau_underflows(capsys, beta, tau):
    """a* sin a* -> pi/2 as beta*tau -> 0 (a* -> pi/2), so the ceiling is pi / (2 tau) to relative O(beta*tau)."""
    code, out, err = run_cli(capsys, "stability", "--beta", str(beta), "--tau", str(tau), "--json")
    assert code == 0, err
    obj = json.loads(out)
    np.testing.assert_allclose(obj["ceiling"], math.pi / (2 * tau), rtol=1e-12, atol=0)
    np.testing.assert_allclose(rc.stability_ceiling(beta, tau), math.pi / (2 * tau), rtol=1e-12, atol=0)
    code, out, _ = run_cli(capsys, "stability", "--beta", str(beta), "--tau", str(tau))
    assert "(0, 0)" not in out and "1.570796327e+" in out


def test_stability_ceiling_beyond_floating_point_is_refused(capsys):
    assert_error(*run_cli(
        capsys, "stability", "--beta", "1", "--tau", "1e-320"), "stability ceiling", "beyond floating")
    with pytest.raises(rc.InvalidParameterError, match="beyond floating point"):
        rc.monotone_ceiling(1e-200, 1e-200)  # underflowing beta*tau: refused, not 0


def test_spacing_for_a_huge_target_is_finite_and_consistent(capsys):
    """d_min = k sigma_max (delta + c) / (delta + c - 1) -> k sigma_max for delta = 1.7e308 (it printed inf)."""
    code, out, err = run_cli(capsys, "spacing", "--target", "1.7e308", "--json")
    assert code == 0, err
    obj = json.loads(out)
    k = math.sqrt(-2 * math.log(obj["eps"]))  # EVaR's factor (Theorem 1)
    np.testing.assert_allclose(obj["d_min"], k * obj["sigma_max"], rtol=1e-14, atol=0)
    assert obj["eps_min"] < 1  # certified at d = 1.01 for some eps: then d_min <= d must hold
    assert obj["d_min"] <= obj["d"]
    # the risk at d_min meets the target (finite), independently of minimal_spacing
    assert rc.evar(obj["sigma_max"] * 1.0000001, d=obj["d_min"] * 1.000001, c=obj["c"], eps=obj["eps"]) <= 1.7e308


def test_disconnected_pairs_are_infinite_at_every_spacing(capsys, tmp_path):
    path = tmp_path / "two.csv"
    path.write_text("u,v,weight\n0,1,1\n2,3,1\n")
    code, out, err = run_cli(capsys, "risk", "--graph", str(path))
    assert code == 0, err
    line = next(x for x in out.splitlines() if x.startswith("infinite risk"))
    assert "every risk is finite" not in line
    assert "pair 2) stays infinite at every spacing" in line


# --- tracebacks ----------------------------------------------------------------------------------

def test_huge_budget_is_the_binding_budget_not_a_rust_panic(capsys):
    """Above (n - 1) ceiling / 2 the budget cannot bind; the design equals the one at a smaller non-binding budget."""
    code, out, err = run_cli(capsys, "design", "--objective", "lambda2", "--candidates", "band:8:2", "--budget", "1e50",
                         "--json")
    assert code == 0, err
    big = json.loads(out)
    assert big["status"] == "optimal" and big["budget"] == 1e50
    posed = nd.maximize_lambda2("band:8:2", budget=1e300)
    free = nd.maximize_lambda2("band:8:2", budget=1.2 * posed.certificate.budget_used)  # solved as given
    assert free.certificate.budget_used < 1.2 * posed.certificate.budget_used * (1 - 1e-3)  # did not bind either
    np.testing.assert_allclose(posed.lambda2, free.lambda2, rtol=1e-6, atol=0)
    np.testing.assert_allclose(big["lambda2"], free.lambda2, rtol=1e-6, atol=0)
    # closed forms on complete:5: uniform weights w have lambda_2 = ... = lambda_n = 5 w, so with no budget limit
    # the optimum puts every eigenvalue at the ceiling, and with max_weight 3 it is 5 * 3 = 15
    top = nd.maximize_lambda2("complete:5", budget=1e300)
    np.testing.assert_allclose(top.lambda2, top.spec.ceiling, rtol=1e-6, atol=0)
    np.testing.assert_allclose(nd.maximize_lambda2("complete:5", budget=1e300, max_weight=3.0).lambda2, 15.0,
                               rtol=1e-6, atol=0)


@pytest.mark.slow
def test_huge_budget_risk_objective():
    r = nd.minimize_risk("band:5:2", budget=1e300, random_starts=0, lower_bound=False)
    assert r.budget == 1e300 and math.isfinite(r.sigma_max)
    ceiling = r.spec.ceiling
    assert r.budget_used <= (5 - 1) * ceiling / 2 * (1 + 1e-9)
    assert r.lambda_max <= ceiling * (1 + 1e-9)


@pytest.mark.slow
def test_tiny_budget_is_a_clean_error_without_solver_text_on_stdout():
    proc = subprocess.run([sys.executable, "-m", "netdesign.cli", "design", "--objective", "lambda2", "--candidates",
                           "band:8:2", "--budget", "1e-300", "--solver", "scs"],
                          check=False, capture_output=True, text=True, timeout=300)
    assert proc.stdout == "" and proc.returncode in (1, 2), (proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr


def test_python_entry_points_raise_the_package_errors(tmp_path):
    with pytest.raises(rc.InvalidParameterError, match="measure must be one of sigma, var, cvar, evar, got 'mean'"):
        rc.assess_risk("path:5").worst("mean")
    with pytest.raises(rc.GraphError, match="at least 2 x 2"):
        rc.assess_risk(np.zeros((0, 0)))
    with pytest.raises(rc.InvalidParameterError, match="params must be a risk_core.PlatoonParameters, got dict"):
        rc.assess_risk("path:4", params={"tau": 0.02})
    with pytest.raises(rc.InvalidParameterError, match="unknown parameter taw; allowed: tau"):
        rc.assess_risk("path:4", taw=0.02)
    with pytest.raises(rc.InvalidParameterError, match="lacks the keys eigenvalues"):
        nd.plot_design({"junk": 1}, tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()


def test_a_100000_character_argument_is_exit_2(capsys):
    long = "x" * 100_000
    for spec in (long, long + ".csv", "complete:" + "1" * 100_000):
        code, out, err = run_cli(capsys, "risk", "--graph", spec)
        assert_error(code, out, err)
        assert len(err) < 500, len(err)


@pytest.mark.parametrize(("redirect", "fragment"), [(">&-", "standard output is closed"),
                                                    (">/dev/full", "No space left on device")])
def test_an_unwritable_stdout_is_exit_2(redirect, fragment):
    proc = subprocess.run(["sh", "-c", f'exec "$0" -m netdesign.cli risk {redirect}', sys.executable],
                          check=False, capture_output=False, stderr=subprocess.PIPE, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert fragment in proc.stderr and proc.stderr.count("\n") == 1 and "internal error" not in proc.stderr


# --- silently ignored input -----------------------------------------------------------------------

@pytest.mark.parametrize("value", ["0", "-5", "nan", "inf", "lots"])
def test_memory_limit_variable_is_checked(capsys, monkeypatch, value):
    monkeypatch.setenv("NETDESIGN_MEMORY_LIMIT", value)
    assert_error(*run_cli(capsys, "risk"), "NETDESIGN_MEMORY_LIMIT must be a positive finite number", repr(value))


@pytest.mark.parametrize(("argv", "fragment"), [
    (["design", "--objective", "lambda2", "--risk-objective", "mean"], "--risk-objective applies to --objective risk"),
    (["design", "--objective", "lambda2", "--random-starts", "5", "--seed", "2"], "--random-starts, --seed apply"),
    (["design", "--target-risk", "0.5", "--risk-objective", "mean"], "--risk-objective mean with --target-risk"),
    (["design", "--plot", "out.xyz"], "cannot write a figure as '.xyz'; the extension must be one of"),
    (["budgets", "--budgets", "5", "--plot", "out.xyz"], "'.xyz'"),
    (["risk", "--weights", "random:0.8:1.2"], "needs a seed: random:LO:HI:SEED"),
    (["risk", "--tau", "1_0e-2"], "--tau must be a number, got '1_0e-2'"),
    (["risk", "--graph", "complete:１１"], "N must be an integer, got '１１'"),
    (["risk", "--graph", "geometric:20:1_0:1"], "D must be a mean degree"),
    (["risk", "--weights", "random:0.8:1.2:٣"], "--weights must be"),
    (["design", "--budget", "１０"], "--budget must be a number"),
    (["design", "--random-starts", "1_0"], "--random-starts must be an integer"),
    (["budgets", "--budgets", "5,1_0"], "--budgets must be comma-separated"),
    (["risk", ""], "PROBLEM must not be empty"),
    (["design", "--out", ""], "--out must not be empty"),
    (["budgets", "--budgets", "5", "--objectives", "lambda2", "--random-starts", "2"], "--random-starts applies"),
])
def test_ignored_or_misread_input_is_refused(capsys, argv, fragment):
    assert_error(*run_cli(capsys, *argv), fragment)


@pytest.mark.slow
def test_plot_extension_chooses_the_format(tmp_path):
    r = nd.maximize_lambda2("complete:5", budget=5.0)
    svg, pdf, png = (nd.plot_design(r, tmp_path / name) for name in ("d.svg", "d.pdf", "d.png"))
    assert svg.read_bytes().lstrip().startswith(b"<?xml") and pdf.read_bytes().startswith(b"%PDF")
    assert png.read_bytes().startswith(b"\x89PNG")


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_parse_number_reads_what_repr_writes(x):
    from risk_core._validation import parse_number

    assert parse_number(repr(x)) == x
    assert parse_number(f"{x:e}") == float(f"{x:e}")


@given(st.text(alphabet="0123456789_.eE+- ١２３", min_size=1, max_size=12))
def test_parse_number_is_ascii_decimal_only(text):
    from risk_core._validation import parse_number

    try:
        value = parse_number(text)
    except rc.InvalidParameterError:
        assert "_" in text or any(c not in "0123456789.eE+- " for c in text) or _python_rejects(text) \
            or text.strip(" ") != text.strip()
    else:
        assert "_" not in text and value == float(text) and text.strip(" ").isascii()


def _python_rejects(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return True
    return False


def test_parse_integer():
    from risk_core._validation import parse_integer

    assert parse_integer(" 11") == 11 and parse_integer("-3") == -3
    for bad in ("1_1", "１１", "1e3", "1.0", "", "0x10", "+", "1" * 5000):
        with pytest.raises(rc.InvalidParameterError):
            parse_integer(bad, "N")


def test_budgets_failures_say_which_design(capsys):
    code, out, err = run_cli(capsys, "budgets", "--candidates", "complete:5", "--budgets", "1,2", "--min-weight", "1")
    assert code == 1
    last = err.strip().splitlines()[-1]
    for b in (1, 2):
        for what in ("risk-minimal", "lambda_2-max", "uniform"):
            assert f"budget {b} {what} design infeasible" in last, last


def test_unconverged_design_is_not_called_a_local_optimum():
    from dataclasses import replace

    from netdesign.cli.design import format_risk_design
    from netdesign.design.riskmin.minimize import risk_design_at
    from netdesign.design.spec import make_spec

    spec = make_spec("band:5:2")
    r = risk_design_at(spec, np.ones(spec.m), 7.0, kkt_residual=0.5, bound={"status": "skipped", "message": "off"})
    text = format_risk_design(replace(r, status="unconverged"))
    assert "the design is a local optimum" not in text and "unconverged, not a proven local optimum" in text
    assert "local certificate" not in text
    assert "the design is a local optimum, without a gap" in format_risk_design(replace(r, status="local"))


# --- output text ----------------------------------------------------------------------------------

def test_header_does_not_name_the_problem_for_other_candidates(capsys):
    code, out, _ = run_cli(capsys, "design", "--objective", "lambda2", "--candidates", "band:6:2", "--budget", "5")
    assert code == 0
    assert out.splitlines()[0].startswith("design (parameters of paper-case-study): ")
    code, out, _ = run_cli(capsys, "design", "--objective", "lambda2", "--budget", "5")
    assert out.splitlines()[0].startswith("design (paper-case-study): ")


@pytest.mark.parametrize("measure", ["var", "cvar", "evar"])
def test_measures_are_spelled_as_in_the_paper(capsys, measure):
    code, out, _ = run_cli(capsys, "spacing", "--target", "0.5", "--measure", measure)
    assert code == 0
    assert {"var": "VaR_j", "cvar": "CVaR_j", "evar": "EVaR_j"}[measure] in out
    assert "EVAR" not in out and "CVAR" not in out and "VAR_j" not in out


def test_budget_used_and_budget_have_the_same_digits(capsys):
    code, out, _ = run_cli(capsys, "design", "--objective", "lambda2", "--candidates", "complete:5", "--budget",
                       "7.3413245")
    assert code == 0
    line = next(x for x in out.splitlines() if "budget used" in x)
    assert "of 7.3413245;" in line, line


# --- one default everywhere ---------------------------------------------------------------------

def test_python_and_cli_default_to_the_risk_objective(capsys):
    assert inspect.signature(nd.design_from_problem).parameters["objective"].default == "risk"
    r = nd.design_from_problem("paper_case_study", candidates="band:5:2", budget=5.0, random_starts=0,
                               lower_bound=False)
    assert isinstance(r, nd.RiskDesignResult)
    code, out, _ = run_cli(capsys, "design", "--candidates", "band:5:2", "--budget", "5", "--random-starts", "0",
                       "--json")
    assert code == 0 and r.objective == "worst"
    np.testing.assert_allclose(json.loads(out)["sigma_max"], r.sigma_max, rtol=1e-9, atol=0)  # the same design
