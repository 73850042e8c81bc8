"""Clean a solver's weights into an exactly feasible design: clip to the bounds, prune the residue on
unused edges, and scale so that budget, ceiling (max problem) or target (min problem) hold exactly.

Every step only loses rounding-level accuracy; the certificate (:func:`netdesign.design.certify.certify_design`)
then judges the cleaned weights, not the solver's.
"""

from __future__ import annotations

import numpy as np

from netdesign.design.certify import design_spectrum
from netdesign.design.eigen import DENSE_EIG_MAX_N, gershgorin_max, sparse_laplacian
from netdesign.design.spec import DesignSpec

__all__ = ["PRUNE_RTOL", "SPARSE_PRUNE_RTOL", "binding_budget"]

#: Free weights below ``PRUNE_RTOL * max(w)`` are set to zero (solvers leave ~1e-9..1e-7
#: relative residue on edges the optimum does not use); the design is certified after pruning.
PRUNE_RTOL = 1e-6
#: The same for the sparse formulation: its optima spread weight over many edges, some of them
#: legitimately ~1e-5 of the largest, and Clarabel's residue on unused edges is ~1e-9 relative.
SPARSE_PRUNE_RTOL = 1e-9


def _prune(spec: DesignSpec, w: np.ndarray, rtol: float = PRUNE_RTOL) -> np.ndarray:
    w = np.clip(w, spec.lower, spec.upper)
    top = float(w.max(initial=0.0))
    if top > 0:
        w = np.where((w < rtol * top) & (spec.lower == 0), 0.0, w)
    return w


def _blend(spec: DesignSpec, w: np.ndarray, alpha: float) -> np.ndarray:
    return np.minimum(spec.lower + alpha * (w - spec.lower), spec.upper)


def _lambda_max(spec: DesignSpec, w: np.ndarray) -> float:
    """An upper bound on ``lambda_n`` that the certificate accepts: exact for small n, else certified."""
    if spec.n <= DENSE_EIG_MAX_N:
        return float(np.linalg.eigvalsh(spec.laplacian(w))[-1])
    lap = sparse_laplacian(spec.n, np.vstack([spec.edges, spec.fixed_edges]), np.concatenate([w, spec.fixed_weights]))
    top = gershgorin_max(lap)
    return top if top <= spec.ceiling * (1 - 1e-12) else design_spectrum(spec, w).lambda_max_high


def _restore_max(spec: DesignSpec, w: np.ndarray, budget: float) -> np.ndarray:
    """Scale the part above the lower bounds down until budget and ceiling hold exactly.

    ``L(lower + a (w - lower))`` is Loewner-increasing in ``a``, so ``lambda_n`` and the
    budget decrease with ``a``; ``a = 0`` is feasible (checked when the spec was made).
    """
    extra = float((w - spec.lower).sum())
    room = budget - spec.min_budget
    alpha = 1.0 if extra <= room else max(room, 0.0) / extra
    target = spec.ceiling * (1 - 1e-12)

    def lam_n(a: float) -> float:
        return _lambda_max(spec, _blend(spec, w, a))

    top = lam_n(alpha)
    if top > target:
        lo, hi = 0.0, alpha * target / top  # exact when lower = 0 and there are no fixed edges
        if lam_n(hi) <= target:
            alpha = hi
        else:  # missed by rounding (then just below it) or by the lower bounds and fixed edges (bisect from 0)
            lo = hi * (1 - 1e-9) if lam_n(hi * (1 - 1e-9)) <= target else 0.0
            hi = hi if lo > 0 else alpha
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if lam_n(mid) <= target else (lo, mid)
            alpha = lo
    return _blend(spec, w, alpha) if alpha < 1.0 else w


def binding_budget(spec: DesignSpec) -> float:
    """A budget above which the budget constraint cannot bind: every design under the ceiling and bounds fits it.

    ``2 sum(w) = tr L(w) = lambda_2 + ... + lambda_n <= (n - 1) ceiling`` (fixed edges included), and
    ``sum(w) <= fixed + sum_e upper_e`` with the implied upper bounds of :meth:`DesignSpec.implied_upper`.
    A larger budget poses the same problem; the solvers get this one (their data stay well scaled).
    """
    return max(min((spec.n - 1) * spec.ceiling / 2.0, spec.fixed_sum + float(spec.implied_upper(None).sum())),
               spec.min_budget)


def _restore_min(spec: DesignSpec, w: np.ndarray, target: float) -> np.ndarray:
    """Scale up (at most by 1e-4) if ``lambda_2`` is a hair short of the target."""
    def lam2(a: float) -> float:
        return design_spectrum(spec, _blend(spec, w, a)).lambda2_low

    now = lam2(1.0)
    if now >= target or now <= 0:
        return w
    guess = target / now
    if guess > 1 + 1e-4:
        return w
    if lam2(guess) >= target:
        return _blend(spec, w, guess)
    return w
