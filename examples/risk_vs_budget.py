"""Collision risk against the weight budget: risk-minimal, lambda_2-max and uniform designs.
=========================================================================================

For each budget and two candidate sets of an n-vehicle platoon (the complete graph and
the range-limited band of radius 3) the budget comparison (a one-axis study) computes
three designs under the stability ceiling: the risk-minimal weights
(:func:`netdesign.minimize_risk`, a local optimum with a certified lower bound on the
global optimum where one is available), the certified lambda_2-maximising weights (the
paper's proxy) and uniform weights. The figure shows the exact worst-pair sigma of each
design with the certified band [lower bound, risk-minimal] shaded, the worst-pair EVaR of
each design, and the smallest budget whose certified worst-case EVaR meets a target on the
complete graph (the reverse problem of the lambda_2 design).

Usage::

    python3 examples/risk_vs_budget.py [--out DIR] [--quick] [--target-risk DELTA] [--workers N] [--random-starts K]

Writes ``DIR/risk_vs_budget.png`` (default ``./figures``). It designs 16 risk-minimal networks
(8 budgets, 2 candidate sets), each with its certified lower bound, plus the lambda_2 and uniform
designs: about 25 s on a quiet 2-core machine (48 s of CPU time against 87 s for the earlier
defaults of 10 budgets and 3 random starts per design, which took 41 s on a quiet machine);
``--quick`` (6 vehicles, 3 budgets) takes about a third of that, most of it fixed costs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from _common import example_parser, save
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

import risk_core as rc
from netdesign import compare_budgets, minimize_budget_for_risk
from netdesign.plots.budgets import STYLE, draw_budget_sigma


def main(argv: list[str] | None = None) -> Path:
    parser = example_parser(__doc__)  # --quick: few budgets and a smaller platoon
    parser.add_argument("--target-risk", type=float, default=0.1,
                        help="EVaR target of the reverse problem (default 0.1)")
    parser.add_argument("--workers", type=int, default=1, help="Dask worker processes (default 1: in-process)")
    parser.add_argument("--random-starts", type=int, default=0,
                        help="seeded random starts of each risk-minimal design besides the lambda_2-max and uniform "
                        "starts (default 0; the certified band shows how far each design can be from the optimum)")
    args = parser.parse_args(argv)
    n = 6 if args.quick else 11
    params = rc.PlatoonParameters()
    budgets = np.geomspace(1.5 * (n - 1), 60.0 * (n - 1), 3 if args.quick else 8)
    sets = (f"complete:{n}", f"band:{n}:3")
    comparisons = {spec: compare_budgets(spec, budgets, params=params, workers=args.workers,
                                         random_starts=args.random_starts) for spec in sets}
    reverse = minimize_budget_for_risk(f"complete:{n}", target_risk=args.target_risk, params=params)

    fig = Figure(figsize=(15, 4.6))
    axes = fig.subplots(1, 3)
    for ax, spec in zip(axes[:2], sets):
        rows = comparisons[spec].to_dict()["rows"]
        draw_budget_sigma(ax, rows)
        ax.set_yscale("log")
        ax.set_ylabel(r"worst-pair $\max_j \sigma_j$")
        ax.set_title(f"{spec}: worst-pair sigma of the three designs")
    ax3 = axes[2]
    for spec, ls in zip(sets, ("-", "--")):
        rows = comparisons[spec].rows
        b = np.array([r.budget for r in rows])
        for obj, key in (("risk", "risk_worst_evar"), ("lambda2", "worst_evar"), ("uniform", "uniform_worst_evar")):
            y = np.array([np.nan if getattr(r, key) is None else getattr(r, key) for r in rows], dtype=float)
            ax3.plot(b, np.where(np.isfinite(y), y, np.nan), "o" + ls, color=STYLE[obj][0], ms=3,
                     label=f"{spec}, {STYLE[obj][1]}")
    ax3.axhline(args.target_risk, color="grey", lw=0.8)
    ax3.axvline(reverse.budget, color="C3", ls="-.",
                label=f"complete, lambda_2 design: min. budget for EVaR <= {args.target_risk:g} ({reverse.budget:.4g})")
    ax3.set_yscale("symlog", linthresh=1e-2)
    ax3.set_ylim(bottom=0)
    ax3.set_ylabel("worst-pair EVaR (dimensionless; infinite values omitted)")
    ax3.set_title(f"collision risk, n = {n}")
    for ax in axes:
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(r"weight budget $B = \sum_e w_e$")
        ax.legend(fontsize=6)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    band = comparisons[sets[1]].rows
    ratio = max(r.sigma_max / r.risk_sigma_max for r in band if r.sigma_max and r.risk_sigma_max)
    return save(fig, args.out, "risk_vs_budget.png", dpi=120,
                summary=f"minimum budget on complete:{n} for worst-case EVaR <= {args.target_risk:g}: "
                f"{reverse.budget:.6g} (lambda_2 >= {reverse.target_lambda2:.6g}, status {reverse.status}); "
                f"on {sets[1]} the lambda_2-max design's worst sigma is up to {ratio:.3g}x the risk-minimal one")


if __name__ == "__main__":
    main()
