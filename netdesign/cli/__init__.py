"""The ``netdesign`` command line: a thin layer over library calls (see :mod:`netdesign.cli.main`)."""

from netdesign.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
