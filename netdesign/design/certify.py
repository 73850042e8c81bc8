r"""Certificates for designs, computed independently of the solver.

A design is a weight vector. Its certificate recomputes everything that matters
from the weights alone -- the Laplacian spectrum by ``numpy.linalg.eigvalsh``,
stability and the monotone regime with :mod:`risk_core`, budget and bound
violations, the per-pair VaR/CVaR/EVaR and Theorem 2's bounds by
:func:`risk_core.assess_risk` -- and compares the independent ``lambda_2`` (or budget)
with the solver's claim and with a *Lagrangian bound* rebuilt here from the solver's
dual variables.

Lagrangian bounds
-----------------
For the max-``lambda_2`` problem (see :mod:`netdesign.design.lambda2.sdp`) and any ``Z, Y >= 0`` with
``tr Z = 1`` and ``nu >= 0``, every feasible ``(t, w)`` satisfies

.. math:: t \le \mu\langle Z, 11^T/n\rangle + c\,\mathrm{tr}\,Y + \langle Z - Y, L_F\rangle
          + \nu (B - w_F) + \sum_e w_e (a_e - \nu),
          \qquad a_e = \langle Z - Y, L_e\rangle,

and ``w`` lies in the box ``lower <= w <= hi`` with the finite implied bounds of
:meth:`DesignSpec.implied_upper`, so maximising each term over the box gives an
upper bound on the optimum that is valid for *any* such dual point, exact or not.
We project the solver's ``Z`` and ``Y`` onto the PSD cone, normalise by ``tr Z``
and minimise the (convex, piecewise-linear) bound over ``nu >= 0`` exactly.
For the min-budget problem, ``sum(w) >= sum_e w_e (1 - a_e) - <Z - Y, L_F>
- mu <Z, 11^T/n> + T tr Z - c tr Y + w_F``, minimised over the box, is a lower bound on
the budget.

The sparse formulation's dual points (:class:`CliqueDuals`) enter the same formulas with
``Z = H Z_H H^T`` (so ``<Z, 11^T> = 0``): ``Z_H`` and ``Y`` are needed only on chordal
patterns containing those of ``H^T L_e H`` and ``L_e``, with PSD clique blocks, because a
PSD matrix on a chordal pattern is a sum of PSD matrices on its cliques
(:mod:`netdesign.design.chordal`); here the cliques are found and every block is made PSD by
a shift, so these bounds too are valid for any matrices.

Status
------
``optimal``: every feasibility check passes (to ``FEASIBILITY_RTOL``, rounding level),
the independent value agrees with the solver's to ``rtol`` and the certified gap to
the Lagrangian bound is at most ``rtol``, so the design is within ``rtol`` (relative)
of the optimum. ``inaccurate``: feasible, but one of the last two fails.
``infeasible``: the weights violate a constraint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp

import risk_core as rc
from netdesign.design.chordal import clique_lambda_min, elimination_cliques, maximal_cliques
from netdesign.design.eigen import DENSE_EIG_MAX_N, certified_extremes, incidence_matrix, sparse_laplacian
from netdesign.design.solvers import Duals, SolverOutput
from netdesign.design.spec import DesignSpec
from risk_core.serialization import Record

__all__ = [
    "DEFAULT_RTOL",
    "FEASIBILITY_RTOL",
    "Certificate",
    "Check",
    "CliqueDuals",
    "budget_lower_bound",
    "certify_design",
    "design_spectrum",
    "lambda2_upper_bound",
]

#: Default relative tolerance for "optimal": solver agreement and certified duality gap.
DEFAULT_RTOL = 1e-4
#: Relative tolerance of the feasibility checks (budget, bounds, ceiling, targets).
FEASIBILITY_RTOL = 1e-9

Kind = Literal["max_lambda2", "min_budget"]
Status = Literal["optimal", "inaccurate", "infeasible"]
_FEASIBILITY = ("connected", "budget", "bounds", "ceiling", "stable", "target_lambda2", "monotone_regime",
                "risk_target")


@dataclass(frozen=True)
class Check(Record):
    """One line of a certificate: what was checked, whether it passed, and the numbers."""

    name: str
    passed: bool
    detail: str


@dataclass(frozen=True, eq=False)
class Certificate:
    """Independent verification of one design.

    Attributes
    ----------
    status : {"optimal", "inaccurate", "infeasible"}
    kind : {"max_lambda2", "min_budget"}
    lambda2, lambda_max : float
        ``lambda_2`` and ``lambda_n`` of the returned weights (``eigvalsh``).
    solver_value : float or None
        The solver's ``t`` (max problem) or budget (min problem).
    lambda2_upper_bound : float or None
        Lagrangian upper bound on the optimal ``lambda_2`` (max problem).
    budget_lower_bound : float or None
        Lagrangian lower bound on the minimum budget (min problem).
    gap : float
        Certified relative gap: ``(ub - lambda2) / lambda2`` or ``(budget_used - lb) / budget_used``.
    budget : float or None
        The budget constraint (max problem).
    budget_used : float
        ``sum(w)``, fixed edges included.
    ceiling : float
    ceiling_mode : str
    stability_ceiling, monotone_ceiling : float
    stable, monotone_regime : bool
        ``lambda_n`` below the stability ceiling; ``lambda_n <= lambda*``.
    bound_violation : float
        Largest violation of the per-edge bounds (0 when none).
    edges_used : int
        Edges with positive weight, fixed edges included.
    target_lambda2, target_risk : float or None
    rtol : float
    checks : tuple of Check
    risk : RiskReport
        :func:`risk_core.assess_risk` of the designed network.
    eigen_method : {"dense", "sparse"}
        How ``lambda2`` and ``lambda_max`` were computed: ``eigvalsh`` (n <= 400), or
        ARPACK Ritz pairs with residual and Sylvester-inertia enclosures
        (:func:`netdesign.design.eigen.certified_extremes`). Every check uses the
        conservative end of the enclosure (``lambda2_low``, ``lambda_max_high``).
    lambda2_low, lambda_max_high : float
        Certified lower bound on ``lambda_2`` and upper bound on ``lambda_n`` (equal to
        ``lambda2`` and ``lambda_max`` with the dense method).
    """

    status: Status
    kind: Kind
    lambda2: float
    lambda_max: float
    solver_value: float | None
    lambda2_upper_bound: float | None
    budget_lower_bound: float | None
    gap: float
    budget: float | None
    budget_used: float
    ceiling: float
    ceiling_mode: str
    stability_ceiling: float
    monotone_ceiling: float
    stable: bool
    monotone_regime: bool
    bound_violation: float
    edges_used: int
    target_lambda2: float | None
    target_risk: float | None
    rtol: float
    checks: tuple[Check, ...]
    risk: rc.RiskReport
    eigen_method: str = "dense"
    lambda2_low: float | None = None
    lambda_max_high: float | None = None

    def failed(self) -> tuple[Check, ...]:
        """The checks that did not pass."""
        return tuple(c for c in self.checks if not c.passed)

    def to_dict(self) -> dict:
        """JSON-ready dict (``pairs`` and ``bounds`` as in ``netdesign risk --json``)."""
        risk = self.risk.to_dict()
        return rc.json_ready({
            "status": self.status, "kind": self.kind,
            "lambda2": self.lambda2, "lambda_max": self.lambda_max,
            "solver_value": self.solver_value,
            "lambda2_upper_bound": self.lambda2_upper_bound, "budget_lower_bound": self.budget_lower_bound,
            "gap": self.gap, "budget": self.budget, "budget_used": self.budget_used,
            "ceiling": self.ceiling, "ceiling_mode": self.ceiling_mode,
            "stability_ceiling": self.stability_ceiling, "monotone_ceiling": self.monotone_ceiling,
            "stable": self.stable, "monotone_regime": self.monotone_regime,
            "bound_violation": self.bound_violation, "edges_used": self.edges_used,
            "target_lambda2": self.target_lambda2, "target_risk": self.target_risk, "rtol": self.rtol,
            "checks": [{"name": c.name, "passed": c.passed, "detail": c.detail} for c in self.checks],
            "eigenvalues": risk["eigenvalues"], "pairs": risk["pairs"], "bounds": risk["bounds"],
            "eigen_method": self.eigen_method, "lambda2_low": self.lambda2_low,
            "lambda_max_high": self.lambda_max_high,
        })


@dataclass(frozen=True, eq=False)
class CliqueDuals:
    r"""A dual point of the sparse formulation, given on chordal sparsity patterns only.

    The sparse formulation (:mod:`netdesign.design.lambda2.sdp_sparse`) poses
    ``lambda_2(L) >= t`` as ``H^T L(w) H - t I >= 0`` for an orthonormal basis ``H`` of
    ``1^perp``, and the ceiling as ``ceiling I - L(w) >= 0``. Their multipliers are
    needed only on the (chordal) patterns of these matrices, and only their clique
    blocks need to be PSD (:mod:`netdesign.design.chordal`); the bounds of this module
    find the cliques themselves (of a chordal extension if the pattern is not chordal),
    shift each multiplier by its most negative clique eigenvalue and allow for the
    rounding in ``H^T H = I``, ``H^T 1 = 0``, so they are valid for any symmetric
    matrices given here.

    Attributes
    ----------
    basis : scipy.sparse matrix, shape (n, k)
        ``H``.
    lower : scipy.sparse matrix, shape (k, k)
        The multiplier of ``H^T L(w) H >= t I`` on a chordal pattern containing that of
        every ``H^T L_e H``.
    ceiling : scipy.sparse matrix, shape (n, n), or None
        The multiplier of ``L(w) <= ceiling I`` on a chordal pattern containing the
        candidate graph's; ``None`` when the ceiling was not imposed.
    """

    basis: sp.spmatrix
    lower: sp.spmatrix
    ceiling: sp.spmatrix | None = None


def _shifted(mat: sp.spmatrix, cover: sp.spmatrix) -> sp.csr_matrix:
    """``mat + max(0, -lambda_min over the cliques) I`` on a chordal pattern containing ``mat``'s and ``cover``'s.

    The pattern's maximal cliques if it is chordal, else those of a chordal extension
    (minimum-degree fill): either way Agler's decomposition of a PSD matrix supported on
    ``cover`` exists on these cliques (see :mod:`netdesign.design.chordal`).
    """
    k = mat.shape[0]
    pattern = abs(sp.csr_matrix(mat)) + abs(sp.csr_matrix(cover)) + sp.identity(k, format="csr")
    cliques = maximal_cliques(pattern) or elimination_cliques(pattern)
    shift = max(0.0, -clique_lambda_min(mat, cliques))
    return (sp.csr_matrix(mat, dtype=float) + shift * sp.identity(k, format="csr")).tocsr()


def _clique_dual_terms(spec: DesignSpec, duals: CliqueDuals) -> tuple[float, float, float, float, np.ndarray]:
    n = spec.n
    h = sp.csc_matrix(duals.basis, dtype=float)
    k = h.shape[1]
    # H^T H = I and H^T 1 = 0 hold to rounding only: y^T H^T L H y >= lambda_2 ||P H y||^2 >= lambda_2 (1 - eta)
    # ||y||^2 (P the projector onto 1^perp), with eta bounding ||H^T H - I||_2 + ||H^T 1||^2 / n
    eta = float(abs(h.T @ h - sp.identity(k)).sum() + np.sum((h.T @ np.ones(n)) ** 2) / n)
    if not eta < 0.5:
        return 0.0, 0.0, 0.0, 0.0, np.zeros(spec.m)
    inc, incf = incidence_matrix(n, spec.edges), incidence_matrix(n, spec.fixed_edges)
    b, bf = (h.T @ inc).tocsc(), (h.T @ incf).tocsc()
    cover = abs(b) @ abs(b).T + abs(bf) @ abs(bf).T
    z = _shifted(duals.lower, cover)
    a = np.asarray(b.multiply(z @ b).sum(axis=0)).ravel()
    fixed = float(spec.fixed_weights @ np.asarray(bf.multiply(z @ bf).sum(axis=0)).ravel()) if bf.shape[1] else 0.0
    tr_y = 0.0
    if duals.ceiling is not None:
        y = _shifted(duals.ceiling, abs(inc) @ abs(inc).T + abs(incf) @ abs(incf).T)
        a = a - np.asarray(inc.multiply(y @ inc).sum(axis=0)).ravel()
        if incf.shape[1]:
            fixed -= float(spec.fixed_weights @ np.asarray(incf.multiply(y @ incf).sum(axis=0)).ravel())
        tr_y = float(y.diagonal().sum())
    return (1.0 - eta) * float(z.diagonal().sum()), 0.0, tr_y, fixed, a


def _dual_terms(spec: DesignSpec, duals: Duals | CliqueDuals) -> tuple[float, float, float, float, np.ndarray]:
    """``(tr Z, mu <Z, 11^T> / n, tr Y, <Z - Y, L_F>, a)`` with ``a_e = <Z - Y, L_e>``; Z, Y made PSD.

    For :class:`CliqueDuals`, ``Z`` stands for ``H Z H^T`` (so ``<Z, 11^T> = 0``) and
    ``tr Z`` already carries the factor ``1 - eta`` of the basis' rounding; a basis far
    from orthonormal gives ``tr Z = 0`` (no bound).
    """
    if isinstance(duals, CliqueDuals):
        return _clique_dual_terms(spec, duals)
    z, y = _psd_part(duals.lower_lmi), _psd_part(duals.ceiling_lmi)
    d = z - y
    return (float(np.trace(z)), duals.mu * float(z.sum()) / spec.n, float(np.trace(y)), _fixed_inner(spec, d),
            _edge_inner(spec, d))


def _psd_part(m: np.ndarray) -> np.ndarray:
    sym = 0.5 * (m + m.T)
    lam, vec = np.linalg.eigh(sym)
    return (vec * np.clip(lam, 0.0, None)) @ vec.T


def _edge_inner(spec: DesignSpec, d: np.ndarray) -> np.ndarray:
    """``<D, L_e>`` for every free edge e."""
    u, v = spec.edges[:, 0], spec.edges[:, 1]
    return d[u, u] + d[v, v] - 2.0 * d[u, v]


def _fixed_inner(spec: DesignSpec, d: np.ndarray) -> float:
    if spec.fixed_edges.size == 0:
        return 0.0
    u, v = spec.fixed_edges[:, 0], spec.fixed_edges[:, 1]
    return float(np.dot(spec.fixed_weights, d[u, u] + d[v, v] - 2.0 * d[u, v]))


def _min_over_nu(a: np.ndarray, lo: np.ndarray, hi: np.ndarray, room: float) -> float:
    """``min_{nu >= 0} nu room + sum_e max((a_e - nu) lo_e, (a_e - nu) hi_e)`` exactly.

    Convex and piecewise linear in nu with breakpoints at the ``a_e``; evaluated at
    0 and at every positive breakpoint with prefix sums (O(m log m)).
    """
    def value(nu: float) -> float:
        s = a - nu
        return nu * room + float(np.sum(np.where(s > 0, s * hi, s * lo)))

    best = value(0.0)
    pos = np.sort(a[a > 0])
    if pos.size:
        order = np.argsort(a)
        a_s, lo_s, hi_s = a[order], lo[order], hi[order]
        # nu = a_(k): edges j with a_j > nu take hi, the others lo (ties contribute 0 either way).
        cum_lo, cum_lo_a = np.cumsum(lo_s), np.cumsum(lo_s * a_s)
        tot_hi, tot_hi_a = hi_s.sum(), (hi_s * a_s).sum()
        cum_hi, cum_hi_a = np.cumsum(hi_s), np.cumsum(hi_s * a_s)
        k = np.searchsorted(a_s, pos, side="right") - 1  # last index with a_j <= nu
        vals = (pos * room + (tot_hi_a - cum_hi_a[k]) - pos * (tot_hi - cum_hi[k])
                + cum_lo_a[k] - pos * cum_lo[k])
        best = min(best, float(vals.min()))
    return best


def lambda2_upper_bound(spec: DesignSpec, duals: Duals | CliqueDuals, budget: float) -> float:
    """Lagrangian upper bound on the max-``lambda_2`` optimum from (approximate) duals.

    Valid for any dual point (see the module notes); ``inf`` if ``Z`` has no positive part.

    Parameters
    ----------
    spec : DesignSpec
    duals : Duals or CliqueDuals
        From :meth:`netdesign.design.sdp.MaxLambda2Program.solve` (its ``mu`` must be at least
        every attainable ``lambda_2``, which it guarantees) or the sparse formulation.
    budget : float
        Total budget, fixed edges included.
    """
    tr, shift, tr_y, fixed, a = _dual_terms(spec, duals)
    if not tr > 0:
        return math.inf
    # lambda_n <= max over edges of d_u + d_v <= 2 sum(w) <= 2 budget for every feasible point, so the
    # ceiling multiplier may be priced at min(ceiling, 2 budget): at a budget of 1e-10 the stability
    # ceiling (~157) would turn a dual residue of 1e-14 into a relative gap of 6e-4.
    const = (shift + min(spec.ceiling, 2.0 * budget) * tr_y + fixed) / tr
    if spec.m == 0:
        return const
    hi = spec.implied_upper(budget)
    return const + _min_over_nu(a / tr, spec.lower, hi, budget - spec.fixed_sum)


def budget_lower_bound(spec: DesignSpec, duals: Duals | CliqueDuals, target: float, *,
                       feasible_budget: float | None = None) -> float:
    """Lagrangian lower bound on the minimum budget for ``lambda_2 >= target`` (fixed edges included).

    ``feasible_budget``: the budget of a design known to be feasible. The minimum is at most that, so
    only points with ``sum(w) <= 2 feasible_budget`` matter (the factor 2 absorbs the rounding-level
    tolerance of the feasibility checks), and on those ``lambda_n <= 2 sum(w)``: the ceiling multiplier
    may be priced at ``min(ceiling, 4 feasible_budget)`` and every weight's box ends at
    ``2 feasible_budget`` (:meth:`DesignSpec.implied_upper` of that budget), as :func:`lambda2_upper_bound`
    uses the budget. At a target of 1e-9 the box ``w_e <= ceiling / 2 = 78`` turned a dual residue of
    5e-6 into a relative gap of 1.4e-3 (status ``inaccurate`` for an optimal design; at 1e-12 the bound
    was negative).
    """
    tr, shift, tr_y, fixed, a = _dual_terms(spec, duals)
    ceiling = spec.ceiling if feasible_budget is None else min(spec.ceiling, 4.0 * feasible_budget)
    const = spec.fixed_sum - fixed - shift + target * tr - ceiling * tr_y
    if spec.m == 0:
        return const
    s = 1.0 - a
    hi = spec.implied_upper(None if feasible_budget is None else 2.0 * feasible_budget)
    return const + float(np.sum(np.minimum(s * spec.lower, s * hi)))


def certify_design(spec: DesignSpec, weights: np.ndarray, *, budget: float | None = None,
            target_lambda2: float | None = None, target_risk: float | None = None,
            output: SolverOutput | None = None, rtol: float = DEFAULT_RTOL) -> Certificate:
    """Certify free weights ``weights`` of ``spec`` against the design problem.

    Parameters
    ----------
    spec : DesignSpec
    weights : ndarray, shape (m,)
        Free-edge weights (fixed edges come from ``spec``).
    budget : float, optional
        Max-``lambda_2`` problem: the budget. Exactly one of ``budget`` and
        ``target_lambda2`` must be given.
    target_lambda2 : float, optional
        Min-budget problem: the target.
    target_risk : float, optional
        Min-budget problem from a risk target: also require Theorem 2's bound to be
        valid (``lambda_n <= lambda*``) and at most ``target_risk``.
    output : SolverOutput, optional
        The solver's claim and duals; without it the design can at best be ``inaccurate``.
    rtol : float, default DEFAULT_RTOL

    Returns
    -------
    Certificate

    Examples
    --------
    Uniform weights 0.5 on the 6 edges of the complete graph on 4 vehicles: ``lambda_2 = 4 w = 2``, the
    budget 3 is used up. Every feasibility check passes; without a solver's claim and duals optimality
    cannot be certified, so the status is ``inaccurate``:

    >>> import numpy as np
    >>> from netdesign import make_spec, maximize_lambda2
    >>> spec = make_spec("complete:4")
    >>> cert = certify_design(spec, np.full(6, 0.5), budget=3.0)
    >>> cert.status, round(cert.lambda2, 12), cert.budget_used
    ('inaccurate', 2.0, 3.0)
    >>> [c.name for c in cert.checks if not c.passed]
    ['solver_agreement', 'dual_gap']
    >>> certify_design(spec, np.full(6, 0.6), budget=3.0).status  # sum(w) = 3.6 > 3
    'infeasible'

    The designer certifies its own result with the solver's duals: the Lagrangian bound proves the
    uniform weights optimal (``lambda_2 <= 2 B / (n - 1) = 2``):

    >>> cert = maximize_lambda2(spec, budget=3.0).certificate
    >>> cert.status, round(cert.lambda2, 6), round(cert.lambda2_upper_bound, 6)
    ('optimal', 2.0, 2.0)
    """
    budget, target_lambda2, w, rtol = _certify_inputs(spec, weights, budget, target_lambda2, rtol)
    p = spec.params
    kind: Kind = "max_lambda2" if budget is not None else "min_budget"
    spectrum = design_spectrum(spec, w)
    lam2, lam_n = spectrum.lambda2, spectrum.lambda_max
    lam2_lo, lam_n_hi = spectrum.lambda2_low, spectrum.lambda_max_high
    used = float(w.sum()) + spec.fixed_sum
    checks: list[Check] = []

    def check(name: str, ok: bool, detail: str) -> None:
        checks.append(Check(name, bool(ok), detail))

    enclosure = "" if spectrum.method == "dense" else f" (certified >= {lam2_lo:.10g}, sparse eigensolver)"
    check("connected", lam_n > 0 and lam2_lo > 1e-12 * lam_n, f"lambda_2 = {lam2:.10g}{enclosure}")
    if budget is not None:
        check("budget", used <= budget * (1 + FEASIBILITY_RTOL), f"sum(w) = {used:.10g} <= budget {budget:.10g}")
    viol = float(max(0.0, np.max(spec.lower - w, initial=0.0), np.max(w - spec.upper, initial=0.0)))
    scale = float(np.max(np.abs(w), initial=0.0)) or 1.0  # relative: budgets of 1e-20 are legitimate
    check("bounds", viol <= FEASIBILITY_RTOL * scale, f"largest bound violation {viol:.3g}")
    check("ceiling", lam_n_hi <= spec.ceiling * (1 + FEASIBILITY_RTOL),
          f"lambda_n = {lam_n_hi:.10g} <= {spec.ceiling_mode} ceiling {spec.ceiling:.10g}")
    report = rc.assess_risk(spec.graph(w), p)
    check("stable", report.stable, report.stability_message)
    lam_star = report.monotone_ceiling
    monotone = lam_n_hi <= lam_star
    if spec.ceiling_mode == "monotone" or target_risk is not None:
        check("monotone_regime", monotone, f"lambda_n = {lam_n:.10g} <= lambda* = {lam_star:.10g}")
    if target_lambda2 is not None:
        check("target_lambda2", lam2_lo >= target_lambda2 * (1 - FEASIBILITY_RTOL),
              f"lambda_2 = {lam2:.10g} >= target {target_lambda2:.10g}")
    if target_risk is not None:
        b = report.bounds
        ok = b.theorem_valid and b.upper <= target_risk + FEASIBILITY_RTOL * max(1.0, target_risk)
        check("risk_target", ok, f"Theorem 2 EVaR bound {b.upper:.10g} <= target {target_risk:.10g} "
              f"({'valid' if b.theorem_valid else 'NOT valid'}: lambda_n vs lambda*)")

    ub, lb, gap, solver_value = _optimality_checks(spec, kind, output, checks, budget, target_lambda2, used,
                                                   lam2, lam2_lo, rtol)
    gap = max(gap, 0.0) if math.isfinite(gap) else gap

    feasible = all(c.passed for c in checks if c.name in _FEASIBILITY)
    status: Status = "infeasible" if not feasible else "optimal" if all(c.passed for c in checks) else "inaccurate"
    edges_used = int(np.count_nonzero(w > 0) + np.count_nonzero(spec.fixed_weights > 0))
    return Certificate(status, kind, lam2, lam_n, solver_value, ub, lb, gap, budget, used, spec.ceiling,
                       spec.ceiling_mode, report.stability_ceiling, lam_star, report.stable, bool(monotone), viol,
                       edges_used, target_lambda2, target_risk, rtol, tuple(checks), report, spectrum.method, lam2_lo,
                       lam_n_hi)


def _certify_inputs(spec: DesignSpec, weights: np.ndarray, budget: float | None, target_lambda2: float | None,
                    rtol: float) -> tuple[float | None, float | None, np.ndarray, float]:
    """The validated ``budget``, ``target_lambda2``, ``weights`` and ``rtol`` of :func:`certify_design`."""
    if (budget is None) == (target_lambda2 is None):
        raise rc.InvalidParameterError(
            "certify_design needs exactly one of budget (max lambda_2) and target_lambda2 (min budget)")
    rtol = rc._validation.check_positive("rtol", rtol)
    if budget is not None:
        budget = rc._validation.check_positive("budget", budget)
    else:
        target_lambda2 = rc._validation.check_positive("target_lambda2", target_lambda2)
    w = rc._validation.check_array("weights", weights)
    if w.shape != (spec.m,):
        raise rc.InvalidParameterError(f"weights must have shape ({spec.m},), got {w.shape}")
    return budget, target_lambda2, w, rtol


def _optimality_checks(spec: DesignSpec, kind: Kind, output: SolverOutput | None, checks: list[Check],
                       budget: float | None, target_lambda2: float | None, used: float, lam2: float,
                       lam2_lo: float, rtol: float) -> tuple[float | None, float | None, float, float | None]:
    """Append the solver-agreement and dual-gap checks to ``checks``; return ``(ub, lb, gap, solver_value)``.

    The Lagrangian bound is rebuilt from the solver's duals; the budget bound of the min-budget problem
    uses the design's budget only when the feasibility checks already in ``checks`` pass.
    """

    def check(name: str, ok: bool, detail: str) -> None:
        checks.append(Check(name, bool(ok), detail))

    ub = lb = None
    solver_value = None if output is None else output.value
    if output is not None and output.duals is not None:
        if kind == "max_lambda2":
            ub = lambda2_upper_bound(spec, output.duals, budget)  # type: ignore[arg-type]
        else:
            feasible = all(c.passed for c in checks if c.name in _FEASIBILITY)
            lb = budget_lower_bound(spec, output.duals, target_lambda2,  # type: ignore[arg-type]
                                    feasible_budget=used if feasible else None)
    if kind == "max_lambda2":
        gap = (ub - lam2_lo) / lam2_lo if ub is not None and lam2_lo > 0 else math.inf
        agree = solver_value is not None and abs(lam2 - solver_value) <= rtol * max(lam2, 1e-300)
        check("solver_agreement", agree, f"independent lambda_2 {lam2:.10g} vs solver t "
              + ("none" if solver_value is None else f"{solver_value:.10g}"))
        check("dual_gap", gap <= rtol, f"Lagrangian bound {ub if ub is None else f'{ub:.10g}'}, "
              f"relative gap {gap:.3g} <= rtol {rtol:g}")
    else:
        gap = (used - lb) / used if lb is not None and used > 0 else math.inf
        agree = solver_value is not None and abs(used - solver_value) <= rtol * max(used, 1e-300)
        check("solver_agreement", agree, f"independent budget {used:.10g} vs solver "
              + ("none" if solver_value is None else f"{solver_value:.10g}"))
        check("dual_gap", gap <= rtol, f"Lagrangian budget bound {lb if lb is None else f'{lb:.10g}'}, "
              f"relative gap {gap:.3g} <= rtol {rtol:g}")
    return ub, lb, gap, solver_value


def design_spectrum(spec: DesignSpec, weights: np.ndarray, *, dense_max_n: int = DENSE_EIG_MAX_N):
    """Certified ``lambda_2`` and ``lambda_n`` of the design ``weights`` (fixed edges included).

    Dense ``eigvalsh`` up to ``dense_max_n`` vehicles, sparse Ritz pairs with certified
    enclosures above (:func:`netdesign.design.eigen.certified_extremes`).
    """
    w = np.concatenate([np.asarray(weights, dtype=float), spec.fixed_weights])
    lap = sparse_laplacian(spec.n, np.vstack([spec.edges, spec.fixed_edges]), w)
    return certified_extremes(lap, dense_max_n=dense_max_n)
