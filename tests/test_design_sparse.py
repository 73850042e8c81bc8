"""The sparse formulation (issue 8): agreement with the dense one, closed forms, dual bounds, eigen-enclosures."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import risk_core as rc
from netdesign.design import Designer, make_spec
from netdesign.design.certify import CliqueDuals, budget_lower_bound, lambda2_upper_bound
from netdesign.design.chordal import clique_lambda_min, clique_psd_part, elimination_cliques, maximal_cliques
from netdesign.design.eigen import certified_extremes, inertia_below, sparse_laplacian
from netdesign.design.lambda2.designer import ESTIMATE_NOTICE_SECONDS, choose_formulation, estimate_seconds
from netdesign.design.lambda2.sdp_sparse import haar_basis


def networkx_spectrum(spec, weights):
    """Independent eigenvalues: networkx Laplacian + numpy."""
    g = nx.Graph()
    g.add_nodes_from(range(spec.n))
    for (u, v), w in zip(np.vstack([spec.edges, spec.fixed_edges]), np.r_[weights, spec.fixed_weights]):
        if w > 0:
            g.add_edge(int(u), int(v), weight=float(w))
    return np.linalg.eigvalsh(nx.laplacian_matrix(g, nodelist=range(spec.n), weight="weight").toarray().astype(float))


@pytest.mark.parametrize("cands", ["band:37:4", "path:16", "cycle:20"])
def test_haar_basis_is_orthonormal_and_sparse(cands):
    g = rc.graph_from_spec(cands)
    h = haar_basis(g.n, g.edges)
    dense = h.toarray()
    np.testing.assert_allclose(dense.T @ dense, np.eye(g.n - 1), atol=1e-12)
    np.testing.assert_allclose(dense.sum(axis=0), 0.0, atol=1e-12)
    assert h.nnz <= g.n * (math.ceil(math.log2(g.n)) + 1)


def test_haar_basis_spectral_bisection_for_unordered_graphs():
    g = rc.graph_from_spec("geometric:60:8:3")
    h = haar_basis(g.n, g.edges).toarray()
    np.testing.assert_allclose(h.T @ h, np.eye(g.n - 1), atol=1e-12)
    # H^T L H has the eigenvalues lambda_2..lambda_n of L
    lap = g.laplacian()
    np.testing.assert_allclose(np.linalg.eigvalsh(h.T @ lap @ h), np.linalg.eigvalsh(lap)[1:], atol=1e-10)


def test_formulation_choice_by_structure():
    assert choose_formulation(make_spec("band:100:5")) == "sparse"
    assert choose_formulation(make_spec("complete:100")) == "dense"
    assert choose_formulation(make_spec("band:10:2")) == "dense"  # small: the dense SDP is as fast
    assert Designer(make_spec("band:100:5"), solver="scs").formulation == "dense"  # SCS only poses the dense one
    with pytest.raises(rc.InvalidParameterError, match="formulation must be one of dense, sparse, got 'chordal'"):
        Designer(make_spec("path:5"), formulation="chordal")


@st.composite
def sparse_candidates(draw):
    n = draw(st.integers(6, 12))
    seed = draw(st.integers(0, 10_000))
    rng = np.random.default_rng(seed)
    edges = {(i, i + 1) for i in range(n - 1)}  # connected
    for _ in range(draw(st.integers(0, n))):
        u, v = sorted(rng.choice(n, size=2, replace=False))
        edges.add((int(u), int(v)))
    budget = draw(st.floats(1.0, 50.0))
    return rc.PlatoonGraph(n, np.array(sorted(edges)), np.ones(len(edges))), budget


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sparse_candidates())
def test_sparse_and_dense_formulations_agree(case):
    graph, budget = case
    spec = make_spec(graph)
    dense = Designer(spec, solver="clarabel", formulation="dense").maximize(budget)
    sparse = Designer(spec, formulation="sparse").maximize(budget)
    assert sparse.formulation == "sparse" and sparse.status == "optimal"
    np.testing.assert_allclose(sparse.lambda2, dense.lambda2, rtol=1e-5)
    np.testing.assert_allclose(networkx_spectrum(spec, sparse.weights)[1], sparse.lambda2, rtol=1e-9)
    # and the reverse problem: the budget that reaches the optimum is the budget
    back = Designer(spec, formulation="sparse").minimize(0.999 * sparse.lambda2)
    assert back.status == "optimal"
    np.testing.assert_allclose(back.budget, Designer(spec, solver="clarabel", formulation="dense").minimize(
        0.999 * sparse.lambda2).budget, rtol=1e-5)


def test_path_closed_form_sparse():
    n, budget = 40, 50.0
    r = Designer(make_spec(f"path:{n}")).maximize(budget)
    assert r.formulation == "sparse" and r.status == "optimal"
    np.testing.assert_allclose(r.lambda2, 12 * budget / (n * (n * n - 1)), rtol=1e-6)
    # the optimal path weights are w_i = 6 B i (n - i) / (n (n^2 - 1)) (Fiedler vector linear)
    i = np.arange(1, n)
    np.testing.assert_allclose(r.weights, 6 * budget * i * (n - i) / (n * (n * n - 1)), rtol=1e-4)


@pytest.mark.parametrize("budget", [20.0, 2000.0])
def test_complete_closed_form_sparse_with_ceiling(budget):
    n, ceiling = 10, 30.0
    r = Designer(make_spec(f"complete:{n}", ceiling=ceiling), formulation="sparse").maximize(budget)
    assert r.status == "optimal"
    np.testing.assert_allclose(r.lambda2, min(2 * budget / (n - 1), ceiling), rtol=1e-6)
    assert r.certificate.lambda_max <= ceiling * (1 + 1e-9)


@pytest.mark.slow
def test_fixed_edges_and_ceiling_exact_in_sparse_formulation():
    fixed = [(0, 1, 2.0), (5, 6, 0.0), (3, 20, 1.5)]  # a fixed weight, a forbidden candidate, an added edge
    kw = {"ceiling": 12.0, "min_weight": 0.05, "max_weight": 3.0, "fixed": fixed}
    spec = make_spec("band:40:3", **kw)
    sparse = Designer(spec).maximize(150.0)
    dense = Designer(spec, solver="clarabel", formulation="dense").maximize(150.0)
    assert sparse.formulation == "sparse" and sparse.status == "optimal"
    np.testing.assert_allclose(sparse.lambda2, dense.lambda2, rtol=1e-5)
    lam = networkx_spectrum(spec, sparse.weights)
    assert lam[-1] <= 12.0 * (1 + 1e-9)
    assert lam[-1] >= 12.0 * (1 - 1e-4)  # the ceiling binds at this budget
    assert [a.message for a in sparse.attempts][-1] == "ceiling LMI added"
    w = {(u, v): x for u, v, x in sparse.edge_list()}
    assert w[(0, 1)] == 2.0 and (5, 6) not in w and w[(3, 20)] == 1.5
    assert np.all(sparse.weights >= 0.05 - 1e-12) and np.all(sparse.weights <= 3.0 + 1e-12)
    assert sparse.certificate.budget_used <= 150.0 * (1 + 1e-9)


def _lambda_max(spec):
    return lambda w: float(np.linalg.eigvalsh(spec.laplacian(w))[-1])


def _symmetric_on(pattern: sp.spmatrix, rng, scale: float) -> sp.csr_matrix:
    """A random symmetric matrix with the given pattern (diagonal included)."""
    upper = sp.triu(abs(sp.csr_matrix(pattern)) + sp.identity(pattern.shape[0]), format="coo")
    vals = rng.normal(size=upper.nnz) * scale
    m = sp.csr_matrix((vals, (upper.row, upper.col)), shape=pattern.shape)
    return (m + sp.triu(m, 1).T).tocsr()


@pytest.mark.slow
def test_dual_bounds_valid_for_arbitrary_dual_points():
    spec = make_spec("band:30:3", ceiling=20.0, fixed=[(0, 2, 0.5)])
    budget = 40.0
    best = Designer(spec).maximize(budget)
    assert best.status == "optimal" and best.formulation == "sparse"
    opt = best.lambda2
    target = 0.9 * opt
    low = Designer(spec).minimize(target)
    assert low.status == "optimal"
    out = Designer(spec).sparse_max_program.solve(budget, lambda_max=_lambda_max(spec))
    h, pat_z = out.duals.basis, out.duals.lower
    pat_y = out.duals.ceiling if out.duals.ceiling is not None else sp.csr_matrix(spec.laplacian(np.ones(spec.m)))
    rng = np.random.default_rng(0)
    k = h.shape[1]
    for trial in range(200):
        # random matrices on the solver's (chordal) patterns, dense ones, and indefinite ones
        if trial % 3 == 0:
            f = rng.normal(size=(k, int(rng.integers(1, 6))))
            z = sp.csr_matrix(f @ f.T)
        else:
            z = _symmetric_on(pat_z, rng, rng.exponential())
        y = None if trial % 2 else _symmetric_on(pat_y, rng, rng.exponential()) @ sp.identity(spec.n)
        duals = CliqueDuals(h, z, y)
        assert lambda2_upper_bound(spec, duals, budget) >= opt * (1 - 1e-9)
        assert budget_lower_bound(spec, duals, target) <= low.budget * (1 + 1e-9)
    # perturbations of the solver's own (near-optimal) dual point stay valid too, and it is tight
    for _ in range(50):
        z = out.duals.lower + _symmetric_on(pat_z, rng, 1e-3 * abs(out.duals.lower).max())
        assert lambda2_upper_bound(spec, CliqueDuals(h, z, out.duals.ceiling), budget) >= opt * (1 - 1e-9)
    assert lambda2_upper_bound(spec, out.duals, budget) <= opt * (1 + 1e-4)


def test_dual_bound_valid_on_any_pattern_and_basis():
    spec = make_spec("band:30:3")
    budget = 40.0
    opt = Designer(spec).maximize(budget).lambda2
    out = Designer(spec).sparse_max_program.solve(budget, lambda_max=_lambda_max(spec))
    h = out.duals.basis
    k = h.shape[1]
    rng = np.random.default_rng(1)
    cycle = sp.diags([1.0, 1.0], [-1, 1], shape=(k, k)).tolil()
    cycle[0, k - 1] = cycle[k - 1, 0] = 1.0  # a k-cycle: not chordal, so a chordal extension is used
    for pattern in (sp.csr_matrix(cycle), sp.identity(k, format="csr"), out.duals.lower):
        for _ in range(20):
            z = _symmetric_on(pattern, rng, 1.0)
            assert lambda2_upper_bound(spec, CliqueDuals(h, z), budget) >= opt * (1 - 1e-9)
    # a basis that is not orthonormal: the allowance for it keeps the bound valid
    for factor in (1 - 1e-4, 1 + 1e-4):  # uncorrected, 1 - 1e-4 would give opt (1 - 2e-4): invalid
        bound = lambda2_upper_bound(spec, CliqueDuals(h * factor, out.duals.lower), budget)
        assert opt * (1 - 1e-9) <= bound < math.inf
    assert math.isinf(lambda2_upper_bound(spec, CliqueDuals(h * 2.0, out.duals.lower), budget))


@pytest.mark.parametrize("seed", range(6))
def test_maximal_cliques_match_networkx(seed):
    rng = np.random.default_rng(seed)
    g = nx.gnp_random_graph(40, 0.08, seed=seed)
    chordal, _ = nx.complete_to_chordal_graph(g)
    for graph in (g, chordal):
        pat = nx.to_scipy_sparse_array(graph, nodelist=range(40), format="csr")
        cliques = maximal_cliques(pat)
        if not nx.is_chordal(graph):
            assert cliques is None
            continue
        assert {frozenset(c.tolist()) for c in cliques} == set(nx.chordal_graph_cliques(graph))
        z = _symmetric_on(pat, rng, 1.0)
        fixed = clique_psd_part(z, cliques)
        assert clique_lambda_min(fixed, cliques) >= -1e-12
        assert clique_lambda_min(z, cliques) < 0  # it had something to fix
        assert np.all((fixed.toarray() != 0) <= (z.toarray() + np.eye(40) != 0))  # no entry outside the pattern
    # minimum-degree elimination: the maximal cliques of a chordal graph containing g
    filled = nx.Graph()
    filled.add_nodes_from(range(40))
    cliques = elimination_cliques(nx.to_scipy_sparse_array(g, nodelist=range(40), format="csr"))
    for c in cliques:
        filled.add_edges_from((int(u), int(v)) for i, u in enumerate(c) for v in c[i + 1:])
    assert nx.is_chordal(filled) and all(filled.has_edge(u, v) for u, v in g.edges)
    assert {frozenset(c.tolist()) for c in cliques} == set(nx.chordal_graph_cliques(filled))


@pytest.mark.slow
def test_band_300_in_ci_time():
    spec = make_spec("band:300:5")
    r = Designer(spec).maximize(3000.0)
    assert r.formulation == "sparse" and r.status == "optimal" and r.certificate.gap <= 1e-4
    lam = np.linalg.eigvalsh(spec.laplacian(r.weights))
    np.testing.assert_allclose(lam[1], r.lambda2, rtol=1e-9)
    assert r.certificate.lambda2_upper_bound >= r.lambda2


@pytest.mark.parametrize("seed", [0, 1])
def test_sparse_eigen_certificate_against_dense(seed):
    g = rc.with_random_weights(rc.graph_from_spec(f"geometric:500:8:{seed}"), 0.2, 3.0, seed=seed)
    lap = g.laplacian_sparse()
    c = certified_extremes(lap)
    lam = np.linalg.eigvalsh(lap.toarray())
    assert c.method == "sparse"
    assert c.lambda2_low <= lam[1] * (1 + 1e-12) and lam[1] <= c.lambda2_high * (1 + 1e-12)
    assert c.lambda_max_low <= lam[-1] * (1 + 1e-12) and lam[-1] <= c.lambda_max_high * (1 + 1e-12)
    np.testing.assert_allclose([c.lambda2, c.lambda_max], [lam[1], lam[-1]], rtol=1e-8)
    assert certified_extremes(lap, dense_max_n=1000).method == "dense"


def test_inertia_counts_match_eigenvalues():
    g = rc.with_random_weights(rc.graph_from_spec("band:200:4"), seed=2)
    lap = g.laplacian_sparse()
    lam = np.linalg.eigvalsh(lap.toarray())
    for sigma in (lam[1] * 0.5, 0.5 * (lam[5] + lam[6]), lam[-1] * 1.01):
        count = inertia_below(lap - sigma * sp.identity(200))
        assert count == int(np.count_nonzero(lam < sigma))


def test_sparse_laplacian_matches_graph():
    g = rc.with_random_weights(rc.graph_from_spec("band:12:3"), seed=4)
    np.testing.assert_allclose(sparse_laplacian(g.n, g.edges, g.weights).toarray(), g.laplacian())


@pytest.mark.slow
def test_sparse_estimate_against_measured_times():
    # measured on 2 cores (bench_design.py --sparse): band:100:5 0.4 s, band:1000:5 11-15 s, geometric:500:8:1 45-50 s
    # (that graph is geometric:500:8:10 since the seed fix: seeds 1-9 fell through to seed 10)
    est = {c: estimate_seconds(make_spec(c), "sparse") for c in ("band:100:5", "band:1000:5", "geometric:500:8:10")}
    assert est["band:100:5"] < 1.5
    assert 5.0 < est["band:1000:5"] < 45.0
    assert ESTIMATE_NOTICE_SECONDS < est["geometric:500:8:10"] < 150.0  # a notice is printed before it
