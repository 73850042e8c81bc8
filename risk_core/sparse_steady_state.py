"""The sparse route of :func:`risk_core.steady_state`: stability, connectivity, the certified spectrum
interval and the certified expansion of f, then the pair variances of :mod:`risk_core.sparse_statistics`.

Order of work (nothing heavy before the verdicts): connected components (union-find); stability from one
Sylvester inertia count of ``L - ceiling I`` (``lambda_n < ceiling`` iff all n eigenvalues lie below it);
then per component the certified enclosure of its non-zero spectrum
(:func:`risk_core.extreme_eigenvalues.spectrum_enclosure`), the expansion proven on it
(:func:`risk_core.expansion.certified_expansion`) and the variances. Messages are the dense method's.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from risk_core.exceptions import InvalidParameterError
from risk_core.expansion import CertifiedExpansion, certified_expansion
from risk_core.extreme_eigenvalues import (
    DENSE_EIG_MAX_N,
    CertifiedSpectrum,
    certified_extremes,
    gershgorin_max,
    inertia_below,
    spectrum_enclosure,
)
from risk_core.graphs import PlatoonGraph
from risk_core.sparse_statistics import pair_structure_problem, sparse_pair_variances
from risk_core.stability import StabilityReport, stability_ceiling
from risk_core.steady_state_result import SteadyState, unstable_state

__all__ = ["eigenvalue_by_inertia", "sparse_steady_state"]


def eigenvalue_by_inertia(lap: sp.spmatrix, k: int, low: float, high: float, *,
                          rtol: float = 1e-9) -> tuple[float, float]:
    """An enclosure of ``lambda_{k+1}`` (0-based ``k``) inside ``[low, high]``, by bisection on inertia counts.

    ``L - sigma I`` has more than ``k`` negative eigenvalues iff ``lambda_{k+1} < sigma``. Stops at relative
    width ``rtol`` (or where an inertia count is unavailable).
    """
    lap = sp.csc_matrix(lap)
    eye = sp.identity(lap.shape[0], format="csc")
    for _ in range(80):
        if high - low <= rtol * max(abs(high), 1e-300):
            break
        mid = 0.5 * (low + high)
        count = inertia_below(lap - mid * eye, ordering="NATURAL")
        if count is None:
            break
        low, high = (low, mid) if count > k else (mid, high)
    return low, high


def _decline(forced: bool, why: str) -> None:
    if forced:
        raise InvalidParameterError(f"method='sparse' does not apply: {why}; use method='dense' or 'auto'")


def _subgraph(pg: PlatoonGraph, nodes: np.ndarray) -> PlatoonGraph:
    """The component on ``nodes`` (sorted), renumbered ``0..len(nodes)-1`` in platoon order."""
    local = np.full(pg.n, -1)
    local[nodes] = np.arange(nodes.size)
    keep = local[pg.edges[:, 0]] >= 0
    return PlatoonGraph(int(nodes.size), local[pg.edges[keep]], pg.weights[keep])


def _component_variances(pg: PlatoonGraph, *, tau: float, beta: float, c1: float, ceiling: float,
                         forced: bool) -> tuple[np.ndarray, CertifiedSpectrum, CertifiedExpansion, float] | None:
    """Variances of a connected component's consecutive pairs, its enclosure, expansion and rounding check."""
    lap = pg.laplacian_sparse()
    if pg.n <= DENSE_EIG_MAX_N:  # small component: dense eigenvalues, widened by their rounding
        spectrum = certified_extremes(lap)
        pad = 64 * np.finfo(float).eps * spectrum.lambda_max
        spectrum = CertifiedSpectrum(spectrum.lambda2, spectrum.lambda2 - pad, spectrum.lambda2 + pad,
                                     spectrum.lambda_max, spectrum.lambda_max - pad, spectrum.lambda_max + pad,
                                     "dense")
    else:
        spectrum = spectrum_enclosure(lap)
    high = spectrum.lambda_max_high
    if high >= ceiling:  # lambda_n < ceiling is known (inertia): tighten the upper end below the ceiling
        high = eigenvalue_by_inertia(lap, pg.n - 1, spectrum.lambda_max_low, ceiling, rtol=1e-12)[1]
    if not 0 < spectrum.lambda2_low < high < ceiling:
        _decline(forced, f"no certified spectrum interval below the stability ceiling {ceiling:.6g}")
        return None
    expansion = certified_expansion(spectrum.lambda2_low, high, tau=tau, beta=beta)
    if expansion is None:
        _decline(forced, f"lambda_n <= {high:.6g} is too close to the stability ceiling {ceiling:.6g} for a "
                         "certified expansion of f")
        return None
    pv = sparse_pair_variances(pg, expansion, c1=c1)
    if not np.all(pv.variance > 0):
        raise InvalidParameterError("the sparse method produced a non-positive variance (rounding); "
                                    "use method='dense'")
    return pv.variance, spectrum, expansion, pv.rounding_check


def sparse_steady_state(pg: PlatoonGraph, *, tau: float, beta: float, g: float, c1: float,
                        forced: bool) -> SteadyState | None:
    """:class:`SteadyState` by the sparse method, or None where it does not apply and is not ``forced``."""
    labels = pg.components()
    n_comp = int(labels.max()) + 1
    groups = [np.flatnonzero(labels == c) for c in range(n_comp)]
    subgraphs = [_subgraph(pg, nodes) if n_comp > 1 else pg for nodes in groups]
    problems = [pair_structure_problem(sg) for sg in subgraphs if sg.n > 1]
    if any(problems):
        _decline(forced, next(p for p in problems if p))
        return None
    ceiling = stability_ceiling(beta, tau)
    lap = sp.csc_matrix(pg.laplacian_sparse())
    top = gershgorin_max(lap)
    count = pg.n if top < ceiling else inertia_below(lap - ceiling * sp.identity(pg.n, format="csc"))
    if count is None:
        _decline(forced, "the inertia count of L - ceiling I is not available")
        return None
    if ceiling <= 0 or count < pg.n:
        if n_comp > 1:
            _decline(forced, "the graph is disconnected and unstable")
            return None
        lam_n = float(np.mean(eigenvalue_by_inertia(lap, pg.n - 1, max(ceiling, 0.0), top))) if ceiling > 0 else top
        return unstable_state(pg, lam_n, tau=tau, beta=beta, g=g, method="sparse")
    return _assemble(pg, groups, subgraphs, tau=tau, beta=beta, c1=c1, ceiling=ceiling, forced=forced)


def _assemble(pg: PlatoonGraph, groups: list[np.ndarray], subgraphs: list[PlatoonGraph], *, tau: float,
              beta: float, c1: float, ceiling: float, forced: bool) -> SteadyState | None:
    n_comp = len(groups)
    variance = np.full(pg.n - 1, np.inf)
    lam2, lamn, eta, rounding = np.inf, 0.0, 0.0, 0.0
    widest, expansion = None, None
    for nodes, sg in zip(groups, subgraphs):
        if sg.n < 2:
            continue
        part = _component_variances(sg, tau=tau, beta=beta, c1=c1, ceiling=ceiling, forced=forced)
        if part is None:
            return None
        local, spectrum, expansion, check = part
        adjacent = np.flatnonzero(np.diff(nodes) == 1)
        variance[nodes[adjacent]] = local[adjacent]
        eta, rounding = max(eta, expansion.eta), max(rounding, check)
        if widest is None or spectrum.lambda_max_high / spectrum.lambda2_low > widest.lambda_max_high / widest.lambda2_low:
            widest = spectrum
        lam2, lamn = min(lam2, spectrum.lambda2_low), max(lamn, spectrum.lambda_max_high)
    lam = np.full(pg.n, np.nan)
    lam[:n_comp] = 0.0
    if n_comp == 1:
        lam[1], lam[-1] = widest.lambda2, widest.lambda_max
        report = StabilityReport(True, ceiling, None, None,
                                 f"stable: all eigenvalues lambda_2..lambda_n lie in (0, {ceiling:.6g})")
    else:
        lam[n_comp], lam[-1] = lam2, lamn
        report = StabilityReport(False, ceiling, 2, 0.0, f"the graph has {n_comp} connected components; "
                                                          "each component is stable on its own")
    notes = [""] * (pg.n - 1)
    for j in np.flatnonzero(~np.isfinite(variance)):
        notes[j] = (f"vehicles {j} and {j + 1} are in different connected components: "
                    "their distance has no stationary distribution")
    from risk_core.delay_integral import delay_integral

    f = np.full(pg.n, np.nan)
    f[:n_comp] = np.inf
    known = np.isfinite(lam) & (lam > 0)
    f[known] = delay_integral(lam[known] * tau, beta * tau)
    return SteadyState(lam, f, np.sqrt(variance), report, tuple(notes), n_comp, np.zeros((pg.n - 1, 0)), c1,
                       "sparse", eta, rounding, widest, expansion)
