"""A certified lambda_2-maximising network drawn with edge widths proportional to weights.
=======================================================================================

Designs the range-limited platoon of ``problems/data/band20_range_limited.toml``
(20 vehicles whose radios reach 3 vehicles ahead and behind: 54 candidate edges) with a
budget of 600 (``--quick``: band:10:2 with the same weight per link, 600/54) and draws it
as an arc diagram next to the uniform-weight band network with the same budget, with both networks' exact per-pair EVaR. Maximising lambda_2 improves
Theorem 2's worst-case *bound*, not necessarily the actual risk of every pair: here
the uniform network, whose larger eigenvalues damp neighbour distances better,
has the lower worst-case EVaR.

Usage::

    python3 examples/designed_network.py [--out DIR] [--quick]

Writes ``DIR/designed_network.png`` (default ``./figures``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from _common import example_parser, save
from matplotlib.figure import Figure

import risk_core as rc
from netdesign import maximize_lambda2
from netdesign.plots import draw_network

BAND_20_3_EDGES = 19 + 18 + 17  # pairs at distance 1, 2 and 3 among 20 vehicles: 54 edges


def main(argv: list[str] | None = None) -> Path:
    args = example_parser(__doc__).parse_args(argv)  # --quick: a 10-vehicle platoon
    n, reach = (10, 2) if args.quick else (20, 3)
    params = rc.PlatoonParameters()
    candidates = f"band:{n}:{reach}"
    per_link = 600.0 / BAND_20_3_EDGES  # a budget of 600 on band:20:3, the same weight per link elsewhere
    uniform = rc.graph_from_spec(candidates, weight=per_link)
    budget = per_link * uniform.weights.size
    result = maximize_lambda2(candidates, budget=budget, params=params)
    base = rc.assess_risk(uniform, params)

    fig = Figure(figsize=(13, 8))
    grid = fig.add_gridspec(2, 2, height_ratios=[1, 1], width_ratios=[2.3, 1])
    ax1 = fig.add_subplot(grid[0, 0])
    draw_network(ax1, result.graph, title=f"designed ({result.status}): lambda_2 = {result.lambda2:.4g}, "
                 f"{result.certificate.edges_used} edges, budget {budget:.4g}")
    ax2 = fig.add_subplot(grid[1, 0])
    draw_network(ax2, uniform, title=f"uniform weights on {candidates}: lambda_2 = {base.eigenvalues[1]:.4g}, "
                 f"same budget")
    ax3 = fig.add_subplot(grid[:, 1])
    pairs = np.arange(1, n)
    ax3.plot(pairs, [p.evar for p in result.risk.pairs], "o-", label="designed")
    ax3.plot(pairs, [p.evar for p in base.pairs], "s--", label="uniform")
    ax3.set_xlabel("pair j (vehicles j-1, j)")
    ax3.set_ylabel("EVaR of collision (dimensionless)")
    ax3.set_title(f"per-pair EVaR (eps = {params.eps:g}, d = {params.d:g})")
    ax3.legend()
    ax3.grid(alpha=0.3)
    fig.tight_layout()
    return save(fig, args.out, "designed_network.png", dpi=110,
                summary=f"designed lambda_2 = {result.lambda2:.6g} vs uniform {base.eigenvalues[1]:.6g}; "
                f"worst EVaR {result.risk.worst('evar'):.4g} vs {base.worst('evar'):.4g}")


if __name__ == "__main__":
    main()
