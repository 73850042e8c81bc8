r"""The tangent sandwich on failure Laplacians: a certified bound on ``R`` over a weight box (issue 15).

Not a row of the aggregate family of :mod:`.rows` (operator convexity alone keeps at most
``(E_nu sqrt F)^2 / E_nu F`` of a pair's variance, 0.48-0.69 for the interior failures of band:20:3):
the Loewner order of each scenario's Laplacian on a box, as
:func:`netdesign.design.riskmin.bound_boxes.tangent_box_bound` uses it for the nominal network, scenario by
scenario under one certificate.

Construction
------------
On a box ``l <= w <= u`` every scenario Laplacian ``L_s(w) = L(w) - w_f b_f b_f^T`` is affine and
non-decreasing in ``w`` (the failed edge ``f`` has coefficient 0), so ``L_s(l) <= L_s(w)`` in the Loewner
order. Let ``0 <= psi_s <= sqrt(F)`` be proven on ``[ell_s, C]``, ``ell_s <= lambda_2(L_s(l))`` (every
feasible design has its spectrum in ``[lambda_2(L_s(l)), C]`` since ``L_s <= L <= C I``), and split
``psi_s = psi_dec + k L`` with ``psi_dec = b + sum_i a_i / (lam + c_i)`` operator monotone decreasing and
operator convex. On the complement of ``1``, for tangent points ``w_k`` (``L_sk = L_s(w_k)``; the reference
first, then the SDP's minimisers of the cutting-plane rounds):

.. math:: A_{sk}(w) = \psi_{dec}(L_{sk}) + \mathrm D\psi_{dec}(L_{sk})[L_s(w) - L_{sk}] + k L_s(w)
          \preceq \psi_s(L_s(w)) \preceq T_s(w),

with ``T_s`` the secant of ``psi_dec`` over the simplex ``{w >= l, sum(w) <= B}`` plus ``k L_s(w)``
(:func:`_sides`), all affine in ``w``. For scenario-pair weights ``pi`` on the simplex, any ``z_sj`` and
``M_sk, Y_s >= 0`` with ``sum_k M_sk - Y_s = S_s = sum_j pi_sj (z_sj e_j^T + e_j z_sj^T)``,

.. math:: \frac{R(w)^2}{c_1} \ge \sum_{s,j} \pi_{sj} |\psi_s(L_s) e_j|^2
          \ge \sum_s \Bigl[\sum_k \langle A_{sk}(w), M_{sk}\rangle - \langle T_s(w), Y_s\rangle\Bigr]
          - \sum_{s,j} \pi_{sj} |z_{sj}|^2 ,

an affine function of ``w`` minimised exactly over the box and the budget (the nominal ceiling is dropped,
which only enlarges the set). One SDP (Clarabel) proposes ``pi``, ``z``, ``M`` and ``Y``:
``min_{x, G_s} max_{s,j} |G_s e_j|^2`` with ``A_sk(x) <= G_s <= T_s(x)``; the value is then recomputed in numpy
from them (:func:`_certificate`), valid whatever the solver returned.

Research stage, not a stage of :func:`.bound.resilient_lower_bound`: on band:20:3 at budget 60 the orthants
``w >= theta w*`` (theta 0.1-0.5) of the resilient design are certified at 0.91 of ``R*`` (0.914 after four
cutting-plane rounds, 0.98 at theta = 0.9), short of the 0.95 that 5 % needs, in minutes per SDP; the slabs of
the complement hold designs within 1-3 % of ``R*``. Measured values:
``docs/theory/resilient_bound.rst``, section "The tangent sandwich on failure Laplacians".
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

import risk_core as rc
from netdesign.design.resilient.scenarios import Scenario, ScenarioSpectra, scenario_laplacians, scenario_spectra
from netdesign.design.riskmin.bound_boxes import _basis, _check_box, _min_over_box, _psi_dec
from netdesign.design.riskmin.bound_certificate import certified_sigma
from netdesign.design.riskmin.bound_rows import _pair_matrix, _pole_family
from netdesign.design.spec import DesignSpec
from risk_core._validation import check_count
from risk_core.minorants import Minorant, fit_minorant, minorant_grid, prove_minorant
from risk_core.sensitivity import divided_differences

__all__ = ["SCENARIO_RTOL", "PAIR_RTOL", "ScenarioBoxBound", "scenario_box_bound"]

#: Scenarios whose worst variance at the reference is within this relative distance of ``R(w_0)^2`` enter.
SCENARIO_RTOL = 0.3
#: Scenario-pairs whose lower side ``|A_s(w_0) e_j|^2`` is at least this fraction of the largest enter the SDP.
PAIR_RTOL = 0.3


@dataclass(frozen=True, eq=False)
class ScenarioBoxBound:
    """A certified lower bound on ``R(w) = max_s max_j sigma_j(w; s)`` over the feasible designs of a weight box.

    Attributes
    ----------
    value : float
        Lower bound (sigma units) on ``R(w)`` for every feasible ``w`` with ``lower <= w <= upper``; 0.0 when
        no certificate could be built (``status`` says why), ``inf`` when the box holds no feasible design.
    status : {"certified", "empty", "failed"}
    scenarios : int
        Scenarios in the certificate.
    pairs : int
        Scenario-pairs in the SDP.
    reference_value : float
        ``R(w_0)`` of the reference (exact).
    seconds : float
    history : tuple of float
        The certified value after each round (the first: the tangent at the reference alone; each further
        round adds every scenario's tangent at the last SDP's minimiser). ``value`` is their maximum.
    sdp_point : ndarray of shape (m,) or None
        The last SDP's minimiser ``x`` (a design of the box where the relaxation is lowest; its true ``R``
        shows how far the relaxation is from the box's optimum). Only a diagnostic.
    message : str
    """

    value: float
    status: str
    scenarios: int
    pairs: int
    reference_value: float
    seconds: float
    history: tuple[float, ...] = ()
    sdp_point: np.ndarray | None = None
    message: str = ""

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return rc.json_ready(dict(self.__dict__))


@dataclass(frozen=True, eq=False)
class _Sides:
    """One scenario's sandwich on the complement of ``1``: ``A_k(x) <= psi(L_s(x)) <= T(x)`` for every tangent ``k``.

    ``A_k(x) = a0[k] + sum_e x_e parts[k][e]`` (the tangent of ``psi_dec`` at one design, plus ``k L_s(x)``),
    ``T(x) = t0 + sum_e x_e tparts[e]`` (the secant upper side).
    """

    psi: Minorant
    bt: np.ndarray
    fixed: np.ndarray
    a0: tuple[np.ndarray, ...]
    parts: tuple[np.ndarray, ...]
    t0: np.ndarray
    tparts: np.ndarray
    factor: float = 1.0

    def lower(self, x: np.ndarray, k: int = 0) -> np.ndarray:
        """``A_k(x)``."""
        return self.a0[k] + np.einsum("e,eab->ab", x, self.parts[k])

    def upper(self, x: np.ndarray) -> np.ndarray:
        """``T(x)``."""
        return self.t0 + np.einsum("e,eab->ab", x, self.tparts)

    def with_tangent(self, x: np.ndarray) -> _Sides:
        """The sides with the tangent at ``x`` added (``L_s(x)`` positive definite on the complement of ``1``)."""
        a0, parts = _tangent(self.psi, self.bt, self.fixed, x)
        return replace(self, a0=self.a0 + (self.factor * a0,), parts=self.parts + (self.factor * parts,))

    def scaled(self, factor: float) -> _Sides:
        """Every side times ``factor`` (for the SDP's conditioning)."""
        return replace(self, a0=tuple(factor * a for a in self.a0), parts=tuple(factor * p for p in self.parts),
                       t0=factor * self.t0, tparts=factor * self.tparts, factor=factor * self.factor)


def _tangent(psi: Minorant, bt: np.ndarray, fixed: np.ndarray, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(a0, parts)``: ``psi_dec(L0) + D psi_dec(L0)[L(x) - L0] + k L(x)`` at ``L0 = fixed + sum x0_e b_e b_e^T``.

    ``psi_dec`` is operator convex, so this is a Loewner lower bound of ``psi(L(x))`` for every ``x`` with
    ``L(x)`` positive definite (Daleckii-Krein: ``D psi(L0)[H] = Q (Gamma o Q^T H Q) Q^T``).
    """
    lam, q = np.linalg.eigh(fixed + (bt * x0) @ bt.T)
    shifted = lam[:, None] + psi.poles[None, :]
    vals = psi.b + (psi.a[None, :] / shifted).sum(axis=1)
    gamma = divided_differences(lam, vals, -(psi.a[None, :] / shifted**2).sum(axis=1))
    c = q.T @ bt
    tang = np.einsum("ai,ie,ij,je,bj->eab", q, c, gamma, c, q, optimize=True)  # D psi_dec(L0)[b_e b_e^T]
    a0 = (q * vals) @ q.T - np.einsum("e,eab->ab", x0, tang) + psi.k * fixed
    return 0.5 * (a0 + a0.T), tang + psi.k * np.einsum("ae,be->eab", bt, bt)


def _edge_vectors(spec: DesignSpec, v: np.ndarray, sc: Scenario) -> np.ndarray:
    """``b_e`` in the basis ``v``, shape (n-1, m); the failed free edge's column is 0."""
    bt = (v[spec.edges[:, 0]] - v[spec.edges[:, 1]]).T
    if sc.kind == "free":
        bt = bt.copy()
        bt[:, sc.index] = 0.0
    return bt


def _fit_scenario_psi(spec: DesignSpec, lap: np.ndarray, variance: np.ndarray, ell: float) -> Minorant | None:
    """``0 <= psi <= sqrt(F)`` proven on ``[ell, C]``, fitted to the scenario's near-worst pairs at ``lap``.

    The fit weights the modes by ``sum_j p_j (e_j^T q_k)^2 sqrt(F(lambda_k))`` with ``p ~ (v_j / max v)^4`` (the
    pairs that carry the scenario's worst variance) plus a 2 % uniform floor.
    """
    p = spec.params
    grid = minorant_grid(p.tau, p.beta, spec.ceiling)
    lam, q = np.linalg.eigh(lap)
    if lam[1] <= ell:
        return None
    weights = (variance / variance.max()) ** 4
    weights = 0.98 * weights / weights.sum() + 0.02 / weights.size
    coords = q[1:, 1:] - q[:-1, 1:]
    mass = (weights @ coords**2) * np.sqrt(grid.f(lam[1:]))
    psi = fit_minorant(lam[1:], mass, grid, _pole_family(lam, spec.ceiling, 6), power=0.5, lower=ell)
    return None if psi is None else prove_minorant(psi, grid, power=0.5, lower=ell)


def _sides(spec: DesignSpec, v: np.ndarray, sc: Scenario, psi: Minorant, w0: np.ndarray, lo: np.ndarray,
           room: float) -> _Sides:
    """The tangent lower side at ``w0`` and the secant upper side of one scenario.

    Upper side: every ``w >= lo`` with ``sum(w) <= room`` is the convex combination
    ``(1 - sum_i t_i) lo + sum_i t_i (lo + r e_i)``, ``t_i = (w_i - lo_i) / r``, ``r = room - sum(lo)``, of the
    vertices of a simplex, and ``L_s`` is affine, so operator convexity gives
    ``psi_dec(L_s(w)) <= (1 - sum t) psi_dec(L_s(lo)) + sum_i t_i psi_dec(L_s(lo + r e_i))``; it is below the
    budget-blind ``psi_dec(L_s(lo))`` (operator monotone decreasing) on the whole simplex.
    """
    bt = _edge_vectors(spec, v, sc)
    fixed = v.T @ scenario_laplacians(spec, np.zeros(spec.m), (sc,))[0] @ v
    a0, parts = _tangent(psi, bt, fixed, w0)
    r = room - float(lo.sum())
    base = fixed + (bt * lo) @ bt.T
    p0 = _psi_dec(psi, base)
    if r > 0:
        slopes = np.array([(_psi_dec(psi, base + r * np.outer(bt[:, i], bt[:, i])) - p0) / r for i in range(spec.m)])
    else:
        slopes = np.zeros_like(parts)
    slopes = 0.5 * (slopes + slopes.transpose(0, 2, 1))
    t0 = p0 - np.einsum("e,eab->ab", lo, slopes) + psi.k * fixed
    edge = np.einsum("ae,be->eab", bt, bt)
    return _Sides(psi, bt, fixed, (a0,), (parts,), 0.5 * (t0 + t0.T), slopes + psi.k * edge)


def _propose(sides: list[_Sides], e: np.ndarray, pairs: list[np.ndarray], lo: np.ndarray, hi: np.ndarray,
             room: float) -> tuple[np.ndarray, list] | None:
    """The SDP ``min_{x, G_s} max_{s,j} |G_s e_j|^2``, ``A_sk(x) <= G_s <= T_s(x)``: its minimiser and multipliers.

    Returns ``x`` and per scenario ``(pi_s, z_s, M_s, Y_s)``: pair weights (all scenarios together on the
    simplex), ``z_sj = G_s e_j``, the multipliers of the lower sides and of the upper side. Only proposes:
    :func:`_certificate` recomputes the bound from them.
    """
    import cvxpy as cp

    from netdesign.design.solvers import solve_clarabel_quietly

    k, m = sides[0].t0.shape[0], lo.size
    x, t = cp.Variable(m), cp.Variable()
    cons = [x >= lo, x <= hi, cp.sum(x) <= room]
    parts = []
    for sd, js in zip(sides, pairs):
        g = cp.Variable((k, k), symmetric=True)
        lows = [g - a0 - cp.reshape(pa.reshape(m, k * k).T @ x, (k, k), order="C") >> 0
                for a0, pa in zip(sd.a0, sd.parts)]
        cap = sd.t0 + cp.reshape(sd.tparts.reshape(m, k * k).T @ x, (k, k), order="C") - g >> 0
        epi = [cp.sum_squares(g @ e[:, j]) <= t for j in js]
        cons += [*lows, cap, *epi]
        parts.append((g, lows, cap, epi))
    prob = cp.Problem(cp.Minimize(t), cons)
    if not solve_clarabel_quietly(prob) or x.value is None:
        return None
    out = []
    for (g, lows, cap, epi), js in zip(parts, pairs):
        if cap.dual_value is None or any(c.dual_value is None for c in lows):
            return None
        pi = np.array([max(float(np.ravel(c.dual_value)[0]), 0.0) for c in epi])
        out.append((pi, np.asarray(g.value) @ e[:, js], [np.asarray(c.dual_value, dtype=float) for c in lows],
                    np.asarray(cap.dual_value, dtype=float)))
    total = sum(float(o[0].sum()) for o in out)
    if total <= 0:
        return None
    return np.asarray(x.value, dtype=float), [(pi / total, z, ms, y) for pi, z, ms, y in out]


def _psd(a: np.ndarray) -> np.ndarray:
    ev, vec = np.linalg.eigh(0.5 * (a + a.T))
    return (vec * np.maximum(ev, 0.0)) @ vec.T


def _certificate(sides: list[_Sides], e: np.ndarray, pairs: list[np.ndarray], multipliers: list, lo: np.ndarray,
                 hi: np.ndarray, room: float) -> float:
    """``min_x sum_s [sum_k <A_sk(x), M_sk> - <T_s(x), Y_s>] - sum pi |z|^2`` over the box and budget.

    Valid for any ``pi`` (non-negative, sum at most 1), ``z``, and multipliers made admissible here: every
    ``M_sk`` (k >= 1) and ``Y_s`` projected onto the PSD cone, ``M_s0 = S_s + Y_s - sum_{k>=1} M_sk`` with
    ``S_s = sum_j pi_sj (z_sj e_j^T + e_j z_sj^T)``, and ``Y_s`` raised by the negative part of ``M_s0``. Then for
    ``G = psi(L_s(w))``, ``<G, S_s> = sum_k <G, M_sk> - <G, Y_s> >= sum_k <A_sk(w), M_sk> - <T_s(w), Y_s>``.
    """
    const, coef = 0.0, np.zeros(lo.size)
    for sd, js, (p, z, ms, y) in zip(sides, pairs, multipliers):
        s = (z * p) @ e[:, js].T
        s = s + s.T
        y = _psd(y)
        rest = [_psd(mk) for mk in ms[1:]]
        first = s + y - sum(rest, np.zeros_like(s))
        ev, vec = np.linalg.eigh(0.5 * (first + first.T))
        raise_y = (vec * np.maximum(-ev, 0.0)) @ vec.T
        y, first = y + raise_y, first + raise_y
        for a0, pa, mk in zip(sd.a0, sd.parts, [first, *rest]):
            coef += np.einsum("eab,ab->e", pa, mk)
            const += float(np.sum(a0 * mk))
        coef -= np.einsum("eab,ab->e", sd.tparts, y)
        const -= float(np.sum(sd.t0 * y)) + float(p @ np.sum(z * z, axis=0))
    return const + _min_over_box(coef, lo, hi, room)


def _all_sides(spec: DesignSpec, ss: ScenarioSpectra, chosen: np.ndarray, v: np.ndarray, w0: np.ndarray,
               lo: np.ndarray, room: float) -> list[_Sides] | str:
    """The sandwich of every chosen scenario, or why one cannot be built."""
    sides = []
    for s in chosen:
        sc = ss.scenarios[s]
        lam_lo = float(np.linalg.eigvalsh(scenario_laplacians(spec, lo, (sc,))[0])[1])
        if lam_lo <= 1e-9 * max(1.0, float(ss.eigenvalues[s, -1])):
            return f"scenario {sc.label} is disconnected at the box's lower corner"
        ell = 0.999 * min(lam_lo, float(ss.eigenvalues[s, 1]))
        psi = _fit_scenario_psi(spec, scenario_laplacians(spec, w0, (sc,))[0], ss.variance[s], ell)
        if psi is None:
            return f"no proven minorant for scenario {sc.label}"
        sides.append(_sides(spec, v, sc, psi, w0, lo, room))
    return sides


def scenario_box_bound(spec: DesignSpec, budget: float, scenarios: tuple[Scenario, ...], lower: np.ndarray,
                       upper: np.ndarray, *, reference: np.ndarray, rounds: int = 0,
                       scenario_rtol: float = SCENARIO_RTOL, pair_rtol: float = PAIR_RTOL) -> ScenarioBoxBound:
    """Certified lower bound on ``R(w) = max_s max_j sigma_j(w; s)`` over the feasible designs of a weight box.

    The tangent sandwich of every scenario near the worst at ``reference`` under one certificate (module
    notes). Valid for every ``w`` with ``lower <= w <= upper`` that meets the budget and the nominal ceiling.

    Parameters
    ----------
    spec : DesignSpec
    budget : float
        ``sum(all weights) <= budget``.
    scenarios : tuple of Scenario
        :func:`~netdesign.design.resilient.scenarios.failure_scenarios` of ``spec`` (or a subset: the bound then
        holds for the maximum over that subset, which is below ``R``).
    lower, upper : ndarray of shape (m,)
        The box. Every scenario entering the certificate must be connected at ``lower``.
    reference : ndarray of shape (m,)
        A design connected in every scenario (e.g. the resilient local optimum): the tangents and the fits of
        ``psi`` are taken there; it need not lie in the box.
    rounds : int, default 0
        Cutting-plane rounds: each adds, for every scenario, the tangent lower side at the last SDP's
        minimiser (one more PSD block per scenario in the next SDP).
    scenario_rtol : float, default :data:`SCENARIO_RTOL`
        Scenarios whose worst variance at the reference is at least ``(1 - scenario_rtol) R(w_0)^2`` enter the
        certificate (1: all). Fewer scenarios make a smaller SDP and a weaker bound (the maximum over a subset);
        near a resilient optimum most scenarios are active anyway.
    pair_rtol : float, default :data:`PAIR_RTOL`
        Scenario-pairs whose lower side ``|A_s(w_0) e_j|^2`` is at least ``pair_rtol`` times the largest enter.

    Returns
    -------
    ScenarioBoxBound

    Raises
    ------
    InvalidParameterError
        Bad budget, bounds or reference (shape, sign, crossed bounds).

    Examples
    --------
    >>> import numpy as np
    >>> from netdesign import make_spec
    >>> from netdesign.design.resilient.scenarios import failure_scenarios, scenario_spectra
    >>> spec = make_spec("cycle:5")
    >>> sc = failure_scenarios(spec)
    >>> w = np.full(5, 2.0)
    >>> b = scenario_box_bound(spec, 10.0, sc, 0.5 * w, np.full(5, 10.0), reference=w)
    >>> r = float(np.sqrt(scenario_spectra(spec, w, sc).worst))
    >>> b.status, bool(0.95 * r < b.value <= r)  # equal weights are optimal on a ring
    ('certified', True)
    """
    start = time.perf_counter()
    budget, lo, hi = _check_box(spec, budget, lower, upper)
    w0 = spec.check_weights("reference", reference)
    rounds = check_count("rounds", rounds)
    for name, x in (("scenario_rtol", scenario_rtol), ("pair_rtol", pair_rtol)):
        if not (isinstance(x, (int, float)) and 0 < x <= 1):
            raise rc.InvalidParameterError(f"{name} must be in (0, 1], got {x!r}")
    room = budget - spec.fixed_sum
    ss = scenario_spectra(spec, w0, scenarios)
    ref_value = math.sqrt(ss.worst) if ss.finite else math.inf

    def done(value: float, status: str, used: int = 0, npairs: int = 0, message: str = "",
             history: tuple[float, ...] = (), point: np.ndarray | None = None) -> ScenarioBoxBound:
        return ScenarioBoxBound(value, status, used, npairs, ref_value, time.perf_counter() - start, history, point,
                                message)

    if float(lo.sum()) > room * (1 + 1e-12):
        return done(math.inf, "empty", message="the box's lower corner exceeds the budget")
    if not ss.finite:
        return done(0.0, "failed", message="the reference is disconnected in a scenario")
    hi = np.minimum(hi, lo + max(room - float(lo.sum()), 0.0))
    n, v = spec.n, _basis(spec.n)
    e = v.T @ _pair_matrix(n)
    chosen = np.flatnonzero(ss.variance.max(axis=1) >= (1.0 - scenario_rtol) * ss.worst)
    sides = _all_sides(spec, ss, chosen, v, w0, lo, room)
    if isinstance(sides, str):
        return done(0.0, "failed", message=sides)
    at_ref = [np.sum((sd.lower(w0) @ e) ** 2, axis=0) for sd in sides]
    top = max(float(a.max()) for a in at_ref)
    pairs = [np.flatnonzero(a >= pair_rtol * top) for a in at_ref]
    keep = [i for i, js in enumerate(pairs) if js.size]
    sides, pairs = [sides[i].scaled(1.0 / math.sqrt(top)) for i in keep], [pairs[i] for i in keep]
    npairs, history, point = int(sum(js.size for js in pairs)), [], None
    for k in range(rounds + 1):
        got = _propose(sides, e, pairs, lo, hi, room)
        if got is None:
            break
        x, multipliers = got
        g = _certificate(sides, e, pairs, multipliers, lo, hi, room) * top
        history.append(certified_sigma(ss.c1, g))
        point = x
        if k < rounds:
            x = np.clip(x, lo, hi)
            sides = [sd.with_tangent(x) for sd in sides]
    if not history:
        return done(0.0, "failed", len(sides), npairs, "the proposing SDP failed")
    value = max(history)
    return done(value, "certified" if value > 0 else "failed", len(sides), npairs,
                "" if value > 0 else "the certificate is not positive", tuple(history), point)
