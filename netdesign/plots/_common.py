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


def _plain(data: object, what: str = "data") -> Mapping:
    """The JSON-ready dict of a result (its ``to_dict()``), or ``data`` itself when it is one; else an error
    naming ``what`` (``plot_budgets(5.0, ...)`` raised AttributeError: 'float' object has no attribute 'get')."""
    data = data.to_dict() if hasattr(data, "to_dict") else data
    if not isinstance(data, Mapping):
        from risk_core import InvalidParameterError

        raise InvalidParameterError(f"{what} must be a result or its to_dict(), got {type(data).__name__}")
    return data


def _integer_ticks(axis) -> None:
    """Integer tick positions only (vehicle, pair and index axes: no 2.5 or 7.5)."""
    from matplotlib.ticker import MaxNLocator

    axis.set_major_locator(MaxNLocator(integer=True))


def _value_ticks(ax, values, *, most: int = 10) -> None:
    """On a log x axis, ticks at the swept values themselves, labelled plainly (no 2x10^0 3x10^0 clutter)."""
    import numpy as np
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter

    v = np.unique(np.asarray(values, dtype=float))
    v = v[np.isfinite(v) & (v > 0)]
    if v.size == 0:
        return
    if v.size > most:
        v = v[np.unique(np.linspace(0, v.size - 1, most).round().astype(int))]
    ax.xaxis.set_major_locator(FixedLocator(v))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _pos: f"{x:.4g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())


def _plot_finite(ax, x, y, fmt: str, **kwargs) -> bool:
    """Plot only the finite points of ``y``; nothing (and no legend entry) when there are none."""
    import numpy as np

    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    if not np.any(ok):
        return False
    ax.plot(x[ok], y[ok], fmt, **kwargs)
    return True


def _note(ax, text: str) -> None:
    """A small note in the lower left corner of a panel (what was left out, and why)."""
    ax.text(0.02, 0.02, text, transform=ax.transAxes, fontsize=7, va="bottom", ha="left",
            bbox={"boxstyle": "round", "fc": "white", "ec": "0.8", "alpha": 0.9})
