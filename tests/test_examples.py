"""Every example script runs headless with small settings and writes non-trivial PNGs.

Scripts are found by globbing ``examples/*.py`` (files starting with ``_`` are helpers);
``--quick`` is passed to the scripts that offer it.
"""

from __future__ import annotations

import importlib.util
import math
import os
import subprocess
import sys
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

import risk_core as rc

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
# the two design-layer examples have their own, more specific test (tests/test_examples_design.py)
DEDICATED = {"risk_vs_budget.py", "designed_network.py"}
SCRIPTS = sorted(p for p in EXAMPLES.glob("*.py") if not p.name.startswith("_") and p.name not in DEDICATED)


def test_there_are_examples():
    assert len(SCRIPTS) >= 6


#: Examples whose quick run takes well over 3 s on a quiet machine (pytest --durations): run in CI only.
SLOW_EXAMPLES = {"delay_integral_map", "evar_vs_eps", "evar_vs_lambda", "mc_histogram", "risk_comparison", "risk_geometry",
                 "risk_vs_delay", "weight_error_histogram"}


@pytest.mark.parametrize("script", [pytest.param(p, marks=pytest.mark.slow) if p.stem in SLOW_EXAMPLES else p
                                    for p in SCRIPTS], ids=[p.stem for p in SCRIPTS])
def test_example_writes_pngs(script, tmp_path):
    out = tmp_path / "figures"
    argv = [sys.executable, str(script), "--out", str(out)]
    if "--quick" in script.read_text(encoding="utf-8"):
        argv.append("--quick")
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    pngs = sorted(out.glob("*.png"))
    assert pngs, f"{script.name} wrote no PNG into {out}"
    for png in pngs:
        assert png.stat().st_size > 10_000, png.name
        img = mpimg.imread(png)
        assert min(img.shape[:2]) >= 200, (png.name, img.shape)
        assert float(np.std(img[..., :3])) > 0.02, f"{png.name} is (nearly) blank"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(EXAMPLES))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(EXAMPLES))
    return module


def test_evar_asymptote_reported_in_the_readme_is_where_kappa_star_is_one(case):
    """The lambda of Fig. 4(b)'s asymptote: kappa* = 1 there, by risk_core.spectral_bounds, and close to the
    delay-free estimate sqrt(2 g^2 / beta) / d_eps (delay correction O(lambda tau) = 4e-2 here)."""
    mod = _load("evar_vs_lambda")
    low, high = mod.kappa_crossings(1.0)
    for lam in (low, high):
        b = rc.spectral_bounds(np.array([0.0, lam, lam]), **case)
        assert b.kappa_upper == pytest.approx(1.0, rel=1e-9)
    d_eps = case["d"] / math.sqrt(-math.log(case["eps"]))
    assert low == pytest.approx(math.sqrt(2 * case["g"] ** 2 / case["beta"]) / d_eps, rel=5e-3)
    assert not 2.0 < low < 3.0  # the paper's "approximately 2.5" does not follow from Theorem 2
    assert rc.monotone_ceiling(case["beta"], case["tau"]) < high < rc.stability_ceiling(case["beta"], case["tau"])
    # where EVaR is zero: kappa* = c / (c - 1), and E(lambda) = 0 between the two crossings
    z_low, z_high = mod.kappa_crossings(case["c"] / (case["c"] - 1))
    assert low < z_low < z_high < high
    mid = rc.spectral_bounds(np.array([0.0, math.sqrt(z_low * z_high)]), **case)
    assert mid.upper == 0.0


def test_paper_asymptote_matches_a_missing_factor_two(case):
    """The paper's ~2.5 is where kappa* = 1 if sigma^2 = c1 f (one mode, without sum_k (e_j^T q_k)^2 = 2)."""
    mod = _load("evar_vs_lambda")
    lam, _ = mod.kappa_crossings(1 / math.sqrt(2))
    c1 = rc.variance_constant(tau=case["tau"], g=case["g"])
    sigma_one_mode = math.sqrt(c1 * rc.delay_integral(lam * case["tau"], case["beta"] * case["tau"]))
    assert rc.threshold("evar", sigma_one_mode, d=case["d"], eps=case["eps"]) == pytest.approx(0.0, abs=1e-9)
    d_eps = case["d"] / math.sqrt(-math.log(case["eps"]))
    assert lam == pytest.approx(math.sqrt(case["g"] ** 2 / case["beta"]) / d_eps, rel=5e-3)
