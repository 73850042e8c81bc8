"""One graph builder (netdesign.problems.weighted_graph) behind the CLI and the studies, one behaviour."""

from __future__ import annotations

import json

import numpy as np
import pytest
from netdesign.problems import weighted_graph

import risk_core as rc
from netdesign import run_study
from netdesign.cli import common, main
from netdesign.study import task
from netdesign.study.spec import parse_study

CSV = "u,v,weight\n0,1,2.0\n1,2,1.0\n0,2,1.5\n2,3,0.5\n"


@pytest.fixture
def csv(tmp_path):
    path = tmp_path / "g.csv"
    path.write_text(CSV, encoding="utf-8")
    return path


def _cli_sigma(capsys, *argv) -> tuple[int, np.ndarray | None, str]:
    code = main(["risk", *map(str, argv), "--json"])
    out, err = capsys.readouterr()
    sigma = np.array([p["sigma"] for p in json.loads(out)["pairs"]]) if code == 0 else None
    return code, sigma, err


def _study_sigma(spec: str, graph: dict) -> float:
    df = run_study({"name": "g", "graph": {"spec": spec, **graph}, "design": {"objective": "given"}}, workers=1)
    assert df["status"].iloc[0] == "evaluated", df["message"].iloc[0]
    return float(df["sigma_max"].iloc[0])


def test_the_cli_and_the_studies_share_one_builder():
    assert common.build_graph is weighted_graph


def test_csv_weights_are_the_file_weights_on_both_sides(csv, capsys):
    code, sigma, _ = _cli_sigma(capsys, "--graph", csv)
    exact = rc.steady_state(rc.read_edge_csv(csv)).sigma  # the file's weights, independently read
    assert code == 0 and np.allclose(sigma, exact, rtol=1e-12, atol=0)
    assert _study_sigma(str(csv), {}) == pytest.approx(float(exact.max()), rel=1e-12)


@pytest.mark.parametrize("weights", [2.0, "random:0.8:1.2:3"])
def test_a_weights_option_with_a_csv_is_an_error_on_both_sides(csv, capsys, weights):
    """The study used to ignore a number (file weights) and overwrite the file with random weights."""
    with pytest.raises(rc.InvalidParameterError, match=r"carries its own weights"):
        weighted_graph(str(csv), weights)
    code, _, err = _cli_sigma(capsys, "--graph", csv, "--weights", weights)
    assert code == 2 and "carries its own weights" in err
    with pytest.raises(rc.ProblemFileError, match=r"key 'graph.weights'.*carries its own weights"):
        parse_study({"name": "g", "graph": {"spec": str(csv), "weights": weights}, "design": {"objective": "given"}})


def test_weights_seed_with_a_csv_is_an_error(csv):
    with pytest.raises(rc.ProblemFileError, match=r"key 'sweep.weights_seed'.*carries its own weights"):
        parse_study({"name": "g", "graph": {"spec": str(csv)}, "design": {"objective": "given"},
                     "sweep": {"weights_seed": [1, 2]}})


@pytest.mark.parametrize("weights", [2.5, "random:0.8:1.2:3"])
def test_family_weights_agree_on_both_sides(capsys, weights):
    code, sigma, _ = _cli_sigma(capsys, "--graph", "band:7:2", "--weights", weights)
    assert code == 0
    assert _study_sigma("band:7:2", {"weights": weights}) == pytest.approx(float(sigma.max()), rel=1e-12)


def test_weights_seed_is_the_random_weights_option():
    """The paper's U[0.8, 1.2] weights of a study seed are exactly ``random:0.8:1.2:SEED``."""
    point = {"candidates": "pcycle:9:4", "weights_seed": 5, "weights": None}
    expected = rc.with_random_weights(rc.graph_from_spec("pcycle:9:4"), 0.8, 1.2, seed=5)
    got = task._given_graph(point)
    assert np.array_equal(got.edges, expected.edges) and np.array_equal(got.weights, expected.weights)


def test_a_graph_that_is_not_a_spec_string_is_a_one_line_error():
    """An array passed as the SPEC used to be called 'the CSV edge list array([[...' over several lines."""
    with pytest.raises(rc.InvalidParameterError, match=r"^spec must be a graph SPEC .* got ndarray$"):
        weighted_graph(np.zeros((3, 3)), 2.0)
