"""N-1 link failures: the risk of a network after each single link fails, ranked.

Removing edge ``e = (u, v)`` of weight ``w_e`` changes the Laplacian by a rank-one downdate,
``L' = L - w_e b_e b_e^T`` (``b_e = e_u - e_v``); in the eigenbasis of ``L`` it is
``diag(lambda) - z z^T`` with ``z = sqrt(w_e) Q^T b_e`` (no component on the constant vector).

* ``method="rank-one"`` (default, :mod:`risk_core._downdate_variances`): no eigendecomposition of ``L'``.
  With the certified expansion ``r`` of ``F`` (:mod:`risk_core.expansion`, proven relative error about
  3e-11 on an interval proven to hold every spectrum after a failure), ``r(L')`` is ``r(L)`` plus
  Sherman-Morrison corrections of its two poles and a Chebyshev divided-difference correction of its
  polynomial part, all of rank ``O(degree)``; the pair coordinates of a whole block of failures are one
  BLAS-3 product. Repeated eigenvalues and zero components of ``z`` need no deflation. A failure whose
  rounding estimate exceeds :data:`risk_core._downdate_variances.ROUNDING_RTOL` or whose link is nearly a
  bridge (``1 - w_e R_eff(e) < MIN_SCHUR``) is recomputed from scratch. Derivation:
  ``docs/theory/robust_risk_numerics.rst``.
* ``method="secular"`` (also the fall-back of ``rank-one`` when no expansion can be certified, i.e.
  ``lambda_n`` at or above the stability ceiling): eigenvalues from the secular equation and eigenvectors
  from the Loewner (Gu-Eisenstat) formula, :mod:`risk_core._secular`, exact ``f`` at the new eigenvalues;
  every failure is checked by its eigen-residual and an orthogonality probe and recomputed from scratch
  when the check fails or when the downdate has (nearly) repeated poles.
* ``method="full"``: a dense eigendecomposition of ``L'`` per failure (the reference).

Every reported sigma is exact to about 1e-10 relative (the tests compare every one with ``full``).

Facts a safety case needs (proofs in ``docs/guide/robustness.rst``):

* Removing an edge only lowers eigenvalues (``L' <= L``, Weyl/interlacing: ``lambda'_k <= lambda_k``),
  so a failure can never push a stable mode out of the stability region ``(0, ceiling)``; the only
  way a failure makes the platoon unstable is by disconnecting it: the edge is a bridge.
* A failure can raise sigma (lower eigenvalues, ``f`` decreasing below the monotone ceiling) or lower
  it (above the monotone ceiling, or by redistributing the pair coordinates); both are reported as found.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from threadpoolctl import threadpool_limits

from risk_core._downdate_variances import MIN_SCHUR, downdate_variances, spectrum_floor
from risk_core._secular import secular_downdate
from risk_core._validation import check_run_time, duration_text
from risk_core.delay_integral import delay_integral
from risk_core.expansion import CertifiedExpansion, certified_expansion
from risk_core.graphs import PlatoonGraph, as_graph
from risk_core.measures import evar
from risk_core.parameters import PlatoonParameters
from risk_core.serialization import json_ready
from risk_core.statistics import steady_state, variance_constant

__all__ = ["METHODS", "ContingencyReport", "LinkFailure", "contingency", "covering_expansion", "expansion_values"]

#: ``method=`` values of :func:`contingency`.
METHODS = ("rank-one", "secular", "full")

#: Relative tolerance of the residual ``|(D - z z^T) v - x v|_max / lambda_n`` and of the orthogonality
#: probe ``|V^T V r - r|_max / |r|_max``; a failure above it is recomputed from scratch. Gu-Eisenstat vectors
#: measure about 1e-16 on both (band:200:5, geometric graphs); the check catches gross failures (clusters of
#: nearly equal poles). It bounds the backward error by about ``N * RESIDUAL_RTOL * lambda_n``, which moves
#: sigma by at most about that times ``max |F'/F|`` (``~ 3 / lambda_min``) relatively; the tests compare
#: every sigma with a dense recomputation instead (agreement 1e-13).
RESIDUAL_RTOL = 1e-12
#: ``method="rank-one"`` uses the low-rank corrections when the full recomputations would take at least this
#: long (estimated); below, the certification of the expansion (0.05 s on the case study, several seconds
#: when ``tau lambda_n`` is large) is not worth it and the secular path runs instead.
RANK_ONE_MIN_SECONDS = 0.5
_BATCH_ELEMENTS = 3_000_000  # entries of one (batch, N, N) array


@dataclass(frozen=True)
class LinkFailure:
    """The network after one link fails.

    Attributes
    ----------
    edge : tuple of int
        ``(u, v)``, ``u < v``.
    weight : float
        Its weight before the failure.
    sigma_max : float
        ``max_j sigma_j`` after the failure (exact; ``inf`` when disconnected or unstable).
    evar_max : float
        Worst-pair EVaR after the failure (exact).
    worst_pair : int or None
        1-based pair attaining ``sigma_max`` (None when every pair is infinite).
    note : str
        ``""``, or why the risk is infinite (a bridge: the two sides are named).
    method : {"rank-one", "secular", "recomputed", "full", "bridge"}
        How the numbers were obtained.
    """

    edge: tuple[int, int]
    weight: float
    sigma_max: float
    evar_max: float
    worst_pair: int | None
    note: str
    method: str

    def to_dict(self) -> dict:
        """``{edge: [u, v], weight, sigma_max, evar_max, worst_pair, note, method}``."""
        return json_ready({"edge": list(self.edge), "weight": self.weight, "sigma_max": self.sigma_max,
                           "evar_max": self.evar_max, "worst_pair": self.worst_pair, "note": self.note,
                           "method": self.method})


@dataclass(frozen=True)
class ContingencyReport:
    """Every single-link failure of a network, ranked critical first (largest ``sigma_max`` first).

    Attributes
    ----------
    failures : tuple of LinkFailure
        Ranked: infinite risks first, then by decreasing ``sigma_max`` (ties by edge).
    nominal_sigma_max, nominal_evar_max : float
        The network without failure.
    bridges : int
        Number of links whose failure disconnects the platoon.
    recomputed : int
        Number of failures recomputed from scratch (residual check or repeated poles).
    seconds : float
        Wall time.
    """

    failures: tuple[LinkFailure, ...]
    nominal_sigma_max: float
    nominal_evar_max: float
    bridges: int
    recomputed: int
    seconds: float = field(default=0.0, compare=False)

    @property
    def worst(self) -> LinkFailure | None:
        """The most critical failure (None for a graph without edges)."""
        return self.failures[0] if self.failures else None

    def to_dict(self) -> dict:
        """JSON-ready: ``failures`` (ranked), ``worst_failure`` and the summary counts."""
        return json_ready({"failures": [f.to_dict() for f in self.failures],
                           "worst_failure": None if self.worst is None else self.worst.to_dict(),
                           "nominal_sigma_max": self.nominal_sigma_max, "nominal_evar_max": self.nominal_evar_max,
                           "bridges": self.bridges, "recomputed": self.recomputed})


def contingency(graph: object, params: PlatoonParameters | None = None, *, method: str = "rank-one",
                seed: int = 0, max_seconds: float | None = None,
                on_plan: Callable[[str, float], None] | None = None) -> ContingencyReport:
    """Worst-pair sigma and EVaR after each single link failure (N-1 contingency), ranked.

    Parameters
    ----------
    graph : graph-like
        Anything :func:`risk_core.as_graph` accepts.
    params : PlatoonParameters, optional
        Default: the paper's case study.
    method : {"rank-one", "secular", "full"}, default "rank-one"
        ``rank-one``: from one eigendecomposition of ``L``, every failure's pair variances as low-rank
        corrections (Sherman-Morrison for the poles of ``F``, a Chebyshev divided difference for the rest)
        with the certified expansion of ``F`` (relative error about 3e-11, proven) and a rounding check per
        failure; for small networks (full recomputation estimated below :data:`RANK_ONE_MIN_SECONDS`) and
        where the expansion is unavailable (spectrum at the stability ceiling) it runs ``secular``:
        secular equation and Loewner eigenvectors per failure, with an eigen-residual check;
        ``full``: one dense eigendecomposition and exact ``f`` per failure (the reference the tests and the
        benchmark compare with). Failures that fail their check are recomputed as in ``full``.
    seed : int, default 0
        Seed of the orthogonality probe vectors (``secular``).
    max_seconds : float, optional
        Refuse (before they start) dense recomputations estimated to take longer (default: no limit). Long
        rings need them: their low-rank corrections lose digits (cycle:400: all 400 failures).
    on_plan : callable, optional
        ``on_plan(line, seconds)`` receives the estimate of the dense recomputations when it is at least a second
        (the CLI prints it on stderr and applies its long-run rule).

    Returns
    -------
    ContingencyReport

    Raises
    ------
    InvalidParameterError
        The recomputations are estimated above ``max_seconds``.

    Examples
    --------
    >>> r = contingency("cycle:5")
    >>> r.bridges, r.worst.note == ""  # a ring survives any single failure (it becomes a path)
    (0, True)
    >>> r2 = contingency("path:4")
    >>> r2.bridges, r2.worst.sigma_max
    (3, inf)
    >>> r3, r4 = contingency("band:12:3"), contingency("band:12:3", method="full")
    >>> bool(abs(r3.worst.sigma_max / r4.worst.sigma_max - 1) < 1e-9)
    True
    """
    from risk_core.exceptions import InvalidParameterError

    if method not in METHODS:
        raise InvalidParameterError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    start = time.perf_counter()
    p = params or PlatoonParameters()
    pg = as_graph(graph)
    with threadpool_limits(limits=1):  # small dense blocks: BLAS threads only contend
        nominal = steady_state(pg, tau=p.tau, beta=p.beta, g=p.g)
        nom_sigma = float(np.max(nominal.sigma)) if pg.n > 1 else 0.0
        bridge_notes = _bridge_notes(pg)
        sigma = np.full(len(pg.weights), np.nan)
        pairs = np.full(len(pg.weights), -1)
        notes = [""] * len(pg.weights)
        methods = [method] * len(pg.weights)
        todo = [i for i in range(len(pg.weights)) if i not in bridge_notes]
        for i, note in bridge_notes.items():
            sigma[i], notes[i], methods[i] = np.inf, note, "bridge"
        redo = todo
        if method != "full" and nominal.n_components == 1 and todo:
            lam, q = np.linalg.eigh(pg.laplacian())
            low_rank = method == "rank-one" and _full_seconds(pg.n, len(todo)) >= RANK_ONE_MIN_SECONDS
            redo, left = _downdate(pg, p, lam, q, todo, sigma, pairs) if low_rank else ([], todo)
            for i in left:
                methods[i] = "secular"
            if left:
                redo += _rank_one(pg, p, lam, q, left, sigma, pairs, notes, np.random.default_rng(seed))
        if redo:
            _plan_recomputations(pg.n, len(redo), len(todo), max_seconds, on_plan)
        for i in redo:
            sigma[i], pairs[i], notes[i] = _recompute(pg, p, i)
            methods[i] = "recomputed" if method != "full" else "full"
    ev = np.atleast_1d(evar(sigma, d=p.d, c=p.c, eps=p.eps))
    failures = [LinkFailure((int(pg.edges[i, 0]), int(pg.edges[i, 1])), float(pg.weights[i]), float(sigma[i]),
                            float(ev[i]), None if pairs[i] < 0 else int(pairs[i]) + 1, notes[i], methods[i])
                for i in range(len(pg.weights))]
    failures.sort(key=lambda f: (-f.sigma_max, f.edge))
    return ContingencyReport(tuple(failures), nom_sigma, float(evar(nom_sigma, d=p.d, c=p.c, eps=p.eps)),
                             len(bridge_notes), len(redo) if method != "full" else 0,
                             time.perf_counter() - start)


def _full_seconds(n: int, failures: int) -> float:
    """Estimated time of ``failures`` dense recomputations (one BLAS thread: eigh and ``f`` at ``n`` values).

    Measured per failure of cycle:N, one thread, load 3: 0.007 / 0.025 / 0.12 / 0.68 s at N = 200 / 400 / 800 /
    1200 (the former ``3e-9 N^3`` said 8-13x more).
    """
    return failures * (4e-10 * n**3 + 1.5e-5 * n)


def _plan_recomputations(n: int, count: int, failures: int, max_seconds: float | None,
                         on_plan: Callable[[str, float], None] | None) -> None:
    """The estimate of the dense recomputations left, to ``on_plan``, then the ``max_seconds`` rule."""
    seconds = _full_seconds(n, count)
    line = (f"contingency: {count} of {failures} failures recomputed by a dense eigendecomposition each (their "
            f"low-rank corrections would lose digits, or meet repeated eigenvalues); estimated run time "
            f"{duration_text(seconds)}")
    if on_plan is not None and seconds >= 1.0:
        on_plan(line, seconds)
    check_run_time("contingency", seconds, max_seconds, how="raise max_seconds (the CLI: --time-limit or --yes)")


@lru_cache(maxsize=32)
def _expansion(lam_low: float, lam_high: float, tau: float, beta: float) -> CertifiedExpansion | None:
    return certified_expansion(lam_low, lam_high, tau=tau, beta=beta)


def covering_expansion(lam_low: float, lam_high: float, tau: float, beta: float) -> CertifiedExpansion | None:
    """A certified expansion of ``F`` on an interval containing ``[lam_low, lam_high]`` (None: not available).

    The interval is rounded outwards (``lam_low`` down to a power of 2, ``lam_high`` up to 1/1024 of its
    binade) so that repeated calls with nearby spectra (designs, studies) reuse one cached expansion.
    None when ``lam_high`` is at or too close to the stability ceiling (no degree reaches the target).

    Examples
    --------
    >>> e = covering_expansion(0.3, 9.7, 0.01, 1 / 3)
    >>> bool(e.s_low <= 0.3 * 0.01 and 9.7 * 0.01 <= e.s_high and e.eta <= 1e-10)
    True
    """
    lo = 2.0 ** np.floor(np.log2(lam_low))
    hi = float(np.ceil(lam_high * 1024.0 / 2.0 ** np.floor(np.log2(lam_high))) * 2.0 ** np.floor(np.log2(lam_high))
               / 1024.0)
    return _expansion(lo, hi, tau, beta) or _expansion(lam_low, lam_high, tau, beta)


_covering_expansion = covering_expansion  # the name the benchmark and the tests used


def expansion_values(expansion: CertifiedExpansion, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``r(lambda)`` and ``dr/dlambda`` of a certified expansion at ``lam`` (any shape, inside its interval).

    ``r`` is within ``expansion.eta`` (relative, proven) of ``F(lambda) = f(lambda tau, beta tau)`` on the
    interval; the derivative is the exact derivative of ``r`` (not certified against ``F'``: it steers
    optimisers, whose values are re-evaluated exactly).

    Examples
    --------
    >>> import numpy as np
    >>> from risk_core import delay_integral
    >>> e = covering_expansion(0.5, 8.0, 0.01, 1 / 3)
    >>> r, dr = expansion_values(e, np.array([1.0, 4.0]))
    >>> bool(np.all(np.abs(r / delay_integral(np.array([0.01, 0.04]), 0.01 / 3) - 1) <= e.eta))
    True
    """
    tau = expansion.tau
    s = np.asarray(lam, dtype=float) * tau
    x = 2.0 * s / expansion.s_high - 1.0
    q = expansion.q_coef
    value = expansion.a0 / (s * s) + expansion.a1 / s + np.polynomial.chebyshev.chebval(x, q)
    slope = (-2.0 * expansion.a0 / (s * s * s) - expansion.a1 / (s * s)
             + np.polynomial.chebyshev.chebval(x, np.polynomial.chebyshev.chebder(q)) * 2.0 / expansion.s_high)
    return value, tau * slope


def _downdate(pg: PlatoonGraph, p: PlatoonParameters, lam: np.ndarray, q: np.ndarray, todo: list[int],
              sigma: np.ndarray, pairs: np.ndarray) -> tuple[list[int], list[int]]:
    """The ``rank-one`` path: fill ``sigma``/``pairs``; return (to recompute, left for the secular path)."""
    d, q_nz = lam[1:], q[:, 1:]
    if d.size == 0 or d[0] <= 0:
        return [], todo
    edges = pg.edges[todo]
    z_all = np.sqrt(pg.weights[todo])[:, None] * (q_nz[edges[:, 0]] - q_nz[edges[:, 1]])
    schur, floor = spectrum_floor(d, z_all)
    usable = schur >= MIN_SCHUR
    if not usable.any():
        return list(todo), []
    # every spectrum after a failure lies in [floor, lambda_n] (Schur bound below, interlacing above)
    expansion = covering_expansion(float(floor[usable].min()), float(d[-1]) * (1 + 1e-12), p.tau, p.beta)
    if expansion is None:  # lambda_n too close to (or above) the stability ceiling
        return [], todo
    rows = np.flatnonzero(usable)
    out = downdate_variances(d, q_nz, edges[rows], pg.weights[todo][rows], expansion,
                             variance_constant(tau=p.tau, g=p.g))
    redo = [todo[r] for r in np.flatnonzero(~usable)]
    for k, r in enumerate(rows):
        i = todo[r]
        if out.ok[k]:
            sigma[i] = float(np.sqrt(out.variance[k].max()))
            pairs[i] = int(np.argmax(out.variance[k]))
        else:
            redo.append(i)
    return redo, []


def _bridge_notes(pg: PlatoonGraph) -> dict[int, str]:
    """Edge index -> why its failure disconnects the platoon (the smaller side is named)."""
    import networkx as nx

    g = nx.Graph()
    g.add_nodes_from(range(pg.n))
    g.add_edges_from((int(u), int(v)) for u, v in pg.edges)
    index = {(int(u), int(v)): i for i, (u, v) in enumerate(pg.edges)}
    out = {}
    for u, v in nx.bridges(g):
        key = (min(u, v), max(u, v))
        h = g.copy()
        h.remove_edge(*key)
        side = sorted(nx.node_connected_component(h, key[0]))
        other = sorted(set(range(pg.n)) - set(side))
        small = side if len(side) <= len(other) else other
        shown = ", ".join(map(str, small[:8])) + (", ..." if len(small) > 8 else "")
        out[index[key]] = (f"disconnects the platoon (a bridge): vehicles {{{shown}}} ({len(small)} of {pg.n}) are "
                           "cut off, so some distance has no stationary distribution; risk infinite")
    return out


def _reduced(pg: PlatoonGraph, i: int) -> PlatoonGraph:
    keep = np.ones(len(pg.weights), dtype=bool)
    keep[i] = False
    return PlatoonGraph(pg.n, pg.edges[keep], pg.weights[keep])


def _recompute(pg: PlatoonGraph, p: PlatoonParameters, i: int) -> tuple[float, int, str]:
    """sigma_max, its pair (0-based, -1 if none) and a note, from a dense eigendecomposition of ``L'``."""
    ss = steady_state(_reduced(pg, i), tau=p.tau, beta=p.beta, g=p.g)
    s = float(np.max(ss.sigma))
    finite = np.isfinite(ss.sigma)
    pair = int(np.argmax(ss.sigma)) if finite.all() else -1
    note = "" if ss.stability.stable else f"unstable after the failure: {ss.stability.message}"
    return s, pair, note


def _rank_one(pg: PlatoonGraph, p: PlatoonParameters, lam: np.ndarray, q: np.ndarray, todo: list[int],
              sigma: np.ndarray, pairs: np.ndarray, notes: list[str], rng: np.random.Generator) -> list[int]:
    """The ``secular`` path: fill ``sigma``/``pairs``/``notes`` for ``todo``; return those to recompute."""
    d = lam[1:]
    q_nz = q[:, 1:]
    coords = q_nz[1:, :] - q_nz[:-1, :]  # P^T: (pairs, modes)
    n_modes = d.size
    lam_n = float(d[-1])
    edges = pg.edges[todo]
    z_all = np.sqrt(pg.weights[todo])[:, None] * (q_nz[edges[:, 0]] - q_nz[edges[:, 1]])
    eps = np.finfo(float).eps
    c1 = variance_constant(tau=p.tau, g=p.g)
    redo: list[int] = []
    plans = []
    for row, i in enumerate(todo):
        z = z_all[row]
        znorm = float(np.linalg.norm(z))
        act = np.abs(z) > 8 * eps * max(lam_n, znorm * znorm) / max(znorm, 1e-300)
        gaps = np.diff(d[act])
        if act.sum() == 0 or (gaps.size and gaps.min() <= 1e-9 * lam_n):
            redo.append(i)  # (nearly) repeated poles would need Givens deflation: recompute exactly
            continue
        plans.append((i, row, act))
    batch = max(1, _BATCH_ELEMENTS // (n_modes * n_modes))
    for lo in range(0, len(plans), batch):
        chunk = plans[lo:lo + batch]
        rows = [row for _, row, _ in chunk]
        active = np.array([act for _, _, act in chunk])
        zz = np.where(active, z_all[rows], 0.0)
        with np.errstate(all="ignore"):
            new_lam, v = secular_downdate(d, zz, active)
        ok = _residual_ok(d, zz, new_lam, v, active, lam_n, rng) & np.all(new_lam > 0, axis=1)
        new_coords = np.matmul(coords, v)  # (B, pairs, modes): P'^T = P^T V
        f = np.full(new_lam.shape, np.inf)
        f[ok] = delay_integral(new_lam[ok] * p.tau, p.beta * p.tau)  # one batched call for the chunk
        with np.errstate(invalid="ignore"):
            var = c1 * np.einsum("bjk,bjk,bk->bj", new_coords, new_coords, np.where(np.isfinite(f), f, 0.0))
        for k, (i, _, _) in enumerate(chunk):
            if not ok[k]:
                redo.append(i)
            elif not np.all(np.isfinite(f[k])):
                sigma[i] = np.inf
                notes[i] = (f"unstable after the failure: lambda_max = {new_lam[k].max():.6g} is at or above the "
                            "stability ceiling")
            else:
                sigma[i] = float(np.sqrt(var[k].max()))
                pairs[i] = int(np.argmax(var[k]))
    return redo


def _residual_ok(d: np.ndarray, z: np.ndarray, x: np.ndarray, v: np.ndarray, active: np.ndarray, lam_n: float,
                 rng: np.random.Generator) -> np.ndarray:
    """Per failure: eigen-residual ``|(D - z z^T) V - V X|`` and an orthogonality probe ``|V^T V r - r|``.

    Both ``O(N^2)`` per failure, relative to ``lambda_n``; a failure above ``RESIDUAL_RTOL`` is recomputed.
    """
    zv = np.einsum("bi,bik->bk", z, v)
    res = d[None, :, None] * v - z[:, :, None] * zv[:, None, :] - v * x[:, None, :]
    res_max = np.abs(res).max(axis=(1, 2))
    probe = rng.standard_normal(x.shape)
    back = np.einsum("bik,bi->bk", v, np.einsum("bik,bk->bi", v, probe))
    orth = np.abs(back - probe).max(axis=1) / np.abs(probe).max(axis=1)
    res_ok = np.isfinite(res_max) & (res_max <= RESIDUAL_RTOL * max(lam_n, 1.0))
    return res_ok & np.isfinite(orth) & (orth <= 10 * RESIDUAL_RTOL)
