"""The Python entry points with bad arguments, from a first-day user's sweep: each test failed before its fix.

Same rules as the command line: a one-line ``InvalidParameterError`` (or ``GraphError``) that names the
argument, the value and what is allowed, never a message about something the user did not give.
"""

from __future__ import annotations

import numpy as np
import pytest

import risk_core as rc


@pytest.mark.parametrize(("graph", "fragment"), [
    # before: 'n (number of vehicles) must be an integer >= 2, got 0' (no n was given): a 2 x 2 matrix with NaN
    # is not equal to its transpose, so it was read as an edge list of float nodes
    (np.array([[0.0, np.nan], [np.nan, 0.0]]), "a graph matrix must contain only finite numbers"),
    ([(0.0, 1.0)], "edges entry 1: node u=0.0 must be an integer"),           # float nodes: the same n = 0
    ([(0.5, 1, 1.0)], "edges entry 1: node u=0.5 must be an integer"),
    ([], "an empty edge list has no vehicles"),
    (np.zeros((0, 2)), "an empty edge list has no vehicles"),
])
def test_graph_errors_name_what_is_wrong(graph, fragment):
    with pytest.raises(rc.GraphError, match="^" + fragment.replace("(", r"\(").replace(")", r"\)")) as info:
        rc.assess_risk(graph)
    assert "got 0" not in str(info.value)


def test_graphs_that_were_fine_still_are():
    """The same graphs, well formed: path:3's Laplacian spectrum {0, 1, 3} from a matrix, an edge list and n=."""
    adjacency = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    for graph in (adjacency, [(0, 1), (1, 2)], [(0, 1, 1.0), (1, 2, 1.0)]):
        np.testing.assert_allclose(np.linalg.eigvalsh(rc.as_graph(graph).laplacian()), [0.0, 1.0, 3.0], atol=1e-12)
    assert rc.as_graph(np.array([[0.0, 2.0], [2.0, 0.0]])).weights.tolist() == [2.0]  # 2 x 2 symmetric: a matrix
    assert rc.as_graph([], n=3).n == 3


@pytest.mark.parametrize("measure", [rc.var, rc.cvar, rc.evar])
@pytest.mark.parametrize(("sigma", "fragment"), [
    (-1.0, "got -1.0"),                                  # before: 'got NaN or negative', without the value
    (float("nan"), "got nan"),
    (np.array([0.1, -2.0, np.nan]), "got -2.0 at index 1"),
])
def test_risk_measures_name_the_bad_sigma(measure, sigma, fragment):
    with pytest.raises(rc.InvalidParameterError, match="sigma must be >= 0") as info:
        measure(sigma)
    assert fragment in str(info.value)


def test_risk_measures_keep_their_closed_forms():
    """EVaR of N(d, sigma^2): d / (d - sigma sqrt(-2 ln eps)) - c on the middle branch (Theorem 1); inf allowed."""
    p = rc.PlatoonParameters()
    sigma = np.array([0.1, 0.3, np.inf])
    expected = p.d / (p.d - sigma[:2] * np.sqrt(-2 * np.log(p.eps))) - p.c
    got = rc.evar(sigma, d=p.d, c=p.c, eps=p.eps)
    np.testing.assert_allclose(np.maximum(got[:2], 0), np.maximum(expected, 0), rtol=1e-12)
    assert got[2] == np.inf


# --- found, not fixed here (numerical code owned elsewhere): strict xfails with the reproduction ------------

def test_a_tiny_budget_design_does_not_abort_on_its_bound():
    """The docs promise every budget down to the float64 limit (about 1e-97 here) is solved exactly; the design
    itself is (``lower_bound=False``), and sigma scales as 1 / budget (PAPER-NOTES item 9; the next order is
    s1 s2 < 1e-17 here). Below about 1e-15 the bound's minorant grid raised 'f is not monotone on each side of
    its minimum on the proof grid' and the design aborted (CLI exit 2); now the design comes without a bound."""
    from netdesign import minimize_risk

    ref = minimize_risk("band:5:2", budget=1.0, random_starts=0, lower_bound=False)
    tiny = minimize_risk("band:5:2", budget=1e-16, random_starts=0)
    assert tiny.sigma_max == pytest.approx(ref.sigma_max / 1e-16, rel=1e-4)
    assert tiny.sigma_lower_bound is None or tiny.sigma_lower_bound <= tiny.sigma_max


def test_a_target_met_by_every_budget_names_the_target_not_a_budget():
    from netdesign import minimum_budget_for_risk

    """`netdesign design --candidates band:5:2 --d 1e100 --target-risk 0` stopped with 'budget must be >= 7e-98
    ..., got a binding budget of 4.2e-99', a budget the user never gave: the bisection went below the smallest
    budget the design represents."""
    with pytest.raises(rc.InvalidParameterError) as exc:
        minimum_budget_for_risk("band:5:2", target_risk=0.0, params=rc.PlatoonParameters(d=1e100), random_starts=0)
    assert "binding budget" not in str(exc.value) and "target_risk = 0" in str(exc.value), str(exc.value)
    assert "every budget down to" in str(exc.value)


@pytest.mark.parametrize("spec", ["complete:3", "complete:10", "pcycle:11:10", "band:6:5"])
def test_sparse_method_on_a_single_eigenvalue_agrees_with_the_dense_one(spec):
    """Complete graphs have lambda_2 = lambda_n: the certified interval was a few ulps wide and the expansion's
    proof divided by cells of zero width (``risk --method sparse --graph complete:5``: internal error, exit 1).
    Checked against the dense eigendecomposition, an independent method, to its rounding."""
    sparse = rc.assess_risk(spec, method="sparse")
    dense = rc.assess_risk(spec, method="dense")
    assert sparse.steady.method == "sparse"
    np.testing.assert_allclose(sparse.sigma, dense.sigma, rtol=1e-10)
    assert 0 < sparse.steady.error_bound <= 1e-10  # the proven relative error of sigma_j^2


def test_a_platoon_without_links_is_a_report_not_an_internal_message(tmp_path):
    """An edge list whose weights are all 0 (``u,v,weight / 0,1,0``) or ``as_graph([], n=4)``: every vehicle is
    its own component. Before: 'eigenvalues must hold the n >= 2 Laplacian eigenvalues of a platoon, got 1'
    (the stability check got the zero mode alone); now every distance has infinite sigma, as for any
    disconnected pair, and the stability line says why."""
    for graph in (rc.as_graph([], n=4), rc.as_graph([(0, 1, 0.0)])):
        report = rc.assess_risk(graph)
        assert np.all(np.isinf(report.sigma)) and report.sigma.size == graph.n - 1
        assert not report.stable and "the graph has no edges" in report.stability_message
        assert np.all(report.eigenvalues == 0.0)
    linked = rc.assess_risk(rc.as_graph([(0, 1, 1.0)], n=3))  # one link, one isolated vehicle: unchanged
    assert np.isfinite(linked.sigma[0]) and np.isinf(linked.sigma[1])


_STUDY = {"name": "s", "design": {"candidates": "band:5:2", "objective": "uniform"}, "sweep": {"budget": [2.0, 4.0]}}


@pytest.mark.parametrize(("kwargs", "fragment"), [
    ({"workers": 1.5, "out": "never"}, "workers must be an integer >= 1, got 1.5"),   # before: a Dask cluster started
    ({"workers": "2", "out": "never"}, "workers must be an integer >= 1, got '2'"),
    ({"workers": 1, "out": 3}, "out must be a path"),                               # before: TypeError
    ({"workers": 1, "resume": True}, "resume=True needs out"),                      # before: ignored
])
def test_run_study_checks_its_arguments_before_any_work(tmp_path, monkeypatch, kwargs, fragment):
    import netdesign as nd

    monkeypatch.chdir(tmp_path)
    with pytest.raises(rc.InvalidParameterError, match="^" + fragment.replace("(", r"\(")):
        nd.run_study(_STUDY, **kwargs)
    assert not (tmp_path / "never").exists()


def test_run_study_in_process_still_gives_the_closed_form():
    """Uniform weights B / m on band:5:2 (m = 7 edges): lambda_2 of the weighted graph, from numpy directly."""
    import netdesign as nd

    df = nd.run_study(_STUDY, workers=1)
    lap = rc.as_graph("band:5:2").laplacian()
    expected = [np.linalg.eigvalsh(lap * b / 7)[1] for b in (2.0, 4.0)]
    np.testing.assert_allclose(df["lambda2"].to_numpy(dtype=float), expected, rtol=1e-9)


def test_a_spec_with_surrounding_spaces_is_read_alike():
    """'complete:5 ' was accepted (int() takes the space) and ' complete:5' refused as an unknown SPEC."""
    from risk_core.graphs import is_family_spec

    base = rc.graph_from_spec("band:6:2")
    for spec in (" band:6:2", "band:6:2 ", "\tband:6:2\n"):
        assert is_family_spec(spec)
        g = rc.graph_from_spec(spec)
        assert g.n == base.n and np.array_equal(g.edges, base.edges)


def test_a_short_burn_in_is_noted_by_the_python_api_too():
    """The note on a burn-in below the default was added by the CLI only: ``simulate(burn_in=0)`` in Python gave
    sigma_mc 21 % low (path:3, 20 paths x 10) without a word. The default burn-in gets no note."""
    from risk_core.simulation import simulate

    short = simulate("path:3", paths=20, horizon=10.0, burn_in=0.0, seed=1)
    assert any("burn-in 0 is 0 x the slowest time constant" in n for n in short.notes)
    assert max(p.sigma_mc / p.sigma_exact for p in short.pairs) < 0.95  # the bias the note warns of
    default = simulate("path:3", paths=20, horizon=10.0, seed=1)
    assert not any("burn-in" in n for n in default.notes)


@pytest.mark.parametrize("heatmap, fragment", [(("a", "b"), "heatmap axis 'a' is not a column"),
                                               (("budget",), "must be a pair of column names"),
                                               ("budget,tau", "must be a pair of column names")])
def test_plot_study_names_a_bad_heatmap(tmp_path, heatmap, fragment):
    """An unknown heat-map axis was silently replaced by the panel 'a heat map needs two swept axes'."""
    from netdesign import plot_study

    rows = [{"candidates": "complete:5", "objective": "lambda2", "budget": b, "tau": 0.01, "sigma_max": 1 / b}
            for b in (2.0, 4.0)]
    with pytest.raises(rc.InvalidParameterError, match=fragment):
        plot_study(rows, tmp_path / "s.png", heatmap=heatmap)
    assert not (tmp_path / "s.png").exists()


def test_small_results_have_a_strict_json_to_dict():
    """House style: frozen result dataclasses have ``to_dict()`` for JSON; these had none (SteadyState,
    StabilityReport, SpacingCertificate, SpectralBounds, PairRisk, PlatoonParameters, CertifiedSpectrum, ...)."""
    import dataclasses
    import json

    import netdesign as nd
    import risk_core.simulation as sim

    missing = [f"{mod.__name__}.{name}" for mod in (rc, nd, sim) for name in mod.__all__
               if dataclasses.is_dataclass(cls := getattr(mod, name)) and isinstance(cls, type)
               and not hasattr(cls, "to_dict") and name not in ("PlatoonGraph", "DesignSpec", "MinorantGrid",
                                                               "PairSpectrum", "VarianceGradient")]
    assert not missing, missing
    report = rc.assess_risk("path:2000", method="sparse")  # a sparse steady state carries its enclosure
    steady = json.loads(json.dumps(report.steady.to_dict(), allow_nan=False))
    assert steady["spectrum"]["lambda2_low"] <= steady["spectrum"]["lambda2_high"]
    assert steady["sigma"] == pytest.approx(list(report.sigma), rel=1e-15) and "_modes" not in steady
    assert steady["eigenvalues"][0] == 0.0 and steady["eigenvalues"][2] is None  # interior ones not computed
    assert json.loads(json.dumps(report.pairs[0].to_dict()))["sigma"] == report.pairs[0].sigma
    nan_estimate = dataclasses.replace(report.steady.spectrum, lambda2=float("nan"))
    assert nan_estimate.to_dict()["lambda2"] is None
