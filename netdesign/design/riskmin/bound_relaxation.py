"""The convex programme over the rows of the risk lower bound (LMIs in cvxpy; module notes of :mod:`.lower_bound`).

Its solution only proposes row weights, a tangent point and LMI multipliers; the certified value
comes from :func:`.bound_certificate._certified` in numpy, valid for any of them.
"""

from __future__ import annotations

import warnings

import cvxpy as cp
import numpy as np

from netdesign.design.certify import _psd_part
from netdesign.design.riskmin.bound_rows import _pair_matrix, _Row
from netdesign.design.solvers import CLARABEL_OPTIONS, laplacian_operator
from netdesign.design.spec import DesignSpec

__all__: list[str] = []


class _Relaxation:
    """The convex programme over the rows (scaled: weights by ``s``, objective by ``f_scale``)."""

    def __init__(self, spec: DesignSpec, budget: float, rows: list[_Row], poles: np.ndarray, objective: str,
                 s: float, f_scale: float, ell: float) -> None:
        n, m = spec.n, spec.m
        self.w = cp.Variable(m, nonneg=True)
        vec = laplacian_operator(n, spec.edges) @ self.w
        if spec.fixed_edges.size:
            vec = vec + spec.laplacian(np.zeros(m)).ravel(order="F") / s
        lap = cp.reshape(vec, (n, n), order="F")
        e = _pair_matrix(n)
        cons: list[cp.Constraint] = []
        pair_rows = [t for t, r in enumerate(rows) if r.pair >= 0]
        agg_rows = [t for t, r in enumerate(rows) if r.pair < 0]
        values: list[cp.Expression] = [None] * len(rows)  # type: ignore[list-item]
        ones = np.full((n, n), 1.0 / n)
        mu_hat = max(1.0, 2.0 * ell / s)
        self.mu = mu_hat * s
        for i, c in enumerate(poles):
            shift = mu_hat * ones if c == 0 else (c / s) * np.eye(n)
            users = [t for t in pair_rows if rows[t].a[i] > 0]
            if users:
                sv = cp.Variable((n - 1, n - 1), symmetric=True)
                cons.append(cp.bmat([[lap + shift, e], [e.T, sv]]) >> 0)
                diag = cp.diag(sv)
                for t in users:
                    term = rows[t].a[i] / (s * f_scale) * diag[rows[t].pair]
                    values[t] = term if values[t] is None else values[t] + term
            for t in agg_rows:
                if rows[t].a[i] > 0:
                    # vz / |vz| keeps the LMI of order one at every budget (vz grows like 1 / budget)
                    size = max(float(np.linalg.norm(rows[t].vz)), np.finfo(float).tiny)
                    vz = rows[t].vz / size
                    tv = cp.Variable((vz.shape[1], vz.shape[1]), symmetric=True)
                    cons.append(cp.bmat([[lap + shift, vz], [vz.T, tv]]) >> 0)
                    term = rows[t].a[i] * size**2 / (s * f_scale) * cp.trace(tv)
                    values[t] = term if values[t] is None else values[t] + term
        lin = np.array([r.lin for r in rows]) * (s / f_scale)
        const = np.array([r.const for r in rows]) / f_scale
        phi = [const[t] + lin[t] @ self.w + (0 if values[t] is None else values[t]) for t in range(len(rows))]
        self.ceiling = spec.ceiling / s * np.eye(n) - lap >> 0
        cons.append(self.ceiling)
        self.lower_lmi = lap + mu_hat * ones - (ell / s) * np.eye(n) >> 0
        cons.append(self.lower_lmi)
        cons.append(cp.sum(self.w) <= (budget - spec.fixed_sum) / s)
        if np.any(spec.lower > 0):
            cons.append(self.w >= spec.lower / s)
        fin = np.isfinite(spec.upper)
        if fin.any():
            cons.append(self.w[np.flatnonzero(fin)] <= spec.upper[fin] / s)
        self.rows = rows
        self.objective = objective
        if objective == "worst":
            self.t = cp.Variable()
            self.epi = [self.t >= phi[t] for t in range(len(rows))]
            goal = self.t
        else:
            tp = cp.Variable(n - 1)
            self.t = cp.Variable()
            self.epi = [(tp[rows[t].pair] if rows[t].pair >= 0 else self.t) >= phi[t] for t in range(len(rows))]
            self.sum_con = self.t >= cp.sum(tp) if pair_rows else None
            if self.sum_con is not None:
                cons.append(self.sum_con)
            goal = self.t
        cons.extend(self.epi)
        self.problem = cp.Problem(cp.Minimize(goal), cons)
        self.s, self.f_scale = s, f_scale

    def solve(self, solver: str, time_limit: float) -> tuple[str, str]:
        opts: dict[str, object] = dict(CLARABEL_OPTIONS)
        if solver == "scs":
            opts = {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 100_000, "time_limit_secs": max(time_limit, 1.0)}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self.problem.solve(solver=solver.upper(), **opts)
        except (cp.error.SolverError, ArithmeticError, ValueError) as exc:
            return "error", f"{type(exc).__name__}: {exc}"
        return str(self.problem.status), ""

    def weights(self, n: int) -> np.ndarray | None:
        """Row weights for the certificate from the solver's multipliers (clipped, normalised)."""
        vals = [c.dual_value for c in self.epi]
        if any(v is None for v in vals):
            return None
        pi = np.clip(np.array([float(np.asarray(v).ravel()[0]) for v in vals]), 0.0, None)
        if self.objective == "worst":
            tot = pi.sum()
            return pi / tot if tot > 0 else None
        pair = np.array([r.pair for r in self.rows])
        theta0 = 0.0
        if self.sum_con is not None and self.sum_con.dual_value is not None:
            theta0 = max(float(np.asarray(self.sum_con.dual_value).ravel()[0]), 0.0)
        tot = theta0 + pi[pair < 0].sum()
        if tot <= 0:
            return None
        pi, theta0 = pi / tot, theta0 / tot
        for j in range(n - 1):  # every pair's weights must sum to theta0
            idx = np.flatnonzero(pair == j)
            if idx.size == 0:
                if theta0 > 0:
                    return None
                continue
            ssum = pi[idx].sum()
            pi[idx] = theta0 * (pi[idx] / ssum if ssum > 0 else np.eye(idx.size)[0])
        return pi

    def pair_weights(self, pi: np.ndarray, n: int) -> np.ndarray:
        """The pair weights ``p`` implied by row weights (aggregate rows spread theirs evenly)."""
        p = np.zeros(n - 1)
        for r, wt in zip(self.rows, pi):
            if r.pair >= 0:
                p[r.pair] += wt
        rest = 1.0 - p.sum()
        return p + max(rest, 0.0) / (n - 1)

    def _scaled_dual(self, con: cp.Constraint) -> np.ndarray | None:
        y = con.dual_value
        if y is None:
            return None
        # scaled problem: <Y_hat, (.)/s> with objective value / f_scale -> Y = Y_hat f_scale / s
        return _psd_part(np.asarray(y, dtype=float)) * self.f_scale / self.s

    def ceiling_dual(self) -> np.ndarray | None:
        return self._scaled_dual(self.ceiling)

    def lower_dual(self) -> np.ndarray | None:
        return self._scaled_dual(self.lower_lmi)

