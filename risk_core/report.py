"""One call that answers "how risky is this network?": :func:`assess_risk`."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

from risk_core._validation import check_choice
from risk_core.bounds import SpectralBounds, spectral_bounds
from risk_core.delay_integral import monotone_ceiling
from risk_core.exceptions import InvalidParameterError
from risk_core.graphs import as_graph
from risk_core.measures import MEASURES, cvar, evar, measure_factor, var
from risk_core.parameters import PlatoonParameters
from risk_core.serialization import Record, json_ready
from risk_core.statistics import SteadyState, steady_state

__all__ = ["INFINITE_RISK", "PairRisk", "RiskReport", "assess_risk", "infinite_risk_note", "method_line",
           "method_summary"]


@dataclass(frozen=True)
class PairRisk(Record):
    """Risk of one pair j (1-based): vehicles j-1 and j.

    ``note`` says why a risk is infinite: the pair is unstable or in two components (infinite sigma), or
    its finite sigma is too large for the spacing (see :func:`infinite_risk_note`); ``""`` otherwise.
    """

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
        """``max_j`` over the pairs of ``"sigma"`` or of a measure (``"var"``, ``"cvar"``, ``"evar"``).

        Raises
        ------
        InvalidParameterError
            For any other name (``"mean"`` used to raise a bare AttributeError).

        Examples
        --------
        >>> r = assess_risk("pcycle:11:4")
        >>> round(r.worst("sigma"), 4), r.worst("sigma") == max(p.sigma for p in r.pairs)
        (0.4003, True)
        """
        check_choice("measure", measure, ("sigma", *MEASURES))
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
            "method": method_summary(self.steady),
        })


def method_summary(ss: SteadyState) -> dict:
    """How the sigmas were computed and how exact they are (the ``method`` key of the JSON report).

    ``error_bound_variance`` is the proven relative bound on every ``sigma_j**2`` from the method (``0`` for
    the dense method: exact to rounding), ``error_bound_sigma`` the implied bound on ``sigma_j``;
    ``rounding_check`` the sparse method's measured difference to an independent solve at a few pairs.
    """
    out: dict = {"name": ss.method, "error_bound_variance": ss.error_bound,
                 "error_bound_sigma": 1.0 - float(np.sqrt(1.0 - ss.error_bound)), "rounding_check": ss.rounding_check}
    if ss.spectrum is not None:
        sp = ss.spectrum
        out["spectrum_enclosure"] = {"lambda2_low": sp.lambda2_low, "lambda2_high": sp.lambda2_high,
                                     "lambda_n_low": sp.lambda_max_low, "lambda_n_high": sp.lambda_max_high}
    if ss.expansion is not None:
        out["expansion"] = ss.expansion.to_dict()
    return out


def method_line(ss: SteadyState) -> str:
    """One line for the text report: the method and its error bound."""
    if ss.method == "dense":
        return "sigma_j: exact (dense eigendecomposition, to rounding)"
    if ss.expansion is None:
        return "sigma_j: sparse method (unstable: no variance to compute)"
    e = ss.expansion
    return (f"sigma_j: sparse method (pair coordinates, certified expansion of f of degree {e.degree} on the "
            f"certified spectrum interval [{e.s_low / e.tau:.6g}, {e.s_high / e.tau:.6g}]); proven relative "
            f"error of sigma_j^2 <= {ss.error_bound:.2g}, rounding check {ss.rounding_check:.2g}")


def _bound_eigenvalues(ss: SteadyState, lam_star: float) -> np.ndarray:
    """Eigenvalues for :func:`spectral_bounds`: all known ones (dense), or the certified interval ends (sparse).

    f decreases up to ``lambda*`` and increases after, so over ``[lambda2_low, lambda_n_high]`` its maximum is
    at an end and its minimum at an end or at ``lambda*``: adding ``lambda*`` when it lies inside keeps the
    always-valid spectrum bounds valid when only the interval is known.
    """
    if ss.spectrum is None or ss.n_components > 1:
        return ss.eigenvalues[np.isfinite(ss.eigenvalues)]  # all, unless instability was found before the eigh
    lo, hi = ss.spectrum.lambda2_low, ss.spectrum.lambda_max_high
    return np.array([0.0, lo, *([lam_star] if lo < lam_star < hi else []), hi])


INFINITE_RISK = "infinite risk:"  # how every note of :func:`infinite_risk_note` begins


@lru_cache(maxsize=16)
def _factors(eps: float) -> dict[str, float]:
    """:func:`measure_factor` of every measure at ``eps`` (cached: one report asks for it once per pair)."""
    return {m: measure_factor(m, eps) for m in MEASURES}


def infinite_risk_note(sigma: float, p: PlatoonParameters) -> str:
    """Why a pair with a finite ``sigma`` has an infinite risk, and the spacing that would make it finite.

    A measure is infinite when its threshold ``d - k sigma`` is <= 0 (``k`` = :func:`measure_factor`);
    it is finite for every spacing ``d > k sigma``. ``""`` when every measure is finite.

    Parameters
    ----------
    sigma : float
        Standard deviation of the pair's distance.
    p : PlatoonParameters
        Supplies ``d`` and ``eps``.

    Returns
    -------
    str
        Starts with :data:`INFINITE_RISK`, or ``""``.

    Examples
    --------
    At the case study's ``eps = 0.1`` EVaR's factor is ``k = sqrt(-2 ln eps) = 2.146``: ``sigma = 0.5``
    needs ``d > 1.073``, more than ``d = 1.01``; VaR and CVaR stay finite.

    >>> import math
    >>> from risk_core import INFINITE_RISK, PlatoonParameters
    >>> p = PlatoonParameters()
    >>> note = infinite_risk_note(0.5, p)
    >>> note.startswith(INFINITE_RISK), note.split("; ")[-1]
    (True, 'finite for d > 1.073 (EVaR)')
    >>> round(0.5 * math.sqrt(-2 * math.log(p.eps)), 3)
    1.073
    >>> infinite_risk_note(0.2, p)  # every measure finite
    ''
    """
    if not np.isfinite(sigma):
        return ""
    ks = _factors(p.eps)
    bad = [m for m in MEASURES if p.d - ks[m] * sigma <= 0]
    if not bad:
        return ""
    names = {"var": "VaR", "cvar": "CVaR", "evar": "EVaR"}
    return (f"{INFINITE_RISK} sigma = {sigma:.4g} is too large for the spacing d = {p.d:g}: the threshold "
            f"d - k sigma is <= 0 for " + ", ".join(f"{names[m]} (k = {ks[m]:.4g})" for m in bad)
            + f" at eps = {p.eps:g}; finite for d > " + ", ".join(f"{ks[m] * sigma:.4g} ({names[m]})" for m in bad))


def assess_risk(graph: object, params: PlatoonParameters | None = None, *, method: str = "auto",
                **overrides: float) -> RiskReport:
    """Exact steady-state risk of every inter-vehicle distance, with spectral bounds.

    Parameters
    ----------
    graph : graph-like
        Anything :func:`risk_core.as_graph` accepts.
    params : PlatoonParameters, optional
        Defaults to the paper's case study.
    method : {"auto", "dense", "sparse"}, default "auto"
        How the exact sigmas are computed (:func:`risk_core.steady_state`): the dense eigendecomposition, or
        for large sparse graphs the pair-coordinate method with a proven relative error bound (reported in
        ``to_dict()["method"]``). In the sparse method the spectral bounds use the certified enclosures of
        ``lambda_2`` and ``lambda_n`` (conservative by at most their width).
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
    p = PlatoonParameters() if params is None else params
    if not isinstance(p, PlatoonParameters):
        raise InvalidParameterError(f"params must be a risk_core.PlatoonParameters, got {type(p).__name__} "
                                    "(give single values as keywords: assess_risk(graph, tau=0.02))")
    unknown = sorted(set(overrides) - set(asdict(p)))
    if unknown:
        raise InvalidParameterError(f"unknown parameter{'s' if len(unknown) > 1 else ''} {', '.join(unknown)}; "
                                    f"allowed: {', '.join(asdict(p))}")
    if overrides:
        p = PlatoonParameters(**{**asdict(p), **overrides})
    pg = as_graph(graph)
    ss = steady_state(pg, tau=p.tau, beta=p.beta, g=p.g, method=method)
    risk = {"var": var, "cvar": cvar, "evar": evar}
    values = {m: np.atleast_1d(fn(ss.sigma, d=p.d, c=p.c, eps=p.eps)) for m, fn in risk.items()}
    pairs = tuple(PairRisk(j + 1, float(ss.sigma[j]), float(values["var"][j]), float(values["cvar"][j]),
                           float(values["evar"][j]), ss.pair_notes[j] or infinite_risk_note(ss.sigma[j], p))
                  for j in range(pg.n - 1))
    known = _bound_eigenvalues(ss, monotone_ceiling(p.beta, p.tau))
    bounds = spectral_bounds(known, tau=p.tau, beta=p.beta, g=p.g, d=p.d, c=p.c, eps=p.eps)
    return RiskReport(p, ss.eigenvalues, ss.stability.stable, ss.stability.message, ss.stability.ceiling,
                      monotone_ceiling(p.beta, p.tau), pairs, bounds, ss)
