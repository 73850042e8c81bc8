"""Figures (issue 9, item 1.9): titles inside the canvas, a readable spectrum and network at any n,
example figures that say what they draw."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

import risk_core as rc
from netdesign.plots import design as design_plots

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _design_dict(graph: rc.PlatoonGraph, *, ceiling: float = 156.71) -> dict:
    lam = np.linalg.eigvalsh(graph.laplacian())
    return {"weights": [list(e) for e in graph.edge_list()], "eigenvalues": lam.tolist(), "candidates": "test",
            "edges_used": len(graph.weights), "budget_used": float(graph.weights.sum()), "lambda2": float(lam[1]),
            "lambda_max": float(lam[-1]), "status": "optimal", "ceiling": ceiling, "ceiling_mode": "stability",
            "certificate": {"stability_ceiling": 156.8668, "monotone_ceiling": 151.4}}


@pytest.fixture
def captured(monkeypatch):
    figures = []

    def keep(fig, path):
        figures.append(fig)
        return Path(path)

    monkeypatch.setattr(design_plots, "_save", keep)
    return figures


def _inside(fig, artist) -> bool:
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    box = artist.get_window_extent(canvas.get_renderer())
    return box.x0 >= 0 and box.y0 >= 0 and box.x1 <= fig.bbox.width + 0.5 and box.y1 <= fig.bbox.height + 0.5


def test_near_ceiling_spectrum_has_a_zoom_and_titles_fit(captured):
    # uniform band:20:3 scaled so that lambda_n sits 0.1 % below the stability ceiling, as designs do
    g = rc.graph_from_spec("band:20:3")
    g = rc.graph_from_spec("band:20:3", weight=156.71 / np.linalg.eigvalsh(g.laplacian())[-1])
    design_plots.plot_design(_design_dict(g), "unused.png")
    fig = captured[0]
    axes = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    titled = [ax for ax in axes if ax.get_title()]
    assert titled and all(_inside(fig, ax.title) for ax in titled)  # the spectrum title used to run off the right
    top, bottom = (ax for ax in axes if ax.get_ylabel() in ("zoom (linear)", r"$\lambda_k$ (1/s, log scale)"))
    assert bottom.get_yscale() == "log" and top.get_yscale() == "linear"
    lo, hi = top.get_ylim()
    lam_n, bar = 156.71, 156.8668
    assert lo < lam_n < bar < hi and (bar - lam_n) / (hi - lo) > 0.1  # apart, not on one line
    assert any(isinstance(p, type(design_plots.Arc((0, 0), 1, 1))) for p in axes[0].patches)  # arc diagram


def test_many_vehicles_get_a_weight_matrix(captured):
    g = rc.with_random_weights(rc.graph_from_spec("band:150:3"), 0.5, 3.0, seed=1)
    design_plots.plot_design(_design_dict(g), "unused.png")
    fig = captured[0]
    net = fig.axes[0]
    assert not net.patches and len(net.images) == 1  # a heat map, not 150 unreadable arcs
    image = net.images[0].get_array()
    assert image.shape == (150, 150)
    assert image[0, 1] == pytest.approx(g.weights[0]) and np.ma.is_masked(image[0, 100])
    spectrum = [ax for ax in fig.axes if ax.get_ylabel() == r"$\lambda_k$ (1/s, log scale)"]
    assert len(spectrum) == 1 and spectrum[0].get_yscale() == "log"  # far from the ceiling: no zoom panel
    assert all(_inside(fig, ax.title) for ax in fig.axes if ax.get_title())


def test_plot_design_writes_a_png(tmp_path):
    out = design_plots.plot_design(_design_dict(rc.graph_from_spec("path:5")), tmp_path / "new" / "d.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _load(name: str):
    sys.path.insert(0, str(EXAMPLES))
    try:
        spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(EXAMPLES))
    return module


def test_designed_network_example_counts_the_edges_of_band_20_3():
    mod = _load("designed_network")
    assert mod.BAND_20_3_EDGES == rc.graph_from_spec("band:20:3").weights.size == 54


def test_fig4b_markers_sit_at_the_bounds_of_each_graph(tmp_path, monkeypatch):
    mod = _load("evar_vs_lambda")
    figures = []
    monkeypatch.setattr(mod, "save", lambda fig, *a, **k: figures.append(fig))
    monkeypatch.setattr(sys, "argv", ["evar_vs_lambda.py", "--quick", "--out", str(tmp_path)])
    mod.main()
    ax = figures[0].axes[0]
    ymax = ax.get_ylim()[1]
    markers = {line.get_marker(): line for line in ax.lines if line.get_marker() in ("v", "^", "D", "s", "o")}
    assert len(markers) == 5
    p = mod.CASE
    for top, mk in ((2, "v"), (4, "^"), (6, "D"), (8, "s"), (10, "o")):
        lam = np.linalg.eigvalsh(mod.paper_graph(top).laplacian())
        b = rc.spectral_bounds(lam, tau=p.tau, beta=p.beta, g=p.g, d=p.d, c=p.c, eps=p.eps)
        x, y = markers[mk].get_data()
        np.testing.assert_allclose(x, [lam[1], lam[-1]], rtol=1e-12)
        np.testing.assert_allclose(y, np.minimum([b.upper, b.lower], 0.985 * ymax), rtol=1e-9)
