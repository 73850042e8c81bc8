"""Figures of one designed network: the arc diagram of its weights and its Laplacian spectrum."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Arc

import risk_core as rc
from netdesign.plots._common import _plain, _save

__all__ = ["draw_network", "plot_design"]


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
    cert = c.get("certificate", c)  # lambda_2 designs nest the ceilings in their certificate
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
    sigma = f", $\\sigma_{{max}}$ = {c['sigma_max']:.4g}" if c.get("sigma_max") is not None else ""
    ax2.set_title(f"spectrum: $\\lambda_2$ = {c['lambda2']:.5g}, $\\lambda_n$ = {c['lambda_max']:.5g}{sigma} "
                  f"[{c['status']}]")
    ax2.legend(fontsize=7, loc="center right")
    fig.tight_layout()
    return _save(fig, path)


