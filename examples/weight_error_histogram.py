"""Weight errors: distribution of the worst-pair sigma when every weight is w_e (1 + delta_e), delta_e ~ U[-rho, rho].
===================================================================================================================

The paper's random case draws weights from U[0.8, 1.2], i.e. rho = 0.2 around unit weights. For the
case study's 4-cycle the script draws seeded perturbations, computes the exact sigma_max of each draw,
and marks the nominal value, the worst case found by the local search and the certified upper bound over
the whole box (``risk_core.worst_case_sigma``), so the histogram sits inside a proven bracket.

    python examples/weight_error_histogram.py --out figures
"""

from __future__ import annotations

from _common import CASE, example_parser, paper_graph, plt, save, set_style

import risk_core as rc


def main() -> None:
    args = example_parser(__doc__).parse_args()
    set_style()
    rho = 0.2
    g = paper_graph(4)
    draws = 200 if args.quick else 4000
    mc = rc.weight_error_distribution(g, rho, CASE, draws=draws, seed=1)
    wc = rc.worst_case_sigma(g, rho, CASE, seed=1, starts=3 if args.quick else 6)
    fig, ax = plt.subplots(figsize=(5.6, 3.6), layout="constrained")
    ax.hist(mc.samples, bins=30 if args.quick else 60, color="#0072BD", alpha=0.75, density=True,
            label=f"{draws} draws (exact sigma each)")
    for x, color, ls, label in ((mc.sigma_nominal, "k", "-", "nominal"), (wc.sigma_found, "C1", "--", "worst found"),
                                (wc.sigma_upper, "C3", ":", "certified upper bound")):
        ax.axvline(x, color=color, ls=ls, lw=1.2, label=f"{label} {x:.4g}")
    est, lo, hi = mc.quantiles[0.95]
    ax.axvspan(lo, hi, color="0.7", alpha=0.4, label=f"95 % quantile {est:.4g} (95 % interval)")
    ax.set_xlabel("max_j sigma_j")
    ax.set_ylabel("density")
    ax.set_title(f"pcycle:11:4, weights (1 + delta), |delta| <= {rho:g}")
    ax.legend(fontsize=7)
    save(fig, args.out, "weight_error_histogram.png",
         summary=f"sigma_max in [{mc.samples.min():.4g}, {mc.samples.max():.4g}] over the draws; box bracket "
                 f"[{wc.sigma_found:.4g}, {wc.sigma_upper:.4g}]")


if __name__ == "__main__":
    main()
