"""The CLI reference, generated at build time from the argparse parsers of :mod:`netdesign.cli`.

``.. netdesign-cli::`` imports :func:`netdesign.cli.build_parser` (which registers every
sub-command), walks the parser and renders one section per sub-command: its help, its usage
line as argparse prints it, and every positional argument and option with its metavar,
choices, default and help. Nothing is written by hand, so the reference cannot drift from the
parser.

:func:`walk` is also what ``tests/test_docs.py`` uses to check that the reference covers every
option of every sub-command and that the command lines written in the docs parse.
"""

from __future__ import annotations

import argparse
import os
import re
from dataclasses import dataclass, field

__all__ = ["Command", "Option", "commands", "render", "setup", "walk"]


@dataclass(frozen=True)
class Option:
    """One argument of a sub-command: ``flags`` is empty for a positional argument."""

    flags: tuple[str, ...]
    dest: str
    metavar: str
    help: str
    choices: tuple[str, ...] = ()
    default: object = None
    required: bool = False
    group: str = ""  # "one of: ..." for a member of a mutually exclusive group


@dataclass(frozen=True)
class Command:
    """One sub-command: ``netdesign NAME``."""

    name: str
    help: str
    description: str
    usage: str
    options: tuple[Option, ...] = field(default=())


def _metavar(action: argparse.Action) -> str:
    if action.nargs == 0:
        return ""
    if action.metavar is not None:
        return str(action.metavar) if not isinstance(action.metavar, tuple) else " ".join(action.metavar)
    if action.choices is not None:
        return "{" + ",".join(str(c) for c in action.choices) + "}"
    return action.dest.upper() if action.option_strings else action.dest


def _help(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    if not action.help or action.help == argparse.SUPPRESS:
        return ""
    return parser._get_formatter()._expand_help(action)


def _groups(parser: argparse.ArgumentParser) -> dict[int, str]:
    out: dict[int, str] = {}
    for group in parser._mutually_exclusive_groups:
        flags = [a.option_strings[0] for a in group._group_actions if a.option_strings]
        for action in group._group_actions:
            out[id(action)] = "one of " + ", ".join(flags)
    return out


def _subcommands(parser: argparse.ArgumentParser) -> tuple[argparse._SubParsersAction, dict[str, str]]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help or "" for a in action._choices_actions}
            return action, helps
    raise ValueError(f"parser {parser.prog!r} has no sub-commands")


def walk(parser: argparse.ArgumentParser | None = None) -> list[Command]:
    """Every sub-command of ``parser`` (default: the full ``netdesign`` parser) with its options."""
    if parser is None:
        from netdesign.cli import build_parser

        parser = build_parser()
    action, helps = _subcommands(parser)
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100"  # argparse wraps the usage line to the terminal width
    try:
        out = []
        for name, sub in action.choices.items():
            groups = _groups(sub)
            options = tuple(
                Option(flags=tuple(a.option_strings), dest=a.dest, metavar=_metavar(a), help=_help(sub, a),
                       choices=tuple(str(c) for c in a.choices) if a.choices is not None else (),
                       default=None if a.default in (None, argparse.SUPPRESS, False) else a.default,
                       required=bool(a.required), group=groups.get(id(a), ""))
                for a in sub._actions)
            out.append(Command(name=name, help=helps.get(name, ""), description=sub.description or "",
                               usage=sub.format_usage().strip(), options=options))
        return out
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old


def commands() -> dict[str, Command]:
    """:func:`walk` of the ``netdesign`` parser, by sub-command name."""
    return {c.name: c for c in walk()}


_SPECIAL = re.compile(r"([\\`*_|\[\]<>:])")


def _text(text: str) -> str:
    """Plain text as reStructuredText: every markup character escaped, whitespace collapsed."""
    return _SPECIAL.sub(r"\\\1", " ".join(text.split()))


def _literal(text: str) -> str:
    return "``" + text.replace("``", "` `") + "``"


def _option_rst(option: Option) -> list[str]:
    name = ", ".join(f"{f} {option.metavar}".strip() for f in option.flags) if option.flags else option.metavar
    notes = []
    if option.required:
        notes.append("required")
    if option.group:
        notes.append(option.group)
    if option.choices and "{" not in option.metavar:
        notes.append("choices: " + ", ".join(option.choices))
    if option.default is not None and not isinstance(option.default, (list, tuple, dict)):
        notes.append(f"default: {option.default}")
    body = _text(option.help) if option.help else "(no help text)"
    if notes:
        body += " *(" + _text("; ".join(notes)) + ")*"
    return [_literal(name), "   " + body, ""]


def render(command_list: list[Command] | None = None) -> str:
    """The reference as reStructuredText: one section per sub-command."""
    out: list[str] = []
    for command in command_list if command_list is not None else walk():
        title = f"netdesign {command.name}"
        out += [f".. _cli-{command.name}:", "", title, "-" * len(title), ""]
        if command.help:
            out += [_text(command.help[0].upper() + command.help[1:]) + ".", ""]
        if command.description and command.description != command.help:
            out += [_text(command.description), ""]
        out += [".. code-block:: text", ""] + ["   " + line for line in command.usage.splitlines()] + [""]
        positionals = [o for o in command.options if not o.flags]
        flags = [o for o in command.options if o.flags]
        if positionals:
            out += ["**Positional arguments**", ""]
            for option in positionals:
                out += _option_rst(option)
        if flags:
            out += ["**Options**", ""]
            for option in flags:
                out += _option_rst(option)
    return "\n".join(out) + "\n"


def setup(app):  # pragma: no cover - exercised by the Sphinx build
    from docutils.parsers.rst import Directive
    from docutils.statemachine import StringList
    from sphinx.util.nodes import nested_parse_with_titles
    from docutils import nodes

    class NetdesignCli(Directive):
        """``.. netdesign-cli::``: the generated reference of every sub-command."""

        has_content = False

        def run(self):
            node = nodes.section()
            node.document = self.state.document
            nested_parse_with_titles(self.state, StringList(render().splitlines(), source="netdesign.cli"), node)
            return node.children

    app.add_directive("netdesign-cli", NetdesignCli)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
