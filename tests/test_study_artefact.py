"""The project as a research artefact: --version, licence, citation, and a results key that follows the code."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import pytest

from netdesign.cli.main import main
from netdesign.study import grid
from netdesign.study.spec import parse_study

ROOT = Path(__file__).resolve().parents[1]
STUDY = {"name": "key", "design": {"candidates": "complete:4", "objective": "uniform"}, "sweep": {"budget": [1.0, 2.0]}}


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def test_version_option_prints_the_code_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out.strip()
    assert out == f"netdesign {grid.code_version()}"
    assert out.startswith(f"netdesign {_pyproject()['project']['version']}")


def test_licence_is_bsd3_everywhere():
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert text.startswith("BSD 3-Clause License")
    assert "Neither the name of the copyright holder" in text  # the third clause
    assert _pyproject()["project"]["license"] == {"text": "BSD-3-Clause"}


def test_citation_names_the_software_and_the_paper():
    text = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    assert re.search(r"^cff-version: 1\.2\.0$", text, re.M)
    assert re.search(r"^version: (\S+)$", text, re.M).group(1) == _pyproject()["project"]["version"]
    assert re.search(r"^license: BSD-3-Clause$", text, re.M)
    assert "preferred-citation:" in text and "Entropic Value-at-Risk for Inter-Vehicle Collision" in text
    for name in ("Pandey", "Motee"):  # the authors of /work/shared/paper
        assert f"family-names: {name}" in text


def test_source_hash_changes_with_any_source_edit(tmp_path):
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "a.py").write_text("x = 1\n")
    (tmp_path / "pkg" / "data.toml").write_text("name = 'p'\n")
    before = grid.source_hash([tmp_path / "pkg"])
    (tmp_path / "pkg" / "notes.txt").write_text("not source\n")
    assert grid.source_hash([tmp_path / "pkg"]) == before
    (tmp_path / "pkg" / "a.py").write_text("x = 2\n")
    edited = grid.source_hash([tmp_path / "pkg"])
    (tmp_path / "pkg" / "data.toml").write_text("name = 'q'\n")
    assert len({before, edited, grid.source_hash([tmp_path / "pkg"])}) == 3


def test_development_install_keys_include_the_source_hash(monkeypatch):
    """An editable checkout (this test run) must not reuse results of other code with the same version."""
    assert grid._is_development_install()
    assert grid.code_version() == f"{grid.package_version()}+src.{grid.source_hash()}"
    keys = parse_study(STUDY).keys
    monkeypatch.setattr(grid, "source_hash", lambda roots=None: "000000000000")
    grid.code_version.cache_clear()
    try:
        edited = parse_study(STUDY)
        assert not set(edited.keys) & set(keys)
    finally:
        monkeypatch.undo()
        grid.code_version.cache_clear()
    assert parse_study(STUDY).keys == keys


def test_a_rerun_after_a_code_change_recomputes_into_the_same_directory(tmp_path, monkeypatch):
    from netdesign import run_study

    out = tmp_path / "res"
    first = run_study(STUDY, workers=1, out=out)
    lines: list[str] = []
    assert run_study(STUDY, workers=1, out=out, summary=lines.append).equals(first)
    assert "reused from earlier runs: 2" in lines  # same code: every point reused
    monkeypatch.setattr(grid, "source_hash", lambda roots=None: "000000000000")
    grid.code_version.cache_clear()
    try:
        lines.clear()
        again = run_study(STUDY, workers=1, out=out, summary=lines.append)  # same study: no --resume needed
        assert not any(line.startswith("reused") for line in lines)  # other code: computed again
        assert set(again["version"]) == {f"{grid.package_version()}+src.000000000000"}
        manifest = json.loads((out / "manifest.json").read_text())
        assert manifest["code_version"].endswith("+src.000000000000") and manifest["version"] == grid.package_version()
    finally:
        monkeypatch.undo()
        grid.code_version.cache_clear()


def test_every_package_folder_is_installed():
    """``pip install .`` (not editable) installs only the packages pyproject.toml lists; a missing one
    (``netdesign.design.resilient`` was) breaks ``--resilient`` with ModuleNotFoundError after a normal install."""
    config = _pyproject()["tool"]["setuptools"]
    listed = set(config["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for top in ("risk_core", "netdesign")
             for p in (ROOT / top).rglob("__init__.py")}
    found |= {"netdesign.problems"} if (ROOT / "problems" / "__init__.py").exists() else set()
    assert found <= listed, sorted(found - listed)
    assert all((ROOT / config.get("package-dir", {}).get(name, name.replace(".", "/")) / "__init__.py").exists()
               for name in listed)


def test_an_interrupted_part_write_leaves_no_temporary_file(tmp_path):
    """A study killed (SIGTERM -> KeyboardInterrupt) while a part was being written left its ``.tmp`` behind now and
    then (tests/test_study_dask.py::test_killed_study_resumes_every_row_once failed once in CI on it)."""
    from netdesign.study import store

    def interrupted(tmp):
        tmp.write_bytes(b"half")  # a half-written part, then the interrupt
        raise KeyboardInterrupt

    final = tmp_path / "part-1.parquet"
    with pytest.raises(KeyboardInterrupt):
        store._atomically(final, final.with_suffix(".tmp"), interrupted)
    assert list(tmp_path.iterdir()) == []
    store._atomically(final, final.with_suffix(".tmp"), lambda tmp: tmp.write_bytes(b"whole"))
    assert [p.name for p in tmp_path.iterdir()] == ["part-1.parquet"] and final.read_bytes() == b"whole"
