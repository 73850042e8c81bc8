"""Designs from problem files: the ``[design]`` table of a problem, with overrides.

The entry point of the command line's ``design`` and ``budgets``: it reads the goal and the
constraints of a problem and dispatches to the ``lambda_2`` programme
(:mod:`netdesign.design.lambda2.designer`) or the risk-minimal design (:mod:`netdesign.design.riskmin.minimize`,
:mod:`netdesign.design.riskmin.budget`), so it sits above both.
"""

from __future__ import annotations

import risk_core as rc
from netdesign.design.certify import DEFAULT_RTOL
from netdesign.design.lambda2.designer import maximize_lambda2, minimize_budget, minimize_budget_for_risk
from netdesign.design.riskmin.budget import minimum_budget_for_risk
from netdesign.design.riskmin.minimize import minimize_risk
from netdesign.design.spec import DesignSpec, as_spec
from netdesign.problems import Problem, load_problem

__all__ = ["budget_spec", "design_from_problem", "problem_settings"]


def design_from_problem(problem: object, *, candidates: str | None = None, budget: float | None = None,
                        target_lambda2: float | None = None, target_risk: float | None = None,
                        ceiling: str | float | None = None, solver: str | None = None,
                        min_weight: float | None = None, max_weight: float | None = None,
                        rtol: float = DEFAULT_RTOL, objective: str = "risk", risk_objective: str = "worst",
                        random_starts: int | None = None, seed: int = 0, lower_bound: bool = True):
    """Solve the ``[design]`` table of a problem file, with optional overrides.

    Parameters
    ----------
    problem : problems.Problem or str or Path
        A loaded problem, a TOML path or a canned problem name.
    candidates, budget, target_lambda2, target_risk, ceiling, solver, min_weight, max_weight
        Override the file's values; at most one goal may be given (it replaces the file's goal).
        Without candidates anywhere, the complete graph on the problem's vehicles is used. A
        :class:`~netdesign.DesignSpec` as ``candidates`` (:func:`budget_spec`, say) is used as it is.
    objective : {"risk", "lambda2"}, default "risk"
        ``risk`` (the default, as for ``netdesign design``): the risk-minimal design
        (:func:`netdesign.minimize_risk`; a target risk is then the exact minimum budget,
        :func:`netdesign.minimum_budget_for_risk`). ``lambda2``: the certified ``lambda_2`` SDP
        (:func:`maximize_lambda2`; a target risk then inverts Theorem 2's bound). A
        ``target_lambda2`` is always a ``lambda_2`` goal.
    risk_objective, random_starts, seed, lower_bound
        Options of :func:`netdesign.minimize_risk` (objective ``risk`` only); ``random_starts``
        defaults to that of the function called (3 for a budget, 0 for each design of a target
        risk's bisection). A target risk is a worst-pair EVaR, so it takes ``risk_objective="worst"``.

    Returns
    -------
    DesignResult, RiskDesignResult or RiskBudgetResult
        ``DesignResult`` for ``lambda2`` goals; ``RiskDesignResult`` for a budget with
        objective ``risk``; ``RiskBudgetResult`` for a target risk with objective ``risk``.

    Examples
    --------
    >>> r = design_from_problem("paper_case_study", objective="lambda2")
    >>> round(r.lambda2, 6)  # uniform unit weights on the complete graph: 2 * 55 / 10
    11.0
    """
    prob = problem if isinstance(problem, Problem) else load_problem(problem)  # type: ignore[arg-type]
    d = prob.design
    goals = {k: v for k, v in (("budget", budget), ("target_lambda2", target_lambda2), ("target_risk", target_risk))
             if v is not None}
    if len(goals) > 1:
        raise rc.InvalidParameterError(
            f"give at most one of budget, target_lambda2, target_risk; got {', '.join(goals)}")
    if not goals:
        goals = {k: d[k] for k in ("budget", "target_lambda2", "target_risk") if k in d}
    if not goals:
        raise rc.InvalidParameterError(f"problem {prob.name!r} has no design goal: give a budget, a target_lambda2 "
                                       "or a target_risk")
    if objective not in ("lambda2", "risk"):
        raise rc.InvalidParameterError(f"objective must be 'lambda2' or 'risk', got {objective!r}")
    settings = problem_settings(prob, candidates=candidates, ceiling=ceiling, solver=solver, min_weight=min_weight,
                                max_weight=max_weight)
    cand, ceil = settings.pop("candidates"), settings.pop("ceiling")
    (goal, value), = goals.items()
    if objective == "risk" and goal != "target_lambda2":
        starts = {} if random_starts is None else {"random_starts": random_starts}
        if goal == "target_risk":
            if risk_objective != "worst":
                raise rc.InvalidParameterError(f"a target risk bounds the worst pair's EVaR, so it needs "
                                               f"risk_objective 'worst', got {risk_objective!r}")
            return minimum_budget_for_risk(cand, target_risk=value, ceiling=ceil or "stability", seed=seed,
                                           lower_bound=lower_bound, **starts, **settings)
        return minimize_risk(cand, budget=value, ceiling=ceil or "stability", objective=risk_objective, seed=seed,
                             lower_bound=lower_bound, **starts, **settings)
    if goal == "target_risk":
        return minimize_budget_for_risk(cand, target_risk=value, ceiling=ceil or "monotone", rtol=rtol, **settings)
    if goal == "target_lambda2":
        return minimize_budget(cand, target_lambda2=value, ceiling=ceil or "stability", rtol=rtol, **settings)
    return maximize_lambda2(cand, budget=value, ceiling=ceil or "stability", rtol=rtol, **settings)


def budget_spec(problem: object, *, candidates: str | None = None, ceiling: str | float | None = None,
                min_weight: float | None = None, max_weight: float | None = None) -> DesignSpec:
    """The validated spec that :func:`design_from_problem` solves for a budget goal (either objective).

    Built once, it serves both the run-time estimate and the design (pass it as ``candidates``).

    Examples
    --------
    >>> spec = budget_spec("band20_range_limited")
    >>> spec.label, spec.m, spec.ceiling_mode
    ('band:20:3', 54, 'stability')
    """
    s = problem_settings(problem, candidates=candidates, ceiling=ceiling, min_weight=min_weight,
                         max_weight=max_weight)
    return as_spec(s["candidates"], params=s["params"], ceiling=s["ceiling"] or "stability",
                   min_weight=s["min_weight"], max_weight=s["max_weight"], fixed=s["fixed"])


def problem_settings(problem: object, *, candidates: str | None = None, ceiling: str | float | None = None,
                     solver: str | None = None, min_weight: float | None = None,
                     max_weight: float | None = None) -> dict:
    """The design constraints of a problem's ``[design]`` table, with overrides.

    Returns a dict with keys ``candidates``, ``params``, ``ceiling`` (None when neither
    the file nor the override sets it), ``min_weight``, ``max_weight``, ``fixed`` and
    ``solver``. Without candidates anywhere, the complete graph on the problem's
    vehicles (its ``[graph]`` SPEC, else 11) is used.
    """
    prob = problem if isinstance(problem, Problem) else load_problem(problem)  # type: ignore[arg-type]
    d = prob.design
    cand = candidates if candidates is not None else d.get("candidates")
    if isinstance(cand, str) and not cand.strip():
        raise rc.InvalidParameterError(f"candidates must not be empty, got {cand!r}; give a graph SPEC "
                                       f"({rc.graphs._SPEC_HELP.removeprefix('allowed: ')}) or leave it out for "
                                       "the problem's candidates (else the complete graph)")
    if cand is None:
        n = rc.graph_from_spec(prob.graph_spec).n if prob.graph_spec else 11
        cand = f"complete:{n}"
    return {"candidates": cand, "params": prob.params,
            "ceiling": ceiling if ceiling is not None else d.get("ceiling"),
            "min_weight": d.get("min_weight", 0.0) if min_weight is None else min_weight,
            "max_weight": d.get("max_weight") if max_weight is None else max_weight,
            "fixed": [tuple(x) for x in d.get("fixed", [])], "solver": solver or d.get("solver")}
