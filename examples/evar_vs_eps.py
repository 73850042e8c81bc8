"""Fig. 5 of the paper: EVaR against the level epsilon for the 6-cycle (``pcycle:11:6``).
======================================================================================

(a) EVaR of every pair of the randomly weighted 6-cycle (weights U[0.8, 1.2],
seeded) at a few levels; (b) the continuous curve for unit weights, where all
pairs share one sigma, with VaR and CVaR for reference. EVaR is infinite for
``eps <= exp(-d**2 / (2 sigma**2))`` and zero for ``eps >= exp(-(d - d/c)**2 / (2 sigma**2))``;
both edges are marked.

    python examples/evar_vs_eps.py --out figures
"""

from __future__ import annotations

import numpy as np
from _common import CASE, COLORS, LABELS, example_parser, paper_graph, plt, save, set_style

import risk_core as rc

LEVELS = (0.05, 0.10, 0.15)


def main() -> None:
    p = example_parser(__doc__)
    p.add_argument("--seed", type=int, default=0, help="seed of the random weights (default 0)")
    args = p.parse_args()
    set_style()
    c, d = CASE.c, CASE.d
    fig, (left, right) = plt.subplots(1, 2, figsize=(8.4, 3.4), layout="constrained")

    sigma = rc.steady_state(paper_graph(6, random_weights=True, seed=args.seed), tau=CASE.tau, beta=CASE.beta,
                            g=CASE.g).sigma
    pairs = np.arange(1, sigma.size + 1)
    shades = ("#1b5e20", "#77AC30", "#c5e1a5")
    for i, (eps, col) in enumerate(zip(LEVELS, shades)):
        e = np.asarray(rc.evar(sigma, d=d, c=c, eps=eps))
        left.plot(pairs + (i - 1) * 0.15, e, "o-", ms=4, lw=0.8, color=col, mec="k", mew=0.4,
                  label=f"$\\varepsilon$ = {eps:g}")
    left.set_xticks(pairs)
    left.set_xlabel("pair j (vehicles j-1, j)")
    left.set_ylabel("EVaR (dimensionless)")
    left.set_ylim(bottom=0)
    left.set_title(f"(a) 6-cycle, weights in [0.8, 1.2] (seed {args.seed})")
    left.legend()

    s = float(rc.steady_state(paper_graph(6), tau=CASE.tau, beta=CASE.beta, g=CASE.g).sigma.max())
    eps = np.geomspace(1e-4, 0.999, 300 if args.quick else 3000)
    for m in rc.MEASURES:
        risk = np.array([float(getattr(rc, m)(s, d=d, c=c, eps=x)) for x in eps])  # eps is a scalar argument
        right.plot(eps, np.where(np.isfinite(risk), risk, np.nan), color=COLORS[m], lw=2 if m == "evar" else 1.2,
                   label=LABELS[m])
    eps_inf = np.exp(-d * d / (2 * s * s))
    eps_zero = np.exp(-(d - d / c) ** 2 / (2 * s * s))
    right.axvline(eps_inf, color="k", ls="--", lw=1, label=f"EVaR = $\\infty$ for $\\varepsilon \\leq$ {eps_inf:.3g}")
    right.axvline(eps_zero, color="0.4", ls=":", lw=1.2, label=f"EVaR = 0 for $\\varepsilon \\geq$ {eps_zero:.3g}")
    right.set_xscale("log")
    right.set_ylim(0, 10)
    right.set_xlim(eps[0], 1)
    right.set_xlabel("level $\\varepsilon$")
    right.set_ylabel("risk (dimensionless)")
    right.set_title(f"(b) 6-cycle, unit weights ($\\sigma_j$ = {s:.4f})")
    right.legend(fontsize=7)
    fig.suptitle(f"EVaR against $\\varepsilon$: d = {d:g}, c = {c:g}, $\\tau$ = {CASE.tau:g}, "
                 f"$\\beta$ = {CASE.beta:.3g}")
    save(fig, args.out, "fig5_evar_vs_eps.png")


if __name__ == "__main__":
    main()
