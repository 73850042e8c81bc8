"""Entry point of the ``netdesign`` command line: the parser and the exit-status contract.

Exit status: 0 success; 1 an infeasible design problem or a failed solve;
2 invalid input (one line on stderr containing ``error``). Never a traceback.
Each sub-command lives in a module of its own that registers its parser here.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import risk_core as rc
from netdesign.cli import budgets, design, risk, simulate, study
from netdesign.cli.common import _Parser
from netdesign.exceptions import InfeasibleDesignError, SolverFailedError

__all__ = ["build_parser", "main"]

_COMMANDS = (risk, design, budgets, simulate, study)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (each sub-command module registers its parsers)."""
    parser = _Parser(prog="netdesign", description="Collision risk and network design for delayed stochastic platoons.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for module in _COMMANDS:
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``netdesign`` console script."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return int(args.func(args))
    except InfeasibleDesignError as exc:
        sys.stderr.write(f"netdesign: infeasible: {exc}\n")
        return 1
    except SolverFailedError as exc:
        sys.stderr.write(f"netdesign: solver error: {exc}\n")
        return 1
    except rc.NetdesignError as exc:
        sys.stderr.write(f"netdesign: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("netdesign: error: interrupted\n")
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
