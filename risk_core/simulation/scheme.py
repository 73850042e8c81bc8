"""The Euler--Maruyama time-stepping kernel and raw distance trajectories."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import scipy.sparse as sp

import risk_core as rc
from risk_core._validation import check_platoon
from risk_core.simulation.constants import _DENSE_MAX_N, _NOISE_ELEMENTS
from risk_core.simulation.euler_bias import steps_per_delay

__all__ = ["simulate_distances"]


class _Euler:
    """Euler--Maruyama integrator for a block of paths, stepping in place."""

    def __init__(self, lap: np.ndarray | sp.csr_matrix, *, k: int, h: float, beta: float, g: float, paths: int,
                 rng: np.random.Generator) -> None:
        n = lap.shape[0]
        self.lap, self.k, self.h, self.beta, self.rng = lap, k, h, beta, rng
        self.scale = g * math.sqrt(h)
        self.e = np.zeros((n, paths))
        self.v = np.zeros((n, paths))
        self.ring = np.zeros((k, n, paths))  # L w of the last k steps; zero history on [-tau, 0]
        self.w = np.empty((n, paths))
        self.tmp = np.empty((n, paths))
        self.block = max(1, _NOISE_ELEMENTS // (n * paths))
        self.dense = isinstance(lap, np.ndarray)

    def steps(self, count: int) -> Iterator[None]:
        """Advance ``count`` steps, yielding after each one (state in ``self.e``, ``self.v``)."""
        e, v, w, tmp, ring, h, beta, k = self.e, self.v, self.w, self.tmp, self.ring, self.h, self.beta, self.k
        n, paths = e.shape
        slot = 0
        done = 0
        while done < count:
            nb = min(self.block, count - done)
            noise = self.rng.standard_normal((nb, n, paths))
            noise *= self.scale
            for i in range(nb):
                np.multiply(e, beta, out=w)
                w += v  # w[n] = v[n] + beta e[n]
                np.multiply(v, h, out=tmp)
                e += tmp  # e[n+1] = e[n] + h v[n]
                np.multiply(ring[slot], h, out=tmp)
                v -= tmp  # - h L w[n-k]
                v += noise[i]
                if self.dense:
                    np.matmul(self.lap, w, out=ring[slot])
                else:
                    ring[slot] = self.lap @ w
                slot = slot + 1 if slot + 1 < k else 0
                yield
            done += nb


def _laplacian(pg: rc.PlatoonGraph) -> np.ndarray | sp.csr_matrix:
    density = 2 * len(pg.weights) / max(1, pg.n * pg.n)
    return pg.laplacian() if pg.n <= _DENSE_MAX_N or density > 0.1 else pg.laplacian_sparse()


def _connected_stable(graph: object, *, tau: float, beta: float, g: float) -> tuple[rc.PlatoonGraph, rc.SteadyState]:
    pg = rc.as_graph(graph)
    if pg.n < 2:
        raise rc.InvalidParameterError(f"graph must have at least 2 vehicles, got {pg.n}")
    ss = rc.steady_state(pg, tau=tau, beta=beta, g=g)
    if not ss.stability.stable:
        raise rc.InvalidParameterError(f"cannot simulate a stationary platoon: {ss.stability.message}")
    return pg, ss


def _check_count(name: str, value: object, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise rc.InvalidParameterError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _check_seed(seed: object) -> int | None:
    if seed is None:
        return None
    return _check_count("seed", seed, 0)


def simulate_distances(graph: object, *, tau: float = 0.01, beta: float = 1 / 3, g: float = 1.0,
                       dt: float | None = None, steps: int, paths: int = 1, seed: int | None = 0,
                       record_every: int = 1) -> np.ndarray:
    """Raw Euler--Maruyama trajectories of the distance deviations, from the equilibrium.

    Parameters
    ----------
    graph : graph-like
        Any connected graph (stability is *not* required: transients can be studied).
    tau, beta, g : float
        Platoon parameters.
    dt : float, optional
        ``tau / k``; default ``tau``.
    steps : int
        Number of time steps.
    paths : int, default 1
    seed : int or None, default 0
        Seed of ``np.random.default_rng``. The normal of step ``i``, vehicle ``j``,
        path ``p`` is the ``((i n) + j) paths + p``-th draw of that generator.
    record_every : int, default 1
        Keep every ``record_every``-th step.

    Returns
    -------
    ndarray, shape (steps // record_every, paths, n-1)
        ``d_j(t) - d`` at ``t = dt * record_every * (1, 2, ...)``.

    Examples
    --------
    >>> x = simulate_distances("path:3", steps=10, paths=2, seed=1)
    >>> x.shape
    (10, 2, 2)
    """
    tau, beta, g = check_platoon(tau=tau, beta=beta, g=g)
    k = steps_per_delay(tau, tau if dt is None else dt)
    steps = _check_count("steps", steps, 1)
    paths = _check_count("paths", paths, 1)
    record_every = _check_count("record_every", record_every, 1)
    pg = rc.as_graph(graph)
    kern = _Euler(_laplacian(pg), k=k, h=tau / k, beta=beta, g=g, paths=paths,
                  rng=np.random.default_rng(_check_seed(seed)))
    out = np.empty((steps // record_every, paths, pg.n - 1))
    r = 0
    for i, _ in enumerate(kern.steps(steps), start=1):
        if i % record_every == 0:
            out[r] = (kern.e[1:] - kern.e[:-1]).T
            r += 1
    return out

