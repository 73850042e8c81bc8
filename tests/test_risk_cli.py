"""The CLI contract of `netdesign risk`, `spacing` and `stability`."""

import math
import subprocess
import sys

import pytest
from helpers import run_cli, strict_json

import risk_core as rc
from netdesign.cli import main


def test_risk_json_contract(capsys):
    code, out, err = run_cli(capsys, "risk", "--json")
    assert code == 0 and err == ""
    data = strict_json(out)
    assert {"eigenvalues", "stable", "stability_ceiling", "monotone_ceiling", "pairs", "bounds"} <= data.keys()
    assert set(data["bounds"]) >= {"evar_upper", "evar_lower", "theorem_valid", "spectrum_upper", "spectrum_lower"}
    assert data["eigenvalues"] == sorted(data["eigenvalues"])
    ref = rc.assess_risk("pcycle:11:4")  # the embedded default: the paper's 4-cycle with case-study parameters
    assert [p["pair"] for p in data["pairs"]] == list(range(1, 11))
    for got, want in zip(data["pairs"], ref.pairs):
        assert {"pair", "sigma", "var", "cvar", "evar"} <= got.keys()
        assert got["evar"] == pytest.approx(want.evar, rel=1e-12)
    assert data["bounds"]["evar_upper"] == "inf"  # strings for infinity
    assert data["stability_ceiling"] == pytest.approx(rc.stability_ceiling(1 / 3, 0.01), rel=1e-12)


def test_risk_options_override(capsys, tmp_path):
    csv = tmp_path / "g.csv"
    csv.write_text("u,v,weight\n0,1,2.0\n1,2,1.0\n0,2,1.5\n")
    code, out, _ = run_cli(
        capsys, "risk", "--graph", str(csv), "--tau", "0.02", "--beta", "0.5", "--g", "2", "--d", "3",
        "--c", "1.5", "--eps", "0.05", "--json")
    assert code == 0
    data = strict_json(out)
    ref = rc.assess_risk(rc.read_edge_csv(csv), tau=0.02, beta=0.5, g=2.0, d=3.0, c=1.5, eps=0.05)
    assert [p["sigma"] for p in data["pairs"]] == pytest.approx([p.sigma for p in ref.pairs], rel=1e-12)
    code, out, _ = run_cli(capsys, "risk", "--graph", "complete:5", "--weights", "random:0.8:1.2:7", "--json")
    ref = rc.assess_risk(rc.with_random_weights(rc.graph_from_spec("complete:5"), 0.8, 1.2, seed=7))
    assert [p["evar"] for p in strict_json(out)["pairs"]] == pytest.approx([p.evar for p in ref.pairs], rel=1e-12)


def test_risk_table_is_readable(capsys):
    code, out, _ = run_cli(capsys, "risk", "--graph", "path:11")
    assert code == 0
    assert "pair" in out and "EVaR" in out and "inf" in out
    assert "Theorem 2" in out


def test_unstable_and_disconnected_are_reported(capsys):
    code, out, _ = run_cli(capsys, "risk", "--graph", "complete:4", "--weights", "100", "--json")
    data = strict_json(out)
    assert code == 0 and data["stable"] is False and all(p["evar"] == "inf" for p in data["pairs"])
    code, out, _ = run_cli(capsys, "risk", "--graph", "complete:4", "--weights", "100")
    assert "ceiling" in out


def test_spacing(capsys):
    code, out, _ = run_cli(capsys, "spacing", "--target", "0.5", "--measure", "cvar", "--json")
    data = strict_json(out)
    sigma = rc.steady_state("pcycle:11:4").sigma
    assert data["d_min"] == pytest.approx(rc.minimal_spacing(sigma, target=0.5, measure="cvar").d_min, rel=1e-12)
    assert rc.cvar(sigma, d=data["d_min"]).max() == pytest.approx(0.5, abs=1e-9)
    code, out, _ = run_cli(capsys, "spacing", "--target", "0.5")
    assert code == 0 and "d_min" in out


def test_stability(capsys):
    code, out, _ = run_cli(capsys, "stability", "--beta", "0.3333333333333333", "--tau", "0.01", "--json")
    data = strict_json(out)
    assert data["ceiling"] == pytest.approx(rc.stability_ceiling(1 / 3, 0.01), rel=1e-12)
    assert data["monotone_ceiling"] == pytest.approx(rc.monotone_ceiling(1 / 3, 0.01), rel=1e-12)
    code, out, _ = run_cli(capsys, "stability", "--beta", "200", "--tau", "0.01")
    assert code == 0 and "no Laplacian eigenvalue is stable" in out
    code, out, _ = run_cli(capsys, "stability", "--beta", "200", "--tau", "0.01", "--json")
    assert strict_json(out)["ceiling"] == 0.0


BAD = [
    (["risk", "--eps", "0"], "--eps"), (["risk", "--eps", "1.5"], "--eps"), (["risk", "--c", "0.5"], "--c"),
    (["risk", "--d", "0"], "--d"), (["risk", "--tau", "-1"], "--tau"), (["risk", "--beta", "nan"], "--beta"),
    (["risk", "--g", "inf"], "--g"), (["risk", "--d", "abc"], "--d"), (["risk", "--graph", "star:5"], "SPEC"),
    (["risk", "--graph", "pcycle:11:3"], "even"), (["risk", "--weights", "-1"], "--weights"),
    (["risk", "--weights", "random:2:1:0"], "--weights"), (["spacing", "--target", "-1"], "target"),
    (["spacing", "--target", "1", "--measure", "foo"], "measure"), (["stability", "--tau", "0"], "--tau"),
    (["risk", "no_such_problem.toml"], "cannot read"), (["nosuchcommand"], "invalid choice"), ([], "required"),
]


@pytest.mark.parametrize(("argv", "match"), BAD)
def test_invalid_input_exit_2_one_line(capsys, argv, match):
    code, _, err = run_cli(capsys, *argv)  # argparse-level errors and the library's: status 2
    assert code == 2
    assert err.count("\n") == 1 and "error" in err and match in err
    assert "Traceback" not in err


CSV_BAD = {
    "neg.csv": ("u,v,weight\n0,1,-2\n", "line 2"),
    "text.csv": ("u,v,weight\n0,1,heavy\n", "line 2"),
    "loop.csv": ("u,v,weight\n0,1,1\n2,2,1\n", "line 3: self-loop"),
    "dup.csv": ("u,v,weight\n0,1,1\n1,0,1\n", "duplicate"),
    "node.csv": ("u,v,weight\n0,-3,1\n", "outside"),
    "header.csv": ("from,to\n0,1\n", "header"),
    "binary.csv": (b"\xff\xfe\x00", "cannot read"),
}


@pytest.mark.parametrize("name", sorted(CSV_BAD))
def test_bad_csv_files_exit_2_naming_the_file(capsys, tmp_path, name):
    content, match = CSV_BAD[name]
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    code = main(["risk", "--graph", str(path)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and match in err and name in err


def test_bad_problem_file(capsys, tmp_path):
    bad = tmp_path / "p.toml"
    bad.write_text('name = "x"\n[platoon]\ntau = -1\n')
    assert main(["risk", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "p.toml" in err and "platoon.tau" in err
    bad.write_text('name = "x"\n[platoon]\ntua = 1\n')
    assert main(["risk", str(bad)]) == 2
    assert "unknown key" in capsys.readouterr().err
    bad.write_text('name = "x"\n[platoon\n')
    assert main(["risk", str(bad)]) == 2
    assert "TOML" in capsys.readouterr().err


def test_console_script_never_prints_a_traceback(tmp_path):
    for argv in (["risk", "--eps", "2"], ["risk", "--graph", str(tmp_path)]):
        proc = subprocess.run([sys.executable, "-m", "netdesign.cli", *argv], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2
        assert "Traceback" not in proc.stderr and "error" in proc.stderr and proc.stderr.count("\n") == 1
    proc = subprocess.run([sys.executable, "-m", "netdesign.cli", "risk", "--json"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and math.isfinite(strict_json(proc.stdout)["pairs"][0]["sigma"])
