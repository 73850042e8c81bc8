"""The design problem as data: candidate edges, weight bounds, fixed edges and the ceiling.

A :class:`DesignSpec` is validated once and shared by the SDP (:mod:`netdesign.design.lambda2.sdp`),
the certificate (:mod:`netdesign.design.certify`) and the budget comparison
(:mod:`netdesign.study.budgets`). The goal (a budget, a target ``lambda_2`` or a risk
target) is *not* part of it, so one spec serves a whole budget sweep.

Conventions
-----------
* The budget counts every edge weight, fixed edges included: ``sum(w) <= B``.
* Fixed edges need not be candidates: a fixed weight ``> 0`` adds the edge, a fixed
  weight of ``0`` forbids a candidate edge.
* The eigenvalue ceiling constrains every eigenvalue: ``L(w) <= ceiling * I``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real
from typing import Literal

import numpy as np
import scipy.linalg
import scipy.sparse as sp

import risk_core as rc
from netdesign.exceptions import InfeasibleDesignError
from risk_core._validation import _short, check_array, check_positive

__all__ = ["STABILITY_MARGIN", "CeilingMode", "DesignSpec", "RobustCeiling", "as_spec", "make_spec",
           "resolve_ceiling", "robust_ceiling"]

#: Relative safety margin below the stability ceiling used by ``ceiling="stability"``:
#: designs satisfy ``lambda_n <= (1 - STABILITY_MARGIN) * lambda_bar``, strictly inside the
#: stability region (the variance is infinite on its boundary and huge next to it).
STABILITY_MARGIN = 1e-3

CeilingMode = Literal["stability", "monotone", "value"]


def resolve_ceiling(ceiling: str | float, params: rc.PlatoonParameters) -> tuple[float, CeilingMode]:
    """The numeric eigenvalue ceiling of a ceiling option.

    Parameters
    ----------
    ceiling : {"stability", "monotone"} or float
        ``"stability"``: ``(1 - STABILITY_MARGIN) * lambda_bar(beta, tau)``;
        ``"monotone"``: the monotone ceiling ``lambda*`` (Theorem 2's bounds are valid
        for ``lambda_n <= lambda*``); a number: that value, which must lie below the
        stability ceiling.
    params : PlatoonParameters
        Supplies ``beta`` and ``tau``.

    Returns
    -------
    (value, mode) : tuple of float and str
        ``mode`` is ``"stability"``, ``"monotone"`` or ``"value"``.

    Raises
    ------
    InvalidParameterError
        Unknown mode, a non-positive number, or a number at or above the stability ceiling.
    InfeasibleDesignError
        ``beta * tau >= 1``: no eigenvalue is stable.

    Examples
    --------
    >>> import risk_core as rc
    >>> value, mode = resolve_ceiling("stability", rc.PlatoonParameters())
    >>> mode, round(value, 3)
    ('stability', 156.71)
    """
    bar = rc.stability_ceiling(params.beta, params.tau)
    if bar <= 0:
        raise InfeasibleDesignError(f"beta*tau = {params.beta * params.tau:g} >= 1: no Laplacian eigenvalue is stable, "
                                    "so no network can be designed; reduce beta or tau")
    if isinstance(ceiling, str):
        if ceiling == "stability":
            return (1.0 - STABILITY_MARGIN) * bar, "stability"
        if ceiling == "monotone":
            return rc.monotone_ceiling(params.beta, params.tau), "monotone"
        try:
            ceiling = float(ceiling)
        except ValueError:
            raise rc.InvalidParameterError(f"ceiling must be 'stability', 'monotone' or a positive number, "
                                           f"got {_short(ceiling)!r}") from None
    if isinstance(ceiling, bool) or not isinstance(ceiling, (Real, np.floating, np.integer)):
        raise rc.InvalidParameterError(f"ceiling must be 'stability', 'monotone' or a positive number, "
                                       f"got {_short(ceiling)!r}")
    value = check_positive("ceiling", ceiling)
    if value >= bar:
        raise rc.InvalidParameterError(
            f"ceiling must be below the stability ceiling {bar:.6g} (beta={params.beta:g}, tau={params.tau:g}), "
            f"got {ceiling!r}; use 'stability' for the largest safe ceiling")
    return value, "value"


@dataclass(frozen=True)
class RobustCeiling:
    """The eigenvalue ceiling of a design that must also keep a delay margin and tolerate weight errors.

    Attributes
    ----------
    value : float
        The ceiling on the nominal ``lambda_n``: ``min(base, delay_margin_ceiling) / (1 + weight_error)``.
    binding : {"stability", "monotone", "value", "delay_margin"}
        Which constraint is the smaller one before the weight-error factor.
    base, base_mode : float, str
        The ceiling option's value (:func:`resolve_ceiling`) and its mode.
    delay_margin_ceiling : float or None
        ``lambda_bar(beta, T)``: every ``lambda_n`` up to it keeps the network stable for all ``tau < T``.
    min_delay_margin : float or None
        ``T``.
    weight_error : float
        ``rho``: the ceiling holds for ``(1 + rho) lambda_n``, i.e. for every weight error ``|delta_e| <= rho``.
    """

    value: float
    binding: str
    base: float
    base_mode: str
    delay_margin_ceiling: float | None
    min_delay_margin: float | None
    weight_error: float

    def to_dict(self) -> dict:
        """JSON-ready dict (the ``ceiling_constraints`` object of ``netdesign design --json``)."""
        return rc.json_ready(dict(self.__dict__))


def robust_ceiling(ceiling: str | float, params: rc.PlatoonParameters, *, min_delay_margin: float | None = None,
                   weight_error: float = 0.0) -> RobustCeiling:
    """Combine the ceiling option with a required delay margin ``T`` and a weight error ``rho``.

    ``tau*(lambda)`` decreases in ``lambda`` (:mod:`risk_core.delay_margins`), so ``tau*(lambda_n) >= T``
    exactly when ``lambda_n <= lambda_bar(beta, T)``; a weight error ``|delta_e| <= rho`` scales
    ``lambda_n`` by at most ``1 + rho`` (exact: ``delta = rho 1``), so the nominal ceiling is
    ``min(base, lambda_bar(beta, T)) / (1 + rho)``. Pass ``value`` as the numeric ``ceiling`` of
    :func:`make_spec` (it is then mode ``"value"``).

    Raises
    ------
    InvalidParameterError
        ``T <= 0`` or ``rho`` outside ``[0, 1)``.
    InfeasibleDesignError
        ``beta T >= 1``: no network keeps that delay margin (``tau* < 1 / beta`` for every lambda).

    Examples
    --------
    >>> import risk_core as rc
    >>> r = robust_ceiling("stability", rc.PlatoonParameters(), min_delay_margin=0.02, weight_error=0.2)
    >>> r.binding, round(r.value, 4)
    ('delay_margin', 65.2719)
    """
    from risk_core.delay_margins import delay_margin_ceiling
    from risk_core.weight_errors import check_rho

    rho = check_rho(weight_error, "weight_error")
    base, mode = resolve_ceiling(ceiling, params)
    dm = None
    binding: str = mode
    value = base
    if min_delay_margin is not None:
        t = check_positive("min_delay_margin", min_delay_margin)
        dm = delay_margin_ceiling(params.beta, t)
        if dm <= 0:
            raise InfeasibleDesignError(f"min_delay_margin = {t:g}: no network is stable up to that delay, since "
                                        f"tau* < 1/beta = {1 / params.beta:g} for every eigenvalue; lower it")
        if dm < base:
            value, binding = dm, "delay_margin"
    return RobustCeiling(value / (1 + rho), binding, base, mode, dm,
                         None if min_delay_margin is None else float(min_delay_margin), rho)


@dataclass(frozen=True, eq=False)
class DesignSpec:
    """Validated constraints of a weight-design problem (everything except the goal).

    Attributes
    ----------
    n : int
        Number of vehicles.
    edges : ndarray of int, shape (m, 2)
        The free (optimised) candidate edges, ``u < v``, sorted.
    lower, upper : ndarray, shape (m,)
        Per-edge bounds ``lower <= w <= upper`` (``upper`` may be ``inf``).
    fixed_edges : ndarray of int, shape (k, 2)
        Edges whose weight is fixed (possibly 0, which forbids the edge).
    fixed_weights : ndarray, shape (k,)
    ceiling : float
        Eigenvalue ceiling: ``L(w) <= ceiling * I``.
    ceiling_mode : {"stability", "monotone", "value"}
    params : PlatoonParameters
    label : str
        How the candidates were given (a SPEC), for reports.
    """

    n: int
    edges: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    fixed_edges: np.ndarray
    fixed_weights: np.ndarray
    ceiling: float
    ceiling_mode: CeilingMode
    params: rc.PlatoonParameters
    label: str = ""

    @property
    def m(self) -> int:
        """Number of free edges."""
        return int(self.edges.shape[0])

    @property
    def fixed_sum(self) -> float:
        """Total weight of the fixed edges (counted in the budget)."""
        return float(self.fixed_weights.sum())

    @property
    def min_budget(self) -> float:
        """The smallest budget any design needs: fixed weights plus the lower bounds."""
        return self.fixed_sum + float(self.lower.sum())

    def check_weights(self, name: str, value: object) -> np.ndarray:
        """``value`` as free-edge weights: numeric, shape ``(m,)``, finite and ``>= 0`` (else one line naming ``name``).

        Examples
        --------
        >>> spec = make_spec("band:4:2")
        >>> spec.check_weights("w", [1.0] * spec.m).shape
        (5,)
        """
        w = check_array(name, value)
        if w.shape != (self.m,):
            raise rc.InvalidParameterError(f"{name} must have shape ({self.m},), one per free edge, got {w.shape}")
        if np.any(w < 0):
            raise rc.InvalidParameterError(f"{name} must be finite and >= 0, got min {float(w.min()):g}")
        return w

    def laplacian(self, weights: np.ndarray) -> np.ndarray:
        """Dense Laplacian of free weights ``weights`` (shape (m,)) plus the fixed edges."""
        return _laplacian(self.n, np.vstack([self.edges, self.fixed_edges]),
                          np.concatenate([np.asarray(weights, dtype=float), self.fixed_weights]))

    def implied_upper(self, budget: float | None = None) -> np.ndarray:
        """Upper bounds on every free weight implied by the constraints, shape (m,).

        ``w_e <= upper_e``; ``w_e <= ceiling / 2`` because ``lambda_n(L) >= 2 w_e``
        (Rayleigh quotient at ``(e_u - e_v) / sqrt 2``); and, with a budget,
        ``w_e <= B - fixed - sum_{f != e} lower_f``. Always finite, so the Lagrangian
        bounds of :mod:`netdesign.design.certify` are finite for any dual point.
        """
        hi = np.minimum(self.upper, self.ceiling / 2.0)
        if budget is not None:
            room = budget - self.fixed_sum - (self.lower.sum() - self.lower)
            hi = np.minimum(hi, room)
        return np.maximum(hi, self.lower)

    def graph(self, weights: np.ndarray) -> rc.PlatoonGraph:
        """The designed network: free edges with positive weight and fixed edges with positive weight."""
        w = np.concatenate([np.asarray(weights, dtype=float), self.fixed_weights])
        e = np.vstack([self.edges, self.fixed_edges]).astype(int)
        keep = w > 0
        order = np.lexsort((e[keep, 1], e[keep, 0]))
        return rc.PlatoonGraph(self.n, e[keep][order].reshape(-1, 2), w[keep][order])


def _laplacian(n: int, edges: np.ndarray, weights: np.ndarray) -> np.ndarray:
    u, v = edges[:, 0], edges[:, 1]
    lap = sp.coo_matrix((np.concatenate([-weights, -weights, weights, weights]),
                         (np.concatenate([u, v, u, v]), np.concatenate([v, u, u, v]))), shape=(n, n))
    return lap.toarray()


def _bound_array(name: str, value: float | np.ndarray | None, m: int, default: float, *, allow_inf: bool) -> np.ndarray:
    if value is None:
        return np.full(m, default)
    try:
        arr = np.asarray(value, dtype=float)
    except OverflowError:  # an int beyond floating point
        arr = np.asarray(np.inf)
    except (TypeError, ValueError):
        raise rc.InvalidParameterError(f"{name} must be a number or an array of shape ({m},), got "
                                       f"{_short(value)!r}") from None
    if arr.ndim == 0:
        arr = np.full(m, float(arr))
    if arr.shape != (m,):
        raise rc.InvalidParameterError(f"{name} must be a number or an array of shape ({m},) (one per candidate edge), "
                                       f"got shape {arr.shape}")
    bad = np.isnan(arr) | (arr < 0) | (np.isinf(arr) & (not allow_inf))
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        what = "a number >= 0" + (" (inf allowed)" if allow_inf else ", finite")
        raise rc.InvalidParameterError(f"{name} must be {what}, got {float(arr[i])!r} at edge index {i}")
    return arr


def _parse_fixed(fixed: object, n: int) -> dict[tuple[int, int], float]:
    out: dict[tuple[int, int], float] = {}
    try:
        items = list(fixed) if fixed is not None else []
    except TypeError:
        raise rc.InvalidParameterError(f"fixed must be a list of (u, v, weight), got {fixed!r}") from None
    for i, item in enumerate(items):
        try:
            u, v, w = item
        except (TypeError, ValueError):
            raise rc.InvalidParameterError(f"fixed[{i}] must be (u, v, weight), got {item!r}") from None
        for node in (u, v):
            if isinstance(node, bool) or not isinstance(node, (int, np.integer)) or not 0 <= node < n:
                raise rc.InvalidParameterError(f"fixed[{i}]: node {node!r} must be an integer in 0..{n - 1}")
        if u == v:
            raise rc.InvalidParameterError(f"fixed[{i}]: self-loop at node {u} is not allowed")
        number = not isinstance(w, bool) and isinstance(w, (Real, np.floating, np.integer))
        if not (number and math.isfinite(w) and w >= 0):
            raise rc.InvalidParameterError(f"fixed[{i}]: weight must be a finite number >= 0, got {w!r}")
        key = (int(min(u, v)), int(max(u, v)))
        if key in out:
            raise rc.InvalidParameterError(f"fixed[{i}]: edge {key} is fixed twice")
        out[key] = float(w)
    return out


def make_spec(candidates: object, *, params: rc.PlatoonParameters | None = None, ceiling: str | float = "stability",
              min_weight: float | np.ndarray = 0.0, max_weight: float | np.ndarray | None = None,
              fixed: object = ()) -> DesignSpec:
    """Validate the constraints of a design problem.

    Parameters
    ----------
    candidates : str or graph-like
        The candidate edges: a SPEC (``complete:N``, ``band:N:R``, ...) or anything
        :func:`risk_core.as_graph` accepts; weights, if any, are ignored.
    params : PlatoonParameters, optional
        Platoon parameters (default: the paper's case study).
    ceiling : {"stability", "monotone"} or float, default "stability"
        See :func:`resolve_ceiling`.
    min_weight, max_weight : float or ndarray of shape (m,), optional
        Bounds on every free candidate weight (default ``0 <= w``, no upper bound).
    fixed : iterable of (u, v, weight), optional
        Edges with fixed weight (not optimised, counted in the budget).

    Returns
    -------
    DesignSpec

    Raises
    ------
    InvalidParameterError
        Malformed candidates, bounds or fixed edges, or a bad ceiling.
    InfeasibleDesignError
        Constraints that conflict whatever the goal: the fixed edges and lower bounds
        alone exceed the ceiling, ``min_weight > max_weight``, or candidates and fixed
        edges that cannot connect the platoon.

    Examples
    --------
    >>> spec = make_spec("band:6:2")  # 9 candidate edges, stability ceiling with its margin
    >>> spec.n, len(spec.edges), spec.ceiling_mode, round(spec.ceiling, 2)
    (6, 9, 'stability', 156.71)
    """
    params = rc.PlatoonParameters() if params is None else params
    if not isinstance(params, rc.PlatoonParameters):
        raise rc.InvalidParameterError(f"params must be a PlatoonParameters, got {type(params).__name__}")
    label = candidates if isinstance(candidates, str) else "custom"
    cand = rc.as_graph(candidates)
    value, mode = resolve_ceiling(ceiling, params)
    fixed_map = _parse_fixed(fixed, cand.n)
    all_edges = [tuple(map(int, e)) for e in cand.edges]
    free_mask = np.array([e not in fixed_map for e in all_edges], dtype=bool)
    m_all = len(all_edges)
    lower_all = _bound_array("min_weight", min_weight, m_all, 0.0, allow_inf=False)
    upper_all = _bound_array("max_weight", max_weight, m_all, math.inf, allow_inf=True)
    if np.any(upper_all <= 0):
        i = int(np.flatnonzero(upper_all <= 0)[0])
        raise rc.InvalidParameterError(f"max_weight must be positive, got {float(upper_all[i])!r} at edge index {i}")
    bad = lower_all > upper_all
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise InfeasibleDesignError(f"min_weight {lower_all[i]:g} exceeds max_weight {upper_all[i]:g} "
                                    f"on candidate edge {all_edges[i]}")
    edges = np.array([e for e, f in zip(all_edges, free_mask) if f], dtype=int).reshape(-1, 2)
    fixed_keys = sorted(fixed_map)
    spec = DesignSpec(cand.n, edges, lower_all[free_mask], upper_all[free_mask],
                      np.array(fixed_keys, dtype=int).reshape(-1, 2), np.array([fixed_map[k] for k in fixed_keys]),
                      value, mode, params, label)
    _check_static(spec)
    return spec


def as_spec(candidates: object, **constraints: object) -> DesignSpec:
    """``candidates`` itself when it is a :class:`DesignSpec` (already validated: ``constraints`` are then
    ignored), else :func:`make_spec` of it with ``constraints``; what every design function does first.

    Examples
    --------
    >>> spec = make_spec("band:6:2")
    >>> as_spec(spec) is spec, as_spec("band:6:2", ceiling=50.0).ceiling
    (True, 50.0)
    """
    return candidates if isinstance(candidates, DesignSpec) else make_spec(candidates, **constraints)


def _check_static(spec: DesignSpec) -> None:
    """Conflicts that no goal can resolve."""
    low = spec.laplacian(spec.lower)
    # max degree <= lambda_n <= 2 max degree: the eigendecomposition (50 s at 4000 vehicles) only in between
    # (and never on an infinite degree: min_weight = 1e308 overflows, and eigh refuses inf)
    top = float(np.max(np.diag(low), initial=0.0))
    lam_min, what = 2.0 * top, "lambda_n"
    if top > spec.ceiling:
        lam_min, what = top, "lambda_n >= the largest weighted degree"
    elif lam_min > spec.ceiling:
        lam_min = float(scipy.linalg.eigh(low, eigvals_only=True, subset_by_index=[spec.n - 1, spec.n - 1])[0])
    if lam_min > spec.ceiling:
        raise InfeasibleDesignError(
            f"the fixed edges and the minimum weights alone give {what} = {lam_min:.6g}, above the "
            f"{spec.ceiling_mode} ceiling {spec.ceiling:.6g}; lower the fixed weights or min_weight, "
            "or raise the ceiling")
    usable = np.vstack([spec.edges, spec.fixed_edges[spec.fixed_weights > 0]])
    probe = rc.PlatoonGraph(spec.n, usable.reshape(-1, 2).astype(int), np.ones(usable.shape[0]))
    if np.unique(probe.components()).size > 1:
        raise InfeasibleDesignError(
            f"the candidate edges ({spec.label}) and fixed edges do not connect all {spec.n} vehicles, so "
            "lambda_2 = 0 for every design and the platoon cannot be stable; add candidate edges")
    if lam_min >= spec.ceiling * (1 - _AT_CEILING_RTOL):  # (lam_min: an upper bound on lambda_n or lambda_n)
        _check_locked_at_ceiling(spec, low)


#: lambda_n of the fixed edges and minimum weights this close to the ceiling (relative) counts as on it.
_AT_CEILING_RTOL = 1e-12


def _check_locked_at_ceiling(spec: DesignSpec, low: np.ndarray) -> None:
    """Where the fixed edges and minimum weights alone put ``lambda_n`` on the ceiling: ``v^T L(w) v <= C`` for the top
    eigenvector ``v`` bounds the weight above its minimum of every free edge by ``(C - lambda_n) / (b_e^T v)^2``; the
    edges where that is at most ``1e-9 C`` are locked, and if the others do not connect the platoon, no design is
    (usefully) stable."""
    lam, vec = scipy.linalg.eigh(low, subset_by_value=[spec.ceiling * (1 - 1e-9), np.inf])
    if lam.size == 0 or float(lam[-1]) < spec.ceiling * (1 - _AT_CEILING_RTOL):
        return
    room = max(spec.ceiling - float(lam[-1]), 0.0)
    bv2 = (vec[spec.edges[:, 0], -1] - vec[spec.edges[:, 1], -1]) ** 2
    moves = (bv2 > 1e-12) & (room <= 1e-9 * spec.ceiling * bv2)
    usable = np.vstack([spec.edges[~moves | (spec.lower > 0)], spec.fixed_edges[spec.fixed_weights > 0]])
    probe = rc.PlatoonGraph(spec.n, usable.reshape(-1, 2).astype(int), np.ones(usable.shape[0]))
    if np.unique(probe.components()).size > 1:
        raise InfeasibleDesignError(
            f"the fixed edges and the minimum weights alone give lambda_n = {float(lam[-1]):.6g}, on the "
            f"{spec.ceiling_mode} ceiling {spec.ceiling:.6g}: the candidate edges that would connect the rest "
            "can carry at most 1e-9 x the ceiling before lambda_n exceeds it, so no design connects all vehicles; "
            "lower the fixed weights or min_weight, or raise the ceiling")
