"""A first-day user's sweep of the command line and the Python API: each test failed before its fix.

Every case is a defect found by running the documented commands with hostile or unusual input: a message
naming the library's keyword instead of the option the user typed, a problem file whose inconsistency was
accepted, a ``--json`` object missing what the text shows, a Monte Carlo interval that ignored a known
bias.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import run_cli

import risk_core as rc


def assert_one_line_error(code, out, err, *fragments):
    assert code == 2, (code, out, err)
    assert out == "" and err.count("\n") == 1 and "error" in err and "Traceback" not in err, err
    for fragment in fragments:
        assert fragment in err, (fragment, err)


# --- option values: the message names the option, not the Python keyword ----------------------------------

@pytest.mark.parametrize(("argv", "fragments"), [
    # before: 'budget must be positive and finite, got 0.0' (the keyword of minimize_risk, not the option)
    (["design", "--budget", "0"], ["--budget must be positive, got '0'"]),
    (["design", "--budget", "-1"], ["--budget must be positive, got '-1'"]),
    (["design", "--target-lambda2", "0"], ["--target-lambda2 must be positive, got '0'"]),  # was target_lambda2
    (["design", "--target-risk", "-1"], ["--target-risk must be >= 0, got '-1'"]),         # was target_risk
    # before: 'min_weight must be a number >= 0, finite, got -1.0 at edge index 0' (no edge index was given)
    (["design", "--min-weight", "-1"], ["--min-weight must be >= 0, got '-1'"]),
    (["design", "--max-weight", "0"], ["--max-weight must be positive, got '0'"]),
    (["budgets", "--min-weight", "-2"], ["--min-weight must be >= 0, got '-2'"]),
    (["budgets", "--spacing-target", "-1"], ["--spacing-target must be >= 0, got '-1'"]),  # was spacing_target
    (["spacing", "--target", "-1"], ["--target must be >= 0, got '-1'"]),                   # was 'target must be'
    (["simulate", "--burn-in", "-1"], ["--burn-in must be >= 0, got '-1'"]),
])
def test_option_values_are_named_by_the_option(capsys, argv, fragments):
    assert_one_line_error(*run_cli(capsys, *argv), *fragments)


def test_zero_is_still_allowed_where_the_option_allows_it(capsys):
    """``--target 0`` (no risk at all) is still an answer after the stricter parsing; closed form (Theorem 1's
    threshold): EVaR_j = 0 iff d - sigma_j sqrt(-2 ln eps) >= d / c, i.e. d >= sigma_max sqrt(-2 ln eps) / (1 - 1/c)."""
    code, out, err = run_cli(capsys, "spacing", "--graph", "path:3", "--target", "0", "--json")
    assert code == 0, err
    data = json.loads(out)
    p = rc.PlatoonParameters()
    expected = data["sigma_max"] * np.sqrt(-2 * np.log(p.eps)) / (1 - 1 / p.c)
    assert data["d_min"] == pytest.approx(expected, rel=1e-12)


# --- problem files: inconsistencies found when the file is read, naming the file and the key ---------------

def test_a_fixed_edge_given_twice_is_a_problem_file_error(capsys, tmp_path):
    # before: 'netdesign: error: fixed[1]: edge (0, 1) is fixed twice' from `design` only (no file, no key),
    # while `risk` on the same file said nothing
    path = tmp_path / "twice.toml"
    path.write_text('name = "x"\n[graph]\nspec = "path:6"\n[design]\ncandidates = "band:6:2"\nbudget = 10\n'
                    "fixed = [[0, 1, 1.0], [1, 0, 2.0]]\n")
    for command in ("risk", "design"):
        assert_one_line_error(*run_cli(capsys, command, path), "twice.toml: key 'design.fixed[1]'",
                              "edge (0, 1) is already fixed by design.fixed[0]")


def test_graph_and_candidates_of_different_platoons_are_refused(capsys, tmp_path):
    # before: accepted; `risk` assessed 5 vehicles and `design` designed 6 from the same file
    path = tmp_path / "two.toml"
    path.write_text('name = "x"\n[graph]\nspec = "path:5"\n[design]\ncandidates = "band:6:2"\nbudget = 10\n')
    for command in ("risk", "design"):
        assert_one_line_error(*run_cli(capsys, command, path), "two.toml: key 'graph.spec'", "'path:5' has 5 vehicles",
                              "'band:6:2' has 6")
    path.write_text('name = "x"\n[graph]\nspec = "path:6"\n[design]\ncandidates = "band:6:2"\nbudget = 10\n')
    code, out, err = run_cli(capsys, "risk", path, "--json")
    assert code == 0 and len(json.loads(out)["pairs"]) == 5, err


def test_the_canned_problems_describe_one_platoon_each():
    from netdesign.problems import available_problems, load_problem

    for name in available_problems():
        problem = load_problem(name)
        if problem.graph_spec and "candidates" in problem.design:
            assert rc.as_graph(problem.graph_spec).n == rc.as_graph(problem.design["candidates"]).n, name


# --- --json carries what the text shows ------------------------------------------------------------------

def test_stability_json_has_the_minimum_of_f_the_text_shows(capsys):
    # before: the text gave 'minimum f = 443.41 at lambda tau = 1.514' and the JSON had neither
    code, out, err = run_cli(capsys, "stability", "--json")
    assert code == 0, err
    data = json.loads(out)
    s1, s2 = data["monotone_s1"], data["beta_tau"]
    assert s2 == pytest.approx(1 / 300, rel=1e-15) and data["note"] is None
    assert data["monotone_ceiling"] == pytest.approx(s1 / data["tau"], rel=1e-12)
    assert data["monotone_min_f"] == pytest.approx(float(rc.delay_integral(s1, s2)), rel=1e-9)  # f at the point
    for h in (1e-3, -1e-3):  # and it is the minimum along s1 (f decreases up to s1*, then grows)
        assert float(rc.delay_integral(s1 + h, s2)) > data["monotone_min_f"]
    code, text, _ = run_cli(capsys, "stability")
    assert f"minimum f = {data['monotone_min_f']:.10g} at lambda tau = {s1:.10g}" in text


@pytest.mark.parametrize(("argv", "fragment"), [
    (["stability", "--tau", "1e-300", "--json"], "monotone ceiling not computed: f(s1, s2)"),
    (["stability", "--beta", "3", "--tau", "1", "--json"], "no Laplacian eigenvalue is stable"),
])
def test_stability_json_says_why_the_monotone_ceiling_is_missing(capsys, argv, fragment):
    code, out, err = run_cli(capsys, *argv)
    assert code == 0, err
    data = json.loads(out)
    assert data["monotone_min_f"] is None and fragment in data["note"]


# --- Monte Carlo: a known bias is said, not hidden in an interval that ignores it ------------------------

def test_a_short_burn_in_is_noted_in_text_and_json(capsys):
    """``--burn-in 0`` starts the paths at rest: every sigma_mc came out low (path:3, 20 paths x 10: -21 % and
    -4 %, the first interval excluding the exact sigma) with no note; the batch note covered only short batches."""
    argv = ["simulate", "--graph", "path:3", "--paths", "20", "--horizon", "10", "--seed", "0"]
    code, out, err = run_cli(capsys, *argv, "--burn-in", "0", "--json")
    assert code == 0, err
    data = json.loads(out)
    pairs = data["pairs"]
    assert all(p["sigma_mc"] < p["sigma_exact"] for p in pairs)  # the bias the note is about: low, every pair
    assert pairs[0]["sigma_ci"][1] < pairs[0]["sigma_exact"]
    assert any("burn-in 0 is 0 x the slowest time constant" in n for n in data["notes"])
    code, text, _ = run_cli(capsys, *argv, "--burn-in", "0")
    assert "note: the burn-in 0 is 0 x the slowest time constant" in text
    for burn in (None, "30"):  # the default (7 time constants), or a longer one: no such note
        code, out, _ = run_cli(capsys, *argv, "--json", *(("--burn-in", burn) if burn else ()))
        assert code == 0 and not any("burn-in" in n for n in json.loads(out)["notes"])


# --- unknown options: say what the sub-command takes ------------------------------------------------------

@pytest.mark.parametrize(("argv", "fragment"), [
    # before: only 'unrecognized arguments: --graph' (design has no network to assess; it designs on candidates)
    (["design", "--graph", "band:5:2"], "unrecognized arguments: --graph; 'netdesign design' takes --candidates SPEC"),
    (["budgets", "--graph", "band:5:2"], "'netdesign budgets' takes --candidates SPEC"),
    (["risk", "--candidates", "band:5:2"], "'netdesign risk' takes --graph SPEC"),
    (["risk", "--grph", "path:3"], "unrecognized arguments: --grph; did you mean --graph?"),
    (["design", "--budgte", "5"], "did you mean --budget?"),
])
def test_an_unknown_option_names_the_one_meant(capsys, argv, fragment):
    assert_one_line_error(*run_cli(capsys, *argv), fragment)


def test_an_unknown_option_far_from_every_option_gets_no_guess(capsys):
    code, out, err = run_cli(capsys, "risk", "--foo")
    assert_one_line_error(code, out, err, "unrecognized arguments: --foo")
    assert "did you mean" not in err


def test_spacing_json_has_the_parameters_and_stability_line_of_the_text(capsys):
    # before: the text gave tau, beta, g and the stability line; the JSON had neither (only eps, c, d)
    argv = ["spacing", "--graph", "path:4", "--target", "0.5", "--tau", "0.02", "--g", "2"]
    code, out, err = run_cli(capsys, *argv, "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["parameters"] == {"tau": 0.02, "beta": 1 / 3, "g": 2.0, "d": 1.01, "c": 1.21, "eps": 0.1}
    _, text, _ = run_cli(capsys, *argv)
    assert text.splitlines()[2] == data["stability_message"]
    # sigma_max is the risk core's, at the same parameters (c1 = g^2 tau^3 / (2 pi) scales sigma by g)
    sigma = rc.assess_risk("path:4", tau=0.02, g=2.0).sigma.max()
    assert data["sigma_max"] == pytest.approx(sigma, rel=1e-12)


def test_a_csv_weight_beyond_floating_point_is_named_as_written(capsys, tmp_path):
    # before: 'weight inf must be finite and >= 0' for a file that says 1e400
    path = tmp_path / "big.csv"
    path.write_text("u,v,weight\n0,1,1\n1,2,1e400\n")
    assert_one_line_error(*run_cli(capsys, "risk", "--graph", path), "big.csv, line 3: weight '1e400' must be finite")


def test_study_heatmap_without_plot_is_refused_before_any_work(capsys, tmp_path):
    # before: accepted, the study ran and no figure was drawn (the heat map is a panel of --plot)
    study = tmp_path / "two.toml"
    study.write_text('name = "s"\n[design]\ncandidates = "band:5:2"\nobjective = "uniform"\n'
                     "[sweep]\nbudget = [5.0, 6.0]\ntau = [0.01, 0.02]\n")
    out = tmp_path / "results"
    assert_one_line_error(*run_cli(capsys, "study", study, "--workers", "1", "--out", out, "--heatmap", "budget,tau"),
                          "--heatmap budget,tau is a panel of the --plot figure", "add --plot")
    assert not out.exists()


@pytest.mark.parametrize(("argv", "fragment"), [
    # before: accepted and ignored (no random start draws from the seed)
    (["--budget", "3", "--random-starts", "0", "--seed", "5"], "--seed 5 seeds the random starts, and there are none"),
    (["--target-risk", "5", "--seed", "5"], "(the default with --target-risk)"),
])
def test_a_seed_without_random_starts_is_refused(capsys, argv, fragment):
    assert_one_line_error(*run_cli(capsys, "design", "--candidates", "band:5:2", *argv), fragment)


@pytest.mark.parametrize(("argv", "label"), [
    # before: 'ceiling: lambda_n <= 156.71 (value)' although the stability ceiling bound and no --ceiling was given
    (["--min-delay-margin", "0.005"], "(the stability ceiling binds: see the ceiling constraints)"),
    (["--min-delay-margin", "0.2"], "(--min-delay-margin binds: see the ceiling constraints)"),
    (["--weight-error", "0.3"], "(the stability ceiling binds, divided by 1 + rho = 1.3: see the ceiling constraints)"),
])
def test_the_ceiling_line_names_what_binds(capsys, argv, label):
    base = ["design", "--candidates", "band:5:2", "--budget", "3", "--objective", "lambda2", *argv]  # fast: the SDP
    code, text, err = run_cli(capsys, *base)
    assert code == 0, err
    line = next(x for x in text.splitlines() if x.startswith("ceiling: lambda_n <= "))
    assert label in line and "(value)" not in line
    code, out, _ = run_cli(capsys, *base, "--json")
    robust = json.loads(out)["ceiling_constraints"]
    assert line.startswith(f"ceiling: lambda_n <= {robust['value']:.6g} ")
    if argv[0] == "--min-delay-margin":  # the closed form: the delay margin at that ceiling is the margin asked for
        margin = rc.mode_delay_margin([robust["delay_margin_ceiling"]], beta=1 / 3)[0]
        assert margin == pytest.approx(float(argv[1]), rel=1e-9)


def test_the_resilient_report_shows_its_ceiling_constraints(capsys):
    # before: the JSON had ceiling_constraints and the text had no word of them
    code, text, err = run_cli(capsys, "design", "--candidates", "cycle:5", "--budget", "3", "--resilient", "1",
                              "--min-delay-margin", "0.2")
    assert code == 0, err
    assert "(--min-delay-margin binds: see the ceiling constraints), on the network without failure" in text
    assert "ceiling constraints: stability ceiling 156.71; delay margin >= 0.2 needs lambda_n <= 7.62859" in text


@pytest.mark.parametrize("argv", [
    ["design", "--candidates", "band:5:2", "--budget", "3", "--min-weight", "10"],   # the weights exceed the budget
    ["design", "--candidates", "path:5", "--budget", "3", "--resilient", "1"],     # every link is a bridge
    ["budgets", "--candidates", "path:5", "--budgets", "3", "--resilient", "1"],
])
def test_an_infeasible_problem_under_json_is_still_one_json_object(capsys, argv):
    # before: exit 1 with the stderr line and an empty stdout, which `json.loads` refuses
    code, out, err = run_cli(capsys, *argv)
    assert code == 1 and out == "" and err.startswith("netdesign: infeasible: ")
    code, out, err_json = run_cli(capsys, *argv, "--json")
    assert code == 1 and err_json == err
    assert json.loads(out) == {"status": "infeasible", "error": err.removeprefix("netdesign: infeasible: ").strip()}


def test_bad_input_under_json_keeps_stdout_empty(capsys):
    assert_one_line_error(*run_cli(capsys, "design", "--budget", "-1", "--json"), "--budget must be positive")


def test_the_parameter_line_never_rounds_eps_to_a_level_outside_0_1(capsys):
    # before: '--eps 0.9999999999' was printed 'eps=1'
    code, out, err = run_cli(capsys, "risk", "--graph", "path:3", "--eps", "0.9999999999")
    assert code == 0 and "eps=0.9999999999" in out.splitlines()[1], err
    _, out, _ = run_cli(capsys, "risk", "--graph", "path:3")
    assert out.splitlines()[1] == "tau=0.01  beta=0.333333  g=1  d=1.01  c=1.21  eps=0.1"


def test_an_infinite_upper_bound_is_explained_and_its_sigma_bound_holds(capsys):
    """The case study's ``netdesign risk`` printed '1.25454 <= EVaR_j <= inf' without a word. The note's sigma
    bound is sqrt(2 c1 f(lambda_2 tau, beta tau)), computed here from the risk core's f and the closed-form c1,
    and it bounds every exact sigma_j (sum_k (e_j' q_k)^2 = 2 and f is largest at lambda_2 below the monotone
    ceiling)."""
    code, out, err = run_cli(capsys, "risk")
    assert code == 0, err
    line = next(x for x in out.splitlines() if x.startswith("the upper bounds are inf because they are void"))
    p = rc.PlatoonParameters()
    report = rc.assess_risk("pcycle:11:4", p)
    c1 = p.g ** 2 * p.tau ** 3 / (2 * np.pi)
    bound = np.sqrt(2 * c1 * float(rc.delay_integral(report.eigenvalues[1] * p.tau, p.beta * p.tau)))
    assert f"sqrt(2 c1 f(lambda_2 tau, beta tau)) = {bound:.4g}," in line
    assert report.sigma.max() <= bound and bound >= p.d / np.sqrt(-2 * np.log(p.eps))
    _, out, _ = run_cli(capsys, "risk", "--graph", "complete:11", "--weights", "3")  # finite bounds: no such line
    assert "void" not in out and "<= EVaR_j <= inf" not in out


def test_a_problem_without_a_goal_names_the_options(capsys, tmp_path):
    # before: 'give a budget, a target_lambda2 or a target_risk' (the library's keywords, not the options)
    path = tmp_path / "nogoal.toml"
    path.write_text('name = "nogoal"\n[design]\ncandidates = "band:5:2"\n')
    assert_one_line_error(*run_cli(capsys, "design", path), "problem 'nogoal' has no design goal: give --budget B",
                          "--target-risk DELTA", "--target-lambda2 X", "design.budget")
    code, out, err = run_cli(capsys, "design", path, "--budget", "3", "--objective", "lambda2", "--json")
    assert code == 0 and json.loads(out)["budget"] == 3.0, err
