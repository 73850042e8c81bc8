"""Summary figures of a study: EVaR against budget, certified spacing against delay, a sigma_max heat map.

The figures take the study's table (a pandas DataFrame, or anything ``pandas.DataFrame``
accepts, such as a list of row dicts); they import nothing of the design layer.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from netdesign.plots._common import _note, _save, _value_ticks

__all__ = ["plot_study"]

def _frame(df):
    import pandas as pd

    frame = df if isinstance(df, pd.DataFrame) else pd.DataFrame(df)
    frame = frame.copy()
    for col in frame.columns:  # nullable dtypes -> float with NaN for plotting only
        if str(frame[col].dtype) in ("Float64", "Int64"):
            frame[col] = frame[col].astype("float64")
    return frame


def _message(ax: Axes, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=9, wrap=True)
    ax.set_xticks([])
    ax.set_yticks([])


def _groups(frame, x: str, y: str):
    """Curves of ``y`` against ``x``, one per (candidates, objective), best over the other axes."""
    data = frame[frame[x].notna() & frame[y].notna()]
    data = data[np.isfinite(data[y].astype(float)) & (data[y].astype(float) > 0)]
    for (cand, obj), g in data.groupby(["candidates", "objective"], sort=True):
        curve = g.groupby(x)[y].min().sort_index()
        yield f"{cand}, {obj}", curve.index.to_numpy(float), curve.to_numpy(float)


def _varying(frame, name: str) -> bool:
    return name in frame and frame[name].dropna().nunique() > 1


def _evar_vs_budget(ax: Axes, frame) -> None:
    if not _varying(frame, "budget") or "worst_evar" not in frame or frame["worst_evar"].isna().all():
        _message(ax, "no budget axis or no risk column\n(sweep budget, compute.risk = true)")
        return
    curves = list(_groups(frame, "budget", "worst_evar"))
    if not curves:
        _message(ax, "every worst-pair EVaR is infinite (or 0):\nthe spacing d is too small for these designs\n"
                 "(see d_min, or set compute.spacing_target)")
        return
    for label, x, y in curves:
        ax.plot(x, y, "o-", label=label)
    values = frame["worst_evar"].dropna().astype(float)
    left_out = int((~np.isfinite(values)).sum() + (values == 0).sum())
    if left_out:
        _note(ax, f"{left_out} point(s) with infinite or zero EVaR left out")
    ax.set_xscale("log")
    _value_ticks(ax, frame["budget"].dropna().astype(float))
    ax.set_yscale("log")
    ax.set_xlabel(r"budget $\sum_e w_e$")
    ax.set_ylabel("worst-pair EVaR (finite, > 0)")
    ax.set_title("worst EVaR vs budget (min over other axes)")


def _dmin_vs_tau(ax: Axes, frame) -> None:
    if not _varying(frame, "tau") or "d_min" not in frame or frame["d_min"].isna().all():
        _message(ax, "no tau axis or no spacing target\n(sweep tau, set compute.spacing_target)")
        return
    for label, x, y in _groups(frame, "tau", "d_min"):
        ax.plot(x * 1e3, y, "o-", label=label)
    ax.set_xlabel(r"delay $\tau$ (ms)")
    ax.set_ylabel(r"certified $d_{min}$")
    target = frame["spacing_target"].dropna()
    ax.set_title(f"certified spacing vs delay (EVaR <= {float(target.iloc[0]):g}; min over other axes)" if len(target) else
                 "certified spacing vs delay")


def _heat(ax: Axes, fig: Figure, frame, axes: tuple[str, str] | None) -> None:
    numeric = [a for a in ("budget", "tau", "beta", "g", "d", "c", "eps", "weights_seed") if _varying(frame, a)]
    if axes is None:
        axes = tuple(numeric[:2]) if len(numeric) >= 2 else None
    if axes is None or any(a not in frame for a in axes) or "sigma_max" not in frame:
        _message(ax, "a heat map needs two swept axes\n(give heatmap=(X, Y))")
        return
    xa, ya = axes
    data = frame[frame[xa].notna() & frame[ya].notna() & frame["sigma_max"].notna()]
    table = data.pivot_table(index=ya, columns=xa, values="sigma_max", aggfunc="min")
    values = np.log10(np.where(np.isfinite(table.to_numpy(float)), table.to_numpy(float), np.nan))
    im = ax.imshow(values, origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(table.shape[1]), [f"{v:.3g}" for v in table.columns], rotation=45, fontsize=7)
    ax.set_yticks(range(table.shape[0]), [f"{v:.3g}" for v in table.index], fontsize=7)
    ax.set_xlabel(xa)
    ax.set_ylabel(ya)
    ax.set_title(r"$\log_{10} \max_j \sigma_j$ (min over other axes; blank: infinite)")
    fig.colorbar(im, ax=ax)


def _check_heatmap(heatmap: object, frame) -> None:
    """A given ``heatmap`` names two columns of the table (an unknown one drew the 'needs two axes' panel)."""
    from risk_core import InvalidParameterError

    if not (isinstance(heatmap, (tuple, list)) and len(heatmap) == 2 and all(isinstance(a, str) for a in heatmap)):
        raise InvalidParameterError(f"heatmap must be a pair of column names (X, Y), got {heatmap!r}")
    for name in heatmap:
        if name not in frame:
            numeric = [c for c in frame.columns if frame[c].dtype.kind in "fi"]
            raise InvalidParameterError(f"heatmap axis {name!r} is not a column of the study table; numeric "
                                        f"columns: {', '.join(map(str, numeric))}")


def plot_study(df, path: str | Path, *, heatmap: tuple[str, str] | None = None) -> Path:
    """Three summary panels of a study, as a user would draw them by hand.

    1. worst-pair EVaR against the budget, one curve per candidate set and objective (log axes);
    2. certified minimal spacing ``d_min`` against the delay ``tau``;
    3. heat map of ``max_j sigma_j`` over two chosen axes.

    Where a point has other swept inputs, each curve and cell shows the smallest value over
    them. Failed points and infinite values are left out; a panel whose axis was not swept
    says so.

    Parameters
    ----------
    df : pandas.DataFrame or list of dict
        The table of :func:`netdesign.run_study` / :func:`netdesign.load_study`.
    path : str or Path
        PNG file to write (parent directories are created).
    heatmap : (str, str), optional
        The heat map's x and y axes (input columns); default: the first two swept numeric axes.

    Returns
    -------
    Path

    Raises
    ------
    InvalidParameterError
        An empty table, a table without the study columns, a ``heatmap`` that does not name two of its
        columns, or a bad extension of ``path``.

    Examples
    --------
    A two-point study (one swept axis: the heat map panel says it needs two):

    >>> import tempfile
    >>> from pathlib import Path
    >>> from netdesign import run_study
    >>> df = run_study({"name": "doc", "design": {"candidates": "complete:5", "objective": "lambda2"},
    ...                 "sweep": {"budget": [2.0, 4.0]}}, workers=1)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = plot_study(df, Path(tmp) / "study.svg")
    ...     head = path.read_text()[:5]
    >>> path.suffix, head
    ('.svg', '<?xml')
    """
    frame = _frame(df)  # failed points have null outputs and drop out of every panel
    if frame.empty:
        from risk_core import InvalidParameterError

        raise InvalidParameterError("plot_study: the study table has no rows, nothing to plot")
    missing = [c for c in ("candidates", "objective") if c not in frame]
    if missing:
        from risk_core import InvalidParameterError

        raise InvalidParameterError(f"plot_study: the table lacks the study column(s) {', '.join(missing)} "
                                    "(give the table of netdesign.run_study or netdesign.load_study)")
    if heatmap is not None:
        _check_heatmap(heatmap, frame)
    fig = Figure(figsize=(16, 4.8))
    ax1, ax2, ax3 = fig.subplots(1, 3)
    _evar_vs_budget(ax1, frame)
    _dmin_vs_tau(ax2, frame)
    _heat(ax3, fig, frame, heatmap)
    for ax in (ax1, ax2):
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
            ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return _save(fig, path)
