"""The delay integral f(s1, s2) over the stability region S (not in the paper).
============================================================================

(a) ``log10 f`` over S, with the stability boundary ``s1 = a* sin a*`` and the
monotone ceiling ``s1*(s2)`` where ``f(., s2)`` has its minimum: Theorem 2's bounds
from lambda_2 and lambda_n hold only below that curve (PAPER-NOTES item 4).
(b) sections at fixed ``s2``: ``f`` relative to the delay-free approximation
``pi / (s1**2 s2)``: close to 1 only when both ``s1`` and ``s2`` are small (the
delay is short against every time scale of the loop), unbounded at the boundary;
the minimum of ``f`` is marked. The case study
(``s2 = beta tau = 1/300``) is marked. f comes from :func:`risk_core.delay_integral`
(exact, delay Lyapunov matrix), ``s1*`` from :func:`risk_core.monotone_ceiling_s1`.

    python examples/delay_integral_map.py --out figures
"""

from __future__ import annotations

import numpy as np
from _common import CASE, example_parser, plt, save, set_style

import risk_core as rc


def main() -> None:
    args = example_parser(__doc__).parse_args()
    set_style()
    n = 60 if args.quick else 300
    s2 = np.geomspace(1e-3, 0.995, n)
    # s1 as a fraction of the boundary value, refined towards the boundary where f blows up
    frac = np.concatenate([np.linspace(0.01, 0.9, n // 2, endpoint=False), 1 - np.geomspace(0.1, 1e-5, n - n // 2)])
    limit = rc.stability_limit_s1_array(s2)
    S2, FR = np.meshgrid(s2, frac)
    S1 = FR * limit[None, :]
    f = rc.delay_integral(S1, S2)
    s2_curve = np.geomspace(1e-3, 0.99, 30 if args.quick else 120)
    s1_star = np.array([rc.monotone_ceiling_s1(float(x))[0] for x in s2_curve])
    s2_fine = np.geomspace(1e-3, 0.999999, 600)
    boundary = rc.stability_limit_s1_array(s2_fine)
    case_s2 = CASE.beta * CASE.tau

    fig, (ax, right) = plt.subplots(1, 2, figsize=(8.8, 3.7), layout="constrained")
    logf = np.log10(f)
    lo, hi = np.percentile(logf, [1, 97])
    mesh = ax.pcolormesh(S2, S1, np.clip(logf, lo, hi), cmap="viridis", shading="gouraud", rasterized=True)
    fig.colorbar(mesh, ax=ax, label="$\\log_{10} f(s_1, s_2)$ (clipped)", extend="both")
    levels = np.arange(np.ceil(lo), np.floor(hi) + 1)
    cs = ax.contour(S2, S1, logf, levels=levels, colors="w", linewidths=0.5, alpha=0.8)
    ax.clabel(cs, fmt="%g", fontsize=6)
    ax.plot(s2_fine, boundary, "k-", lw=1.5, label="stability boundary $s_1 = a^* \\sin a^*$")
    ax.plot(s2_curve, s1_star, "--", color="#D95319", lw=1.5, label="monotone ceiling $s_1^*(s_2)$ (min of f)")
    ax.axvline(case_s2, color="w", ls=":", lw=1.2, label=f"case study $s_2 = \\beta\\tau$ = {case_s2:.3g}")
    ax.set_xscale("log")
    ax.set_xlim(s2[0], 1)
    ax.set_ylim(0, np.pi / 2 * 1.02)
    ax.set_xlabel("$s_2 = \\beta \\tau$")
    ax.set_ylabel("$s_1 = \\lambda \\tau$")
    ax.set_title("(a) f over the stability region S")
    ax.legend(loc="lower left", fontsize=7, framealpha=0.9)

    # (b) sections at fixed s2: f against s1 as a fraction of the boundary, relative to pi / (s1^2 s2)
    u = np.concatenate([np.linspace(0.01, 0.9, 200, endpoint=False), 1 - np.geomspace(0.1, 1e-6, 200)])
    for x, col in zip((case_s2, 0.03, 0.1, 0.3, 0.6, 0.9), plt.cm.plasma(np.linspace(0, 0.85, 6))):
        lim = rc.stability_limit_s1(x)
        s1 = u * lim
        r = rc.delay_integral(s1, x) * s1**2 * x / np.pi
        right.plot(u, r, color=col, lw=1.3, label=f"$s_2$ = {x:.3g}")
        s_star, f_min = rc.monotone_ceiling_s1(x)
        right.plot(s_star / lim, f_min * s_star**2 * x / np.pi, "o", color=col, mec="k", mew=0.5, ms=4)
    right.plot([], [], "o", color="w", mec="k", ms=4, label="$s_1^*$: minimum of f")
    right.set_yscale("log")
    right.set_ylim(0.5, 1e4)
    right.set_xlim(0, 1)
    right.set_xlabel("$s_1 / (a^* \\sin a^*)$ (fraction of the stability boundary)")
    right.set_ylabel("$f \\,/\\, (\\pi / (s_1^2 s_2))$")
    right.set_title("(b) f relative to its delay-free value")
    right.legend(loc="upper left", fontsize=7, ncol=2)
    save(fig, args.out, "delay_integral_map.png")


if __name__ == "__main__":
    main()
