"""PNG figures of designs and budget comparisons (matplotlib, headless).

Figures are drawn with matplotlib's object-oriented API on an Agg canvas, so they
never open a window and do not change the global pyplot backend. They take plain data:
the JSON-ready dicts of ``to_dict()`` (or any object that has one), so this module
imports nothing of the design layer that calls it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Arc

import risk_core as rc

__all__ = ["draw_network", "plot_budgets", "plot_design"]


def _save(fig: Figure, path: str | Path) -> Path:
    out = Path(path)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(out, format="png", dpi=120)
    return out


def draw_network(ax, graph, *, max_width: float = 6.0, title: str | None = None) -> None:
    """Arc diagram of a platoon network: vehicles on a line, edge widths proportional to weights."""
    import matplotlib as mpl

    n = graph.n
    wmax = float(graph.weights.max()) if graph.weights.size else 1.0
    cmap = mpl.colormaps["viridis"]
    order = np.argsort(graph.weights)  # heavy edges on top
    for k in order:
        u, v = graph.edges[k]
        w = float(graph.weights[k])
        span = float(v - u)
        ax.add_patch(Arc(((u + v) / 2.0, 0.0), span, span, theta1=0, theta2=180,
                         linewidth=max(0.3, max_width * w / wmax), color=cmap(w / wmax), alpha=0.85))
    ax.scatter(np.arange(n), np.zeros(n), s=60, color="black", zorder=3)
    for i in range(n):
        ax.annotate(str(i), (i, 0), textcoords="offset points", xytext=(0, -14), ha="center", fontsize=8)
    span = float((graph.edges[:, 1] - graph.edges[:, 0]).max()) if graph.edges.size else 1.0
    ax.set_xlim(-0.8, n - 0.2)
    ax.set_ylim(-0.08 * n - 0.6, 0.55 * span + 0.3)
    ax.set_yticks([])
    ax.set_xlabel("vehicle (platoon order, 0 = leader)")
    for side in ("left", "right", "top"):
        ax.spines[side].set_visible(False)
    sm = mpl.cm.ScalarMappable(cmap=cmap, norm=mpl.colors.Normalize(0, wmax))
    ax.figure.colorbar(sm, ax=ax, fraction=0.035, pad=0.02, label="edge weight (width and colour)")
    if title:
        ax.set_title(title)


def _plain(data: object) -> Mapping:
    return data.to_dict() if hasattr(data, "to_dict") else data


def plot_design(design: Mapping | object, path: str | Path) -> Path:
    """Designed network (arc diagram, widths proportional to weights) and its Laplacian spectrum.

    Parameters
    ----------
    design : dict or DesignResult
        The dict of ``DesignResult.to_dict()`` (keys of ``netdesign design --json``),
        or any object with such a ``to_dict()``.
    path : str or Path
        PNG file to write (parent directories are created).

    Returns
    -------
    Path
    """
    c = _plain(design)
    cert = c["certificate"]
    lam = np.asarray(c["eigenvalues"], dtype=float)
    graph = rc.as_graph([tuple(e) for e in c["weights"]], n=lam.size)
    fig = Figure(figsize=(12, 4.8))
    ax1, ax2 = fig.subplots(1, 2, gridspec_kw={"width_ratios": [2.2, 1]})
    draw_network(ax1, graph, title=f"designed network on {c['candidates']}: {c['edges_used']} edges, "
                 f"budget used {c['budget_used']:.4g}")
    k = np.arange(1, lam.size + 1)
    ax2.plot(k, lam, "o", color="C0", label="Laplacian eigenvalues")
    ax2.axhline(c["ceiling"], color="C3", ls="--", label=f"design ceiling ({c['ceiling_mode']}) {c['ceiling']:.4g}")
    ax2.axhline(cert["stability_ceiling"], color="C1", ls=":", label=f"stability ceiling {cert['stability_ceiling']:.4g}")
    ax2.axhline(cert["monotone_ceiling"], color="C2", ls="-.", label=f"monotone ceiling {cert['monotone_ceiling']:.4g}")
    ax2.set_xlabel("index k")
    ax2.set_ylabel(r"$\lambda_k$ (1/s)")
    ax2.set_title(f"spectrum: $\\lambda_2$ = {c['lambda2']:.5g}, $\\lambda_n$ = {c['lambda_max']:.5g} [{c['status']}]")
    ax2.legend(fontsize=7, loc="center right")
    fig.tight_layout()
    return _save(fig, path)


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
