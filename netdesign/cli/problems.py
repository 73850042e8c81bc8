"""``netdesign problems``: the canned problems, one line each."""

from __future__ import annotations

import argparse

from netdesign.cli.common import _emit
from netdesign.problems import available_problems, load_problem

__all__ = ["cmd_problems", "problem_rows", "register"]


def problem_rows() -> list[dict]:
    """One dict per canned problem: the name to load it by, its title, what it holds and a one-line description."""
    rows = []
    for name in available_problems():
        prob = load_problem(name)
        first = " ".join(prob.description.split()).split(". ")[0].rstrip(".")
        holds = [what for what, present in (("graph", prob.graph_spec is not None), ("design", bool(prob.design)))
                 if present]
        rows.append({"name": name, "title": prob.name, "has": holds, "graph": prob.graph_spec,
                     "candidates": prob.design.get("candidates"), "description": first})
    return rows


def _short(text: str, width: int = 90) -> str:
    return text if len(text) <= width else text[: width - 3].rsplit(" ", 1)[0] + " ..."


def cmd_problems(args: argparse.Namespace) -> int:
    rows = problem_rows()
    text = "\n".join([
        "canned problems (load one by name, e.g. `netdesign risk paper_case_study`; '-' and '_' both work):",
        "",
        *(f"{r['name']:<24}  {'+'.join(r['has']) or '-':<12}  {_short(r['description'])}" for r in rows),
        "",
        "'graph' problems can be assessed (risk, spacing, simulate); 'design' problems are designed (design, budgets).",
    ])
    _emit({"problems": rows}, args, text)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``problems`` to the ``netdesign`` sub-command parser."""
    p = sub.add_parser("problems", help="list the canned problems with a one-line description each")
    p.add_argument("--json", action="store_true", help="print one strict JSON object on stdout")
    p.set_defaults(func=cmd_problems)
