"""Graph construction, SPEC parsing, CSV reading and their errors."""

import networkx as nx
import numpy as np
import pytest

import risk_core as rc


def test_families_match_networkx():
    assert nx.is_isomorphic(rc.graph_from_spec("complete:7").to_networkx(), nx.complete_graph(7))
    assert nx.utils.edges_equal(rc.graph_from_spec("path:5").to_networkx().edges, nx.path_graph(5).edges)
    assert nx.utils.edges_equal(rc.graph_from_spec("cycle:6").to_networkx().edges, nx.cycle_graph(6).edges)
    ring = nx.circulant_graph(11, [1, 2])
    assert nx.utils.edges_equal(rc.graph_from_spec("pcycle:11:4").to_networkx().edges, ring.edges)
    assert nx.utils.edges_equal(rc.graph_from_spec("pcycle:11:2").to_networkx().edges, nx.cycle_graph(11).edges)
    assert rc.graph_from_spec("pcycle:11:10").edges.shape[0] == 55  # the complete graph (PAPER-NOTES item 7)
    band = rc.graph_from_spec("band:6:2").edge_list()
    assert {(u, v) for u, v, _ in band} == {(u, v) for u in range(6) for v in range(u + 1, 6) if v - u <= 2}


def test_laplacian_properties():
    g = rc.with_random_weights(rc.graph_from_spec("band:8:3"), seed=5)
    lap = g.laplacian()
    np.testing.assert_allclose(lap, lap.T)
    np.testing.assert_allclose(lap.sum(axis=1), 0, atol=1e-12)
    np.testing.assert_allclose(lap, nx.laplacian_matrix(g.to_networkx(), nodelist=range(8)).toarray(), atol=1e-14)


@pytest.mark.parametrize(("spec", "match"), [
    ("foo:3", "unknown graph SPEC"), ("complete", "wrong number"), ("complete:x", "integer"),
    ("complete:1", ">= 2"), ("cycle:2", ">= 3"), ("pcycle:11:3", "even"), ("pcycle:11:12", "in 2..10"),
    ("band:5:0", "in 1..4"), ("path:3:1", "wrong number"),
])
def test_bad_specs(spec, match):
    with pytest.raises(rc.GraphError, match=match):
        rc.graph_from_spec(spec)


@pytest.mark.parametrize(("edges", "match"), [
    ([(0, 0, 1.0)], "self-loop"), ([(0, 1, 1.0), (1, 0, 2.0)], "duplicate"), ([(0, 1, -1.0)], ">= 0"),
    ([(0, 1, float("nan"))], "finite"), ([(0, 1, "a")], "number"), ([(0, 1.5, 1.0)], "integer"),
    ([(0, -1, 1.0)], "outside"), ([(0, 1, 2, 3)], "expected"),
])
def test_bad_edge_lists(edges, match):
    with pytest.raises(rc.GraphError, match=match):
        rc.as_graph(edges)


def test_bad_matrices():
    with pytest.raises(rc.GraphError, match="symmetric"):
        rc.as_graph(np.array([[0, 1, 0], [0, 0, 1], [0, 1, 0]], dtype=float))
    with pytest.raises(rc.GraphError, match="finite"):
        rc.as_graph(np.array([[0, np.nan, 0], [np.nan, 0, 1], [0, 1, 0]]))
    with pytest.raises(rc.GraphError, match="Laplacian"):
        rc.as_graph(np.array([[1, 1, 0], [1, 1, 1], [0, 1, 1]], dtype=float))
    with pytest.raises(rc.GraphError, match="nodes"):
        rc.as_graph(nx.path_graph(["a", "b"]))
    with pytest.raises(rc.GraphError, match="cannot interpret"):
        rc.as_graph(3.0)


def test_csv_roundtrip_and_errors(tmp_path):
    g = rc.with_random_weights(rc.graph_from_spec("pcycle:7:4"), seed=9)
    path = tmp_path / "net.csv"
    rc.write_edge_csv(g, path)
    back = rc.graph_from_spec(str(path))
    np.testing.assert_array_equal(back.edges, g.edges)
    np.testing.assert_array_equal(back.weights, g.weights)

    cases = {
        "header.csv": ("a,b,c\n0,1,1\n", "header"),
        "fields.csv": ("u,v,weight\n0,1\n", "line 2: expected 3 fields"),
        "node.csv": ("u,v,weight\n0,1,1\nx,2,1\n", "line 3: nodes must be integers"),
        "weight.csv": ("u,v,weight\n0,1,abc\n", "line 2: weight must be a number"),
        "neg.csv": ("u,v,weight\n0,1,1\n1,2,-3\n", "line 3: weight"),
        "loop.csv": ("u,v,weight\n1,1,1\n", "line 2: self-loop"),
        "dup.csv": ("u,v,weight\n0,1,1\n1,2,1\n1,0,2\n", "line 4: duplicate edge"),
        "outside.csv": ("u,v,weight\n0,-1,1\n", "line 2: node v=-1 is outside"),
        "nan.csv": ("u,v,weight\n0,1,nan\n", "line 2: weight"),
        "empty.csv": ("u,v,weight\n", "no edges"),
    }
    for name, (text, match) in cases.items():
        p = tmp_path / name
        p.write_text(text)
        with pytest.raises(rc.ProblemFileError, match=match) as info:
            rc.graph_from_spec(str(p))
        assert name in str(info.value)
    with pytest.raises(rc.ProblemFileError, match="cannot read"):
        rc.read_edge_csv(tmp_path / "missing.csv")
    with pytest.raises(rc.ProblemFileError, match="outside 0..2"):
        rc.read_edge_csv(tmp_path / "net.csv", n=3)


def test_random_weights_are_seeded_and_in_range():
    base = rc.graph_from_spec("complete:8")
    a = rc.with_random_weights(base, 0.8, 1.2, seed=4)
    b = rc.with_random_weights(base, 0.8, 1.2, seed=4)
    np.testing.assert_array_equal(a.weights, b.weights)
    assert a.weights.min() >= 0.8 and a.weights.max() <= 1.2
    with pytest.raises(rc.GraphError, match="low"):
        rc.with_random_weights(base, 1.2, 0.8)


def test_two_by_two_arrays():
    lap = np.array([[1.5, -1.5], [-1.5, 1.5]])
    assert rc.as_graph(lap).edge_list() == [(0, 1, 1.5)]
    assert rc.as_graph(np.array([[0.0, 2.0], [2.0, 0.0]])).edge_list() == [(0, 1, 2.0)]
    assert rc.as_graph(np.array([[0, 1], [2, 3]])).edge_list() == [(0, 1, 1.0), (2, 3, 1.0)]  # not symmetric: edges


def test_geometric_family_is_a_disc_graph_of_the_seeded_points_with_the_asked_mean_degree():
    g = rc.graph_from_spec("geometric:300:20:5")  # dense enough that seed 5 itself is connected
    pts = np.random.default_rng(5).random((300, 2))
    dist = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    linked = np.zeros((300, 300), dtype=bool)
    linked[g.edges[:, 0], g.edges[:, 1]] = True
    iu = np.triu_indices(300, 1)
    radius = 0.5 * (dist[iu][linked[iu]].max() + dist[iu][~linked[iu]].min())
    assert dist[iu][linked[iu]].max() < dist[iu][~linked[iu]].min()  # exactly the pairs within a radius
    ref = nx.random_geometric_graph(300, radius, pos={i: tuple(p) for i, p in enumerate(pts)})
    assert nx.utils.edges_equal(g.to_networkx().edges, ref.edges) and nx.is_connected(ref)
    assert np.array_equal(g.edges, rc.graph_from_spec("geometric:300:20:5").edges)  # reproducible
    # the radius gives the asked mean degree, the square's boundary included (Monte Carlo over seeds)
    degrees = [2 * rc.graph_from_spec(f"geometric:2000:10:{s}").edges.shape[0] / 2000 for s in range(5)]
    assert abs(np.mean(degrees) - 10) < 0.3
    with pytest.raises(rc.GraphError, match="raise the mean degree"):
        rc.graph_from_spec("geometric:200:1:0")


def test_communities_family_is_two_complete_halves_joined_by_the_asked_bridges():
    g = rc.graph_from_spec("communities:24:3:1")
    member = np.zeros(24, dtype=bool)
    member[np.random.default_rng(1).permutation(24)[:12]] = True  # the documented seeded split
    same = member[g.edges[:, 0]] == member[g.edges[:, 1]]
    assert int(same.sum()) == 2 * 66 and int((~same).sum()) == 3  # two K12 and three bridges
    assert nx.is_connected(g.to_networkx())
    linked = {tuple(e) for e in g.edges.tolist()}
    assert any((j, j + 1) not in linked for j in range(23))  # some adjacent vehicles are not linked
    assert np.array_equal(g.edges, rc.graph_from_spec("communities:24:3:1").edges)  # reproducible
    assert np.all(g.edges[:, 0] < g.edges[:, 1]) and np.all(g.weights == 1.0)
    for bad, match in [("communities:24:0:1", "B must be in 1..144"), ("communities:3:1:0", "N must be >= 4"),
                       ("communities:24:3", "wrong number of fields")]:
        with pytest.raises(rc.GraphError, match=match):
            rc.graph_from_spec(bad)


def _edge_hash(spec: str) -> str:
    import hashlib

    return hashlib.sha256(rc.graph_from_spec(spec).edges.astype("<i8").tobytes()).hexdigest()[:16]


#: sha256 (first 16 hex digits) of the little-endian int64 edge arrays, computed with the generator of
#: main before the seed fix (commit f57d539): every graph whose first draw is connected, and communities:*.
_FIRST_ATTEMPT_HASHES = {
    "geometric:10:4:3": "46a3353fb28225e2", "geometric:14:5:2": "79eb43d856f1124a",
    "geometric:20:6:1": "6e86f480756dae70", "geometric:30:6:1": "9ba3a6451d9bb99a",
    "geometric:30:6:2": "f65f2ed7ae37c802", "geometric:30:6:3": "8e5260ce19e9acad",
    "geometric:30:6:4": "60f14c09bc89262f", "geometric:30:6:5": "db8bcbdb91612710",
    "geometric:60:6:1": "186df9d2bbb5a5e0", "geometric:60:6:5": "245d41e5a261625e",
    "geometric:80:8:1": "3530bfcbe795e65c", "geometric:200:8:1": "5c017a2d2a80bad8",
    "geometric:300:20:5": "9453235d3d9ac1a4",
    "communities:6:1:0": "7d032c19c1b85b61", "communities:10:2:3": "df86728826005495",
    "communities:12:2:1": "8510fed8a608f736", "communities:24:3:1": "67b13f0b32c7d4f1",
    "communities:30:4:1": "594e209314897a4c",
}


@pytest.mark.parametrize("spec", sorted(_FIRST_ATTEMPT_HASHES))
def test_graphs_whose_first_draw_is_connected_are_unchanged(spec):
    assert _edge_hash(spec) == _FIRST_ATTEMPT_HASHES[spec]


@pytest.mark.parametrize("family", ["geometric:60:6", "geometric:500:8"])
def test_distinct_geometric_seeds_give_distinct_connected_graphs(family):
    # before the fix geometric:60:6:2..5 were one graph, and geometric:500:8:0..5 (seeds fell through to 10)
    graphs = [rc.graph_from_spec(f"{family}:{s}") for s in range(6)]
    assert len({g.edges.tobytes() for g in graphs}) == 6
    for g in graphs:
        assert nx.is_connected(g.to_networkx())


def test_geometric_retry_draws_from_the_documented_seed_sequence():
    """geometric:60:6:S rebuilt from the documented rule with networkx: attempt k draws its points from
    SeedSequence(S, spawn_key=(k,)) (attempt 0: default_rng(S)); the first connected disc graph is the graph."""
    from scipy.optimize import brentq

    # the radius of mean degree 6: (N - 1) P(|X - Y| < r) = 6, P for two uniform points of the unit square
    radius = brentq(lambda r: 59 * (np.pi * r**2 - 8 * r**3 / 3 + r**4 / 2) - 6, 1e-6, 1.0, xtol=1e-15)
    retried = 0
    for seed in range(2, 6):
        for attempt in range(100):
            stream = np.random.SeedSequence(seed, spawn_key=(attempt,)) if attempt else seed
            ref = nx.random_geometric_graph(60, radius, pos=dict(enumerate(np.random.default_rng(stream).random((60, 2)))))
            if nx.is_connected(ref):
                break
        retried += attempt > 0
        assert nx.utils.edges_equal(rc.graph_from_spec(f"geometric:60:6:{seed}").to_networkx().edges, ref.edges)
    assert retried == 3  # seeds 2, 3, 4 are disconnected at their first draw
