"""Budget comparison: the certified max-``lambda_2`` design and its risk for several budgets.

The SDP is compiled once (:class:`netdesign.design.Designer`) and re-solved for each
budget with new parameter values (warm-started with SCS).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import risk_core as rc
from netdesign.design.certify import DEFAULT_RTOL
from netdesign.design.designer import Designer, DesignResult
from netdesign.design.spec import DesignSpec, make_spec
from risk_core._validation import check_nonnegative, check_positive

__all__ = ["BudgetComparison", "BudgetRow", "compare_budgets"]


@dataclass(frozen=True)
class BudgetRow:
    """One budget of a comparison.

    Attributes
    ----------
    budget : float
    status : str
        The certificate's status.
    lambda2, lambda_max : float
        Independently computed ``lambda_2`` and ``lambda_n`` of the design.
    lambda2_upper_bound : float or None
        Certified upper bound on the optimal ``lambda_2`` at this budget.
    edges_used : int
    evar_upper, evar_lower : float
        Theorem 2's bounds (corrected) from ``lambda_2`` and ``lambda_n``.
    theorem_valid : bool
        ``lambda_n <= lambda*``: the two bounds hold.
    spectrum_upper : float
        The always-valid upper bound from ``max_k f(lambda_k tau, beta tau)``.
    worst_evar : float
        ``max_j EVaR_j`` of the design (exact).
    d_min : float
        Smallest spacing d with ``max_j EVaR_j <= spacing_target`` (:func:`risk_core.minimal_spacing`).
    seconds : float
        Time of this budget's design.
    """

    budget: float
    status: str
    lambda2: float
    lambda_max: float
    lambda2_upper_bound: float | None
    edges_used: int
    evar_upper: float
    evar_lower: float
    theorem_valid: bool
    spectrum_upper: float
    worst_evar: float
    d_min: float
    seconds: float


@dataclass(frozen=True, eq=False)
class BudgetComparison:
    """Certified designs for several budgets on one candidate set.

    Attributes
    ----------
    rows : tuple of BudgetRow
        One per budget, ascending.
    results : tuple of DesignResult
        The designs, same order.
    spec : DesignSpec
    spacing_target : float
        The EVaR target of the ``d_min`` column.
    seconds : float
        Total wall time.
    """

    rows: tuple[BudgetRow, ...]
    results: tuple[DesignResult, ...]
    spec: DesignSpec
    spacing_target: float
    seconds: float

    def to_dict(self) -> dict:
        """JSON-ready dict: the table as a list of row dicts plus the setting."""
        return rc.json_ready({
            "candidates": self.spec.label, "ceiling": self.spec.ceiling, "ceiling_mode": self.spec.ceiling_mode,
            "spacing_target": self.spacing_target, "seconds": self.seconds,
            "rows": [dict(vars(r)) for r in self.rows],
        })

    def plot(self, path: str | Path) -> Path:
        """Write the comparison as a PNG (see :func:`netdesign.plots.plot_budgets`)."""
        from netdesign.plots import plot_budgets

        return plot_budgets(self, path)


def _check_budgets(budgets: Sequence[float]) -> list[float]:
    try:
        items = list(budgets)
    except TypeError:
        raise rc.InvalidParameterError(f"budgets must be a sequence of positive numbers, got {budgets!r}") from None
    if not items:
        raise rc.InvalidParameterError("budgets must contain at least one budget")
    values = [check_positive(f"budgets[{i}]", b) for i, b in enumerate(items)]
    return sorted(set(values))


def compare_budgets(candidates: object, budgets: Sequence[float], *, params: rc.PlatoonParameters | None = None,
                    ceiling: str | float = "stability", min_weight: float | np.ndarray = 0.0,
                    max_weight: float | np.ndarray | None = None, fixed: object = (), solver: str | None = None,
                    spacing_target: float = 0.0, rtol: float = DEFAULT_RTOL, progress: bool | None = None,
                    spec: DesignSpec | None = None) -> BudgetComparison:
    """Certified max-``lambda_2`` designs and their risk for each budget.

    Parameters
    ----------
    candidates : str or graph-like
        Candidate edges (ignored when ``spec`` is given).
    budgets : sequence of float
        Positive budgets (sorted ascending, duplicates dropped).
    params, ceiling, min_weight, max_weight, fixed, solver, rtol
        As in :func:`netdesign.maximize_lambda2`.
    spacing_target : float, default 0.0
        EVaR target delta >= 0 of the certified minimal spacing column (0: no risk at all).
    progress : bool, optional
        One line per budget on stderr; default: when stderr is a terminal.
    spec : DesignSpec, optional
        A ready spec instead of ``candidates`` and the constraint keywords.

    Returns
    -------
    BudgetComparison

    Examples
    --------
    >>> cmp = compare_budgets("complete:5", [2.0, 4.0])
    >>> [round(r.lambda2, 6) for r in cmp.rows]  # 2B/(n-1)
    [1.0, 2.0]
    """
    values = _check_budgets(budgets)
    spacing_target = check_nonnegative("spacing_target", spacing_target)
    if spec is None:
        spec = make_spec(candidates, params=params, ceiling=ceiling, min_weight=min_weight, max_weight=max_weight,
                         fixed=fixed)
    designer = Designer(spec, solver=solver, rtol=rtol)
    show = sys.stderr.isatty() if progress is None else bool(progress)
    p = spec.params
    start = time.perf_counter()
    rows, results = [], []
    for i, budget in enumerate(values, start=1):
        result = designer.maximize(budget)
        c = result.certificate
        b = c.risk.bounds
        cert = rc.minimal_spacing(c.risk.sigma, target=spacing_target, eps=p.eps, c=p.c, measure="evar")
        rows.append(BudgetRow(budget, c.status, c.lambda2, c.lambda_max, c.lambda2_upper_bound, c.edges_used,
                              b.upper, b.lower, b.theorem_valid, b.spectrum_upper, c.risk.worst("evar"), cert.d_min,
                              result.seconds))
        results.append(result)
        if show:
            sys.stderr.write(f"[{i}/{len(values)}] budget {budget:g}: lambda_2 = {c.lambda2:.6g} ({c.status}, "
                             f"{result.seconds:.2f} s)\n")
            sys.stderr.flush()
    return BudgetComparison(tuple(rows), tuple(results), spec, spacing_target, time.perf_counter() - start)
