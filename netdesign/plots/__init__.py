"""PNG figures (matplotlib, headless) drawn from plain data.

Figures are drawn with matplotlib's object-oriented API on an Agg canvas, so they never open
a window and do not change the global pyplot backend. They take the JSON-ready dicts of
``to_dict()`` (or any object that has one), so this package imports nothing of the design
layer whose results it draws.
"""

from netdesign.plots.budgets import plot_budgets
from netdesign.plots.design import draw_network, draw_weight_matrix, plot_design
from netdesign.plots.study import plot_study

__all__ = ["draw_network", "draw_weight_matrix", "plot_budgets", "plot_design", "plot_study"]
