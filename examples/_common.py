"""Helpers shared by the example scripts: command line, headless matplotlib, house colours."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import risk_core as rc  # noqa: E402

__all__ = ["CASE", "COLORS", "GRAPH_NAMES", "LABELS", "example_parser", "integer_ticks", "paper_graph", "plt", "save",
           "set_style"]

CASE = rc.PlatoonParameters()  # the paper's case study (Section VI)
COLORS = {"var": "#0072BD", "cvar": "#D95319", "evar": "#77AC30"}  # the paper's Fig. 3 colours
LABELS = {"var": "VaR", "cvar": "CVaR", "evar": "EVaR"}
GRAPH_NAMES = {10: "complete graph", 8: "8-cycle", 6: "6-cycle", 4: "4-cycle", 2: "2-cycle (ring)"}


def example_parser(doc: str | None) -> argparse.ArgumentParser:
    """``--out DIR`` (default ./figures) and ``--quick`` (small settings, for tests).

    ``doc`` is the script's ``__doc__``; its first line (the title) describes the script. The
    gallery runs the scripts without their docstring, so ``doc`` may be empty.

    Two environment variables change the defaults, for runs without a command line (the
    documentation's gallery runs every script this way): ``NETDESIGN_EXAMPLES_OUT=DIR`` the
    output directory, ``NETDESIGN_EXAMPLES_QUICK=1`` the small settings of ``--quick``.
    """
    lines = (doc or "").strip().splitlines()
    p = argparse.ArgumentParser(description=lines[0] if lines else None)
    out = Path(os.environ.get("NETDESIGN_EXAMPLES_OUT") or "figures")
    p.add_argument("--out", type=Path, default=out, help=f"directory for the PNG files (default {out})")
    p.add_argument("--quick", action="store_true", default=os.environ.get("NETDESIGN_EXAMPLES_QUICK") == "1",
                   help="small settings (coarser grids, fewer paths) for tests")
    return p


def paper_graph(p: int, *, random_weights: bool = False, n: int = 11, seed: int = 0) -> rc.PlatoonGraph:
    """The paper's p-cycle on n vehicles (``pcycle:n:p``; p = n-1 is complete), optionally with weights U[0.8, 1.2]."""
    g = rc.graph_from_spec(f"pcycle:{n}:{p}")
    return rc.with_random_weights(g, 0.8, 1.2, seed=seed) if random_weights else g


def set_style() -> None:
    """Paper-sized fonts and light grids."""
    plt.rcParams.update({"font.size": 9, "axes.titlesize": 9, "axes.labelsize": 9, "legend.fontsize": 8,
                         "xtick.labelsize": 8, "ytick.labelsize": 8, "axes.grid": True, "grid.alpha": 0.3,
                         "figure.dpi": 100, "savefig.dpi": 200, "savefig.bbox": "tight"})


#: Axis labels that count things (pairs, vehicles, eigenvalue indices): their ticks are integers.
COUNTED = ("pair", "vehicle", "index")


def integer_ticks(fig: plt.Figure) -> None:
    """Integer ticks on every axis labelled by :data:`COUNTED` (no 2.5 or 7.5 on a pair axis)."""
    from matplotlib.ticker import MaxNLocator

    for ax in fig.axes:
        for axis, label in ((ax.xaxis, ax.get_xlabel()), (ax.yaxis, ax.get_ylabel())):
            shown = len(axis.get_majorticklocs()) > 0  # an arc diagram labels its vehicles without ticks
            if shown and label.strip().lower().startswith(COUNTED) and axis.get_scale() == "linear":
                axis.set_major_locator(MaxNLocator(integer=True))


def save(fig: plt.Figure, out: Path, name: str, *, dpi: float | None = None, summary: str = "") -> Path:
    """Write ``out/name`` (creating ``out``), close the figure and print ``wrote PATH[; summary]``."""
    integer_ticks(fig)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / name
    fig.savefig(path, **({} if dpi is None else {"dpi": dpi}))  # default: rcParams["savefig.dpi"]
    plt.close(fig)
    print(f"wrote {path}" + (f"; {summary}" if summary else ""))
    return path
