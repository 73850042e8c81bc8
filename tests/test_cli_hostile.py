"""Hostile input on the command line: an answer or one line on stderr with exit 2, never a traceback.

Issue 9, items 1.2, 1.4-1.7: memory refused before allocating, numerics for tiny beta*tau and tau,
solver output kept off stdout under --json, no silent fallbacks, names and messages.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from netdesign.problems import available_problems

import risk_core as rc


@pytest.fixture(autouse=True)
def _memory_limit(monkeypatch):
    monkeypatch.setenv("NETDESIGN_MEMORY_LIMIT", "2e9")  # the same refusals on every machine


def assert_one_line_error(code, out, err, *fragments):
    assert code == 2, (code, out, err)
    assert out == "" and err.count("\n") == 1 and err.startswith("netdesign") and "error" in err, err
    assert "Traceback" not in err and "np.float64" not in err
    for fragment in fragments:
        assert fragment in err, (fragment, err)


@pytest.fixture
def csv_files(tmp_path):
    files = {
        "node1e9": "u,v,weight\n0,1000000000,1\n",
        "w1e308": "u,v,weight\n0,1,1e308\n1,2,1e308\n",
        "nan": "u,v,weight\n0,1,nan\n",
        "negative": "u,v,weight\n0,1,-1\n",
        "no_header": "0,1,1\n",
        "fields": "u,v,weight\n0,1\n",
        "self_loop": "u,v,weight\n1,1,1\n",
        "empty": "",
        "tiny_weights": "u,v,weight\n0,1,1e-300\n1,2,1e-300\n",
    }
    paths = {}
    for name, text in files.items():
        paths[name] = tmp_path / f"{name}.csv"
        paths[name].write_text(text)
    return paths


# --- named hostile inputs from the issue ------------------------------------------------------------

@pytest.mark.parametrize(("argv", "fragments"), [
    (["risk", "--graph", "complete:1000000000"], ["complete:1000000000", "of memory", "limit is 2 GB"]),
    (["risk", "--graph", "path:100000", "--method", "dense"], ["dense 100000 x 100000", "320 GB", "limit is 2 GB"]),
    (["risk", "--tau", "1e-300"], ["tau = 1e-300", "floating-point range"]),
    (["risk", "--beta", "1e-300"], ["beta = 1e-300", "beyond floating point"]),
    (["risk", "--graph", ""], ["--graph must not be empty", "complete:N"]),
    (["risk", "path_fiedler"], ["'path-fiedler' has no [graph]", "--graph SPEC", "netdesign design path_fiedler"]),
    (["risk", "no_such_problem"], ["unknown problem 'no_such_problem'", "paper_case_study", "netdesign problems"]),
    (["spacing", "path_fiedler", "--target", "0.5"], ["has no [graph]"]),
    (["stability", "--beta", "-1"], ["--beta must be positive", "-1.0"]),
])
def test_named_hostile_inputs(capsys, argv, fragments):
    assert_one_line_error(*run_cli(capsys, *argv), *fragments)


def test_hostile_csv_files(capsys, csv_files):
    expect = {"node1e9": "n is the largest node number + 1", "w1e308": "overflow", "tiny_weights": "too small",
              "nan": "weight", "negative": "weight", "no_header": "header", "fields": "3 fields",
              "self_loop": "self-loop", "empty": "header"}
    for name, path in csv_files.items():
        assert_one_line_error(*run_cli(capsys, "risk", "--graph", str(path)), expect[name])


def test_beta_and_tau_tiny_give_an_answer(capsys):
    """``--beta 1e-15`` and ``--tau 1e-20`` used to end in a brentq sign error; now they are answered."""
    for argv in (["--beta", "1e-15"], ["--tau", "1e-20"], ["--beta", "1e-200"]):
        code, out, err = run_cli(capsys, "risk", "--json", *argv)
        assert code == 0, err
        report = json.loads(out)
        assert report["stable"] and report["stability_ceiling"] > 0 and report["monotone_ceiling"] > 0


@pytest.mark.parametrize("tau", ["1e-8", "1e-20", "1e-60"])
def test_tau_tiny_matches_the_delay_free_limit(capsys, tau):
    """As tau -> 0, sigma_j^2 -> (g^2 / (2 beta)) sum_k (e_j^T q_k)^2 / lambda_k^2 (the delay-free platoon)."""
    _, out, _ = run_cli(capsys, "risk", "--json", "--tau", tau)
    sigma = np.array([p["sigma"] for p in json.loads(out)["pairs"]])
    lam, q = np.linalg.eigh(rc.graph_from_spec("pcycle:11:4").laplacian())
    e = q[1:, 1:] - q[:-1, 1:]
    beta = 1 / 3
    expected = np.sqrt((e * e) @ (1.0 / lam[1:] ** 2) / (2 * beta))
    np.testing.assert_allclose(sigma, expected, rtol=10 * float(tau) + 1e-13)  # the delay adds O(lambda tau)


# --- a hypothesis sweep ------------------------------------------------------------------------------

_BAD_NUMBERS = ["0", "-1", "nan", "inf", "-inf", "abc", "", "1e999", "0x10", "--"]
_EDGE_NUMBERS = ["1e-300", "1e-20", "1e-15", "1e308", "0.999999", "1", "5e-324", "1e300", "2"]
_GRAPHS = ["", " ", "complete:1000000000", "path:100000", "pcycle:11:3", "band:5:9", "complete:1", "cycle:2",
           "complete:-1", "complete:1e3", "x", "x.csv", "pcycle:11", "path:5:5", "complete:3000", "path:3",
           "band:20:3", "complete:200"]
_WEIGHTS = ["0", "-1", "nan", "random:1:0", "random:0:1", "random:a:b", "2", "1e308", "1e-300", "random:0.8:1.2:7"]


@st.composite
def _argvs(draw):
    command = draw(st.sampled_from(["risk", "spacing", "stability"]))
    argv = [command]
    options = ["--tau", "--beta"] if command == "stability" else ["--tau", "--beta", "--g", "--d", "--c", "--eps",
                                                                   "--graph", "--weights"]
    for option in draw(st.lists(st.sampled_from(options), min_size=1, max_size=3, unique=True)):
        if option == "--graph":
            value = draw(st.sampled_from(_GRAPHS))
        elif option == "--weights":
            value = draw(st.sampled_from(_WEIGHTS))
        else:
            value = draw(st.sampled_from(_BAD_NUMBERS + _EDGE_NUMBERS))
        argv += [option, value]
    if command == "spacing":
        argv += ["--target", draw(st.sampled_from(["0.5", "-1", "nan", "1e308"]))]
    return argv


@pytest.mark.slow
@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(argv=_argvs())
def test_no_traceback_escapes(capsys, argv):
    """Every combination of hostile values is either answered (exit 0, output) or one error line (exit 2)."""
    code, out, err = run_cli(capsys, *argv)  # argparse's own errors too: status 2 after one line
    assert code in (0, 2), (argv, code, err)
    if code == 2:
        assert out == "" and err.count("\n") == 1 and "error" in err, (argv, err)
        assert "Traceback" not in err and "internal error" not in err and "np.float" not in err, (argv, err)
    else:
        assert out and "nan" not in out.split(), (argv, out)


# --- --json keeps stdout clean --------------------------------------------------------------------

_NOISY = """
import os, sys
import risk_core
from netdesign.cli import main

real = risk_core.assess_risk
def noisy(*args, **kwargs):
    os.write(1, b"C-level noise on fd 1\\n")  # what SCS and Clarabel do
    print("python-level noise")
    return real(*args, **kwargs)
risk_core.assess_risk = noisy
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("argv", [["risk", "--json"], ["risk"]])
def test_json_stdout_is_one_object_despite_fd1_writes(argv):
    proc = subprocess.run([sys.executable, "-c", _NOISY, *argv], check=False, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    if "--json" in argv:
        obj = json.loads(proc.stdout)  # exactly one JSON object: anything else fails to parse
        assert proc.stdout.count("\n") == 1 and obj["graph"] == "pcycle:11:4"
        assert "C-level noise on fd 1" in proc.stderr and "python-level noise" in proc.stderr
    else:  # the text report too: solver chatter on fd 1 goes to stderr (SCS's "Failure:error in project_cones")
        assert proc.stdout.startswith("platoon of 11 vehicles") and "noise" not in proc.stdout
        assert "C-level noise on fd 1" in proc.stderr and "python-level noise" in proc.stderr


@pytest.mark.slow
def test_json_under_solver_verbose_output(tmp_path):
    """A real solver writing to fd 1 (SCS, verbose) during ``design --json``: stdout still parses."""
    script = ("import sys, cvxpy as cp\n"
              "from netdesign.design.lambda2 import sdp\n"
              "real = cp.Problem.solve\n"
              "def loud(self, *a, **k):\n"
              "    k['verbose'] = True\n"
              "    return real(self, *a, **k)\n"
              "cp.Problem.solve = loud\n"
              "from netdesign.cli import main\n"
              "sys.exit(main(sys.argv[1:]))\n")
    proc = subprocess.run([sys.executable, "-c", script, "design", "--candidates", "complete:5", "--budget", "5",
                           "--solver", "scs", "--json"], check=False, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    json.loads(proc.stdout)
    assert proc.stdout.count("\n") == 1
    assert "SCS" in proc.stderr or "CVXPY" in proc.stderr  # the solver did talk, on stderr


# --- no silent fallbacks --------------------------------------------------------------------------

def test_weights_on_a_csv_graph_are_an_error_both_ways(capsys, tmp_path):
    path = tmp_path / "w.csv"
    rc.write_edge_csv(rc.graph_from_spec("path:4", weight=2.0), path)
    for weights in ("2", "random:0.8:1.2:3"):
        assert_one_line_error(*run_cli(capsys, "risk", "--graph", str(path), "--weights", weights),
                              "carries its own weights")
    code, out, _ = run_cli(capsys, "risk", "--graph", str(path), "--json")  # without --weights: the file's weights
    assert code == 0 and json.loads(out)["eigenvalues"][-1] == pytest.approx(2 * (2 + np.sqrt(2)), rel=1e-12)


def test_problem_file_with_weights_on_a_csv_is_an_error(tmp_path):
    rc.write_edge_csv(rc.graph_from_spec("path:4"), tmp_path / "g.csv")
    (tmp_path / "p.toml").write_text('name = "x"\n[graph]\nspec = "g.csv"\nweights = 2.0\n')
    with pytest.raises(rc.ProblemFileError, match="graph.weights.*carries its own weights"):
        from netdesign.problems import load_problem
        load_problem(tmp_path / "p.toml")


def test_bom_csv_is_accepted(capsys, tmp_path):
    plain, bom = tmp_path / "plain.csv", tmp_path / "bom.csv"
    plain.write_text("u,v,weight\n0,1,1\n1,2,1.5\n", encoding="utf-8")
    bom.write_text("u,v,weight\n0,1,1\n1,2,1.5\n", encoding="utf-8-sig")
    assert bom.read_bytes().startswith(b"\xef\xbb\xbf")
    outs = []
    for path in (plain, bom):
        code, out, err = run_cli(capsys, "risk", "--graph", str(path), "--json")
        assert code == 0, err
        outs.append(json.loads(out)["pairs"])
    assert outs[0] == outs[1]


# --- names and messages ---------------------------------------------------------------------------

def test_both_spellings_of_a_canned_problem_load(capsys):
    code_a, out_a, _ = run_cli(capsys, "risk", "paper-case-study", "--json")
    code_b, out_b, _ = run_cli(capsys, "risk", "paper_case_study", "--json")
    assert code_a == code_b == 0 and out_a == out_b


@pytest.mark.slow
def test_problems_command_lists_every_canned_problem(capsys):
    code, out, _ = run_cli(capsys, "problems")
    assert code == 0
    names = available_problems()
    assert len(names) >= 7
    listed = [line.split()[0] for line in out.splitlines()[2:2 + len(names)]]
    assert listed == names
    code, out, _ = run_cli(capsys, "problems", "--json")
    rows = json.loads(out)["problems"]
    assert [r["name"] for r in rows] == names
    assert all(r["description"] and "\n" not in r["description"] for r in rows)
    by_name = {r["name"]: r for r in rows}
    assert by_name["paper_case_study"]["has"] == ["graph", "design"] and by_name["path_fiedler"]["has"] == ["design"]
    for r in rows:  # every listed name loads under both spellings
        assert run_cli(capsys, "risk" if "graph" in r["has"] else "design", r["name"].replace("_", "-"), "--json",
                   *([] if "graph" in r["has"] else ["--budget", "5"]))[0] in (0, 1)


def test_numpy_scalars_are_plain_numbers_in_messages():
    with pytest.raises(rc.InvalidParameterError) as info:
        rc.PlatoonParameters(tau=np.float64(-1.0))
    assert "-1.0" in str(info.value) and "np." not in str(info.value)
    with pytest.raises(rc.GraphError) as info:
        rc.as_graph([(np.int64(0), np.int64(7))], n=3)
    assert "v=7" in str(info.value) and "np." not in str(info.value)
    with pytest.raises(rc.InvalidParameterError) as info:
        rc.check_spectrum(np.array([0.0, 1.0]), beta=np.float32(-2.0), tau=0.01)
    assert "-2.0" in str(info.value) and "np." not in str(info.value)


@pytest.mark.parametrize(("graph", "weights", "reason"), [
    ("path:3", None, "disconnected"),  # replaced below by a disconnected CSV
    ("complete:11", "20", "NOT valid: the platoon is unstable"),
    ("complete:11", "14", "NOT valid: lambda_n above the monotone ceiling"),
    ("complete:11", "1", "valid: lambda_n <= monotone ceiling"),
])
def test_bounds_line_says_why(capsys, tmp_path, graph, weights, reason):
    if weights is None:
        path = tmp_path / "two.csv"
        path.write_text("u,v,weight\n0,1,1\n2,3,1\n")
        argv = ["risk", "--graph", str(path)]
        reason = "NOT valid: the graph is disconnected (2 components)"
    else:
        argv = ["risk", "--graph", graph, "--weights", weights]
    code, out, _ = run_cli(capsys, *argv)
    assert code == 0
    line = next(x for x in out.splitlines() if x.startswith("EVaR bounds from lambda_2"))
    assert line.endswith(f"[{reason}]"), line


def test_solver_hint_names_only_cli_options():
    import inspect

    from netdesign.design.lambda2 import designer

    source = inspect.getsource(designer)
    assert "looser rtol" not in source and "--solver clarabel|scs" in source


@pytest.mark.slow
def test_budgets_header_does_not_clash_with_the_footnote_mark(capsys):
    code, out, _ = run_cli(capsys, "budgets", "--candidates", "complete:6", "--budgets", "5,10")
    assert code == 0
    header = next(line for line in out.splitlines() if line.split()[:1] == ["budget"] and "lambda_n" in line)
    assert "lambda_2 (max)" in header and "*" not in header  # '*' marks rows outside the monotone regime


# --- the Python entry points: the package's errors, never a bare AttributeError/KeyError/ValueError ----

_VALUES = [0, -1, 0.0, 1e-320, 1e-300, 1e-20, 0.5, 1, 2, 1e300, 1e308, float("nan"), float("inf"), float("-inf"),
           "1", "abc", "", None, True, [], [1.0, 2.0], np.float64(0.3), np.array([0.1, 0.2]), np.zeros((0,)),
           {"a": 1}, "1_0", "１"]
_GRAPH_LIKES = ["path:5", "", " ", "complete:1", "x", "band:5:9", "complete:１１", "pcycle:6:2", np.zeros((0, 0)),
                np.zeros((1, 1)), np.zeros((3, 3)), np.eye(2), np.full((2, 2), np.nan), [[0, 1]], [(0, 1, -1.0)],
                [(0, 0)], [(0, 1.5)], [], None, 5, {"a": 1}, np.zeros((2, 3)), "x" * 5000]


def _entry_points():
    from netdesign.problems import parse_weights, weighted_graph

    report = rc.assess_risk("path:4")
    return {
        "assess_risk": lambda g, a, b: rc.assess_risk(g, tau=a, beta=b),
        "assess_risk_eps": lambda g, a, b: rc.assess_risk(g, eps=a, d=b),
        "assess_risk_params": lambda g, a, b: rc.assess_risk("path:4", params=a),
        "steady_state": lambda g, a, b: rc.steady_state(g, tau=a, g=b),
        "as_graph": lambda g, a, b: rc.as_graph(g),
        "graph_from_spec": lambda g, a, b: rc.graph_from_spec(g if isinstance(g, str) else str(a), weight=b),
        "stability_ceiling": lambda g, a, b: rc.stability_ceiling(a, b),
        "monotone_ceiling": lambda g, a, b: rc.monotone_ceiling(a, b),
        "minimal_spacing": lambda g, a, b: rc.minimal_spacing(a, target=b),
        "minimal_eps": lambda g, a, b: rc.minimal_eps(a, d=1.0, target=b),
        "evar": lambda g, a, b: rc.evar(a, d=b),
        "cvar": lambda g, a, b: rc.cvar(a, eps=b),
        "measure_factor": lambda g, a, b: rc.measure_factor(a, b),
        "worst": lambda g, a, b: report.worst(a),
        "parameters": lambda g, a, b: rc.PlatoonParameters(tau=a, c=b),
        "check_spectrum": lambda g, a, b: rc.check_spectrum(a, beta=b, tau=0.01),
        "delay_integral": lambda g, a, b: rc.delay_integral(a, b),
        "parse_weights": lambda g, a, b: parse_weights(a),
        "weighted_graph": lambda g, a, b: weighted_graph(g, a),
        "plot_design": lambda g, a, b: nd_plot_design(a),
    }


def nd_plot_design(design):
    import tempfile

    from netdesign import plot_design

    with tempfile.TemporaryDirectory() as tmp:
        plot_design(design, f"{tmp}/x.png")


@pytest.mark.slow
@settings(max_examples=300, deadline=None, derandomize=True)  # the same sample in every CI run
@given(name=st.sampled_from(sorted(_entry_points())), graph=st.sampled_from(_GRAPH_LIKES),
       a=st.sampled_from(_VALUES), b=st.sampled_from(_VALUES))
def test_python_entry_points_raise_only_the_package_errors(name, graph, a, b):
    """Hostile values into the public functions: a result, or a ``risk_core.NetdesignError`` (a ValueError
    subclass for bad input) whose message fits on a line; never another exception type."""
    try:
        _entry_points()[name](graph, a, b)
    except rc.NetdesignError as exc:
        assert len(str(exc)) < 2000 and "\n" not in str(exc), (name, graph, a, b, str(exc)[:300])


# --- found by the user pass of the CLI (each failed before its fix) --------------------------------

@pytest.mark.parametrize(("argv", "fragments"), [
    (["risk", "--weight-error", "0.1", "--seed", "-1"], ["--seed", "integer >= 0", "'-1'"]),  # was an internal error
    (["risk", "--seed", "3"], ["--seed 3 needs --weight-error"]),                               # was ignored
    (["risk", "--weight-error", "0.1", "--weight-draws", "1"], ["--weight-draws", "at least 2", "got 1"]),
    (["risk", "--weight-error", "0.1", "--weight-draws", "-5"], ["--weight-draws", "integer >= 0", "'-5'"]),
    (["stability", "--weights", "2"], ["--weights '2' needs --graph"]),                           # was ignored
    (["risk", "--failures", "1_0"], ["--failures must be an integer", "'1_0'"]),                   # int() read 10
])
def test_user_pass_inputs_are_one_line_errors(capsys, argv, fragments):
    assert_one_line_error(*run_cli(capsys, *argv), *fragments)


def test_stability_without_stable_eigenvalues_still_reports_the_network_margin(capsys):
    """``stability --beta 3 --tau 1 --graph path:3`` dropped the delay margin the user asked for.

    Closed form (PAPER-NOTES item 11): ``omega^2 = (lam^2 + sqrt(lam^4 + 4 beta^2 lam^2)) / 2``,
    ``tau* = arctan(omega / beta) / omega`` at ``lam = lambda_n = 3`` (path:3).
    """
    code, out, err = run_cli(capsys, "stability", "--beta", "3", "--tau", "1", "--graph", "path:3", "--json")
    assert code == 0 and err == ""
    data = json.loads(out)
    lam, beta = 3.0, 3.0
    omega = np.sqrt((lam ** 2 + np.sqrt(lam ** 4 + 4 * beta ** 2 * lam ** 2)) / 2)
    assert data["ceiling"] == 0.0 and data["graph"] == "path:3"
    assert data["delay_margin"]["tau_max"] == pytest.approx(np.arctan(omega / beta) / omega, rel=1e-12)
    assert data["delay_margin"]["stable_at_tau"] is False
    code, out, _ = run_cli(capsys, "stability", "--beta", "3", "--tau", "1", "--graph", "path:3")
    assert code == 0 and "graph path:3: delay margin: tau_max = 0.23704" in out


def test_empty_scheduler_and_empty_budget_list_are_refused(capsys, tmp_path):
    """``study --scheduler ''`` ran the whole study on a local cluster; ``budgets = []`` in a problem file was
    accepted, and ``netdesign budgets`` then said the file had no design.budgets."""
    assert_one_line_error(*run_cli(capsys, "study", Path(__file__).parents[1] / "examples" / "study.toml",
                                  "--scheduler", ""),
                          "--scheduler must not be empty")
    assert_one_line_error(*run_cli(capsys, "budgets", "--budgets", "5", "--scheduler", " "),
                          "--scheduler must not be empty")
    assert_one_line_error(*run_cli(capsys, "budgets", "--budgets", "5", "--workers", "1_0"),
                          "--workers must be a positive integer, got '1_0'")  # int() read 10
    path = tmp_path / "p.toml"
    path.write_text('name = "x"\n[design]\nbudget = 5\ncandidates = "band:6:2"\nbudgets = []\n')
    assert_one_line_error(*run_cli(capsys, "design", path), "design.budgets", "non-empty list", "got []")


# --- budgets and targets below float64's range of the risk (netdesign.cli.limits) ----------------------

@pytest.mark.parametrize(("argv", "fragments"), [
    (["design", "--target-lambda2", "1e-300"], ["--target-lambda2 must be >= 3.08e-147", "got 1e-300", "beyond floating"]),
    (["budgets", "--budgets", "1e-300"], ["--budgets must be >= 1.54e-146 (11 vehicles", "got 1e-300"]),
    (["budgets", "--budgets", "60,1e-300", "--candidates", "band:20:3"], ["--budgets must be >= 2.92e-146 (20 vehicles"]),
    (["design", "--budget", "1e-300"], ["--budget must be >= 1.54e-146", "got 1e-300", "2 budget / (n - 1)"]),
    (["design", "--objective", "lambda2", "--budget", "1e-200", "--tau", "1"],
     ["--budget must be >= 1.88e-149 (11 vehicles, tau = 1, beta = 0.333333)"]),
    # before: 'c1 = g^2 tau^3 / (2 pi) = 0' with a tau and a g the user never gave (the rescaled ones)
    (["design", "--ceiling", "1e-300", "--candidates", "band:10:2", "--budget", "10"], ["ceiling must be >= 3.08e-147"]),
    (["design", "--max-weight", "1e-300", "--candidates", "band:10:2", "--budget", "10"],
     ["max_weight must be >= 8.14e-148", "17 candidate edges"]),
    (["design", "--budget", "1e-140", "--candidates", "band:8:2"], ["budget must be >= 1.3e-97", "13 candidate edges"]),
    (["budgets", "--budgets", "1e-140"], ["--budgets 1e-140: budget must be >= 5.5e-97"]),  # before: a row 'invalid', exit 1
])
def test_budgets_and_targets_without_a_float64_risk_are_refused(capsys, argv, fragments):
    # before: solver error (exit 1) for the target, a table of 'invalid' rows (exit 1) for the budgets
    assert_one_line_error(*run_cli(capsys, *argv), *fragments)


def test_the_limits_are_the_risk_cores_own():
    """smallest_lambda is where risk_core starts refusing f: just above it f is finite, just below an error."""
    from netdesign.cli.limits import smallest_lambda

    for p in (rc.PlatoonParameters(), rc.PlatoonParameters(tau=1.0, beta=0.5), rc.PlatoonParameters(tau=1e-3)):
        lam = smallest_lambda(p)
        assert 0 < rc.delay_integral(lam * p.tau * (1 + 1e-6), p.beta * p.tau) <= 1e300
        with pytest.raises(rc.InvalidParameterError, match="beyond floating point"):
            rc.delay_integral(lam * p.tau * (1 - 1e-6), p.beta * p.tau)


def test_fixed_edges_on_the_ceiling_are_infeasible_with_the_reason(capsys, tmp_path):
    # was "netdesign: solver error: no start point could be built; check the constraints" (exit 1, no reason)
    problem = tmp_path / "locked.toml"
    problem.write_text('name = "locked"\n[design]\ncandidates = "band:8:2"\nbudget = 40.0\nceiling = 4.0\n'
                       "fixed = [[0, 1, 2.0]]\n")
    code, out, err = run_cli(capsys, "design", problem)
    assert code == 1 and out == "" and err.count("\n") == 1 and "Traceback" not in err, (code, err)
    assert err.startswith("netdesign: infeasible: ") and "on the value ceiling 4" in err
    assert "no design connects all vehicles" in err
