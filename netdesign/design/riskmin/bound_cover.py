r"""A certified bound beyond the row family: an orthant around the local design and the slabs that cover the rest.

Research stage of issue 14 (not a stage of :func:`.lower_bound.risk_lower_bound`: minutes, not seconds).

With ``w*`` a local design and ``H`` a set of its heavy edges, every feasible ``w`` lies either in the
orthant ``O = {w >= l}``, ``l_e = theta w*_e`` on ``H`` (0 elsewhere), or in a slab
``R_e = {w_e <= theta w*_e}`` of some ``e`` in ``H``. Hence

.. math:: \min_W \max_j \sigma_j \ge \min\bigl(\beta(O), \min_{e \in H} \beta(R_e)\bigr)

for certified bounds ``beta`` of each piece: the orthant by :func:`.bound_boxes.tangent_box_bound` (the
tangent sandwich, which keeps 0.911 of ``sigma*^2`` on ``geometric:30:6:1`` with the 40 heaviest edges at
``theta = 0.3``, above the row family's 0.888 on the whole polytope), each slab by
:func:`.lower_bound.risk_lower_bound` on the design problem with ``w_e <= theta w*_e`` (its own local
design first, by :func:`.minimize.minimize_risk`): a slab of a heavy edge is usually far from the optimum,
so the rows certify it with room to spare. ``H`` must span the vehicles (``L(l)`` connected).

Not yet enough for 5 % on ``geometric:30:6:1``: some slabs hold designs as good as ``w*`` (near-degenerate
optima), and the rows certify those at 0.94 of ``sigma*`` only, as on the whole polytope; they need the
construction again inside the slab (not implemented). About a minute per slab at ``n = 30``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

import risk_core as rc
from netdesign.design.riskmin.bound_boxes import tangent_box_bound
from netdesign.design.spec import DesignSpec
from risk_core._validation import check_positive

__all__ = ["CoverBound", "cover_bound", "heavy_spanning_edges"]


@dataclass(frozen=True, eq=False)
class CoverBound:
    """Result of :func:`cover_bound`.

    Attributes
    ----------
    value : float
        Certified lower bound on ``min_w max_j sigma_j`` over every feasible design (the least piece).
    orthant : float
        Certified bound of the orthant ``w >= l``.
    slabs : tuple of (int, float, float)
        Per heavy edge: its index, the certified bound of its slab and the slab's local design's ``max_j sigma_j``.
    theta : float
    seconds : float
    complete : bool
        Every slab was bounded (False: stopped by ``time_limit``; ``value`` is then 0.0).
    """

    value: float
    orthant: float
    slabs: tuple[tuple[int, float, float], ...]
    theta: float
    seconds: float
    complete: bool

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return rc.json_ready({"value": self.value, "orthant": self.orthant, "theta": self.theta,
                              "slabs": [{"edge": e, "bound": b, "sigma_local": s} for e, b, s in self.slabs],
                              "seconds": self.seconds, "complete": self.complete})


def heavy_spanning_edges(spec: DesignSpec, weights: np.ndarray, count: int) -> np.ndarray:
    """The ``count`` heaviest edges of ``weights``, extended by the next heaviest until they connect every vehicle.

    Examples
    --------
    >>> import numpy as np
    >>> from netdesign.design.spec import make_spec
    >>> spec = make_spec("band:5:2")
    >>> sorted(heavy_spanning_edges(spec, np.arange(1.0, spec.m + 1), 2).tolist())
    [1, 2, 3, 4, 5, 6]
    """
    order = np.argsort(-np.asarray(weights, dtype=float), kind="stable")
    chosen = list(order[:count])
    for e in order[count:]:
        lap = spec.laplacian(np.isin(np.arange(spec.m), chosen).astype(float))
        if np.linalg.eigvalsh(lap)[1] > 1e-9:
            break
        chosen.append(e)
    return np.array(sorted(chosen), dtype=int)


def cover_bound(spec: DesignSpec, budget: float, weights: np.ndarray, *, theta: float = 0.3,
                heavy: np.ndarray | None = None, slab_time: float = 40.0, time_limit: float = 3600.0) -> CoverBound:
    """Certified lower bound on ``min_w max_j sigma_j`` from an orthant around ``weights`` and the slabs of its heavy edges.

    Parameters
    ----------
    spec : DesignSpec
    budget : float
    weights : ndarray of shape (m,)
        A good (local) design ``w*``; the orthant is ``w >= theta w*`` on ``heavy``.
    theta : float, default 0.3
        In ``(0, 1)``.
    heavy : ndarray of int, optional
        Edges bounded below; default: every edge with ``w*_e > 0`` (:func:`heavy_spanning_edges` picks fewer).
    slab_time : float, default 40.0
        ``time_limit`` of each slab's :func:`.lower_bound.risk_lower_bound`.
    time_limit : float, default 3600.0
        Seconds; no slab starts after it.

    Returns
    -------
    CoverBound

    Raises
    ------
    InvalidParameterError
        ``theta`` outside ``(0, 1)``, weights of the wrong shape, or heavy edges that do not connect the vehicles.
    """
    from netdesign.design.riskmin.lower_bound import risk_lower_bound
    from netdesign.design.riskmin.minimize import minimize_risk

    start = time.perf_counter()
    budget = check_positive("budget", budget)
    if not 0 < theta < 1:
        raise rc.InvalidParameterError(f"theta must be in (0, 1), got {theta!r}")
    w = np.asarray(weights, dtype=float)
    if w.shape != (spec.m,):
        raise rc.InvalidParameterError(f"weights must have shape ({spec.m},), got {w.shape}")
    heavy = np.flatnonzero(w > 0) if heavy is None else np.asarray(heavy, dtype=int)
    lower = spec.lower.astype(float).copy()
    lower[heavy] = np.maximum(lower[heavy], theta * w[heavy])
    if np.linalg.eigvalsh(spec.laplacian(lower))[1] <= 1e-9:
        raise rc.InvalidParameterError("heavy edges must connect every vehicle (L(lower) connected)")
    orthant = tangent_box_bound(spec, budget, lower, spec.implied_upper(budget), reference=w).value
    slabs, complete = [], True
    for e in heavy[np.argsort(-w[heavy])]:
        if time.perf_counter() - start > time_limit:
            complete = False
            break
        upper = spec.upper.copy()
        upper[e] = max(theta * w[e], spec.lower[e])
        slab = replace(spec, upper=upper)
        local = minimize_risk(slab, budget=budget, lower_bound=False, random_starts=0,
                              initial_weights=[np.minimum(w, upper)])
        b = risk_lower_bound(slab, budget, reference_weights=np.asarray(local.weights), time_limit=slab_time)
        slabs.append((int(e), float(b.value), float(local.sigma_max)))
    value = min([orthant] + [b for _, b, _ in slabs]) if complete else 0.0
    return CoverBound(value, orthant, tuple(slabs), theta, time.perf_counter() - start, complete)
