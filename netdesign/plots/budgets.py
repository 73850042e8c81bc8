"""Figures of a budget comparison: connectivity, risk and certified spacing against the budget."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from netdesign.plots._common import _plain, _save

__all__ = ["plot_budgets"]


def _finite(x: list[float]) -> np.ndarray:
    a = np.array([np.nan if v is None else v for v in x], dtype=float)
    return np.where(np.isfinite(a), a, np.nan)


class _Row:
    """Attribute access to one row dict of a budget comparison."""

    def __init__(self, row: Mapping) -> None:
        self.__dict__.update({k: (math.inf if v == "inf" else v) for k, v in row.items()})


def plot_budgets(comparison: Mapping | object, path: str | Path) -> Path:
    """Three panels against the budget: ``lambda_2`` and ``lambda_n``; EVaR bounds and the
    actual worst-case EVaR; the certified minimal spacing. Infinite values are left out.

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
    """
    data = _plain(comparison)
    rows = [_Row(r) for r in data["rows"]]
    b = np.array([r.budget for r in rows])
    fig = Figure(figsize=(14, 4.4))
    ax1, ax2, ax3 = fig.subplots(1, 3)
    ax1.plot(b, [r.lambda2 for r in rows], "o-", label=r"$\lambda_2^*$ (certified)")
    ax1.plot(b, [r.lambda_max for r in rows], "s--", label=r"$\lambda_n$ of the design")
    ax1.axhline(data["ceiling"], color="C3", ls=":", label=f"ceiling ({data['ceiling_mode']})")
    ax1.set_xlabel("budget $\\sum_e w_e$")
    ax1.set_ylabel("eigenvalue (1/s)")
    ax1.set_title("algebraic connectivity vs budget")
    ax1.legend(fontsize=8)

    valid = np.array([r.theorem_valid for r in rows])
    upper = _finite([r.evar_upper if r.theorem_valid else r.spectrum_upper for r in rows])
    ax2.plot(b, upper, "^-", color="C3", label="upper bound (Theorem 2; spectrum bound where invalid)")
    ax2.plot(b[~valid], upper[~valid], "^", color="C3", mfc="white", ms=9, label="  ... Theorem 2 not valid here")
    ax2.plot(b, _finite([r.evar_lower for r in rows]), "v-", color="C2", label=r"lower bound (from $\lambda_n$)")
    ax2.plot(b, _finite([r.worst_evar for r in rows]), "o-", color="C0", label="actual worst-case EVaR")
    ax2.set_xlabel("budget $\\sum_e w_e$")
    ax2.set_ylabel("EVaR (dimensionless)")
    ax2.set_title("collision risk vs budget")
    ax2.legend(fontsize=7)

    ax3.plot(b, _finite([r.d_min for r in rows]), "o-", color="C4")
    ax3.set_xlabel("budget $\\sum_e w_e$")
    ax3.set_ylabel("minimal spacing d")
    ax3.set_title(f"certified spacing for max EVaR <= {data['spacing_target']:g}")
    for ax in (ax1, ax2, ax3):
        ax.grid(alpha=0.3)
        if b.size > 1 and b.max() / b.min() > 20:
            ax.set_xscale("log")
    if any(math.isinf(r.worst_evar) for r in rows):
        ax2.text(0.02, 0.02, "infinite values omitted", transform=ax2.transAxes, fontsize=7)
    fig.tight_layout()
    return _save(fig, path)
