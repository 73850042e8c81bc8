"""N-1 link failures: the rank-one path against a dense recomputation per failure, bridges, ranking, fall-back."""

import numpy as np
import pytest
from numpy.polynomial import chebyshev as cheb

import risk_core as rc
import risk_core._downdate_variances as dvar
import risk_core.link_failures as lf


@pytest.fixture(autouse=True)
def _low_rank_on_small_networks(monkeypatch):
    """The tests' networks are small: run the rank-one path on them (by default it starts at about 0.5 s of work)."""
    monkeypatch.setattr(lf, "RANK_ONE_MIN_SECONDS", 0.0)


def test_small_networks_take_the_secular_path_by_default(monkeypatch):
    monkeypatch.setattr(lf, "RANK_ONE_MIN_SECONDS", 0.5)
    assert {f.method for f in rc.contingency("band:12:3").failures} == {"secular"}
    assert lf._full_seconds(200, 985) > 0.5 > lf._full_seconds(12, 30)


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


@pytest.mark.parametrize("method", ["rank-one", "rank-one-gemm", "secular"])
@pytest.mark.parametrize("seed", range(6))
def test_rank_one_matches_recomputation_on_random_graphs_with_bridges(seed, method, monkeypatch):
    if method == "rank-one-gemm":  # the per-block GEMM instead of precomputed column differences
        monkeypatch.setattr(dvar, "_PRECOMPUTE_ELEMENTS", 0)
        method = "rank-one"
    g = _random_graph(seed)
    p = rc.PlatoonParameters()
    report = rc.contingency(g, p, method=method)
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
            assert f.method == "rank-one"  # no eigendecomposition of L': repeats and z_i = 0 need no deflation
        else:
            assert f.sigma_max == np.inf
    assert report.recomputed == 0


@pytest.mark.parametrize("method, module, name", [("secular", lf, "RESIDUAL_RTOL"),
                                                  ("rank-one", dvar, "ROUNDING_RTOL")])
def test_forced_fall_back_is_still_exact(monkeypatch, method, module, name):
    g = _random_graph(11, n=10, extra=6, pendants=1)
    monkeypatch.setattr(module, name, -1.0)  # every check fails
    report = rc.contingency(g, method=method)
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


def test_a_nearly_bridging_link_is_recomputed():
    """A link whose removal leaves only a feeble detour (1 - w R_eff ~ 1e-6): Sherman-Morrison is refused."""
    edges = np.array([(0, 1), (1, 2), (2, 3), (0, 3), (3, 4), (4, 5), (3, 5)])
    g = rc.PlatoonGraph(6, edges, np.array([1.0, 1.0, 1.0, 1e-6, 1.0, 1.0, 1.0]))
    report = rc.contingency(g)
    heavy = next(f for f in report.failures if f.edge == (2, 3))
    assert heavy.method == "recomputed"
    want = _naive(g, rc.PlatoonParameters())
    for f in report.failures:
        assert f.sigma_max == pytest.approx(want[f.edge], rel=1e-9)


def test_near_the_ceiling_the_secular_path_takes_over():
    """No certified expansion reaches lambda_n = 0.995 ceiling: the secular path, still exact."""
    p = rc.PlatoonParameters()
    g0 = rc.with_random_weights(rc.graph_from_spec("geometric:16:4:3"), seed=5)
    scale = 0.995 * rc.stability_ceiling(p.beta, p.tau) / np.linalg.eigvalsh(g0.laplacian())[-1]
    g = rc.PlatoonGraph(g0.n, g0.edges, g0.weights * scale)
    report = rc.contingency(g, p)
    want = _naive(g, p)
    assert {f.method for f in report.failures} <= {"secular", "recomputed", "bridge"}
    for f in report.failures:
        assert f.sigma_max == pytest.approx(want[f.edge], rel=1e-9) or f.sigma_max == want[f.edge] == np.inf


def test_chebyshev_divided_difference_against_the_definition():
    rng = np.random.default_rng(4)
    for degree in (1, 2, 5, 17):
        c = rng.standard_normal(degree + 1)
        k = dvar.chebyshev_divided_difference(c)
        x, y = rng.uniform(-1, 1, 20), rng.uniform(-1, 1, 20)
        want = (cheb.chebval(x, c) - cheb.chebval(y, c)) / (x - y)
        got = np.einsum("ia,ac,ic->i", cheb.chebvander(x, degree - 1), k, cheb.chebvander(y, degree - 1))
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-11 * np.abs(c).sum())


def test_krylov_coefficients_against_explicit_recurrence():
    """T_a(X - z z^T) z expressed on T_c(X) z, against the matrices built densely."""
    rng = np.random.default_rng(1)
    x = np.sort(rng.uniform(-1, 1, 9))
    z = 0.3 * rng.standard_normal((2, 9))
    m = 6
    tc = cheb.chebvander(x, m - 1).T  # (m, N)
    mu = np.einsum("bi,ci->bc", z * z, tc)
    r = dvar._krylov_coefficients(mu, m)
    for b in range(2):
        xp = np.diag(x) - np.outer(z[b], z[b])
        vs = [z[b], xp @ z[b]]
        while len(vs) < m:
            vs.append(2 * xp @ vs[-1] - vs[-2])
        for a in range(m):
            np.testing.assert_allclose(r[b, a] @ (tc * z[b]), vs[a], rtol=0, atol=1e-13)


def test_spectrum_floor_is_a_lower_bound():
    rng = np.random.default_rng(2)
    d = np.sort(rng.uniform(0.1, 5.0, 12))
    z = rng.standard_normal((200, 12)) * rng.uniform(0.05, 0.6, (200, 1))
    schur, floor = dvar.spectrum_floor(d, z)
    lowest = np.array([np.linalg.eigvalsh(np.diag(d) - np.outer(v, v))[0] for v in z])
    ok = schur > 0
    assert ok.sum() > 50 and np.all(lowest[~ok] <= 1e-12)  # schur <= 0: not positive definite
    assert np.all(floor[ok] <= lowest[ok]) and np.all(floor[ok] > 0)


@pytest.mark.parametrize("tau, beta, frac", [pytest.param(0.1, 2.0, 0.8, marks=pytest.mark.slow), (0.3, 1.0, 0.3)])
def test_other_delays_and_gains_against_recomputation(tau, beta, frac):
    """Larger tau * lambda: the polynomial part of the expansion matters (degree 32 at 0.8 of the ceiling,
    whose certification alone takes several seconds: slow)."""
    p = rc.PlatoonParameters(tau=tau, beta=beta)
    g0 = rc.with_random_weights(rc.graph_from_spec("geometric:16:4:3"), seed=4)
    scale = frac * rc.stability_ceiling(beta, tau) / np.linalg.eigvalsh(g0.laplacian())[-1]
    g = rc.PlatoonGraph(g0.n, g0.edges, g0.weights * scale)
    report = rc.contingency(g, p)
    want = _naive(g, p)
    assert {f.method for f in report.failures} <= {"rank-one", "bridge"}
    for f in report.failures:
        assert f.sigma_max == pytest.approx(want[f.edge], rel=1e-9) or f.sigma_max == want[f.edge] == np.inf


def test_dense_recomputations_are_estimated_before_they_start():
    """cycle:300 needs every failure recomputed densely (the low-rank corrections lose digits on long rings);
    `risk --graph cycle:1600 --failures 1` ran for most of an hour without a word. The estimate now goes to
    ``on_plan`` and ``max_seconds`` refuses it before the first recomputation."""
    seen = []

    def plan(line, seconds):
        seen.append((line, seconds))
        raise KeyboardInterrupt  # stop here: the recomputations have not started

    with pytest.raises(KeyboardInterrupt):
        rc.contingency("cycle:300", on_plan=plan)
    (line, seconds), = seen
    assert line.startswith("contingency: 300 of 300 failures recomputed") and seconds == lf._full_seconds(300, 300)
    with pytest.raises(rc.InvalidParameterError, match=r"contingency: estimated run time about \d"):
        rc.contingency("cycle:300", max_seconds=0.5)
