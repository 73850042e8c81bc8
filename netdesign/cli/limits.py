r"""Budgets and targets too small for any risk in float64: refused up front, naming the option.

Near zero the delay integral behaves like ``f(s1, s2) ~ pi / (s1^2 s2 (1 - s2))`` (``PAPER-NOTES`` item
9), so ``sigma`` grows like ``1 / lambda_2`` and ``sigma^2`` like ``1 / lambda_2^2``. The risk core
evaluates ``f`` exactly as long as it is at most :data:`risk_core.delay_integral.F_MAX` (1e300) and
refuses beyond; ``f`` is at most that for ``s1 = lambda tau >= sqrt(pi / (F_MAX s2 (1 - s2)))``, i.e.
``lambda >= lambda_min`` (3.1e-147 for the case study's ``tau = 0.01``, ``beta = 1/3``).

* A ``lambda_2`` target below ``lambda_min`` asks for a design whose risk, at the target, is beyond
  floating point.
* Every design of budget ``B`` has ``lambda_2 <= 2 B / (n - 1)`` (the trace of ``L`` is ``2 B`` and
  ``lambda_1 = 0``) and ``f`` is decreasing at such small ``s1``, so a budget below
  ``B_min = (n - 1) lambda_min / 2`` has no design whose risk can be computed.

Above these limits a design runs (tiny budgets in rescaled time units,
:mod:`netdesign.design.riskmin.rescale`) and every ``sigma`` is exact; a budget only a little above
``B_min`` may still leave a particular design's ``lambda_2`` below ``lambda_min``, and the risk core then
refuses that design with its own one-line message.
"""

from __future__ import annotations

import math

import risk_core as rc
from risk_core.delay_integral import F_MAX

__all__ = ["MAX_VEHICLES", "check_budget_scale", "check_budgets_scale", "check_design_goal", "check_risk_design_budgets",
           "check_target_lambda2_scale",
           "smallest_lambda"]


def smallest_lambda(params: rc.PlatoonParameters) -> float:
    """The smallest eigenvalue whose ``f(lambda tau, beta tau)`` the risk core can evaluate (module notes).

    Examples
    --------
    >>> import risk_core as rc
    >>> f"{smallest_lambda(rc.PlatoonParameters()):.3g}"
    '3.08e-147'
    """
    s2 = params.beta * params.tau
    return math.sqrt(math.pi / (F_MAX * s2 * (1.0 - s2))) / params.tau


def _where(n: int | None, params: rc.PlatoonParameters) -> str:
    vehicles = "" if n is None else f"{n} vehicles, "
    return f"{vehicles}tau = {params.tau:g}, beta = {params.beta:g}"


def check_target_lambda2_scale(option: str, value: float, params: rc.PlatoonParameters) -> None:
    """Refuse a ``lambda_2`` target below :func:`smallest_lambda` (module notes)."""
    low = smallest_lambda(params) * (1 + 1e-9)
    if 0 < value < low:  # not positive: the design's own validator says so
        raise rc.InvalidParameterError(
            f"{option} must be >= {low:.3g} ({_where(None, params)}), got {value:g}: below it f(lambda_2 tau, beta tau) "
            f"~ pi / (s1^2 s2 (1 - s2)) exceeds {F_MAX:.0e}, so the design's risk is beyond floating point")


def check_budget_scale(option: str, value: float, n: int, params: rc.PlatoonParameters) -> None:
    """Refuse a budget below ``(n - 1) lambda_min / 2``: no design of it has a risk in float64 (module notes)."""
    low = (n - 1) * smallest_lambda(params) / 2 * (1 + 1e-9)
    if 0 < value < low:  # not positive: the design's own validator says so
        raise rc.InvalidParameterError(
            f"{option} must be >= {low:.3g} ({_where(n, params)}), got {value:g}: every design has lambda_2 <= "
            f"2 budget / (n - 1), where f(lambda_2 tau, beta tau) exceeds {F_MAX:.0e}, so no risk can be computed")


#: No graph has this many vehicles: a budget of at least ``MAX_VEHICLES lambda_min`` needs no graph built to pass.
MAX_VEHICLES = 1e9


def check_budgets_scale(option: str, budgets: list[float], candidates: str, params: rc.PlatoonParameters) -> None:
    """:func:`check_budget_scale` of every budget, building the candidate graph (for ``n``) only when one is tiny."""
    tiny = [b for b in budgets if 0 < b < MAX_VEHICLES * smallest_lambda(params)]
    if tiny:
        n = rc.as_graph(candidates).n
        for b in tiny:
            check_budget_scale(option, b, n, params)


def check_design_goal(problem, args) -> None:
    """The ``design`` command's ``--budget`` / ``--target-lambda2`` (or the problem file's) against the limits."""
    from netdesign.design.from_problem import problem_settings

    params = problem.params
    if args.target_lambda2 is not None:
        check_target_lambda2_scale("--target-lambda2", args.target_lambda2, params)
    s = problem_settings(problem, candidates=args.candidates, ceiling=args.ceiling, max_weight=args.max_weight)
    low = smallest_lambda(params) * (1 + 1e-9)
    ceiling = s["ceiling"]
    if isinstance(ceiling, (int, float)) and not isinstance(ceiling, bool) and 0 < ceiling < low:  # lambda_2 <= ceiling
        raise rc.InvalidParameterError(
            f"ceiling must be >= {low:.3g} ({_where(None, params)}), got {ceiling:g}: every design has lambda_2 <= "
            f"ceiling, where f(lambda_2 tau, beta tau) exceeds {F_MAX:.0e}, so no risk can be computed")
    budget, option = args.budget, "--budget"
    if budget is None and args.target_lambda2 is None and args.target_risk is None:
        budget, option = problem.design.get("budget"), "design.budget"
    if budget is not None:
        check_budgets_scale(option, [float(budget)], s["candidates"], params)
    max_weight = s["max_weight"]
    if max_weight is not None and 0 < max_weight < MAX_VEHICLES * low:  # sum(w) <= m max_weight (+ fixed, not counted)
        graph = rc.as_graph(s["candidates"])
        if not s["fixed"] and graph.edges.shape[0] * max_weight < (graph.n - 1) * low / 2:
            raise rc.InvalidParameterError(
                f"max_weight must be >= {(graph.n - 1) * low / (2 * graph.edges.shape[0]):.3g} "
                f"({_where(graph.n, params)}, {graph.edges.shape[0]} candidate edges), got {max_weight:g}: every "
                f"design has lambda_2 <= 2 m max_weight / (n - 1), where f(lambda_2 tau, beta tau) exceeds {F_MAX:.0e}")


def check_risk_design_budgets(option: str, budgets: list[float], spec) -> None:
    """The risk-minimal design's own lower limit (:func:`netdesign.design.riskmin.rescale.time_scale`), named."""
    from netdesign.design.lambda2.designer import binding_budget
    from netdesign.design.riskmin.rescale import time_scale

    binding = binding_budget(spec)
    for b in budgets:
        try:
            time_scale(spec, min(float(b), binding))
        except rc.InvalidParameterError as exc:
            raise rc.InvalidParameterError(f"{option} {b:g}: {exc}") from None
