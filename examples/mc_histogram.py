"""Monte Carlo check of the Gaussian steady state (not in the paper).
==================================================================

Simulates the delayed platoon (:func:`risk_core.simulation.simulate`, the modal scheme:
each mode of L stepped on its own grid with the delay a whole number of steps) on the
randomly weighted 4-cycle and draws

* ``mc_histogram.png``: (a) the histogram of one inter-vehicle distance with the
  exact Gaussian density ``N(d, sigma_j**2)`` and the VaR, CVaR and EVaR thresholds
  (exact, and from the samples); (b) the lower tail ``P(d_j <= x)``: samples with a
  95 % band, the Gaussian value, and the Chernoff certificate behind EVaR.
* ``mc_sigma.png``: sigma_j of every pair, Monte Carlo with 95 % intervals against
  the exact value of :func:`risk_core.steady_state`.

    python examples/mc_histogram.py --out figures
"""

from __future__ import annotations

import numpy as np
from _common import CASE, COLORS, LABELS, example_parser, paper_graph, plt, save, set_style
from scipy.special import ndtr
from scipy.stats import norm

import risk_core as rc
from risk_core.simulation import simulate


def main() -> None:
    p = example_parser(__doc__)
    p.add_argument("--paths", type=int, default=1000, help="independent paths (default 1000)")
    p.add_argument("--horizon", type=float, default=60.0, help="measured time per path (default 60)")
    p.add_argument("--pair", type=int, default=None, help="pair to draw (default: the one with the largest sigma)")
    p.add_argument("--seed", type=int, default=0, help="seed of the weights and the simulation (default 0)")
    args = p.parse_args()
    paths, horizon = (100, 20.0) if args.quick else (args.paths, args.horizon)
    set_style()
    graph = paper_graph(4, random_weights=True, seed=args.seed)
    res = simulate(graph, CASE, paths=paths, horizon=horizon, seed=args.seed, return_samples=True, progress=False)
    sig_exact = np.array([q.sigma_exact for q in res.pairs])
    j = int(np.argmax(sig_exact)) if args.pair is None else args.pair - 1
    pr = res.pairs[j]
    x = res.samples[:, j]
    d, s = CASE.d, pr.sigma_exact
    settings = (f"{res.paths} paths x {res.horizon:g} s, dt = {res.dt:g}, burn-in {res.burn_in:.3g} s, "
                f"{x.size} samples")

    fig, (ax, tail) = plt.subplots(1, 2, figsize=(8.8, 4.4), layout="constrained")
    ax.hist(x, bins=80, density=True, color="0.75", edgecolor="0.55", lw=0.3, label="Monte Carlo")
    grid = np.linspace(d - 4.5 * s, d + 4.5 * s, 400)
    ax.plot(grid, norm.pdf(grid, d, s), "k-", lw=1.3, label=f"N(d, $\\sigma_j^2$), $\\sigma_j$ = {s:.4f}")
    for m in rc.MEASURES:
        t_exact = float(rc.threshold(m, s, d=d, eps=CASE.eps))
        t_mc = float(rc.sample_threshold(x, m, eps=CASE.eps)[0])
        ax.axvline(t_exact, color=COLORS[m], lw=1.5, label=f"{LABELS[m]} threshold: {t_exact:.3f} exact")
        ax.axvline(t_mc, color=COLORS[m], lw=1.2, ls="--", label=f"{LABELS[m]} threshold: {t_mc:.3f} samples")
    ax.axvline(d / CASE.c, color="k", ls=":", lw=1, label=f"d/c = {d / CASE.c:.3f} (edge of $W_0$)")
    ax.set_xlabel(f"distance $\\bar d_{{{pr.pair}}}$ (distance units)")
    ax.set_ylabel("probability density (1/distance)")
    ax.set_title(f"(a) pair {pr.pair}, 4-cycle with weights in [0.8, 1.2]")
    ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)

    xs = np.linspace(d - 4 * s, d - 0.05 * s, 60)
    srt = np.sort(x)
    p_mc = np.searchsorted(srt, xs, side="right") / x.size
    records = res.samples.shape[0] // (res.paths * res.batches_per_path)  # samples are grouped by unit
    per_unit = (res.samples[:, j].reshape(-1, records)[:, :, None] <= xs[None, None, :]).mean(axis=1)
    half = 1.96 * per_unit.std(axis=0, ddof=1) / np.sqrt(per_unit.shape[0])
    tail.fill_between(xs, np.maximum(p_mc - half, 1e-7), p_mc + half, color="0.8", label="samples, 95 % band")
    tail.plot(xs, np.where(p_mc > 0, p_mc, np.nan), "k.", ms=3, label="samples")
    tail.plot(xs, ndtr((xs - d) / s), "-", color=COLORS["var"], lw=1.3, label="Gaussian $\\Phi((x-d)/\\sigma_j)$")
    tail.plot(xs, rc.chernoff_bound(xs, s, d=d), "-", color=COLORS["evar"], lw=1.3,
              label="Chernoff $e^{-(d-x)^2/(2\\sigma_j^2)}$")
    tail.axhline(CASE.eps, color="0.3", ls=":", lw=1, label=f"$\\varepsilon$ = {CASE.eps:g}")
    tail.set_yscale("log")
    tail.set_ylim(max(0.3 / x.size, 1e-6), 1.2)
    tail.set_xlabel("x (distance units)")
    tail.set_ylabel("$P(\\bar d_j \\leq x)$")
    tail.set_title("(b) lower tail and its certificate")
    tail.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)
    fig.suptitle(f"Monte Carlo steady state: {settings}", fontsize=8)
    save(fig, args.out, "mc_histogram.png")

    fig, ax = plt.subplots(figsize=(4.8, 3.2), layout="constrained")
    pairs = np.array([q.pair for q in res.pairs])
    mc = np.array([q.sigma_mc for q in res.pairs])
    ci = np.array([q.sigma_ci for q in res.pairs])
    ax.errorbar(pairs - 0.1, mc, yerr=[mc - ci[:, 0], ci[:, 1] - mc], fmt="o", ms=4, capsize=2, color="k",
                label="Monte Carlo, 95 % interval")
    ax.plot(pairs + 0.1, sig_exact, "D", ms=4, color=COLORS["cvar"], label="exact (risk_core.steady_state)")
    ax.set_xticks(pairs)
    ax.set_xlabel("pair j (vehicles j-1, j)")
    ax.set_ylabel("$\\sigma_j$ (distance units)")
    ax.set_title(f"4-cycle, weights in [0.8, 1.2]; largest error {100 * res.max_rel_error:.2f} %", fontsize=8)
    ax.legend(fontsize=7)
    save(fig, args.out, "mc_sigma.png")


if __name__ == "__main__":
    main()
