"""Budget comparison (moved): it is now a one-axis study, :mod:`netdesign.study.budgets`.

The names stay importable from here; they are loaded on first use, because the study
engine sits above the design layer (risk_core -> problems -> design -> study -> plots -> cli).
"""

from __future__ import annotations

__all__ = ["BudgetComparison", "BudgetRow", "compare_budgets"]  # noqa: F822 - loaded by __getattr__


def __getattr__(name: str):
    if name in __all__:
        from netdesign.study import budgets

        return getattr(budgets, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
