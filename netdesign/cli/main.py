"""Entry point of the ``netdesign`` command line: the parser and the exit-status contract.

Exit status: 0 success; 1 an infeasible design problem or a failed solve;
2 invalid input (one line on stderr containing ``error``). Never a traceback.
Each sub-command lives in a module of its own that registers its parser here.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
from collections.abc import Sequence

import risk_core as rc
from netdesign.cli.common import _Parser, check_outputs, json_stdout
from netdesign.exceptions import InfeasibleDesignError, SolverFailedError

__all__ = ["build_parser", "main"]

_COMMANDS = ("risk", "design", "budgets", "simulate", "study", "problems")  # modules of netdesign.cli, in --help order
_ALSO = {"spacing": "risk", "stability": "risk"}  # sub-commands registered by a module of another name


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The argument parser; each sub-command module registers its parsers.

    Given ``argv`` whose first word is a known sub-command, only the module of that sub-command is
    imported (start-up time: the simulator and the plots are not loaded for ``netdesign risk``).
    """
    parser = _Parser(prog="netdesign", description="Collision risk and network design for delayed stochastic platoons.")
    parser.add_argument("--version", action=_VersionAction, nargs=0,
                        help="print the version (with a hash of the source for a development install) and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    first = argv[0] if argv else None
    wanted = _ALSO.get(first, first)
    for name in (wanted,) if wanted in _COMMANDS else _COMMANDS:
        importlib.import_module(f"netdesign.cli.{name}").register(sub)
    return parser


class _VersionAction(argparse.Action):
    """``--version``: the version is computed only when asked (the source hash reads every module)."""

    def __call__(self, parser, namespace, values, option_string=None):
        from netdesign.study.grid import code_version

        sys.stdout.write(f"netdesign {code_version()}\n")
        parser.exit()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``netdesign`` console script.

    Under ``--json`` file descriptor 1 is redirected to stderr for the whole command, so that solver
    output written by C code cannot corrupt the JSON object (see :func:`netdesign.cli.common.json_stdout`).
    An unexpected exception is reported in one line as an internal error (exit 1); set
    ``NETDESIGN_DEBUG=1`` to see its traceback.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = None
    try:
        args = parser.parse_args(argv)
        if sys.stdout is None:  # fd 1 closed (`netdesign risk >&-`): refuse before the work, not after it
            raise rc.InvalidParameterError("standard output is closed: nowhere to write the report; "
                                           "redirect it to a file or /dev/null instead of closing it")
        check_outputs(args)  # every output path, before any work
        with json_stdout(args):
            return int(args.func(args))
    except InfeasibleDesignError as exc:
        sys.stderr.write(f"netdesign: infeasible: {exc}\n")
        _json_status(args, "infeasible", exc)
        return 1
    except SolverFailedError as exc:
        sys.stderr.write(f"netdesign: solver error: {exc}\n")
        _json_status(args, "solver_error", exc)
        return 1
    except rc.NetdesignError as exc:
        sys.stderr.write(f"netdesign: error: {_one_line(exc)}\n")
        return 2
    except MemoryError:
        sys.stderr.write("netdesign: error: out of memory; try a smaller network or set NETDESIGN_MEMORY_LIMIT\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("netdesign: error: interrupted\n")
        return 130
    except BrokenPipeError:
        return 0
    except (SystemExit, GeneratorExit):
        raise
    except BaseException as exc:  # a bug (or a solver's Rust panic, a BaseException): one line, unless debugging
        if os.environ.get("NETDESIGN_DEBUG"):
            raise
        sys.stderr.write(f"netdesign: internal error: {type(exc).__name__}: {_one_line(exc)} "
                         "(please report it with the command line; NETDESIGN_DEBUG=1 shows the traceback)\n")
        return 1


def _json_status(args: argparse.Namespace | None, status: str, exc: BaseException) -> None:
    """Under ``--json``, an infeasible problem or a failed solve is still one JSON object on stdout.

    Infeasibility is an answer (exit 1), not bad input (exit 2, stdout empty): before, ``--json`` printed
    nothing, and a script reading one object from stdout failed on the empty text.
    """
    if not getattr(args, "json", False) or sys.stdout is None:
        return
    try:
        sys.stdout.write(json.dumps({"status": status, "error": _one_line(exc)}) + "\n")
        sys.stdout.flush()
    except OSError:  # a closed or full stdout: the stderr line above has said it all
        pass


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
