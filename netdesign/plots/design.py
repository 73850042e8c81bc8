"""Figures of one designed network: its weights (arc diagram or weight matrix) and its Laplacian spectrum."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Arc

import risk_core as rc
from netdesign.plots._common import _integer_ticks, _plain, _save, figure_format

__all__ = ["ARC_MAX_N", "draw_network", "draw_weight_matrix", "plot_design"]


ARC_MAX_N = 40  # above this many vehicles the arc diagram is unreadable: plot_design draws the weight matrix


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
    ax.scatter(np.arange(n), np.zeros(n), s=60 if n <= 25 else 20, color="black", zorder=3)
    step = max(1, int(np.ceil(n / 25)))  # at most 25 labels
    for i in range(0, n, step):
        ax.annotate(str(i), (i, 0), textcoords="offset points", xytext=(0, -14), ha="center", fontsize=8)
    top = 0.5 * (float((graph.edges[:, 1] - graph.edges[:, 0]).max()) if graph.edges.size else 1.0)
    ax.set_xlim(-0.8, n - 0.2)
    ax.set_ylim(-0.12 * top - 0.4, 1.08 * top + 0.2)
    ax.set_yticks([])
    ax.set_xticks([])
    ax.set_xlabel("vehicle (platoon order, 0 = leader)")
    for side in ("left", "right", "top", "bottom"):
        ax.spines[side].set_visible(False)
    sm = mpl.cm.ScalarMappable(cmap=cmap, norm=mpl.colors.Normalize(0, wmax))
    ax.figure.colorbar(sm, ax=ax, fraction=0.035, pad=0.02, label="edge weight (width and colour)")
    if title:
        ax.set_title(title, fontsize=10)


def draw_weight_matrix(ax, graph, *, title: str | None = None) -> None:
    """Weighted adjacency matrix as a heat map (white: no edge): readable for any number of vehicles."""
    import matplotlib as mpl

    n = graph.n
    w = np.full((n, n), np.nan)
    w[graph.edges[:, 0], graph.edges[:, 1]] = graph.weights
    w[graph.edges[:, 1], graph.edges[:, 0]] = graph.weights
    cmap = mpl.colormaps["viridis"].with_extremes(bad="white")
    image = ax.imshow(np.ma.masked_invalid(w), cmap=cmap, interpolation="nearest", vmin=0,
                      extent=(-0.5, n - 0.5, n - 0.5, -0.5))
    ax.set_xlabel("vehicle v (platoon order, 0 = leader)")
    ax.set_ylabel("vehicle u")
    _integer_ticks(ax.xaxis)
    _integer_ticks(ax.yaxis)
    ax.figure.colorbar(image, ax=ax, fraction=0.046, pad=0.03, label="edge weight w_uv (white: no edge)")
    if title:
        ax.set_title(title, fontsize=10)


def plot_design(design: Mapping | object, path: str | Path) -> Path:
    """Designed network and its Laplacian spectrum.

    The network is an arc diagram (widths proportional to weights) up to :data:`ARC_MAX_N` vehicles
    and a weighted adjacency matrix (heat map) above. The spectrum ``lambda_2..lambda_n`` is on a log
    axis, so that the eigenvalues near the ceiling lines and the small ones are both visible.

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

    Raises
    ------
    InvalidParameterError
        When ``design`` lacks the keys of a design's ``to_dict()`` (naming them), or the
        extension of ``path`` is not a figure format.

    Examples
    --------
    The max-``lambda_2`` design of the complete graph on 4 vehicles, drawn into a temporary directory
    (the missing sub-directory is created; the extension picks the format):

    >>> import tempfile
    >>> from pathlib import Path
    >>> from netdesign import maximize_lambda2
    >>> design = maximize_lambda2("complete:4", budget=6.0)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = plot_design(design, Path(tmp) / "figures" / "design.png")
    ...     head = path.read_bytes()[1:4]
    >>> path.name, path.suffix, head
    ('design.png', '.png', b'PNG')
    """
    c = _plain(design, "design")
    cert = c.get("certificate", c)  # lambda_2 designs nest the ceilings in their certificate
    missing = [k for k in _DESIGN_KEYS if k not in c] + [k for k in _CEILING_KEYS if not isinstance(cert, Mapping)
                                                          or k not in cert]
    if missing:
        raise rc.InvalidParameterError(f"design lacks the key{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                                       "of a design's to_dict() (netdesign design --json); got keys "
                                       f"{', '.join(map(str, c)) or 'none'}")
    figure_format(path)  # a bad extension is refused before drawing
    lam = np.asarray(c["eigenvalues"], dtype=float)
    graph = rc.as_graph([tuple(e) for e in c["weights"]], n=lam.size)
    fig = Figure(figsize=(13, 5.6), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=[1.6, 1] if graph.n > ARC_MAX_N else [2.2, 1], height_ratios=[1, 2.4])
    ax1 = fig.add_subplot(grid[:, 0])
    title = (f"designed network on {c['candidates']} [{c['status']}]\n{c['edges_used']} edges, budget used "
             f"{c['budget_used']:.4g}")
    if graph.n > ARC_MAX_N:
        draw_weight_matrix(ax1, graph, title=title)
    else:
        draw_network(ax1, graph, title=title)
    bar = cert["stability_ceiling"]
    if bar > 0 and lam[-1] >= _ZOOM_ABOVE * bar:  # lambda_n near the ceiling: broken axis with a linear zoom
        _draw_spectrum(fig.add_subplot(grid[0, 1]), fig.add_subplot(grid[1, 1]), lam, c, cert)
    else:
        _draw_spectrum(None, fig.add_subplot(grid[:, 1]), lam, c, cert)
    return _save(fig, path)


#: Keys of a design's ``to_dict()`` that :func:`plot_design` reads (the ceilings may sit in ``certificate``).
_DESIGN_KEYS = ("eigenvalues", "weights", "candidates", "status", "edges_used", "budget_used", "ceiling")
_CEILING_KEYS = ("stability_ceiling", "monotone_ceiling")

_ZOOM_ABOVE = 0.8  # lambda_n / stability ceiling above which the spectrum gets a zoom on the ceilings


def _draw_spectrum(top, bottom, lam: np.ndarray, c: Mapping, cert: Mapping) -> None:
    """lambda_2..lambda_n on a log axis; with ``top``, a broken axis whose upper part zooms (linear) on the ceilings."""
    ceilings = [(c["ceiling"], "C3", "--", f"design ceiling ({c['ceiling_mode']}) {c['ceiling']:.5g}"),
                (cert["stability_ceiling"], "C1", ":", f"stability ceiling {cert['stability_ceiling']:.5g}"),
                (cert["monotone_ceiling"], "C2", "-.", f"monotone ceiling {cert['monotone_ceiling']:.5g}")]
    bar = cert["stability_ceiling"] if cert["stability_ceiling"] > 0 else lam[-1]
    near = min(lam[-1], c["ceiling"], bar)
    gap = max(abs(bar - near), abs(bar - lam[-1]), 2e-3 * bar)  # the zoom shows lambda_n and the ceilings apart
    hi = max(bar, lam[-1]) + gap
    split = max(near - 2 * gap, 0.5 * near) if top is not None else 1.6 * max(lam[-1], bar)
    k = np.arange(2, lam.size + 1)
    size = 4 if lam.size > 40 else 6
    for ax in (top, bottom) if top is not None else (bottom,):
        ax.plot(k, lam[1:], "o", ms=size, color="C0", label=r"$\lambda_k$, k = 2..n")
        for value, colour, style, label in ceilings:
            ax.axhline(value, color=colour, ls=style, lw=1.2, label=label)
        ax.grid(True, which="major", alpha=0.3)
        ax.set_xlim(0.5, lam.size + 0.5)
        _integer_ticks(ax.xaxis)
    bottom.set_yscale("log")
    low = lam[1] if lam[1] > 0 else split / 1e3
    bottom.set_ylim(min(low / 1.6, split / 2), split)
    bottom.set_xlabel("index k")
    bottom.set_ylabel(r"$\lambda_k$ (1/s, log scale)")
    bottom.legend(fontsize=7, loc="lower right")
    margin = 100 * (1 - lam[-1] / cert["stability_ceiling"]) if cert["stability_ceiling"] > 0 else float("nan")
    sigma = f", $\\sigma_{{max}}$ = {c['sigma_max']:.4g}" if c.get("sigma_max") is not None else ""
    title = (f"spectrum: $\\lambda_2$ = {c['lambda2']:.5g}, $\\lambda_n$ = {c['lambda_max']:.5g}{sigma}\n"
             f"$\\lambda_n$ is {margin:.2g}% below the stability ceiling")
    if top is None:
        bottom.set_title(title, fontsize=10)
        return
    top.set_ylim(split, hi)
    top.tick_params(labelbottom=False)
    top.spines["bottom"].set_linestyle((0, (4, 3)))
    bottom.spines["top"].set_linestyle((0, (4, 3)))
    top.set_ylabel("zoom (linear)", fontsize=8)
    top.set_title(title, fontsize=10)
