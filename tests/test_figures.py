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


# --- issue 16: integer ticks, one budget range on every panel, no empty legend entries, notes, errors ---


def _counted_axes(fig):
    for ax in fig.axes:
        for axis, label in ((ax.xaxis, ax.get_xlabel()), (ax.yaxis, ax.get_ylabel())):
            if label.lower().startswith(("pair", "vehicle", "index")):
                yield ax, axis


def _integer_ticks_only(fig) -> int:
    FigureCanvasAgg(fig).draw()
    seen = 0
    for ax, axis in _counted_axes(fig):
        lo, hi = sorted(axis.get_view_interval())
        ticks = [t for t in axis.get_majorticklocs() if lo <= t <= hi]
        assert all(float(t).is_integer() for t in ticks), (axis.get_label_text(), ticks)
        seen += bool(ticks)  # the arc diagram labels its vehicles itself, without ticks
    return seen


@pytest.mark.parametrize("spec", ["path:3", "path:4", "band:9:2", "band:60:2"])  # path:3, path:4: 0.5 steps before
def test_vehicle_and_index_axes_have_integer_ticks(captured, spec):
    design_plots.plot_design(_design_dict(rc.graph_from_spec(spec)), "unused.png")
    assert _integer_ticks_only(captured[0]) >= 1


def test_example_pair_axes_get_integer_ticks():
    common = _load("_common")
    fig = common.plt.figure()
    ax = fig.add_subplot()
    ax.bar(np.arange(1, 5), [1.0, 2.0, 1.5, 0.5])  # 4 pairs: matplotlib alone puts ticks at 1.5, 2.5, ...
    ax.set_xlabel("pair j (vehicles j-1, j)")
    arcs = fig.add_subplot(2, 1, 2)
    arcs.set_xticks([])  # an arc diagram labels its vehicles itself: no tick axis added under it
    arcs.set_xlabel("vehicle (platoon order, 0 = leader)")
    common.integer_ticks(fig)
    assert _integer_ticks_only(fig) == 1 and len(arcs.get_xticks()) == 0
    common.plt.close(fig)


def _budget_rows(evar_finite: bool = True) -> dict:
    rows = []
    for i, b in enumerate([2.0, 5.0, 10.0, 20.0, 40.0, 80.0]):
        evar = (0.5 / b if i >= 3 else float("inf")) if evar_finite else float("inf")
        rows.append({"budget": b, "lambda2": 0.045 * b, "lambda_max": 0.5 * b, "sigma_max": 20 / b,
                     "risk_sigma_max": 8 / b, "risk_sigma_lower": 7.9 / b, "uniform_sigma_max": 10 / b,
                     "worst_evar": evar, "risk_worst_evar": evar, "uniform_worst_evar": evar,
                     "theorem_valid": True, "evar_upper": float("inf"), "spectrum_upper": float("inf"),
                     "d_min": 60 / b, "risk_d_min": 50 / b, "uniform_d_min": 55 / b})
    return {"rows": rows, "ceiling": 156.7, "ceiling_mode": "stability", "spacing_target": 0.0}


@pytest.fixture
def captured_any(monkeypatch):
    from netdesign.plots import budgets as budget_plots
    from netdesign.plots import study as study_plots

    figures = []

    def keep(fig, path):
        figures.append(fig)
        return Path(path)

    monkeypatch.setattr(budget_plots, "_save", keep)
    monkeypatch.setattr(study_plots, "_save", keep)
    return figures


def _texts(ax) -> str:
    return " ".join(t.get_text() for t in ax.texts)


def test_budgets_figure_panels_share_the_budgets_and_show_the_spectrum(captured_any):
    from netdesign.plots import plot_budgets

    plot_budgets(_budget_rows(), "unused.png")
    fig = captured_any[0]
    axes = [ax for ax in fig.axes if ax.get_xlabel() or ax.get_title()]
    assert len(axes) == 4
    FigureCanvasAgg(fig).draw()
    limits = {tuple(np.round(ax.get_xlim(), 9)) for ax in axes}
    assert len(limits) == 1  # the EVaR panel (finite from budget 20 on) starts where the others do
    lo, hi = limits.pop()
    assert lo < 2.0 and hi > 80.0
    spectrum = axes[0]
    assert spectrum.get_yscale() == "log"  # lambda_2 = 0.09..3.6 below a ceiling of 156.7 is not a flat line
    for ax in axes:  # every legend entry has points
        for handle, label in zip(*ax.get_legend_handles_labels()):
            if hasattr(handle, "get_xydata") and not label.startswith("ceiling"):
                xy = np.asarray(handle.get_xydata(), dtype=float)
                assert np.isfinite(xy).all(axis=1).any(), label
    assert "infinite value(s) omitted" in _texts(axes[2])
    ticks = [t.get_text() for t in axes[2].get_xticklabels() if t.get_text()]
    assert "2" in ticks and "80" in ticks  # the budgets themselves, not 2x10^0, 3x10^0, ...


def test_budgets_figure_says_when_every_evar_is_infinite(captured_any):
    from netdesign.plots import plot_budgets

    plot_budgets(_budget_rows(evar_finite=False), "unused.png")
    evar = captured_any[0].axes[2]
    assert not evar.lines and "no finite worst-pair EVaR" in _texts(evar)


def test_empty_tables_are_an_error_not_a_figure_of_placeholders(tmp_path):
    from netdesign.plots import plot_budgets, plot_study

    with pytest.raises(rc.InvalidParameterError, match="no rows"):
        plot_study([], tmp_path / "s.png")
    with pytest.raises(rc.InvalidParameterError, match="no rows"):
        plot_budgets({"rows": [], "ceiling": 1.0, "ceiling_mode": "stability", "spacing_target": 0.0},
                     tmp_path / "b.png")
    assert not list(tmp_path.iterdir())


def test_study_evar_panel_says_when_every_value_is_infinite(captured_any):
    from netdesign.plots import plot_study

    rows = [{"candidates": "band:12:3", "objective": "lambda2", "status": "optimal", "budget": b, "tau": 0.01,
             "worst_evar": float("inf"), "sigma_max": 1.0 / b, "d_min": None, "spacing_target": None}
            for b in (12.0, 24.0, 48.0)]
    plot_study(rows, "unused.png")
    ax = captured_any[0].axes[0]
    assert not ax.lines and "every worst-pair EVaR is infinite" in _texts(ax)
