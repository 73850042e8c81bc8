"""Fig. 1 and Fig. 4(a) of the paper: the three regions of EVaR (Theorem 1).
=========================================================================

With ``d_eps = d / sqrt(-ln eps)`` and ``kappa = d_eps / (sqrt(2) sigma)``, EVaR is 0
for ``kappa >= c/(c-1)``, ``1/(1 - 1/kappa) - c`` for ``1 < kappa < c/(c-1)`` and
infinite for ``kappa <= 1``.

* ``fig1_risk_geometry.png``: ``d_eps`` against ``sqrt(2) sigma``; the regions are
  wedges bounded by the lines of slope 1 and ``c/(c-1)``. The worst pair of each
  topology of the case study is marked (all share ``d_eps``).
* ``fig4a_evar_vs_kappa.png``: EVaR against ``kappa``, with the same pairs.

    python examples/risk_geometry.py --out figures
"""

from __future__ import annotations

import numpy as np
from _common import CASE, COLORS, GRAPH_NAMES, example_parser, paper_graph, plt, save, set_style

import risk_core as rc

REGION = {"inf": ("#f4c7c3", "EVaR = $\\infty$ ($\\kappa_\\varepsilon \\leq 1$)"),
          "mid": ("#fde9b8", "0 < EVaR < $\\infty$"),
          "zero": ("#cfe8cf", "EVaR = 0 ($\\kappa_\\varepsilon \\geq c/(c-1)$)")}
MARKERS = {10: "o", 8: "s", 6: "D", 4: "^", 2: "v"}


def worst_pairs() -> list[tuple[str, float, str]]:
    """(label, largest sigma_j, marker) for the topologies of the case study."""
    out = []
    for top in (10, 8, 6, 4, 2):
        sigma = rc.steady_state(paper_graph(top), tau=CASE.tau, beta=CASE.beta, g=CASE.g).sigma
        out.append((GRAPH_NAMES[top], float(sigma.max()), MARKERS[top]))
    return out


def main() -> None:
    args = example_parser(__doc__).parse_args()
    set_style()
    c, d, eps = CASE.c, CASE.d, CASE.eps
    d_eps = d / np.sqrt(-np.log(eps))
    slope_zero = c / (c - 1)
    pairs = worst_pairs()

    # Fig. 1: d_eps against sqrt(2) sigma.
    fig, ax = plt.subplots(figsize=(6.6, 3.8), layout="constrained")
    xmax = 1.15 * max(np.sqrt(2) * s for _, s, _ in pairs if np.isfinite(s))
    ymax = 1.5 * d_eps
    x = np.linspace(0.0, xmax, 1001)
    edge_zero = np.minimum(slope_zero * x, ymax)
    edge_inf = np.minimum(x, ymax)
    ax.fill_between(x, 0, edge_inf, color=REGION["inf"][0], lw=0, label=REGION["inf"][1])
    ax.fill_between(x, edge_inf, edge_zero, color=REGION["mid"][0], lw=0, label=REGION["mid"][1])
    ax.fill_between(x, edge_zero, ymax, color=REGION["zero"][0], lw=0, label=REGION["zero"][1])
    ax.plot(x, x, "k-", lw=1)
    ax.plot(x, slope_zero * x, "k--", lw=1)
    ax.annotate("$\\kappa_\\varepsilon = 1$ (slope 1)", (0.9 * ymax, 0.9 * ymax), xytext=(8, -2),
                textcoords="offset points", fontsize=8)
    ax.annotate(f"$\\kappa_\\varepsilon = c/(c-1)$ (slope {slope_zero:.3g})", (0.95 * ymax / slope_zero, 0.95 * ymax),
                xytext=(6, -2), textcoords="offset points", fontsize=8)
    ax.axhline(d_eps, color="0.3", lw=0.8, ls=":")
    ax.annotate(f"$d_\\varepsilon$ = {d_eps:.3f}", (0.7 * xmax, d_eps), xytext=(0, 3), textcoords="offset points",
                ha="center", fontsize=8)
    for label, s, mk in pairs:
        ax.plot(np.sqrt(2) * s, d_eps, mk, color="k", mfc="w", ms=6, label=f"worst pair, {label}")
    ax.set_xlim(0, xmax)
    ax.set_ylim(0, ymax)
    ax.set_xlabel("$\\sqrt{2}\\,\\sigma_j$ (distance units)")
    ax.set_ylabel("$d_\\varepsilon = d / \\sqrt{-\\ln \\varepsilon}$ (distance units)")
    ax.set_title(f"Risk geometry of EVaR: d = {d:g}, $\\varepsilon$ = {eps:g}, c = {c:g}")
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=7)
    save(fig, args.out, "fig1_risk_geometry.png")

    # Fig. 4(a): EVaR against kappa.
    fig, ax = plt.subplots(figsize=(4.6, 3.4), layout="constrained")
    kappa = np.linspace(1.0005, 1.25 * slope_zero, 2000)
    evar = np.maximum(1 / (1 - 1 / kappa) - c, 0.0)
    ytop = 12.0
    ax.axvspan(0, 1, color=REGION["inf"][0], label=REGION["inf"][1])
    ax.axvspan(1, slope_zero, color=REGION["mid"][0], label=REGION["mid"][1])
    ax.axvspan(slope_zero, kappa[-1], color=REGION["zero"][0], label=REGION["zero"][1])
    ax.plot(kappa, evar, "-", color=COLORS["evar"], lw=2, label="Theorem 1")
    ax.axvline(1, color="k", lw=0.8, ls="--")
    for label, s, mk in pairs:
        k = d_eps / (np.sqrt(2) * s)
        e = float(rc.evar(s, d=d, c=c, eps=eps))
        if np.isfinite(e):
            ax.plot(k, e, mk, color="k", mfc="w", ms=6, label=f"worst pair, {label}")
        else:
            ax.plot(max(k, 0.02), ytop, mk, color="k", mfc="w", ms=6, clip_on=False,
                    label=f"{label} (EVaR = $\\infty$)")
    ax.set_xlim(0, kappa[-1])
    ax.set_ylim(0, ytop)
    ax.set_xlabel("$\\kappa_\\varepsilon = d_\\varepsilon / (\\sqrt{2}\\,\\sigma_j)$")
    ax.set_ylabel("EVaR (dimensionless)")
    ax.set_title(f"EVaR against $\\kappa_\\varepsilon$ (c = {c:g}; "
                 f"zero risk from $\\kappa_\\varepsilon$ = {slope_zero:.3g})")
    ax.legend(loc="upper right", fontsize=7, framealpha=0.9)
    save(fig, args.out, "fig4a_evar_vs_kappa.png")


if __name__ == "__main__":
    main()
