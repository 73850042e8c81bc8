"""Risk against delay: worst-pair sigma and EVaR of the paper's graphs as tau grows to the delay margin.
=====================================================================================================

For each p-cycle of the case study (``pcycle:11:p``, beta = 1/3) the delay margin
``tau_max = tau*(lambda_n)`` is exact (``risk_core.delay_margin``); sigma_max and the worst-pair EVaR
are evaluated exactly on a grid of delays up to ``tau_max (1 - 1e-5)``, where sigma grows without bound.
The script also measures whether every sigma_j is non-decreasing in tau on the grid and prints what it
found (see ``docs/guide/robustness.rst``).

    python examples/risk_vs_delay.py --out figures
"""

from __future__ import annotations

import numpy as np
from _common import CASE, COLORS, GRAPH_NAMES, example_parser, paper_graph, plt, save, set_style

import risk_core as rc


def risk_curve(graph: rc.PlatoonGraph, taus: np.ndarray, params: rc.PlatoonParameters = CASE):
    """Per-pair sigma (shape (len(taus), n-1)) and the worst-pair EVaR at each delay (exact)."""
    sigma = np.array([rc.steady_state(graph, tau=t, beta=params.beta, g=params.g).sigma for t in taus])
    evar = np.asarray(rc.evar(sigma.max(axis=1), d=params.d, c=params.c, eps=params.eps))
    return sigma, evar


def main() -> None:
    args = example_parser(__doc__).parse_args()
    set_style()
    points = 40 if args.quick else 300
    fig, (ax_s, ax_e) = plt.subplots(1, 2, figsize=(8.4, 3.6), layout="constrained")
    colors = plt.get_cmap("viridis")(np.linspace(0, 0.9, len(GRAPH_NAMES)))
    decreases = 0
    for color, (p, name) in zip(colors, sorted(GRAPH_NAMES.items())):
        g = paper_graph(p)
        tau_max = rc.delay_margin(g, beta=CASE.beta, tau=CASE.tau).tau_max
        taus = tau_max * np.concatenate([np.geomspace(1e-3, 0.9, points), 1 - np.geomspace(0.1, 1e-5, points // 2)])
        sigma, evar = risk_curve(g, taus)
        decreases += int(np.sum(np.diff(sigma, axis=0) < -1e-12 * sigma[1:]))
        ax_s.loglog(taus, sigma.max(axis=1), color=color, label=f"{name}, tau_max = {tau_max:.4g}")
        ax_s.axvline(tau_max, color=color, ls=":", lw=0.8)
        ax_e.semilogx(taus, np.where(np.isfinite(evar), evar, np.nan), color=color)
    for ax in (ax_s, ax_e):
        ax.axvline(CASE.tau, color="0.4", ls="--", lw=0.8)
        ax.set_xlabel("delay tau")
    ax_s.set_ylabel("max_j sigma_j (exact)")
    ax_e.set_ylabel("worst-pair EVaR (exact; gaps: infinite)")
    ax_e.plot([], [], color=COLORS["evar"], alpha=0)
    ax_s.legend(loc="upper left", fontsize=7)
    ax_s.set_title("sigma_max up to the delay margin (dotted)")
    ax_e.set_title(f"EVaR (d = {CASE.d:g}, eps = {CASE.eps:g}); dashed: tau = {CASE.tau:g}")
    finding = (f"sigma_j non-decreasing in tau at every grid point of every graph ({decreases} decreases)"
               if decreases == 0 else f"{decreases} decreases of some sigma_j between grid points")
    save(fig, args.out, "risk_vs_delay.png", summary=finding)


if __name__ == "__main__":
    main()
