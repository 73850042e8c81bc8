"""Saving figures headless, and turning results into the plain data the figures take."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def figure_formats() -> tuple[str, ...]:
    """The file extensions a figure can be written as: matplotlib's formats (``pgf`` only with its TeX system)."""
    import shutil

    import matplotlib
    from matplotlib.backend_bases import FigureCanvasBase

    formats = FigureCanvasBase.get_supported_filetypes()
    return tuple(sorted(f for f in formats if f != "pgf" or shutil.which(matplotlib.rcParams["pgf.texsystem"])))


def figure_format(path: str | Path, what: str = "path") -> str:
    """The format of a figure file from its extension (``png`` without one); an error naming the allowed ones.

    ``out.xyz`` used to receive PNG bytes; now it is refused before any work is done.

    Examples
    --------
    >>> figure_format("design.svg"), figure_format("design")
    ('svg', 'png')
    """
    from risk_core import InvalidParameterError

    suffix = Path(path).suffix.lower().lstrip(".")
    if not suffix:
        return "png"
    allowed = figure_formats()
    if suffix not in allowed:
        raise InvalidParameterError(f"{what} {str(path)!r}: cannot write a figure as '.{suffix}'; the extension "
                                    f"must be one of {', '.join('.' + f for f in allowed)}")
    return suffix


def _save(fig: Figure, path: str | Path) -> Path:
    out = Path(path)
    fmt = figure_format(out)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(out, format=fmt, dpi=120)
    return out


def _plain(data: object) -> Mapping:
    """The JSON-ready dict of a result (its ``to_dict()``), or ``data`` itself when it is one."""
    return data.to_dict() if hasattr(data, "to_dict") else data
