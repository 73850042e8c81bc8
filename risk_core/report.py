"""One call that answers "how risky is this network?": :func:`assess_risk`."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from risk_core.bounds import SpectralBounds, spectral_bounds
from risk_core.delay_integral import monotone_ceiling
from risk_core.graphs import as_graph
from risk_core.measures import cvar, evar, var
from risk_core.parameters import PlatoonParameters
from risk_core.serialization import json_ready
from risk_core.statistics import SteadyState, steady_state

__all__ = ["PairRisk", "RiskReport", "assess_risk"]


@dataclass(frozen=True)
class PairRisk:
    """Risk of one pair j (1-based): vehicles j-1 and j."""

    pair: int
    sigma: float
    var: float
    cvar: float
    evar: float
    note: str = ""


@dataclass(frozen=True, eq=False)
class RiskReport:
    """Everything the toolkit says about the risk of one network.

    Attributes
    ----------
    parameters : PlatoonParameters
    eigenvalues : ndarray, shape (n,)
        Ascending Laplacian eigenvalues.
    stable : bool
    stability_message : str
    stability_ceiling, monotone_ceiling : float
        ``lambda_bar`` and ``lambda*``.
    pairs : tuple of PairRisk
    bounds : SpectralBounds
        EVaR bounds.
    """

    parameters: PlatoonParameters
    eigenvalues: np.ndarray
    stable: bool
    stability_message: str
    stability_ceiling: float
    monotone_ceiling: float
    pairs: tuple[PairRisk, ...]
    bounds: SpectralBounds
    steady: SteadyState

    @property
    def sigma(self) -> np.ndarray:
        """Per-pair standard deviations, shape (n-1,)."""
        return self.steady.sigma

    def worst(self, measure: str = "evar") -> float:
        """``max_j`` of a measure over the pairs."""
        return max(getattr(p, measure) for p in self.pairs)

    def to_dict(self) -> dict:
        """JSON-ready dict with the keys of ``netdesign risk --json``."""
        b = self.bounds
        return json_ready({
            "parameters": asdict(self.parameters),
            "eigenvalues": [None if np.isnan(x) else float(x) for x in self.eigenvalues],  # None: not computed
            "stable": self.stable,
            "stability_message": self.stability_message,
            "stability_ceiling": self.stability_ceiling,
            "monotone_ceiling": self.monotone_ceiling,
            "pairs": [{"pair": p.pair, "sigma": p.sigma, "var": p.var, "cvar": p.cvar, "evar": p.evar,
                       **({"note": p.note} if p.note else {})} for p in self.pairs],
            "bounds": {"evar_upper": b.upper, "evar_lower": b.lower, "theorem_valid": b.theorem_valid,
                       "spectrum_upper": b.spectrum_upper, "spectrum_lower": b.spectrum_lower,
                       "kappa_upper": b.kappa_upper, "kappa_lower": b.kappa_lower},
        })


def assess_risk(graph: object, params: PlatoonParameters | None = None, **overrides: float) -> RiskReport:
    """Exact steady-state risk of every inter-vehicle distance, with spectral bounds.

    Parameters
    ----------
    graph : graph-like
        Anything :func:`risk_core.as_graph` accepts.
    params : PlatoonParameters, optional
        Defaults to the paper's case study.
    **overrides : float
        Individual parameters (``tau``, ``beta``, ``g``, ``d``, ``c``, ``eps``).

    Returns
    -------
    RiskReport

    Examples
    --------
    >>> r = assess_risk("pcycle:11:4")
    >>> r.stable, len(r.pairs)
    (True, 10)
    """
    p = params or PlatoonParameters()
    if overrides:
        p = PlatoonParameters(**{**asdict(p), **overrides})
    pg = as_graph(graph)
    ss = steady_state(pg, tau=p.tau, beta=p.beta, g=p.g)
    risk = {"var": var, "cvar": cvar, "evar": evar}
    values = {m: np.atleast_1d(fn(ss.sigma, d=p.d, c=p.c, eps=p.eps)) for m, fn in risk.items()}
    pairs = tuple(PairRisk(j + 1, float(ss.sigma[j]), float(values["var"][j]), float(values["cvar"][j]),
                           float(values["evar"][j]), ss.pair_notes[j]) for j in range(pg.n - 1))
    known = ss.eigenvalues[np.isfinite(ss.eigenvalues)]  # all, unless instability was found before the eigh
    bounds = spectral_bounds(known, tau=p.tau, beta=p.beta, g=p.g, d=p.d, c=p.c, eps=p.eps)
    return RiskReport(p, ss.eigenvalues, ss.stability.stable, ss.stability.message, ss.stability.ceiling,
                      monotone_ceiling(p.beta, p.tau), pairs, bounds, ss)
