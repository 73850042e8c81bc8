"""Budget comparison: one compiled problem, closed-form rows, risk columns, plot and progress."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import risk_core as rc
from netdesign import compare_budgets, make_spec
from netdesign.design.sdp import MaxLambda2Program

PARAMS = rc.PlatoonParameters()


def test_complete_rows_closed_form_and_risk_columns():
    n = 6
    budgets = [40.0, 5.0, 10.0, 10.0, 20.0]
    cmp = compare_budgets(f"complete:{n}", budgets, spacing_target=0.2)
    assert [r.budget for r in cmp.rows] == [5.0, 10.0, 20.0, 40.0]  # sorted, de-duplicated
    k = math.sqrt(-2 * math.log(PARAMS.eps))
    for row, result in zip(cmp.rows, cmp.results):
        assert row.status == "optimal"
        np.testing.assert_allclose(row.lambda2, 2 * row.budget / (n - 1), rtol=1e-4, atol=0)
        np.testing.assert_allclose(row.lambda_max, row.lambda2, rtol=1e-4, atol=0)  # uniform: one eigenvalue
        assert row.edges_used == n * (n - 1) // 2
        # risk columns, recomputed from the designed graph
        report = rc.assess_risk(rc.graph_from_spec(f"complete:{n}", weight=row.budget / 15), PARAMS)
        np.testing.assert_allclose(row.worst_evar, report.worst("evar"), rtol=1e-3, atol=1e-9)
        np.testing.assert_allclose(row.evar_upper, report.bounds.upper, rtol=1e-3, atol=1e-9)
        np.testing.assert_allclose(row.evar_lower, report.bounds.lower, rtol=1e-3, atol=1e-9)
        # certified minimal spacing: d (delta + c - 1) = (delta + c) k sigma_max
        sigma_max = float(np.max(result.risk.sigma))
        expected_d = (0.2 + PARAMS.c) * k * sigma_max / (0.2 + PARAMS.c - 1)
        np.testing.assert_allclose(row.d_min, expected_d, rtol=1e-12, atol=0)
        assert row.lambda2_upper_bound >= row.lambda2
    # more budget, less risk
    assert all(a.worst_evar >= b.worst_evar for a, b in zip(cmp.rows, cmp.rows[1:]))
    assert all(a.d_min > b.d_min for a, b in zip(cmp.rows, cmp.rows[1:]))


def test_compiles_once(monkeypatch):
    built = []
    original = MaxLambda2Program.__init__

    def counting(self, spec):
        built.append(spec)
        original(self, spec)

    monkeypatch.setattr(MaxLambda2Program, "__init__", counting)
    cmp = compare_budgets("band:8:2", [4.0, 8.0, 16.0])
    assert len(built) == 1
    assert all(r.status == "optimal" for r in cmp.rows)
    assert [r.lambda2 for r in cmp.rows] == sorted(r.lambda2 for r in cmp.rows)


def test_resolve_matches_fresh_solves_and_ceiling_saturates():
    spec = make_spec("pcycle:8:4", ceiling=30.0)
    cmp = compare_budgets(None, [10.0, 40.0, 400.0], spec=spec, solver="scs")
    fresh = [compare_budgets("pcycle:8:4", [b], ceiling=30.0, solver="clarabel").rows[0] for b in (10.0, 40.0, 400.0)]
    np.testing.assert_allclose([r.lambda2 for r in cmp.rows], [r.lambda2 for r in fresh], rtol=1e-4, atol=0)
    assert cmp.rows[-1].lambda_max <= 30.0 * (1 + 1e-12)
    np.testing.assert_allclose(cmp.rows[-1].lambda_max, 30.0, rtol=1e-6, atol=0)


def test_plot_json_and_progress(tmp_path, capsys):
    cmp = compare_budgets("complete:5", [2.0, 8.0, 40.0], progress=True)
    err = capsys.readouterr().err
    assert err.count("\n") == 3 and "[3/3] budget 40" in err
    path = cmp.plot(tmp_path / "sub" / "budgets.png")
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    d = json.loads(json.dumps(cmp.to_dict(), allow_nan=False))
    assert [r["budget"] for r in d["rows"]] == [2.0, 8.0, 40.0]
    assert set(d["rows"][0]) >= {"budget", "lambda2", "lambda_max", "edges_used", "evar_upper", "evar_lower",
                                 "worst_evar", "d_min", "status"}
    compare_budgets("complete:5", [2.0], progress=False)
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("budgets, message", [
    ([], "budgets must contain at least one budget"),
    ([1.0, -2.0], r"budgets\[1\] must be positive and finite, got -2.0"),
    (3.0, "budgets must be a sequence of positive numbers"),
])
def test_invalid_budgets(budgets, message):
    with pytest.raises(rc.InvalidParameterError, match=message):
        compare_budgets("complete:5", budgets)
