"""Collision risk against the weight budget, from certified max-lambda_2 designs.

For each budget the design layer finds the certified lambda_2-maximising weights on
two candidate sets of the paper's case study (11 vehicles): the complete graph and
the 4-cycle, under the stability ceiling. The figure shows the exact worst-case EVaR
of each designed network with Theorem 2's upper bound (corrected), the smallest
budget whose certified worst-case EVaR meets a target (the reverse problem), and
the designs' lambda_2 and lambda_n, which saturate at the ceiling.

Usage::

    python3 examples/risk_vs_budget.py [--out DIR] [--quick] [--target-risk DELTA]

Writes ``DIR/risk_vs_budget.png`` (default ``./figures``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from _common import example_parser, save
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

import risk_core as rc
from netdesign import compare_budgets, minimize_budget_for_risk


def main(argv: list[str] | None = None) -> Path:
    parser = example_parser(__doc__.split("\n\n")[0])  # --quick: few budgets and a smaller platoon
    parser.add_argument("--target-risk", type=float, default=0.1,
                        help="EVaR target of the reverse problem (default 0.1)")
    args = parser.parse_args(argv)
    n = 7 if args.quick else 11
    params = rc.PlatoonParameters()
    budgets = np.geomspace(1.5 * (n - 1), 100.0 * (n - 1), 4 if args.quick else 14)
    sets = {f"complete:{n}": "C0", f"pcycle:{n}:4": "C1"}
    comparisons = {spec: compare_budgets(spec, budgets, params=params) for spec in sets}
    reverse = minimize_budget_for_risk(f"complete:{n}", target_risk=args.target_risk, params=params)

    def finite(xs: list[float]) -> np.ndarray:
        a = np.asarray(xs, dtype=float)
        return np.where(np.isfinite(a), a, np.nan)

    fig = Figure(figsize=(12, 4.6))
    ax1, ax2 = fig.subplots(1, 2)
    for spec, colour in sets.items():
        rows = comparisons[spec].rows
        b = np.array([r.budget for r in rows])
        ax1.plot(b, finite([r.worst_evar for r in rows]), "o-", color=colour, label=f"{spec}: exact worst-case EVaR")
        ax1.plot(b, finite([r.evar_upper if r.theorem_valid else r.spectrum_upper for r in rows]), "^--",
                 color=colour, alpha=0.7, label=f"{spec}: upper bound (Theorem 2)")
        ax2.plot(b, [r.lambda2 for r in rows], "o-", color=colour, label=f"{spec}: certified $\\lambda_2^*$")
        ax2.plot(b, [r.lambda_max for r in rows], "s:", color=colour, alpha=0.7, label=f"{spec}: $\\lambda_n$")
    ax1.axhline(args.target_risk, color="grey", lw=0.8)
    ax1.axvline(reverse.budget, color="C3", ls="-.",
                label=f"complete: min. budget for EVaR <= {args.target_risk:g} ({reverse.budget:.4g})")
    ax1.set_yscale("symlog", linthresh=1e-2)
    ax1.set_ylim(bottom=0)
    ax1.set_ylabel("EVaR of collision (dimensionless)")
    ax1.set_title(f"collision risk of max-$\\lambda_2$ designs, n = {n}")
    ceiling = comparisons[f"complete:{n}"].spec.ceiling
    ax2.plot(budgets, 2 * budgets / (n - 1), "k:", lw=0.8, label="$2B/(n-1)$ (complete, budget only)")
    ax2.axhline(ceiling, color="C3", ls="--", label=f"stability ceiling (-0.1%) {ceiling:.4g}")
    ax2.set_ylabel("eigenvalue (1/s)")
    ax2.set_title("spectrum of the designs")
    for ax in (ax1, ax2):
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(r"weight budget $B = \sum_e w_e$")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return save(fig, args.out, "risk_vs_budget.png", dpi=120,
                summary=f"minimum budget on complete:{n} for worst-case EVaR <= {args.target_risk:g}: "
                f"{reverse.budget:.6g} (lambda_2 >= {reverse.target_lambda2:.6g}, status {reverse.status})")


if __name__ == "__main__":
    main()
