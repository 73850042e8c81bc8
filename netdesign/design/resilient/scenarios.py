r"""The N-1 scenario set of a design problem and the pair variances of every scenario at once.

A scenario is the nominal network or the network after one link fails: every free candidate
edge ``e`` (its weight set to 0) and every fixed edge of positive weight. Removing ``e`` changes
the Laplacian by ``L_s(w) = L(w) - w_e b_e b_e^T`` (``b_e = e_u - e_v``), still affine in ``w``
and below ``L(w)`` in the Loewner order, so every scenario stays under the nominal ceiling. The
pair variances of scenario ``s`` are ``sigma_j^2(w; s) = c1 e_j^T F(L_s(w)) e_j``; their weighted
sums have the Daleckii-Krein gradient of :meth:`risk_core.PairSpectrum.weighted_gradient` on the
edges of ``L_s``, and the failed edge's own weight has gradient 0 in that scenario.

:func:`scenario_spectra` evaluates all ``S = 1 + m + k`` scenarios with one batched dense
eigendecomposition, ``O(S n^3)``, and ``F`` at their ``S (n - 1)`` eigenvalues: the exact delay integral,
or (``expansion=True``, the engine's steering) the certified expansion of
:func:`risk_core.link_failures.covering_expansion`, proven within about ``1e-10`` relative. The rank-one
structure of the scenarios (``risk_core.contingency``) is not used here: the gradients need every weighted
scenario's eigenvectors, and numpy's batched secular eigenpairs are slower than LAPACK's batched
eigendecomposition at these sizes (``docs/theory/resilient_bound.rst``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

import risk_core as rc
from netdesign.design.spec import DesignSpec
from netdesign.exceptions import InfeasibleDesignError
from risk_core.delay_integral import delay_integral_and_derivative
from risk_core.link_failures import covering_expansion, expansion_values
from risk_core.sensitivity import PairSpectrum, divided_differences

__all__ = ["EXPANSION_MIN_VALUES", "Scenario", "ScenarioSpectra", "check_resilient", "failure_scenarios", "reduced_spec", "reduced_weights",
           "scenario_laplacians", "scenario_spectra", "spectra_from_eigen"]


@dataclass(frozen=True)
class Scenario:
    """One scenario: ``kind`` ``"none"`` (no failure), ``"free"`` or ``"fixed"`` (that edge fails).

    ``index`` is the failed edge's row in ``spec.edges`` or ``spec.fixed_edges`` (-1 for ``none``);
    ``edge`` its ``(u, v)`` (None for ``none``).
    """

    kind: str
    index: int
    edge: tuple[int, int] | None

    @property
    def label(self) -> str:
        """``"none"`` or ``"u-v"``."""
        return "none" if self.edge is None else f"{self.edge[0]}-{self.edge[1]}"


def check_resilient(resilient: object) -> int:
    """``resilient`` if it is 0 or 1 (single-link failures), else a one-line :class:`InvalidParameterError`."""
    if isinstance(resilient, bool) or resilient not in (0, 1):
        raise rc.InvalidParameterError(f"resilient must be 0 (no failures) or 1 (every single-link failure), "
                                       f"got {resilient!r}")
    return int(resilient)


def failure_scenarios(spec: DesignSpec) -> tuple[Scenario, ...]:
    """No failure, then every free candidate edge, then every fixed edge of positive weight.

    Raises
    ------
    InfeasibleDesignError
        A link is a bridge of the candidate set (free and positive fixed edges): its failure
        disconnects the platoon whatever the weights, so no design survives every single failure.

    Examples
    --------
    >>> from netdesign import make_spec
    >>> s = failure_scenarios(make_spec("cycle:4"))
    >>> [x.label for x in s]
    ['none', '0-1', '0-3', '1-2', '2-3']
    """
    _check_no_bridge(spec)
    out = [Scenario("none", -1, None)]
    out += [Scenario("free", i, (int(u), int(v))) for i, (u, v) in enumerate(spec.edges)]
    out += [Scenario("fixed", i, (int(u), int(v))) for i, (u, v) in enumerate(spec.fixed_edges)
            if spec.fixed_weights[i] > 0]
    return tuple(out)


def _check_no_bridge(spec: DesignSpec) -> None:
    import networkx as nx

    g = nx.Graph()
    g.add_nodes_from(range(spec.n))
    g.add_edges_from((int(u), int(v)) for u, v in spec.edges)
    g.add_edges_from((int(u), int(v)) for (u, v), w in zip(spec.fixed_edges, spec.fixed_weights) if w > 0)
    bridges = sorted((min(u, v), max(u, v)) for u, v in nx.bridges(g))
    if bridges:
        u, v = bridges[0]
        h = g.copy()
        h.remove_edge(u, v)
        side = sorted(nx.node_connected_component(h, u))
        small = side if 2 * len(side) <= spec.n else sorted(set(range(spec.n)) - set(side))
        shown = ", ".join(map(str, small[:6])) + (", ..." if len(small) > 6 else "")
        more = f" ({len(bridges)} bridges in all)" if len(bridges) > 1 else ""
        raise InfeasibleDesignError(
            f"no design survives every single link failure: link ({u}, {v}) is a bridge of the candidate set "
            f"{spec.label or 'custom'}{more}; its failure cuts off vehicles {{{shown}}} whatever the weights; "
            "add candidate links around it")


def reduced_spec(spec: DesignSpec, scenario: Scenario) -> DesignSpec:
    """The spec of a scenario: the failed free edge removed from the candidates (a fixed one from the fixed)."""
    if scenario.kind == "free":
        keep = np.arange(spec.m) != scenario.index
        return replace(spec, edges=spec.edges[keep], lower=spec.lower[keep], upper=spec.upper[keep])
    if scenario.kind == "fixed":
        keep = np.arange(spec.fixed_edges.shape[0]) != scenario.index
        return replace(spec, fixed_edges=spec.fixed_edges[keep], fixed_weights=spec.fixed_weights[keep])
    return spec


def reduced_weights(w: np.ndarray, scenario: Scenario) -> np.ndarray:
    """The free weights of :func:`reduced_spec` (the failed free edge's entry dropped)."""
    return np.delete(w, scenario.index) if scenario.kind == "free" else np.asarray(w, dtype=float)


@dataclass(frozen=True, eq=False)
class ScenarioSpectra:
    """Pair variances of every scenario at one design, and the data of their gradients.

    Attributes
    ----------
    scenarios : tuple of Scenario
    eigenvalues : ndarray, shape (S, n)
        Ascending Laplacian eigenvalues of every scenario.
    eigenvectors : ndarray, shape (S, n, n)
    variance : ndarray, shape (S, n-1)
        ``sigma_j^2(w; s)``; ``inf`` in a disconnected or unstable scenario.
    derivatives : ndarray, shape (S, n-1)
        ``tau df/ds1`` at the non-zero eigenvalues (``nan`` where infinite).
    values : ndarray, shape (S, n-1)
        ``F`` at the non-zero eigenvalues.
    c1 : float
    """

    scenarios: tuple[Scenario, ...]
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    variance: np.ndarray
    values: np.ndarray
    derivatives: np.ndarray
    c1: float

    @property
    def finite(self) -> bool:
        """Whether every scenario's variances are finite."""
        return bool(np.all(np.isfinite(self.variance)))

    @property
    def worst(self) -> float:
        """``max_s max_j sigma_j^2(w; s)`` (variance units)."""
        return float(self.variance.max())

    def pair_spectrum(self, s: int) -> PairSpectrum:
        """Scenario ``s`` as a :class:`risk_core.PairSpectrum` (for its weighted gradient)."""
        lam, q = self.eigenvalues[s], self.eigenvectors[s]
        if not np.all(np.isfinite(self.variance[s])):
            return PairSpectrum(lam, q, self.variance[s], False, None, None, self.c1)
        coords = q[1:, 1:] - q[:-1, 1:]
        gamma = divided_differences(lam[1:], self.values[s], self.derivatives[s])
        return PairSpectrum(lam, q, self.variance[s], True, coords, gamma, self.c1)

    def weighted_gradient(self, spec: DesignSpec, weights: np.ndarray, *, rtol: float = 1e-14) -> np.ndarray:
        """Gradient in the free weights of ``sum_{s,j} weights[s, j] sigma_j^2(w; s)``, shape (m,).

        Scenarios whose total weight is below ``rtol`` times the largest are skipped; a failed free
        edge's weight does not enter its scenario (gradient 0 there).
        """
        total = weights.sum(axis=1)
        grad = np.zeros(spec.m)
        top = float(np.abs(total).max(initial=0.0))
        for s in np.flatnonzero(np.abs(total) > rtol * top):
            g = self.pair_spectrum(int(s)).weighted_gradient(spec.edges, weights[s])
            sc = self.scenarios[s]
            if sc.kind == "free":
                g[sc.index] = 0.0
            grad += g
        return grad


def scenario_laplacians(spec: DesignSpec, w: np.ndarray, scenarios: tuple[Scenario, ...]) -> np.ndarray:
    """``L_s(w)`` of every scenario, shape (S, n, n)."""
    lap = spec.laplacian(w)
    out = np.repeat(lap[None], len(scenarios), axis=0)
    for s, sc in enumerate(scenarios):
        if sc.kind == "none":
            continue
        u, v = sc.edge
        we = float(w[sc.index]) if sc.kind == "free" else float(spec.fixed_weights[sc.index])
        out[s, u, u] -= we
        out[s, v, v] -= we
        out[s, u, v] += we
        out[s, v, u] += we
    return out


def scenario_spectra(spec: DesignSpec, w: np.ndarray, scenarios: tuple[Scenario, ...], *,
                     expansion: bool = False) -> ScenarioSpectra:
    """Every scenario's pair variances at the free weights ``w`` (one batched eigendecomposition).

    ``expansion``: ``F`` and ``F'`` at the scenario eigenvalues from the certified expansion of
    :func:`risk_core.link_failures.covering_expansion` (relative error at most its ``eta``, about
    ``1e-10``, proven on an interval containing every eigenvalue) instead of the exact delay integral, when
    there are at least :data:`EXPANSION_MIN_VALUES` eigenvalues and the expansion exists (else exact). The
    exact integral is most of an evaluation's cost (band:50:4: 0.29 s of 0.40 s); the engine steers with
    the expansion and every reported number is recomputed exactly.

    Examples
    --------
    >>> import numpy as np, risk_core as rc
    >>> from netdesign import make_spec
    >>> spec = make_spec("cycle:5")
    >>> sc = failure_scenarios(spec)
    >>> ss = scenario_spectra(spec, np.ones(5), sc)
    >>> path = rc.steady_state("path:5").sigma  # the ring without link 0-4 is the path 0-1-2-3-4
    >>> bool(np.allclose(np.sqrt(ss.variance[2]), path, rtol=1e-12))
    True
    """
    lam, q = np.linalg.eigh(scenario_laplacians(spec, np.maximum(w, 0.0), scenarios))
    return spectra_from_eigen(spec, scenarios, lam, q, expansion=expansion)


#: Fewest scenario eigenvalues (``S (n - 1)``) for which ``expansion=True`` uses the expansion.
EXPANSION_MIN_VALUES = 400


def spectra_from_eigen(spec: DesignSpec, scenarios: tuple[Scenario, ...], lam: np.ndarray, q: np.ndarray, *,
                       expansion: bool = False) -> ScenarioSpectra:
    """:class:`ScenarioSpectra` from the scenarios' eigendecompositions ``lam`` (S, n), ``q`` (S, n, n)."""
    p = spec.params
    n = spec.n
    c1 = rc.variance_constant(tau=p.tau, g=p.g)
    scale = np.maximum(lam[:, -1], 1.0)
    connected = lam[:, 1] > 1e-12 * scale
    values = np.full((len(scenarios), n - 1), np.inf)
    derivatives = np.full((len(scenarios), n - 1), np.nan)
    if connected.any():
        values[connected], derivatives[connected] = _f_and_slope(lam[connected, 1:], p, expansion)
    coords = q[:, 1:, 1:] - q[:, :-1, 1:]  # (S, pairs, modes)
    with np.errstate(invalid="ignore"):
        variance = c1 * np.einsum("sjk,sk->sj", coords * coords, values)
    bad = ~np.all(np.isfinite(variance), axis=1)
    variance[bad] = np.inf
    return ScenarioSpectra(scenarios, lam, q, variance, values, derivatives, c1)


def _f_and_slope(lam: np.ndarray, p: rc.PlatoonParameters, expansion: bool) -> tuple[np.ndarray, np.ndarray]:
    """``F`` and ``dF/dlambda`` at positive eigenvalues: the certified expansion where asked and available."""
    if expansion and lam.size >= EXPANSION_MIN_VALUES:
        lo, hi = float(lam.min()), float(lam.max())
        exp = covering_expansion(lo, hi * (1 + 1e-12), p.tau, p.beta) if lo > 0 else None
        if exp is not None and exp.s_low <= lo * p.tau and hi * p.tau <= exp.s_high:
            return expansion_values(exp, lam)
    f, df = delay_integral_and_derivative(lam * p.tau, p.beta * p.tau)
    return f, p.tau * df
