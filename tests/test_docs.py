"""The documentation cannot drift from the command line.

* The CLI reference (generated at build time by ``docs/_ext/cli_reference.py``) covers every
  sub-command and every option of the real parsers; the options are read here from argparse's own
  ``--help`` text, independently of the extension's walker.
* Every ``netdesign ...`` command line written in the docs and the README names options that exist
  for its sub-command, and every complete command line in a code block parses with the real parser
  (parsing only: nothing is run).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import shlex
import sys
from pathlib import Path

import pytest

from netdesign.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))
import cli_reference  # noqa: E402

OPTION = re.compile(r"(?<![\w-])(--?[A-Za-z][\w-]*)")
PLACEHOLDER = re.compile(r"\[|\||\.\.\.|\bCOMMAND\b")  # synopsis syntax: only the option names are checked


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


SUBPARSERS = _subparsers(build_parser())


def _help_options(sub: argparse.ArgumentParser) -> set[str]:
    """Every option string as argparse's ``--help`` prints it: the invocation column of the option list."""
    listing = sub.format_help().split("\n\n", 1)[1]  # drop the usage paragraph
    found: set[str] = set()
    for line in listing.splitlines():
        if line.startswith("  -"):
            invocation = re.split(r"\s{2,}", line.strip(), maxsplit=1)[0]
            found |= set(OPTION.findall(invocation))
    return found


def test_every_sub_command_has_a_section():
    rst = cli_reference.render()
    names = [c.name for c in cli_reference.walk()]
    assert sorted(names) == sorted(SUBPARSERS)
    assert {"risk", "spacing", "stability", "design", "budgets", "simulate", "study", "problems"} <= set(names)
    for name in SUBPARSERS:
        title = f"netdesign {name}"
        assert f"\n{title}\n{'-' * len(title)}\n" in "\n" + rst, name


@pytest.mark.parametrize("name", sorted(SUBPARSERS))
def test_reference_lists_every_option(name):
    sub = SUBPARSERS[name]
    expected = _help_options(sub)
    assert expected, name
    walked = {flag for o in cli_reference.commands()[name].options for flag in o.flags}
    assert expected <= walked, sorted(expected - walked)
    section = cli_reference.render([cli_reference.commands()[name]])
    for flag in expected:
        assert f"``{flag}" in section or f", {flag}" in section, (name, flag)
    for positional in (a.dest for a in sub._actions if not a.option_strings and a.help != argparse.SUPPRESS):
        assert positional in section, (name, positional)


def test_help_parser_finds_options():
    """The independent reading of --help is not vacuous: it sees the options we know design has."""
    found = _help_options(SUBPARSERS["design"])
    assert {"--objective", "--budget", "--target-risk", "--candidates", "--tau", "--json", "--plot"} <= found
    assert "--graph" not in found  # design chooses the weights: no --graph/--weights


# ---------------------------------------------------------------- command lines in the docs

def _documents() -> list[Path]:
    files = [ROOT / "README.md", ROOT / "examples" / "GALLERY_HEADER.rst"]
    files += sorted(p for p in DOCS.rglob("*.rst")
                    if "_build" not in p.parts and "generated" not in p.parts and "auto_examples" not in p.parts)
    return [f for f in files if f.exists()]


SHELL = {"bash", "sh", "shell"}  # blocks whose lines are all commands; elsewhere a command has a "$ " prompt


def _code_lines(path: Path) -> list[tuple[int, str, bool]]:
    """Lines in code blocks (fenced in Markdown, indented after ``::`` in reST), continuations joined.

    The flag says whether the line is a command to run: it has a ``$ `` prompt, or it is in a
    bash/sh/shell block. Other lines are usage synopses or output, whose option names are still checked
    (a table that starts with ``netdesign stability`` is not a command line).
    """
    lines = path.read_text(encoding="utf-8").splitlines()
    out, inside, indent, lang = [], False, 0, ""
    for number, line in enumerate(lines, 1):
        stripped = line.strip()
        if path.suffix == ".md":
            if stripped.startswith("```"):
                inside, lang = not inside, stripped[3:].strip()
                continue
        else:
            if inside and stripped and len(line) - len(line.lstrip()) <= indent:
                inside = False
            if not inside:
                m = re.match(r"\.\. (?:code-block|code)::\s*(\S*)", stripped)
                if m or (stripped.endswith("::") and not stripped.startswith(".. ")):
                    inside, indent, lang = True, len(line) - len(line.lstrip()), m.group(1) if m else "text"
                continue
        if inside:
            out.append((number, line, stripped.startswith("$ ") or lang in SHELL))
    joined: list[tuple[int, str, bool]] = []
    for number, line, command in out:
        if joined and joined[-1][1].rstrip().endswith("\\"):
            joined[-1] = (joined[-1][0], joined[-1][1].rstrip()[:-1] + " " + line.strip(), joined[-1][2])
        else:
            joined.append((number, line, command))
    return joined


def _inline_commands(path: Path) -> list[tuple[int, str]]:
    text = path.read_text(encoding="utf-8")
    pattern = r"``(netdesign [^`]+)``" if path.suffix == ".rst" else r"(?<!`)`(netdesign [^`]+)`(?!`)"
    return [(text.count("\n", 0, m.start()) + 1, m.group(1)) for m in re.finditer(pattern, text, re.S)]


def _command(line: str) -> str | None:
    """``netdesign ...`` without a prompt or a trailing comment, or None for other lines."""
    line = line.strip()
    line = line[2:] if line.startswith("$ ") else line
    if not re.match(r"netdesign (?:[a-z][a-z-]*|[A-Z]+|--?[a-z][a-z-]*)(?:\s|$)", line):
        return None  # also output lines ("netdesign risk: error: ...", "netdesign 0.1.0+src...")
    return re.sub(r"\s+#.*$", "", " ".join(line.split()))


def _command_lines() -> list[tuple[str, str, bool]]:
    """(where, command line, complete): complete ones come from code blocks and have no synopsis syntax."""
    found = []
    for path in _documents():
        rel = path.relative_to(ROOT)
        for number, line, command in _code_lines(path):
            cmd = _command(line)
            if cmd:
                found.append((f"{rel}:{number}", cmd, command and not PLACEHOLDER.search(cmd)))
        for number, text in _inline_commands(path):
            cmd = _command(text)
            if cmd:
                found.append((f"{rel}:{number}", cmd, False))
    return found


COMMAND_LINES = _command_lines()


def test_docs_have_command_lines():
    assert len(COMMAND_LINES) >= 40
    assert sum(complete for *_, complete in COMMAND_LINES) >= 25
    where = {w.split(":")[0] for w, *_ in COMMAND_LINES}
    assert "README.md" in where and any(w.startswith("docs/guide/") for w in where)


@pytest.mark.parametrize("where, line, complete", COMMAND_LINES, ids=[w for w, *_ in COMMAND_LINES])
def test_command_line_in_the_docs_exists(where, line, complete):
    words = line.split()
    name = words[1]
    if name.isupper() or name.startswith("-"):  # "netdesign COMMAND [options]", "netdesign --help"
        return
    assert name in SUBPARSERS, f"{where}: no sub-command {name!r} in {line!r}"
    options = {s for a in SUBPARSERS[name]._actions for s in a.option_strings}
    for option in OPTION.findall(line.split(" ", 2)[2] if len(words) > 2 else ""):
        if option.startswith("--"):
            assert option in options, f"{where}: {line!r}: netdesign {name} has no option {option}"
    if "[" in line:  # a usage synopsis: an option outside brackets is one the parser requires
        required = {s for a in SUBPARSERS[name]._actions if a.required for s in a.option_strings}
        depth, outside = 0, []
        for token in re.findall(r"\[|\]|--?[A-Za-z][\w-]*", line):
            depth += {"[": 1, "]": -1}.get(token, 0)
            if token.startswith("--") and depth == 0:
                outside.append(token)
        optional = [o for o in outside if o not in required]
        assert not optional, f"{where}: {line!r} writes {optional} as required; the parser has them optional"
    if complete:
        stderr = io.StringIO()
        try:
            with contextlib.redirect_stderr(stderr):
                build_parser().parse_args(shlex.split(line)[1:])
        except SystemExit as exc:
            pytest.fail(f"{where}: {line!r} does not parse (exit {exc.code}): {stderr.getvalue().strip()}")


def test_checker_catches_a_wrong_option():
    """The check above can fail: a renamed option or a missing value is caught."""
    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr), pytest.raises(SystemExit):
        build_parser().parse_args(["design", "--graph", "band:20:3"])
    with contextlib.redirect_stderr(stderr), pytest.raises(SystemExit):
        build_parser().parse_args(["spacing"])  # --target is required
    options = {s for a in SUBPARSERS["stability"]._actions for s in a.option_strings}
    assert "--candidates" not in options and {"--beta", "--tau"} <= options
    with pytest.raises(AssertionError, match="as required"):  # the README's old synopsis of stability
        test_command_line_in_the_docs_exists("x", "netdesign stability --beta B --tau T [--json]", False)
    with pytest.raises(AssertionError, match="has no option --graph"):  # design has no --graph
        test_command_line_in_the_docs_exists("x", "netdesign design --graph band:20:3", True)
    test_command_line_in_the_docs_exists("x", "netdesign spacing --target DELTA [--measure evar] [--json]", False)


def test_problems_docstring_examples_run():
    """pytest's --doctest-modules covers risk_core and netdesign (testpaths); the loader installed as
    netdesign.problems lives in problems/, so its examples are run here."""
    import doctest

    import netdesign.problems.loader as loader

    result = doctest.testmod(loader)
    assert result.attempted >= 4 and result.failed == 0, result


EXAMPLE_SCRIPTS = sorted(p for p in (ROOT / "examples").glob("*.py") if not p.name.startswith("_"))


@pytest.mark.parametrize("script", EXAMPLE_SCRIPTS, ids=[p.stem for p in EXAMPLE_SCRIPTS])
def test_example_is_gallery_compatible(script):
    """sphinx-gallery needs a reST title (a line underlined with '=') at the top of the module docstring,
    and runs the script without that docstring (``__doc__`` is empty): pass ``__doc__`` to
    ``_common.example_parser``, which takes its first line, instead of indexing it."""
    import ast

    tree = ast.parse(script.read_text(encoding="utf-8"))
    doc = ast.get_docstring(tree, clean=False) or ""
    lines = doc.splitlines()
    assert len(lines) >= 2 and lines[0].strip(), f"{script.name}: the docstring must start with a title line"
    assert set(lines[1].strip()) == {"="} and len(lines[1].strip()) >= len(lines[0].strip()), (
        f"{script.name}: underline the docstring's first line with '=' (at least as long) for the gallery")
    assert "__doc__.split" not in script.read_text(encoding="utf-8"), f"{script.name}: __doc__ is empty under the gallery"


def test_every_public_function_has_examples():
    """House style: every public function's numpydoc docstring has a seeded Examples section (run as a doctest)."""
    import inspect

    import netdesign
    import risk_core

    missing = [f"{mod.__name__}.{name}" for mod in (risk_core, netdesign) for name in mod.__all__
               if inspect.isfunction(getattr(mod, name)) and "Examples" not in (inspect.getdoc(getattr(mod, name)) or "")]
    assert not missing, missing
