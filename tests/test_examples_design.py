"""The design-layer examples run headless with small settings and write labelled PNGs."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.parametrize("script, png", [("risk_vs_budget.py", "risk_vs_budget.png"),
                                         ("designed_network.py", "designed_network.png")])
@pytest.mark.slow
def test_example_runs_quick(tmp_path, script, png):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, str(EXAMPLES / script), "--quick", "--out", str(tmp_path / "figs")],
                          capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "figs" / png
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    assert proc.stdout.startswith(f"wrote {out}")
    if script == "designed_network.py":  # the certified optimum beats uniform weights of the same budget
        text = proc.stdout.split("designed lambda_2 = ")[1].split(";")[0]
        designed, uniform = (float(x) for x in text.split(" vs uniform "))
        assert designed > uniform
    else:
        assert "status optimal" in proc.stdout
