"""Figures of a budget comparison: connectivity, sigma_max with the certified band, risk and spacing."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from netdesign.plots._common import _note, _plain, _plot_finite, _save, _value_ticks

__all__ = ["draw_budget_sigma", "plot_budgets"]

#: Colour and label of each design of a comparison.
STYLE = {"risk": ("C0", "risk-minimal"), "lambda2": ("C1", r"$\lambda_2$-max"), "uniform": ("C2", "uniform")}


def _finite(x: list) -> np.ndarray:
    a = np.array([np.nan if (v is None or v == "inf") else v for v in x], dtype=float)
    return np.where(np.isfinite(a), a, np.nan)


def _column(rows: list[Mapping], key: str) -> list:
    return [r.get(key) for r in rows]


def draw_budget_sigma(ax: Axes, rows: list[Mapping], *, label: str = "", colours: Mapping | None = None) -> None:
    """``max_j sigma_j`` of each design against the budget, the risk design's certified band shaded.

    The band runs from the certified lower bound on the optimal ``max_j sigma_j`` (over all
    feasible weights) to the risk-minimal design's value: the optimum lies inside it.
    """
    colours = colours or {k: v[0] for k, v in STYLE.items()}
    b = np.array([r["budget"] for r in rows], dtype=float)
    prefix = f"{label}: " if label else ""
    series = {"risk": "risk_sigma_max", "lambda2": "sigma_max", "uniform": "uniform_sigma_max"}
    marks = {"risk": "o-", "lambda2": "s--", "uniform": "^:"}
    for obj, key in series.items():
        y = _finite(_column(rows, key))
        if np.any(np.isfinite(y)):
            ax.plot(b, y, marks[obj], color=colours[obj], label=f"{prefix}{STYLE[obj][1]}")
    lower = _finite(_column(rows, "risk_sigma_lower"))
    upper = _finite(_column(rows, "risk_sigma_max"))
    ok = np.isfinite(lower) & np.isfinite(upper)
    if np.any(ok):
        ax.fill_between(b[ok], lower[ok], upper[ok], color=colours["risk"], alpha=0.3, lw=0,
                        label=f"{prefix}certified band [lower bound, risk-minimal]")
        ax.plot(b[ok], lower[ok], "_", color=colours["risk"], ms=10, mew=1.5,
                label=f"{prefix}certified lower bound on the optimum")


def plot_budgets(comparison: Mapping | object, path: str | Path) -> Path:
    """Four panels against the budget: ``lambda_2`` and ``lambda_n`` of the lambda_2 design;
    ``max_j sigma_j`` of the risk-minimal, lambda_2-max and uniform designs with the certified
    lower-bound band; the worst-pair EVaR of each design with Theorem 2's bounds; the
    certified minimal spacing of each design. Infinite values are left out.

    Parameters
    ----------
    comparison : dict or BudgetComparison
        The dict of ``BudgetComparison.to_dict()`` (keys of ``netdesign budgets --json``),
        or any object with such a ``to_dict()``.
    path : str or Path
        PNG file to write (parent directories are created).

    Returns
    -------
    Path

    Raises
    ------
    InvalidParameterError
        The comparison has no rows, or the extension of ``path`` is not a figure format.

    Examples
    --------
    A two-budget comparison of the lambda_2 and uniform designs on the complete graph on 5 vehicles:

    >>> import tempfile
    >>> from pathlib import Path
    >>> from netdesign import compare_budgets
    >>> comparison = compare_budgets("complete:5", [2.0, 4.0], objectives=["lambda2", "uniform"])
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = plot_budgets(comparison, Path(tmp) / "budgets.png")
    ...     head = path.read_bytes()[1:4]
    >>> path.suffix, head
    ('.png', b'PNG')
    """
    data = _plain(comparison, "comparison")
    rows = list(data.get("rows") or [])
    if not rows:
        from risk_core import InvalidParameterError

        raise InvalidParameterError("plot_budgets: the comparison has no rows (no budget), nothing to plot")
    b = np.array([r["budget"] for r in rows], dtype=float)
    fig = Figure(figsize=(12, 8.4))
    (ax1, ax2), (ax3, ax4) = fig.subplots(2, 2, sharex=True)  # every panel over the same budgets
    _plot_finite(ax1, b, _finite(_column(rows, "lambda2")), "o-", color="C1", label=r"$\lambda_2^*$ (certified)")
    _plot_finite(ax1, b, _finite(_column(rows, "lambda_max")), "s--", color="C1", alpha=0.6,
                 label=r"$\lambda_n$ of the design")
    ax1.axhline(data["ceiling"], color="C3", ls=":", label=f"ceiling ({data['ceiling_mode']}) {data['ceiling']:.4g}")
    ax1.set_yscale("log")  # lambda_2 and lambda_n far below the ceiling stay visible
    ax1.set_ylabel("eigenvalue (1/s, log scale)")
    ax1.set_title(r"$\lambda_2$-max design: spectrum vs budget")

    draw_budget_sigma(ax2, rows)
    ax2.set_ylabel(r"$\max_j \sigma_j$")
    ax2.set_yscale("log")
    ax2.set_title(r"worst-pair $\sigma$ of the three designs")

    any_evar = False
    for obj, key in (("risk", "risk_worst_evar"), ("lambda2", "worst_evar"), ("uniform", "uniform_worst_evar")):
        any_evar |= _plot_finite(ax3, b, _finite(_column(rows, key)),
                                 "o-" if obj == "risk" else "s--" if obj == "lambda2" else "^:", color=STYLE[obj][0],
                                 label=f"{STYLE[obj][1]}: worst-pair EVaR")
    valid = np.array([bool(r.get("theorem_valid")) for r in rows])
    upper = _finite([r.get("evar_upper") if r.get("theorem_valid") else r.get("spectrum_upper") for r in rows])
    _plot_finite(ax3, b[valid], upper[valid], "v", color="C1", mfc="white",
                 label=r"$\lambda_2$-max: upper bound (Theorem 2)")
    _plot_finite(ax3, b[~valid], upper[~valid], "x", color="C3",
                 label=r"$\lambda_2$-max: spectrum bound (Theorem 2 not valid)")
    ax3.set_ylabel("EVaR (dimensionless)")
    ax3.set_yscale("symlog", linthresh=1e-3)
    ax3.set_title("collision risk vs budget")

    for obj, key in (("risk", "risk_d_min"), ("lambda2", "d_min"), ("uniform", "uniform_d_min")):
        _plot_finite(ax4, b, _finite(_column(rows, key)), "o-", color=STYLE[obj][0], label=STYLE[obj][1])
    ax4.set_ylabel("minimal spacing d")
    ax4.set_title(f"certified spacing for max EVaR <= {data['spacing_target']:g}")
    if b.size > 1 and b.max() / b.min() > 20:
        ax1.set_xscale("log")  # shared by the four panels
        _value_ticks(ax1, b)
    pad = 0.05 * (np.log(b.max() / b.min()) if ax1.get_xscale() == "log" else b.max() - b.min()) if b.size > 1 else 0
    if b.size > 1:
        lo, hi = ((b.min() * np.exp(-pad), b.max() * np.exp(pad)) if ax1.get_xscale() == "log"
                  else (b.min() - pad, b.max() + pad))
        ax1.set_xlim(lo, hi)
    for ax in (ax1, ax2, ax3, ax4):
        ax.grid(alpha=0.3)
        if ax in (ax3, ax4):
            ax.set_xlabel("budget $\\sum_e w_e$")
        ax.tick_params(labelbottom=True)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    infinite = [v is not None and (v == "inf" or (isinstance(v, float) and math.isinf(v)))
                for r in rows for v in (r.get("worst_evar"), r.get("risk_worst_evar"), r.get("uniform_worst_evar"))]
    if not any_evar:
        _note(ax3, "no finite worst-pair EVaR: every design's risk is infinite\n"
                   "at this spacing d (see the minimal spacing panel)")
    elif any(infinite):
        _note(ax3, f"{sum(infinite)} infinite value(s) omitted (spacing d too small for that design)")
    fig.tight_layout()
    return _save(fig, path)
