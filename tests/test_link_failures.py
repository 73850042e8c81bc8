"""N-1 link failures: the rank-one path against a dense recomputation per failure, bridges, ranking, fall-back."""

import numpy as np
import pytest

import risk_core as rc
import risk_core.link_failures as lf


def _random_graph(seed, n=14, extra=10, pendants=2):
    """A random tree plus extra edges plus pendant vehicles (bridges), random weights."""
    rng = np.random.default_rng(seed)
    edges = {(int(rng.integers(0, i)), i) for i in range(1, n)}
    while len(edges) < n - 1 + extra:
        u, v = sorted(map(int, rng.choice(n, 2, replace=False)))
        edges.add((u, v))
    for k in range(pendants):  # vehicles hanging off one link each
        edges.add((int(rng.integers(0, n)), n + k))
    e = np.array(sorted(edges))
    return rc.PlatoonGraph(n + pendants, e, rng.uniform(0.3, 3.0, len(e)))


def _naive(graph, params):
    """sigma_max after each failure by removing the edge and calling steady_state (written from the definition)."""
    out = {}
    for i, (u, v) in enumerate(graph.edges):
        keep = np.arange(len(graph.weights)) != i
        ss = rc.steady_state(rc.PlatoonGraph(graph.n, graph.edges[keep], graph.weights[keep]),
                             tau=params.tau, beta=params.beta, g=params.g)
        out[(int(u), int(v))] = float(np.max(ss.sigma))
    return out


@pytest.mark.parametrize("seed", range(6))
def test_rank_one_matches_recomputation_on_random_graphs_with_bridges(seed):
    g = _random_graph(seed)
    p = rc.PlatoonParameters()
    report = rc.contingency(g, p)
    want = _naive(g, p)
    assert report.bridges >= 2
    got = {f.edge: f for f in report.failures}
    assert set(got) == set(want)
    for edge, sigma in want.items():
        if np.isinf(sigma):
            assert got[edge].sigma_max == np.inf and "bridge" in got[edge].note
        else:
            assert got[edge].sigma_max == pytest.approx(sigma, rel=1e-9)
            assert got[edge].evar_max == pytest.approx(float(rc.evar(sigma)), rel=1e-9, abs=1e-12)
    assert report.recomputed < len(want) // 4  # the rank-one path did the work
    values = [f.sigma_max for f in report.failures]
    assert values == sorted(values, reverse=True)  # ranked: critical first
    assert report.worst is report.failures[0] and report.worst.sigma_max == np.inf


@pytest.mark.parametrize("spec", ["cycle:9", "band:12:2", "pcycle:11:4", "complete:7", "geometric:18:4:3"])
def test_symmetric_and_repeated_spectra(spec):
    """Unit weights: zero components of z (deflation) and repeated eigenvalues (exact fall-back)."""
    g = rc.graph_from_spec(spec)
    report = rc.contingency(g)
    want = _naive(g, rc.PlatoonParameters())
    for f in report.failures:
        if np.isfinite(want[f.edge]):
            assert f.sigma_max == pytest.approx(want[f.edge], rel=1e-9), f
        else:
            assert f.sigma_max == np.inf


def test_forced_fall_back_is_still_exact(monkeypatch):
    g = _random_graph(11, n=10, extra=6, pendants=1)
    monkeypatch.setattr(lf, "RESIDUAL_RTOL", -1.0)  # every residual check fails
    report = rc.contingency(g)
    assert report.recomputed == len(g.weights) - report.bridges
    want = _naive(g, rc.PlatoonParameters())
    for f in report.failures:
        assert f.method in ("recomputed", "bridge")
        assert f.sigma_max == pytest.approx(want[f.edge], rel=1e-12) or f.sigma_max == want[f.edge] == np.inf


def test_failures_only_lower_eigenvalues_so_they_never_destabilise():
    """Interlacing: a stable network near its ceiling stays stable after any non-bridge failure."""
    p = rc.PlatoonParameters()
    g = rc.graph_from_spec("complete:9", weight=0.99 * rc.stability_ceiling(p.beta, p.tau) / 9)
    report = rc.contingency(g, p)
    assert all(np.isfinite(f.sigma_max) and f.note == "" for f in report.failures)


def test_an_unstable_network_and_the_full_method_agree():
    p = rc.PlatoonParameters()
    bar = rc.stability_ceiling(p.beta, p.tau)
    g = rc.with_random_weights(rc.graph_from_spec("pcycle:10:4"), 0.95 * bar / 8, 1.05 * bar / 8, seed=2)
    a, b = rc.contingency(g, p), rc.contingency(g, p, method="full")
    for fa, fb in zip(a.failures, b.failures):
        assert fa.edge == fb.edge
        assert fa.sigma_max == pytest.approx(fb.sigma_max, rel=1e-9) or fa.sigma_max == fb.sigma_max


def test_path_json_contract_and_bad_method():
    r = rc.contingency("path:5")
    d = r.to_dict()
    assert r.bridges == 4 and len(d["failures"]) == 4
    assert set(d["failures"][0]) >= {"edge", "sigma_max", "evar_max", "note"}
    assert d["worst_failure"]["sigma_max"] == "inf" or d["worst_failure"]["sigma_max"] == float("inf")
    assert "{0}" in r.failures[0].note or "vehicles {" in r.failures[0].note
    with pytest.raises(rc.InvalidParameterError, match="method"):
        rc.contingency("path:5", method="fast")
