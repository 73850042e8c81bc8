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
