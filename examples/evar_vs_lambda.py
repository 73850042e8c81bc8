"""Fig. 4(b) of the paper: the EVaR bound of Theorem 2 against a Laplacian eigenvalue.
===================================================================================

``E(lambda)`` is Theorem 1 at ``kappa* = d_eps / (2 sqrt(c1 f(lambda tau, beta tau)))``
(PAPER-NOTES items 2-3): the worst-case bound when ``lambda = lambda_2`` and the
inherent-risk bound when ``lambda = lambda_n``. It is infinite where ``kappa* <= 1``,
i.e. where ``4 c1 f(lambda tau, beta tau) >= d_eps**2``. That happens twice: for
small ``lambda`` (the vertical asymptote the paper puts near 2.5; the theory puts
it at the root computed here, about 3.68 for the case study) and again just
below the stability ceiling, where ``f`` blows up. Between them ``f`` is not
monotone: it has its minimum at the monotone ceiling ``lambda*`` (PAPER-NOTES
item 4), which is marked. The paper's graphs are marked on the curve at their ``lambda_2``
and ``lambda_n``, i.e. at the two bounds they get (one above the axis, or infinite, on its top edge).

    python examples/evar_vs_lambda.py --out figures
"""

from __future__ import annotations

import numpy as np
from _common import CASE, COLORS, GRAPH_NAMES, example_parser, paper_graph, plt, save, set_style
from scipy.optimize import brentq

import risk_core as rc


def kappa_star(lam: np.ndarray | float, params: rc.PlatoonParameters = CASE) -> np.ndarray | float:
    """``d_eps / (2 sqrt(c1 f(lambda tau, beta tau)))`` (0 outside S)."""
    c1 = rc.variance_constant(tau=params.tau, g=params.g)
    f = rc.delay_integral(np.asarray(lam, dtype=float) * params.tau, params.beta * params.tau)
    d_eps = params.d / np.sqrt(-np.log(params.eps))
    return d_eps / (2 * np.sqrt(c1 * f))


def kappa_crossings(level: float, params: rc.PlatoonParameters = CASE) -> tuple[float, float]:
    """The two eigenvalues where ``kappa*(lambda) = level``, below and above the monotone ceiling.

    ``kappa*`` increases on ``(0, lambda*)`` and decreases on ``(lambda*, lambda_bar)``;
    each branch is solved with Brent's method on ``ln kappa* - ln level``. ``nan``
    where ``kappa*`` never reaches ``level``.
    """
    lam_star = rc.monotone_ceiling(params.beta, params.tau)
    ceiling = rc.stability_ceiling(params.beta, params.tau)

    def g(lam: float) -> float:
        return float(np.log(kappa_star(lam, params)) - np.log(level))

    if g(lam_star) <= 0:
        return float("nan"), float("nan")
    low = brentq(g, 1e-9 * lam_star, lam_star, xtol=1e-13, rtol=1e-13)
    high = brentq(g, lam_star, ceiling * (1 - 1e-12), xtol=1e-13, rtol=1e-13)
    return float(low), float(high)


def main() -> None:
    args = example_parser(__doc__).parse_args()
    set_style()
    p = CASE
    c1 = rc.variance_constant(tau=p.tau, g=p.g)
    ceiling = rc.stability_ceiling(p.beta, p.tau)
    lam_star = rc.monotone_ceiling(p.beta, p.tau)
    inf_low, inf_high = kappa_crossings(1.0)
    zero_low, zero_high = kappa_crossings(p.c / (p.c - 1))
    n_points = 400 if args.quick else 4000
    lam = np.concatenate([np.geomspace(0.2, 0.9 * ceiling, n_points // 2),
                          ceiling * (1 - np.geomspace(0.1, 1e-8, n_points // 2))])
    sigma = np.sqrt(2 * c1 * rc.delay_integral(lam * p.tau, p.beta * p.tau))
    evar = np.asarray(rc.evar(sigma, d=p.d, c=p.c, eps=p.eps))
    ymax = 10.0

    fig, (ax, zoom) = plt.subplots(1, 2, figsize=(8.4, 4.2), width_ratios=(2.2, 1), layout="constrained")
    finite = np.where(np.isfinite(evar), evar, np.nan)
    ax.plot(lam, finite, color=COLORS["evar"], lw=2, label="EVaR bound $E(\\lambda)$: Theorem 1 at $\\kappa^*$")
    ax.axvspan(lam[0], inf_low, color="#f4c7c3", lw=0, label="$\\kappa^* \\leq 1$: EVaR = $\\infty$")
    ax.axvspan(inf_high, ceiling * 1.05, color="#f4c7c3", lw=0)
    ax.axvline(inf_low, color="k", ls="--", lw=1, label="$\\kappa^* = 1$ ($4 c_1 f = d_\\varepsilon^2$)")
    ax.axvline(lam_star, color="#7E2F8E", ls="-.", lw=1, label=f"monotone ceiling $\\lambda^*$ = {lam_star:.5g}")
    ax.axvline(ceiling, color="#A2142F", ls=":", lw=1.2, label=f"stability ceiling $\\bar\\lambda$ = {ceiling:.6g}")
    # zoom: lambda - lambda_bar in units of 1e-3
    milli = (lam - ceiling) * 1e3
    zoom.plot(milli, finite, color=COLORS["evar"], lw=2)
    zoom.axvspan((inf_high - ceiling) * 1e3, 1.0, color="#f4c7c3", lw=0)
    zoom.axvline((inf_high - ceiling) * 1e3, color="k", ls="--", lw=1)
    zoom.axvline(0.0, color="#A2142F", ls=":", lw=1.2)
    zoom.set_xlim(1.6 * (zero_high - ceiling) * 1e3, 0.3 * (ceiling - zero_high) * 1e3)
    zoom.set_xlabel("$\\lambda - \\bar\\lambda$ ($10^{-3}$/time)")
    for a in (ax, zoom):
        a.set_ylim(0, ymax)
    ax.set_xlabel("Laplacian eigenvalue $\\lambda$ (1/time)")
    ax.set_xscale("log")
    ax.set_xlim(lam[0], ceiling * 1.05)
    ax.set_ylabel("EVaR (dimensionless)")
    ax.annotate(f"asymptote at $\\lambda$ = {inf_low:.4g}\n(the paper reads $\\approx$ 2.5)", (inf_low, 0.42 * ymax),
                xytext=(6, 0), textcoords="offset points", fontsize=8)
    ax.annotate(f"EVaR = 0 for\n{zero_low:.4g} $\\leq \\lambda \\leq$ {zero_high:.7g}",
                (np.sqrt(zero_low * zero_high), 0.3), ha="center", fontsize=8)
    # the paper's graphs: lambda_2 and lambda_n on the curve, at the bounds they give (Theorem 2: the
    # worst-case bound at lambda_2, the inherent-risk bound at lambda_n); one above the axis (or inf) sits on the top edge
    for top, mk in ((2, "v"), (4, "^"), (6, "D"), (8, "s"), (10, "o")):
        eig = np.linalg.eigvalsh(paper_graph(top).laplacian())[1:]
        ends = np.array([eig.min(), eig.max()])
        b = rc.spectral_bounds(np.concatenate([[0.0], ends]), tau=p.tau, beta=p.beta, g=p.g, d=p.d, c=p.c, eps=p.eps)
        heights = np.array([b.upper, b.lower])
        ax.plot(ends, np.minimum(heights, 0.985 * ymax), mk, color="k", mfc="w", ms=6, clip_on=False, zorder=4,
                label=f"$\\lambda_2$, $\\lambda_n$: {GRAPH_NAMES[top]}")
    ax.set_title("EVaR bound against $\\lambda$")
    zoom.set_title(f"zoom at the ceiling: EVaR jumps from 0\n(at {zero_high:.7g}) to $\\infty$ (at {inf_high:.7g})")
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=3, fontsize=7, frameon=False)
    fig.suptitle(f"Theorem 2 (corrected): $\\tau$ = {p.tau:g}, $\\beta$ = {p.beta:.3g}, g = {p.g:g}, d = {p.d:g}, "
                 f"c = {p.c:g}, $\\varepsilon$ = {p.eps:g}")
    save(fig, args.out, "fig4b_evar_vs_lambda.png")


if __name__ == "__main__":
    main()
