"""Numerics at the edges of (0, 1) and memory limits (issue 9, items 1.2, 1.3, 1.7, 1.8).

References are independent of the code under test: mpmath root finding at 50 digits, scipy's
brentq and normal quantile, scipy.sparse.csgraph, closed-form spectra, asymptotic expansions
derived in the docstrings (and PAPER-NOTES item 9).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import mpmath
import numpy as np
import pytest

import risk_core as rc
from risk_core._limits import check_memory, format_bytes, memory_limit
from risk_core._roots import brentq
from risk_core.stability import boundary_frequency

# --- the stability boundary a* for every s2 in (0, 1) -----------------------------------------------


def _a_star_mp(s2: float) -> float:
    mpmath.mp.dps = 50
    s2m = mpmath.mpf(s2)
    e = mpmath.findroot(lambda e: (mpmath.pi / 2 - e) * mpmath.sin(e) - s2m * mpmath.cos(e),
                        (mpmath.mpf(0), mpmath.mpf(1.2)), solver="anderson")
    return float(mpmath.pi / 2 - e)


@pytest.mark.parametrize("s2", [0.9, 0.6, 0.5, 0.4999, 0.2, 1 / 300, 1e-5, 1e-12])
def test_boundary_frequency_against_50_digits(s2):
    assert boundary_frequency(s2) == pytest.approx(_a_star_mp(s2), rel=4e-16, abs=0)


@pytest.mark.parametrize("s2", [1e-17, 1e-20, 1e-100, 1e-300, 5e-324])
def test_boundary_frequency_for_tiny_s2_follows_its_expansion(s2):
    """(pi/2 - e) tan e = s2 gives e = 2 s2 / pi + 8 s2^2 / pi^3 + O(s2^3): a* -> pi/2 (used to be a brentq error)."""
    a = boundary_frequency(s2)
    assert a == pytest.approx(math.pi / 2 - 2 * s2 / math.pi, rel=1e-16, abs=0)
    assert rc.stability_limit_s1(s2) == pytest.approx(math.pi / 2, rel=1e-15)
    assert rc.stability_ceiling(s2, 1.0) == pytest.approx(rc.stability_limit_s1_array(np.array([s2]))[0], rel=1e-15)


# --- the monotone ceiling for tiny s2 ---------------------------------------------------------------

@pytest.mark.parametrize("s2", [1e-6, 1e-8, 1e-9])
def test_monotone_ceiling_expansion_agrees_with_the_root(s2):
    """s1* = limit (1 - (2/pi) sqrt(s2)) + O(s2), the minimiser of pi/(s1^2 s2) + 16/(pi^2 (limit - s1))."""
    s1_star, f_min = rc.monotone_ceiling_s1(s2)  # brentq on df/ds1 in this range
    limit = rc.stability_limit_s1(s2)
    assert s1_star == pytest.approx(limit * (1 - 2 / math.pi * math.sqrt(s2)), rel=2 * s2)
    assert f_min == pytest.approx(math.pi / (s1_star**2 * s2 * (1 - s2)) + 16 / (math.pi**2 * (limit - s1_star)),
                                  rel=2 * s2)


@pytest.mark.parametrize("s2", [1e-11, 1e-15, 1e-17, 1e-40, 1e-200])
def test_monotone_ceiling_for_tiny_s2(s2):
    s1_star, f_min = rc.monotone_ceiling_s1(s2)
    limit = rc.stability_limit_s1(s2)
    assert 0 < s1_star < limit or s1_star == pytest.approx(limit, rel=1e-15)
    assert f_min == pytest.approx(4 / (math.pi * s2), rel=1e-5)  # pi / (s1*^2 s2) with s1* -> pi/2
    if s2 >= 1e-17:  # f really is smallest there: f just below s1* is larger (exact solve)
        below = rc.delay_integral(s1_star * (1 - 1e-3), s2)
        assert below > f_min
    # the CLI: --beta 1e-15 used to end in a brentq sign error
    assert rc.monotone_ceiling(s2 / 0.01, 0.01) == pytest.approx(s1_star / 0.01, rel=1e-15)


# --- f for tiny s1 and s2 -----------------------------------------------------------------------

@pytest.mark.parametrize("s2", [1e-4, 1 / 300, 0.1, 0.5, 0.9, 0.99])
@pytest.mark.parametrize("factor", [1.0, 10.0, 100.0])
def test_small_s1_expansion_agrees_with_the_solve_at_the_switch(s2, factor):
    """At and above s1 = 1e-7 (1 - s2), where f switches to its expansion, both methods agree."""
    from risk_core.delay_integral import _lyapunov_variance, _small_s1_variance

    s1 = np.array([1e-7 * (1 - s2) * factor])
    solve = _lyapunov_variance(s1, np.array([s2]))[0]
    expansion = _small_s1_variance(s1, np.array([s2]))[0]
    assert expansion == pytest.approx(solve, rel=1e-12 * factor**2 + 1e-13)
    h = 1e-20 * s1
    d_solve = _lyapunov_variance(s1 + 1j * h, np.array([s2]))[0].imag / h[0]
    d_expansion = _small_s1_variance(s1 + 1j * h, np.array([s2]))[0].imag / h[0]
    assert d_expansion == pytest.approx(d_solve, rel=1e-11 * factor**2 + 1e-12)


@pytest.mark.parametrize(("s1", "s2"), [(1e-20, 1e-20), (1e-18, 1e-16), (1e-40, 1e-10), (1e-100, 0.5),
                                        (1e-3, 1e-17), (1e-3, 1e-250), (1.0, 1e-100)])
def test_f_for_tiny_arguments_follows_the_asymptote(s1, s2):
    """f ~ pi / (s1^2 s2 (1 - s2)) (PAPER-NOTES item 9); the solve used to be wrong by 1e20 at s1 = s2 = 1e-20."""
    assert rc.delay_integral(s1, s2) == pytest.approx(math.pi / (s1**2 * s2 * (1 - s2)), rel=max(1e-12, 2 * s1))


def test_f_too_large_for_floating_point_is_an_error():
    with pytest.raises(rc.InvalidParameterError, match="beyond floating point"):
        rc.delay_integral(1e-160, 1 / 300)
    with pytest.raises(rc.InvalidParameterError, match="tau = 1e-300"):
        rc.steady_state("path:3", tau=1e-300)
    with pytest.raises(rc.InvalidParameterError, match="beyond floating point"):
        rc.steady_state("path:3", beta=1e-300)


# --- the root finder and the normal quantile that replaced scipy's (start-up time) -----------------

@pytest.mark.parametrize(("fn", "a", "b"), [
    (lambda x: x**3 - 2, 0.0, 3.0), (lambda x: math.cos(x) - x, 0.0, 1.0), (lambda x: math.exp(x) - 1e6, 0.0, 100.0),
    (lambda x: math.tanh(50 * (x - 0.3)), -1.0, 1.0), (lambda x: x * math.cos(x) - 0.3 * math.sin(x), 1e-300, 1.5),
    (lambda x: (x - 1e-200) * 1e250, 0.0, 1.0),
])
def test_brentq_against_scipy(fn, a, b):
    from scipy.optimize import brentq as scipy_brentq

    ours = brentq(fn, a, b, xtol=1e-300, rtol=1e-15)
    theirs = scipy_brentq(fn, a, b, xtol=1e-300, rtol=1e-15)
    assert ours == pytest.approx(theirs, rel=4e-15)


def test_brentq_without_a_sign_change_is_a_one_line_error():
    with pytest.raises(rc.InvalidParameterError, match="no sign change"):
        brentq(lambda x: x * x + 1, -1.0, 1.0)


@pytest.mark.parametrize("eps", [1e-300, 1e-12, 0.01, 0.1, 0.5, 0.9, 1 - 1e-9])
def test_measure_factors_against_scipy(eps):
    from scipy.special import ndtri

    z = -float(ndtri(eps))
    assert rc.measure_factor("var", eps) == pytest.approx(z, rel=1e-14, abs=1e-15)
    assert rc.measure_factor("cvar", eps) == pytest.approx(math.exp(-z * z / 2) / math.sqrt(2 * math.pi) / eps,
                                                           rel=1e-13)


# --- graphs: vectorised families, components, memory ------------------------------------------------

def _naive_family(kind: str, n: int, p: int = 0) -> list[tuple[int, int]]:
    if kind == "complete":
        return [(u, v) for u in range(n) for v in range(u + 1, n)]
    if kind == "path":
        return [(u, u + 1) for u in range(n - 1)]
    if kind == "cycle":
        return sorted({(min(u, (u + 1) % n), max(u, (u + 1) % n)) for u in range(n)})
    if kind == "pcycle":
        return sorted({(min(u, (u + k) % n), max(u, (u + k) % n)) for u in range(n) for k in range(1, p // 2 + 1)})
    return [(u, v) for u in range(n) for v in range(u + 1, min(n, u + p + 1))]


@pytest.mark.parametrize("spec", ["complete:2", "complete:7", "path:2", "path:9", "cycle:3", "cycle:4", "cycle:10",
                                  "pcycle:11:4", "pcycle:11:10", "pcycle:12:10", "pcycle:5:4", "band:20:3", "band:4:3"])
def test_named_families_match_their_definition(spec):
    kind, *nums = spec.split(":")
    g = rc.graph_from_spec(spec, weight=2.5)
    assert [tuple(e) for e in g.edges.tolist()] == _naive_family(kind, int(nums[0]), *(int(x) for x in nums[1:]))
    assert np.all(g.weights == 2.5) and g.n == int(nums[0])


def test_components_against_scipy():
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    rng = np.random.default_rng(5)
    for _ in range(200):
        n = int(rng.integers(2, 80))
        pairs = {tuple(sorted(rng.choice(n, 2, replace=False).tolist())) for _ in range(int(rng.integers(1, 2 * n)))}
        g = rc.as_graph(sorted(pairs), n=n)
        adj = sp.csr_matrix((np.ones(len(g.weights)), (g.edges[:, 0], g.edges[:, 1])), shape=(n, n))
        assert np.array_equal(g.components(), connected_components(adj, directed=False)[1])
        np.testing.assert_array_equal(g.laplacian(), g.laplacian_sparse().toarray())


def test_memory_limit_and_messages(monkeypatch):
    monkeypatch.setenv("NETDESIGN_MEMORY_LIMIT", "1e6")
    assert memory_limit() == 1e6 and format_bytes(3.2e11) == "320 GB" and format_bytes(999) == "999 B"
    with pytest.raises(rc.InvalidParameterError, match=r"needs about 2 MB of memory; the limit is 1 MB"):
        check_memory("x", 2e6)
    with pytest.raises(rc.InvalidParameterError, match=r"dense 300 x 300 eigendecomposition\) needs about 2.88 MB"):
        rc.steady_state("path:300")
    with pytest.raises(rc.InvalidParameterError, match=r"complete:1000000000.*limit is 1 MB"):
        rc.graph_from_spec("complete:1000000000")
    monkeypatch.delenv("NETDESIGN_MEMORY_LIMIT")
    assert memory_limit() > 1e8  # half the available memory of any machine that runs the suite


# --- stability before the dense eigendecomposition ---------------------------------------------------

@pytest.fixture
def no_dense_eigh(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("the dense eigendecomposition ran")
    monkeypatch.setattr(np.linalg, "eigh", refuse)


@pytest.mark.parametrize(("spec", "weight", "lam_n"), [
    ("complete:200", 1.0, 200.0),  # lambda_n = n w, closed form
    ("cycle:100", 50.0, 200.0),  # 2 w (1 - cos(pi)) for even n
    ("path:80", 60.0, 120 * (1 - math.cos(math.pi * 79 / 80))),  # 2 w (1 - cos(pi (n-1)/n))
])
def test_unstable_found_before_the_eigendecomposition(no_dense_eigh, spec, weight, lam_n):
    report = rc.assess_risk(rc.graph_from_spec(spec, weight=weight))
    n = report.eigenvalues.size
    assert not report.stable and report.eigenvalues[-1] == pytest.approx(lam_n, rel=1e-10)
    assert report.stability_message == (f"lambda_{n} = {report.eigenvalues[-1]:.6g} is at or above the stability "
                                        f"ceiling {report.stability_ceiling:.6g}")
    assert np.all(np.isinf(report.sigma)) and np.isnan(report.eigenvalues[1:-1]).all()
    d = report.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["eigenvalues"][0] == 0.0 and d["eigenvalues"][1] is None and d["eigenvalues"][-1] == pytest.approx(lam_n)
    assert report.steady.covariance().shape == (n - 1, n - 1)


def test_a_stable_network_above_the_gershgorin_bound_still_gets_the_exact_answer():
    """A star with w = 1.5 on 100 vehicles: 2 max degree = 297 > ceiling 156.9 > lambda_n = 150 (= n w)."""
    star = rc.as_graph([(0, k, 1.5) for k in range(1, 100)], n=100)
    report = rc.assess_risk(star)
    assert report.stable and report.eigenvalues[-1] == pytest.approx(150.0, rel=1e-12)
    assert report.eigenvalues[1] == pytest.approx(1.5, rel=1e-10)  # the star's other eigenvalue is w


@pytest.mark.slow
def test_cli_complete_3000_is_reported_unstable_quickly(capsys):
    from netdesign.cli import main

    assert main(["risk", "--graph", "complete:3000", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert not d["stable"] and d["eigenvalues"][-1] == pytest.approx(3000.0, rel=1e-10)
    assert "lambda_3000 = 3000 is at or above the stability ceiling 156.867" in d["stability_message"]


# --- infinite risk explained -----------------------------------------------------------------------

def test_infinite_risk_note_names_the_spacing_that_makes_it_finite():
    base = rc.assess_risk("path:6", d=0.05)
    sigma = max(p.sigma for p in base.pairs)
    k = rc.measure_factor("evar", 0.1)
    assert all(p.note.startswith(rc.INFINITE_RISK) for p in base.pairs if math.isinf(p.evar))
    worst = next(p for p in base.pairs if p.sigma == sigma)
    assert f"{k * sigma:.4g} (EVaR)" in worst.note and "d = 0.05" in worst.note
    # the claim is right: just above k sigma_max every EVaR is finite, just below the worst one is not
    assert all(math.isfinite(p.evar) for p in rc.assess_risk("path:6", d=k * sigma * (1 + 1e-9)).pairs)
    assert math.isinf(rc.assess_risk("path:6", d=k * sigma * (1 - 1e-9)).worst("evar"))
    assert all(p.note == "" for p in rc.assess_risk("complete:6").pairs)  # finite risks carry no note


def test_design_with_infinite_risk_says_why(capsys):
    from netdesign.cli import main

    code = main(["design", "--objective", "lambda2", "--candidates", "band:20:3", "--budget", "40"])
    out = capsys.readouterr().out
    assert code == 0 and "status: optimal" in out
    line = next(x for x in out.splitlines() if x.startswith("infinite risk for 19 of 19 pairs"))
    assert "too large for the spacing d = 1.01" in line and "(EVaR)" in line and "a larger budget" in line


# --- start-up ----------------------------------------------------------------------------------

_HEAVY = ("cvxpy", "matplotlib", "scipy.sparse", "scipy.linalg", "scipy.optimize", "scipy.stats", "scipy.special", "networkx", "dask", "pandas",
          "risk_core.simulation")


@pytest.mark.parametrize("argv", [["stability"], ["risk"], ["problems"]])
def test_light_commands_import_nothing_heavy(argv):
    code = ("import sys\nfrom netdesign.cli import main\nrc = main(sys.argv[1:])\n"
            f"print(sorted(m for m in {_HEAVY!r} if m in sys.modules), file=sys.stderr)\nsys.exit(rc)\n")
    proc = subprocess.run([sys.executable, "-c", code, *argv], check=False, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stderr.strip().splitlines()[-1] == "[]", proc.stderr


def test_design_without_a_figure_does_not_load_matplotlib():
    """``netdesign design`` (the quick start's main job) imported matplotlib for its ``--plot`` option even when
    no figure was asked for (0.45-0.55 s of a 3 s run on a quiet machine)."""
    code = ("import sys\nfrom netdesign.cli import main\nrc = main(sys.argv[1:])\n"
            "print('matplotlib' in sys.modules, file=sys.stderr)\nsys.exit(rc)\n")
    argv = ["design", "--objective", "lambda2", "--candidates", "path:4", "--budget", "3"]
    proc = subprocess.run([sys.executable, "-c", code, *argv], check=False, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stderr.strip().splitlines()[-1] == "False", proc.stderr


def test_lazy_public_names():
    import netdesign

    assert netdesign.__all__ == sorted(netdesign._LAZY) and set(dir(netdesign)) >= set(netdesign.__all__)
    for name in netdesign.__all__:
        assert getattr(netdesign, name) is not None
    with pytest.raises(AttributeError):
        netdesign.no_such_name  # noqa: B018
    for name in rc.__all__:
        assert getattr(rc, name) is not None
    assert callable(rc.delay_integral)  # not shadowed by the submodule of the same name


def test_csv_fast_path_matches_the_row_by_row_reader(tmp_path):
    """Clean edge lists are parsed with numpy; the result is the graph the validated row loop builds."""
    from risk_core.graphs import _from_edges

    rng = np.random.default_rng(11)
    for trial in range(20):
        n = int(rng.integers(2, 40))
        pairs = sorted({tuple(sorted(rng.choice(n, 2, replace=False).tolist())) for _ in range(int(rng.integers(1, 3 * n)))})
        weights = rng.choice([0.0, 0.5, 1.0, 2.25, 1e-3], size=len(pairs))
        lines = ["# comment", " u , v , weight "] + [f"{u}, {v},{float(w)!r}" for (u, v), w in zip(pairs, weights)]
        path = tmp_path / f"g{trial}.csv"
        path.write_text("\n".join(lines) + "\n")
        fast = rc.read_edge_csv(path)
        slow = _from_edges(max(2, max(max(p) for p in pairs) + 1), [(u, v, float(w)) for (u, v), w in zip(pairs, weights)])
        assert fast.n == slow.n
        np.testing.assert_array_equal(fast.edges, slow.edges)
        np.testing.assert_array_equal(fast.weights, slow.weights)
        assert rc.read_edge_csv(path, n=fast.n + 3).n == fast.n + 3


@pytest.mark.parametrize(("row", "message"), [("0,1,1\n1,0,2", "duplicate edge"), ("0,1.5,1", "nodes must be integers"),
                                              ("0,1,-1", "weight"), ("0,1,inf", "weight"), ("0,1", "3 fields")])
def test_csv_errors_still_name_the_line(tmp_path, row, message):
    path = tmp_path / "bad.csv"
    path.write_text("u,v,weight\n2,3,1\n" + row + "\n")
    with pytest.raises(rc.ProblemFileError, match=f"line [34]: .*{message}"):
        rc.read_edge_csv(path)
