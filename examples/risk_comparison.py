"""Fig. 3 of the paper: VaR, CVaR and EVaR of every pair for four topologies.
==========================================================================

Complete graph and the 8-, 6- and 4-cycle on 11 vehicles (``pcycle:11:P``), with
unit weights (top row) and weights drawn uniformly from [0.8, 1.2] (bottom row,
seeded). Exact steady-state values from :func:`risk_core.assess_risk`; CVaR uses
the lower tail (PAPER-NOTES item 1), so VaR <= CVaR <= EVaR everywhere. One
logarithmic risk axis for all panels, so topologies compare at a glance; a
zero risk (safe pair) is drawn as a downward triangle on the bottom edge.

    python examples/risk_comparison.py --out figures
"""

from __future__ import annotations

import numpy as np
from _common import CASE, COLORS, GRAPH_NAMES, LABELS, example_parser, paper_graph, plt, save, set_style

import risk_core as rc

TOPOLOGIES = (10, 8, 6, 4)


def main() -> None:
    p = example_parser(__doc__)
    p.add_argument("--seed", type=int, default=0, help="seed of the random weights (default 0)")
    args = p.parse_args()
    set_style()
    fig, axes = plt.subplots(2, len(TOPOLOGIES), figsize=(10, 5.4), sharex=True, sharey=True,
                             layout="constrained")
    floor = 1e-2
    for row, random_weights in enumerate((False, True)):
        for col, top in enumerate(TOPOLOGIES):
            ax = axes[row, col]
            report = rc.assess_risk(paper_graph(top, random_weights=random_weights, seed=args.seed), CASE)
            pairs = np.array([q.pair for q in report.pairs])
            for k, m in enumerate(rc.MEASURES):
                vals = np.array([getattr(q, m) for q in report.pairs])
                x = pairs + (k - 1) * 0.15
                pos = vals > 0
                ax.plot(x[pos], vals[pos], "o", ms=4, color=COLORS[m], label=LABELS[m] if row == col == 0 else None)
                if not pos.all():
                    ax.plot(x[~pos], np.full((~pos).sum(), floor), "v", ms=5, color=COLORS[m], clip_on=False)
            ax.set_title(f"{GRAPH_NAMES[top]}, " + ("w in [0.8, 1.2]" if random_weights else "w = 1")
                         + f"\n$\\lambda_2$ = {report.eigenvalues[1]:.3g}, $\\lambda_n$ = {report.eigenvalues[-1]:.3g}")
            ax.set_xticks(pairs)
            ax.set_yscale("log")
            ax.set_ylim(floor, 100)
            if row == 1:
                ax.set_xlabel("pair j (vehicles j-1, j)")
            if col == 0:
                ax.set_ylabel("risk (dimensionless)")
    fig.suptitle(f"Collision risk per pair: n = 11, $\\varepsilon$ = {CASE.eps:g}, d = {CASE.d:g}, c = {CASE.c:g}, "
                 f"$\\tau$ = {CASE.tau:g}, $\\beta$ = {CASE.beta:.3g}, g = {CASE.g:g}")
    axes[0, 0].legend(loc="upper center", ncol=3, handletextpad=0.2, columnspacing=0.8)
    save(fig, args.out, "fig3_risk_comparison.png")


if __name__ == "__main__":
    main()
