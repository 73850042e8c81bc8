"""Saving figures headless, and turning results into the plain data the figures take."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def _save(fig: Figure, path: str | Path) -> Path:
    out = Path(path)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(out, format="png", dpi=120)
    return out


def _plain(data: object) -> Mapping:
    """The JSON-ready dict of a result (its ``to_dict()``), or ``data`` itself when it is one."""
    return data.to_dict() if hasattr(data, "to_dict") else data
