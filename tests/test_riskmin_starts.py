"""The risk design's lambda_2-max start (issue 14): the loose, uncertified solve against the certified design."""

from __future__ import annotations

import numpy as np
import pytest

from netdesign import make_spec
from netdesign.design.certify import certify_design
from netdesign.design.lambda2.cleaning import _lambda_max
from netdesign.design.lambda2.designer import Designer
from netdesign.design.lambda2.sdp_sparse import SparseMaxLambda2Program
from netdesign.design.riskmin.starts import LARGE_N, lambda2_start
from netdesign.design.solvers import SolverOutput


def _feasible(spec, w, budget):
    assert w.shape == (spec.m,) and np.all(np.isfinite(w))
    assert np.all(w >= spec.lower) and np.all(w <= spec.upper)
    assert w.sum() + spec.fixed_sum <= budget * (1 + 1e-12)
    assert _lambda_max(spec, w) <= spec.ceiling * (1 + 1e-12)


# band:40:3 at budget 100 is under the ceiling; at 1e4 the ceiling LMI is added (lambda_n = C at the optimum);
# geometric candidates leave adjacent pairs unlinked (the case the start is kept for above LARGE_N vehicles)
@pytest.mark.parametrize(("cand", "budget", "tol"), [("band:40:3", 100.0, 1e-4), ("band:40:3", 1e4, 1e-4),
                                                     ("geometric:60:6:1", 300.0, 1e-3)])
def test_loose_start_against_the_certified_lambda2_design(cand, budget, tol):
    spec = make_spec(cand)
    certified = Designer(spec, progress=False).maximize(budget)
    assert certified.status == "optimal"
    w, note = lambda2_start(spec, budget, uncertified=True, tol=tol)
    assert note == ""
    _feasible(spec, w, budget)
    lam2 = certify_design(spec, w, budget=budget).lambda2  # the loose weights' own lambda_2, computed exactly
    upper = certified.certificate.lambda2_upper_bound      # the certified dual bound: no design exceeds it
    assert lam2 <= upper * (1 + 1e-9)
    assert lam2 >= certified.lambda2 * (1 - 10 * tol)
    ceiling_binds = "ceiling LMI added" in certified.attempts[0].message
    assert ceiling_binds == (budget > 1e3)
    if ceiling_binds:  # the start is on the ceiling as the optimum is, not scaled below it
        assert _lambda_max(spec, w) >= spec.ceiling * (1 - 10 * tol)


def test_uncertified_start_is_the_certified_design_where_the_ceiling_binds():
    # at Clarabel's own tolerances the single solve with the ceiling LMI is the certified design's last solve:
    # the same weights bit for bit (band:40:3 at budget 1e4: lambda_n = C at the optimum)
    spec = make_spec("band:40:3")
    certified = Designer(spec, progress=False).maximize(1e4)
    assert "ceiling LMI added" in certified.attempts[0].message
    w, note = lambda2_start(spec, 1e4, uncertified=True)
    np.testing.assert_array_equal(w, certified.weights)
    assert note == ""


def test_loose_solve_is_looser_and_tol_none_keeps_the_solver_defaults():
    # the loose tolerance is really passed on: Clarabel stops earlier, and the certified design's solve is unchanged
    spec = make_spec("band:60:4")
    iterations = {}
    for tol in (None, 1e-4):
        prog = SparseMaxLambda2Program(spec)
        a, b, cones, settings = prog._assemble(True, 1.0, 1.0, None, 100.0, spec.ceiling, spec.lower, spec.upper,
                                               False, 60.0, tol)
        assert settings.tol_gap_rel == (1e-8 if tol is None else tol) and settings.tol_feas == settings.tol_gap_rel
        status, sol, _, _ = prog._solve(np.r_[np.zeros(spec.m), -1.0], a, b, cones, settings)
        assert status == "optimal"
        iterations[tol] = sol.iterations
    assert iterations[1e-4] < iterations[None]


def test_small_start_is_the_certified_design():
    # up to LARGE_N vehicles without tol the start is the certified design, as before
    spec = make_spec("band:40:3")
    assert spec.n <= LARGE_N
    w, note = lambda2_start(spec, 100.0)
    np.testing.assert_array_equal(w, Designer(spec, progress=False).maximize(100.0).weights)
    assert note == ""


def test_failed_loose_solve_falls_back_to_the_certified_design(monkeypatch):
    spec = make_spec("band:40:3")

    def failed(self, budget, **kwargs):
        if not kwargs.get("with_ceiling"):
            return original(self, budget, **kwargs)
        return SolverOutput("clarabel", "time_limit", None, None, None, 1.0, "")

    original = SparseMaxLambda2Program.solve
    monkeypatch.setattr(SparseMaxLambda2Program, "solve", failed)
    w, note = lambda2_start(spec, 100.0, uncertified=True)
    assert "uncertified lambda_2 SDP: time_limit" in note and note.endswith("certified design used")
    np.testing.assert_allclose(w, Designer(spec, progress=False).maximize(100.0).weights)
