"""Start points of the risk-minimal design, how much each gets, and the up-front run-time estimate.

Starts: the ``lambda_2``-max design (:func:`lambda2_start`: the certified :func:`netdesign.maximize_lambda2` up to
LARGE_N vehicles, its SDP's single solve with the ceiling LMI, uncertified, above), uniform weights
(:func:`netdesign.design.riskmin.uniform.uniform_weights`), ``random_starts`` seeded random
points and any given ones. Every start gets a short warm-up (the first, coolest stage of the
smooth descent: :data:`WARMUP_ITER` L-BFGS-B steps, fewer above :data:`LARGE_N` vehicles),
and only the best :func:`finishers` are descended to the end. Above LARGE_N vehicles the starts
whose exact ``sigma_max`` is over :func:`skip_ratio` times the best start's are evaluated only, and
the finish climbs all temperatures (:func:`finish_temperatures`) until the KKT residual is at most
:data:`FINISH_KKT` (:func:`finish_tolerance`). So the cost is about
``(starts * warm-up + finishers * finish) * (one eigendecomposition + one O(n^3) gradient)``:
linear in the number of starts, cubic in n, and independent of the number of edges but for
the ``O(n m)`` gradient assembly.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence

import numpy as np

import risk_core as rc
from netdesign.design.riskmin.uniform import into_ceiling, random_weights, uniform_weights
from netdesign.design.spec import DesignSpec
from netdesign.exceptions import SolverFailedError
from risk_core._validation import duration_text

__all__ = ["FINISH_KKT", "LARGE_N", "MAX_RANDOM_STARTS", "WARMUP_ITER", "adjacent_pairs_linked",
           "estimate_risk_seconds", "exact_refinement", "finish_iterations", "finish_temperatures",
           "finish_tolerance", "finishers", "lambda2_start", "lambda2_start_useful", "risk_notice", "skip_ratio",
           "start_points", "warmup_iterations"]

#: L-BFGS-B steps of a start's warm-up (up to LARGE_N vehicles; a fifth of them above).
WARMUP_ITER = 20
LARGE_N = 300
#: The most random starts accepted (each costs a warm-up; see the module notes).
MAX_RANDOM_STARTS = 1000
#: Above this n^3 m the exact SLP refinement is skipped (its Jacobian costs ~n^3 m per step).
EXACT_REFINE_MAX = 2e8
#: The finish above LARGE_N vehicles stops once the KKT residual is at most this (a quarter of KKT_TOL).
FINISH_KKT = 2.5e-4


def warmup_iterations(spec: DesignSpec) -> int:
    """L-BFGS-B steps of one start's warm-up."""
    return WARMUP_ITER if spec.n <= LARGE_N else max(WARMUP_ITER // 5, 2)


def finish_iterations(spec: DesignSpec) -> int:
    """L-BFGS-B steps per temperature of the finish: ``WARMUP_ITER * ceil(sqrt(n / 100))``, at most ``2 WARMUP_ITER``.

    The quasi-Newton steps a stage needs grow with the platoon (measured: 20 suffice at 100
    vehicles, 1000 vehicles are far from converged after 20); above LARGE_N vehicles the finish
    has more stages, each restarting L-BFGS-B, and stops at :data:`FINISH_KKT`.
    """
    return WARMUP_ITER * min(2, max(1, math.ceil(math.sqrt(spec.n / 100))))


def finish_temperatures(spec: DesignSpec) -> tuple[float, ...]:
    """Temperatures of the finish: the last three of the descent, or all of them and two more
    high-temperature restarts above LARGE_N vehicles (their warm-up is short, and the coolest
    stage moves the whole design: band:1000:5 from 0.169 to 0.130 in 40 steps, where 80 steps at
    ``t = 100`` reach only 0.131).
    """
    from netdesign.design.riskmin.smooth import TEMPERATURES

    return TEMPERATURES[1:] if spec.n <= LARGE_N else TEMPERATURES + (TEMPERATURES[-1],) * 2


def finish_tolerance(spec: DesignSpec) -> float | None:
    """KKT residual at which the finish stops after a stage (above LARGE_N vehicles; None: every stage)."""
    return None if spec.n <= LARGE_N else FINISH_KKT


def skip_ratio(spec: DesignSpec) -> float:
    """Starts whose exact ``sigma_max`` is above this multiple of the best start's are not warmed up.

    ``inf`` up to LARGE_N vehicles (every start is warmed up); 1.5 above, where a warm-up costs
    as much as ten finishing steps of a small problem and the far starts never win (band:1000:5,
    budget 10000: the uniform start has sigma 0.19, the lambda_2 and random ones 0.83-63, and
    still 0.83-24 after their warm-up, against 0.13 for the uniform start's).
    """
    return math.inf if spec.n <= LARGE_N else 1.5


def finishers(spec: DesignSpec) -> int:
    """How many of the best warmed-up starts are descended to the end (2, or 1 above LARGE_N vehicles)."""
    return 2 if spec.n <= LARGE_N else 1


def exact_refinement(spec: DesignSpec) -> bool:
    """Whether the exact SLP/SQP refinement (full Jacobian, ``O(n^3 m)`` per step) runs after the descent."""
    return float(spec.n) ** 3 * spec.m <= EXACT_REFINE_MAX


def adjacent_pairs_linked(spec: DesignSpec) -> bool:
    """Whether every adjacent pair ``(j-1, j)`` is a free candidate edge (or a fixed edge of positive weight)."""
    both = np.vstack([spec.edges, spec.fixed_edges[spec.fixed_weights > 0]]) if spec.fixed_edges.size else spec.edges
    low = np.minimum(both[:, 0], both[:, 1])
    linked = np.zeros(spec.n - 1, dtype=bool)
    linked[low[np.abs(both[:, 0] - both[:, 1]) == 1]] = True
    return bool(linked.all())


def lambda2_start_useful(spec: DesignSpec) -> bool:
    """Whether the ``lambda_2``-max start is computed: always up to LARGE_N vehicles; above, only where some
    adjacent pair is not a candidate edge (:func:`adjacent_pairs_linked`).

    Its SDP costs as much as a hundred steps there (band:1000:5: 18 s), and where every adjacent pair
    can be linked the risk-minimal design spends on the adjacent links while the ``lambda_2``-max design
    spends on the long ones (docs/theory/riskmin_engine.rst): band:1000:5 at budget 10000 has
    ``sigma = 63`` at the ``lambda_2`` start against 0.19 at the uniform one. Where adjacent vehicles are not
    all linked the uniform start is poor and the ``lambda_2`` start can win (geometric:500:8:10).
    """
    return spec.n <= LARGE_N or not adjacent_pairs_linked(spec)


def lambda2_start(spec: DesignSpec, budget: float, *, solver: str | None = None, progress: bool | None = False,
                  uncertified: bool | None = None, tol: float | None = None) -> tuple[np.ndarray | None, str]:
    """The ``lambda_2``-max start: ``(feasible free weights or None, note)``.

    Up to LARGE_N vehicles (``uncertified=None``), and in the dense formulation, the certified design of
    :meth:`netdesign.design.lambda2.designer.Designer.maximize`. Above LARGE_N vehicles in the sparse
    formulation (or with ``uncertified=True``) one Clarabel solve with the ceiling LMI posed
    from the start, at Clarabel's tolerances (``tol=None``) or at the gap and feasibility tolerance
    ``tol``, cleaned as the designer cleans but neither certified nor retried: a start is only warmed
    up and finished by the engine. Where the ceiling binds this is the certified design's last solve,
    so its weights are the certified design's (the designer first solves without the ceiling LMI,
    then again with it, and certifies: geometric:500:8:10 at budget 5000, 33 of its ~55 Clarabel
    iterations); where it does not bind the ceiling LMI costs time but not optimality. The weights
    are scaled into budget and ceiling (:func:`netdesign.design.riskmin.uniform.into_ceiling`), so they
    are feasible; their ``lambda_2`` is the certified optimum's up to the solver's tolerance.

    Examples
    --------
    >>> from netdesign import make_spec
    >>> spec = make_spec("band:40:3")
    >>> w, note = lambda2_start(spec, 100.0, uncertified=True)
    >>> bool(w.sum() <= 100.0 * (1 + 1e-12)), note
    (True, '')
    """
    from netdesign.design.lambda2.cleaning import SPARSE_PRUNE_RTOL, _prune, _restore_max, binding_budget
    from netdesign.design.lambda2.designer import Designer
    from netdesign.design.lambda2.sdp_sparse import SPARSE_TIME_LIMIT

    designer = Designer(spec, solver=solver, progress=False if progress is None else progress)
    note = ""
    if designer.formulation == "sparse" and (spec.n > LARGE_N if uncertified is None else uncertified):
        posed = min(budget, binding_budget(spec))
        out = designer.sparse_max_program.solve(posed, lambda_max=designer._lambda_max, time_limit=SPARSE_TIME_LIMIT,
                                                tol=tol, with_ceiling=True)
        if out.weights is not None and np.all(np.isfinite(out.weights)):
            cleaned = _restore_max(spec, _prune(spec, out.weights, SPARSE_PRUNE_RTOL), posed)  # as the designer's
            return into_ceiling(spec, cleaned, budget), ""
        note = f"uncertified lambda_2 SDP: {out.status}{'; ' + out.message if out.message else ''}; certified design "
    try:
        return into_ceiling(spec, designer.maximize(budget).weights, budget), note and note + "used"
    except SolverFailedError as exc:
        return None, f"{note}lambda_2 SDP failed: {exc}"


def start_points(spec: DesignSpec, budget: float, *, solver: str | None, progress: bool | None, seed: int,
                 random_starts: int, initial_weights: Sequence[np.ndarray]) -> list[tuple[str, np.ndarray | None, str]]:
    """``(name, feasible free weights or None, note)`` of every start, in order."""
    points: list[tuple[str, np.ndarray | None, str]] = []
    if not lambda2_start_useful(spec):
        points.append(("lambda2", None, f"skipped above {LARGE_N} vehicles: every adjacent pair is a candidate "
                                        "edge, where the lambda_2-max start never wins"))
    else:
        w, note = lambda2_start(spec, budget, solver=solver, progress=progress)
        points.append(("lambda2", w, note))
    points.append(("uniform", uniform_weights(spec, budget), ""))
    rng = np.random.default_rng(seed)
    points += [(f"random-{i}", random_weights(spec, budget, rng), "") for i in range(random_starts)]
    for i, w in enumerate(initial_weights):
        w = np.asarray(w, dtype=float)
        if w.shape != (spec.m,) or not np.all(np.isfinite(w)):
            raise rc.InvalidParameterError(f"initial_weights[{i}] must be finite with shape ({spec.m},), got shape "
                                           f"{w.shape}{'' if w.shape != (spec.m,) else ' with non-finite entries'}")
        points.append((f"given-{i}", into_ceiling(spec, w, budget), ""))
    return points


#: Seconds of one evaluation (eigendecomposition + weighted gradient) per n^3 and the per-mode cost of the delay
#: integral, one BLAS thread on the 2 shared cores when quiet (fitted on benchmarks/bench_riskmin.py).
_EVAL_PER_N3 = 4e-10
_EVAL_PER_N = 7.5e-5
#: Evaluations per L-BFGS-B step (line searches), and per start outside them.
_EVALS_PER_STEP = 1.15


#: SQP polish steps: ``4 + n / 38`` up to SQP_ITER (measured: band:100:5 4-9, band:300:5 12, band:1000:5 30), each
#: about this many evaluations (one or two line-search evaluations, the low-rank Jacobian, ``J J^T`` and the dual).
_SQP_STEPS_PER_N = 1 / 38
_EVALS_PER_SQP_STEP = 3.0


def _polished(spec: DesignSpec) -> bool:
    """Whether the finish is counted as the budget-exact SQP polish (:mod:`.minimax_sqp`): large problems without
    finite upper bounds, except above LARGE_N where the ``lambda_2`` start is computed: it wins there from the
    ceiling, with weights at zero, and the SQP in the weights finishes (:func:`_in_weights`)."""
    return (not exact_refinement(spec) and bool(np.all(np.isinf(spec.upper)))
            and not (spec.n > LARGE_N and lambda2_start_useful(spec)))


def _in_weights(spec: DesignSpec) -> bool:
    """Whether the finish is counted as the SQP in the weights (:mod:`.ceiling_sqp`): large problems where the
    budget-exact polish is not counted (a ``lambda_2`` start on the ceiling above LARGE_N, finite upper bounds)."""
    return not exact_refinement(spec) and not _polished(spec)


#: SQP in the weights: steps (its SQP_ITER; geometric:500:8:10 from the ``lambda_2`` warm-up runs them all) and
#: evaluations' worth per step (one or two line-search evaluations, the low-rank Jacobian, the bounded QP, the KKT
#: residual's LP: geometric:500:8:1 at its optimum 0.51 CPU s a step, 1.3 evaluations of 0.064 s each; 3.5 counted
#: before, when the whole design of geometric:500:8:1 was estimated at 214 s against 417 CPU s measured).
_STEPS_IN_WEIGHTS = 120
_EVALS_PER_STEP_IN_WEIGHTS = 6.0
#: The lower bound's rounds where adjacent vehicles are not all linked (its first certificate is loose there and
#: the later rounds run): about this many ``n^3`` seconds in all (geometric:500:8:1 from its cached design: four
#: rounds, 151 CPU s, gap 78 %), at most the bound's time limit (as long as the design took, at least 60 s).
_LOOSE_BOUND_PER_N3 = 9e-7


def _evaluations(spec: DesignSpec, random_starts: int) -> float:
    """Evaluations of the starts and the finish (above LARGE_N the far starts are not warmed up). With the SQP
    polish: one cool stage above LARGE_N vehicles, then the polish's steps; with the SQP in the weights its steps
    (no cool stage); else the smoothed stages until the KKT stop (all of them counted)."""
    from netdesign.design.riskmin.minimax_sqp import SQP_ITER

    starts = random_starts + (2 if lambda2_start_useful(spec) else 1)
    warmed = starts if spec.n <= LARGE_N else 1
    warm = starts + warmed * (warmup_iterations(spec) * _EVALS_PER_STEP + 1)
    step = finish_iterations(spec) * _EVALS_PER_STEP + 2
    if _polished(spec):
        sqp = min(SQP_ITER, 4 + _SQP_STEPS_PER_N * spec.n) * _EVALS_PER_SQP_STEP
        return warm + finishers(spec) * (sqp + (step if spec.n > LARGE_N else 0.0))
    if _in_weights(spec):
        return warm + finishers(spec) * _STEPS_IN_WEIGHTS * _EVALS_PER_STEP_IN_WEIGHTS
    return warm + finishers(spec) * len(finish_temperatures(spec)) * step


def _bound_seconds(spec: DesignSpec, per_eval: float, design: float = math.inf) -> float:
    """The lower bound: the relaxation's cutting planes up to RELAX_MAX_N vehicles; above, the minorant grid
    (~2 s once per process), about ten ``n^3`` operations, the steps of the weighted sum before it,
    above LARGE_N vehicles the multipliers' fit (``~2e-12 n^2 m k`` with ``k = n`` near-active pairs) and, where
    adjacent vehicles are not all linked, the later rounds (:data:`_LOOSE_BOUND_PER_N3`), up to the bound's time
    limit ``max(60, design)`` (``design``: the estimated seconds before the bound)."""
    from netdesign.design.riskmin.lower_bound import RELAX_MAX_N

    n = float(spec.n)
    if n <= RELAX_MAX_N:
        return 2.0 + 1.6e-8 * n**3 * spec.m
    dual = 0.0 if exact_refinement(spec) else 40 * _EVALS_PER_STEP * per_eval
    # above LARGE_N the multipliers' fit runs only where the engine's own miss FINISH_KKT (not after the polish)
    fit = 2e-12 * n**3 * spec.m if spec.n > LARGE_N and not _polished(spec) else 0.0
    rounds = 0.0 if adjacent_pairs_linked(spec) else min(_LOOSE_BOUND_PER_N3 * n**3, max(60.0, design))
    return 2.0 + 1.5e-8 * n**3 + dual + fit + rounds


def _lambda2_seconds(spec: DesignSpec) -> float:
    """The ``lambda_2`` start: the designer's own estimate up to 1000 vehicles (its sparse programme's cliques;
    building it is slow beyond), else ``1 + 1e-8 n^3`` (measured: band:2000:5 42 s)."""
    if not lambda2_start_useful(spec):
        return 0.0
    if spec.n > 1000:
        return 1.0 + 1e-8 * float(spec.n) ** 3
    from netdesign.design.lambda2.designer import choose_formulation, estimate_seconds

    # above LARGE_N vehicles the start is the single solve with the ceiling LMI (lambda2_start), about 0.8 of the
    # certified design (geometric:500:8:10: 62 s against 77 s at load 3; the certified one 49 s at load 2.6, 108 s
    # on a more loaded machine, against the designer's estimate of 44 s): counted as the designer's estimate
    return estimate_seconds(spec, choose_formulation(spec))


def estimate_risk_seconds(spec: DesignSpec, random_starts: int = 3, *, lower_bound: bool = True) -> float:
    """A rough wall time of :func:`netdesign.minimize_risk` (2 shared cores, quiet), within about 2x.

    Counts what the method does (module notes): every start's warm-up, the finish of the
    best, the exact refinement of small problems, the ``lambda_2`` start and the lower bound; one
    evaluation costs ``~4e-10 n^3 + 7.5e-5 n`` seconds (fitted on ``benchmarks/bench_riskmin.py``).

    Examples
    --------
    >>> from netdesign import make_spec
    >>> spec = make_spec("band:100:5")
    >>> estimate_risk_seconds(spec, 1000, lower_bound=False) > 20 * estimate_risk_seconds(spec, 3, lower_bound=False)
    True
    """
    n = spec.n
    per_eval = _EVAL_PER_N3 * n**3 + _EVAL_PER_N * n
    seconds = 0.3 + _evaluations(spec, random_starts) * per_eval
    if exact_refinement(spec):
        seconds += 1.0 + 60 * 2e-9 * float(n) ** 3 * spec.m
    seconds += _lambda2_seconds(spec)
    if lower_bound:
        seconds += _bound_seconds(spec, per_eval, seconds)
    return seconds


def risk_notice(spec: DesignSpec, random_starts: int, *, lower_bound: bool = True) -> float:
    """Print the run-time estimate on stderr when it is long; returns it."""
    from netdesign.design.lambda2.designer import ESTIMATE_NOTICE_SECONDS

    est = estimate_risk_seconds(spec, random_starts, lower_bound=lower_bound)
    if est >= ESTIMATE_NOTICE_SECONDS:
        sys.stderr.write(f"netdesign: risk-minimal design of {spec.n} vehicles, {spec.m} candidate edges: estimated "
                         f"{duration_text(est)} ({random_starts + 2} starts, ~n^3 per step)\n")
        sys.stderr.flush()
    return est
