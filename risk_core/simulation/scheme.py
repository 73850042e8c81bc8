"""The time-stepping kernels and raw distance trajectories.

Two schemes, both exact for a delay that is a whole number ``k`` of steps ``h = tau / k``:

* **Euler--Maruyama on the whole network** (:class:`_Euler`), the check that does not rely on the
  decoupling of the modes. With ``e = x - y`` and ``w = v + beta e``::

      e[n+1] = e[n] + h v[n]
      v[n+1] = v[n] - h L w[n-k] + g sqrt(h) N(0, I)

  Stable only for ``h`` small against the stiff modes: near the stability boundary the oscillatory
  mode at frequency ``omega ~ a*/tau`` has a decay rate ``r`` far below ``omega**2 h / 2``, Euler's
  spurious growth, so it needs ``k`` in the thousands.
* **Modal** (:class:`_Modal`): with ``L = Q Lambda Q^T`` the modal coordinates ``z = Q^T e`` obey
  independent scalar delay equations ``z'' = -lambda z'(t-tau) - beta lambda z(t-tau) + g xi_k``
  (``Q^T g dW`` is again a standard Brownian motion per mode), each stepped with its own ``h``.
  Over ``[t_n, t_{n+1}]`` the undelayed part is a double integrator, integrated exactly::

      v[n+1] = v[n] - lambda int v(s - tau) ds - beta lambda I + g dW
      z[n+1] = z[n] + h v[n] - lambda int (t_{n+1} - s) v(s - tau) ds - beta lambda K + g dZ

  with ``int v(s - tau) ds = z_b - z_a`` exactly (``a = n-k``, ``b = n-k+1``), ``int (t_{n+1}-s) v(s-tau) ds
  = I - h z_a`` by parts, and only ``I = int_a^b z``, ``K = int_a^b (t_b - s) z(s) ds`` of the smooth
  ``z`` approximated by the cubic Hermite interpolant through ``(z_a, v_a, z_b, v_b)``:
  ``I = h (z_a + z_b)/2 + h**2 (v_a - v_b)/12``, ``K = h**2 (7 z_a + 3 z_b)/20 + h**3 (v_a/20 - v_b/30)``.
  The noise ``(dZ, dW) = (int (t_{n+1}-s) dW, int dW)`` is drawn exactly (two normals per step,
  covariance ``[[h**3/3, h**2/2], [h**2/2, h]]``); the chain is then fourth order in ``h`` and stays
  stable at ``h = tau`` up to the boundary. Modes far from the boundary may draw one normal and take
  ``dZ = h dW / 2`` (its conditional mean given ``dW``; second order), where the exact bias allows it.
  :mod:`~risk_core.simulation.euler_bias` computes the stationary variance of either chain exactly.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

import risk_core as rc
from risk_core._validation import check_choice, check_platoon
from risk_core._validation import check_count as _check_count
from risk_core._validation import check_seed as _check_seed
from risk_core.simulation.constants import _DENSE_MAX_N, _NOISE_ELEMENTS, MEMORY_LIMIT, METHODS
from risk_core.simulation.euler_bias import modal_coefficients, steps_per_delay

__all__ = ["simulate_distances"]


class _Euler:
    """Euler--Maruyama integrator of the whole network for a block of paths, stepping in place."""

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
        self.slot = 0
        self.noise = np.empty((0, n, paths))
        self.next = 0

    def advance(self, count: int = 1) -> None:
        """Advance ``count`` steps (state in ``self.e``, ``self.v``)."""
        e, v, w, tmp, ring, h, beta, k = self.e, self.v, self.w, self.tmp, self.ring, self.h, self.beta, self.k
        for _ in range(count):
            if self.next == len(self.noise):  # the normals of step i, vehicle j, path p in C order
                self.noise = self.rng.standard_normal((self.block,) + e.shape)
                self.noise *= self.scale
                self.next = 0
            np.multiply(e, beta, out=w)
            w += v  # w[n] = v[n] + beta e[n]
            np.multiply(v, h, out=tmp)
            e += tmp  # e[n+1] = e[n] + h v[n]
            np.multiply(ring[self.slot], h, out=tmp)
            v -= tmp  # - h L w[n-k]
            v += self.noise[self.next]
            self.next += 1
            if self.dense:
                np.matmul(self.lap, w, out=ring[self.slot])
            else:
                ring[self.slot] = self.lap @ w
            self.slot = self.slot + 1 if self.slot + 1 < k else 0

    def burn(self, steps: int) -> None:
        """Discard ``steps`` steps from the zero start."""
        self.advance(steps)

    def distances(self, out: np.ndarray) -> None:
        """``d_j - d`` of every path into ``out`` (shape (n-1, paths))."""
        np.subtract(self.e[1:], self.e[:-1], out=out)


class _ModeGroup:
    """The modal scheme for modes sharing one step ``h = tau / k``: a ring of ``(z, v)`` over one delay."""

    def __init__(self, lam: np.ndarray, *, k: int, h: float, beta: float, g: float, paths: int,
                 rng: np.random.Generator, normals: int = 2) -> None:
        shape = (lam.size, 2, paths)  # [:, 0] = z, [:, 1] = v
        self.k, self.h, self.rng, self.normals = k, h, rng, normals
        cza, cva, czb, cvb, dza, dva, dzb, dvb = (np.broadcast_to(c, lam.shape) for c in
                                                  modal_coefficients(lam, h=h, beta=beta))
        self.ma = np.stack([np.stack([dza, dva], -1), np.stack([cza, cva], -1)], 1)  # (modes, 2, 2) on (z_a, v_a)
        self.mb = np.stack([np.stack([dzb, dvb], -1), np.stack([czb, cvb], -1)], 1)
        self.ring = [np.zeros(shape) for _ in range(k + 1)]  # states at n, n-1, ..., n-k (zero history)
        self.new, self.tmp = np.zeros(shape), np.empty(shape)
        self.cur = 0
        self.sv = g * math.sqrt(h)
        self.sz = g * h**1.5 / (2 * math.sqrt(3))
        self.block = max(1, _NOISE_ELEMENTS // (16 * lam.size * paths))  # a few steps: the scaling stays in cache
        self.noise = np.empty((0,) + shape)
        self.next = 0

    @property
    def z(self) -> np.ndarray:
        """Current modal positions, shape (modes, paths)."""
        return self.ring[self.cur][:, 0]

    def _draw(self) -> None:
        # Two normals: step i uses the i-th (modes, 2, paths) block of the stream, (xi_Z, xi_W) per mode,
        # dW = g sqrt(h) xi_W and dZ = h dW / 2 + g h**1.5 xi_Z / (2 sqrt 3). One normal: the i-th
        # (modes, paths) block is xi_W and dZ = h dW / 2, its conditional mean (the chain accounts for it).
        m, _, paths = self.new.shape
        if self.normals == 2:
            nz = self.rng.standard_normal((self.block, m, 2, paths))
            nz[:, :, 1] *= self.sv
            nz[:, :, 0] *= self.sz
        else:
            nz = np.zeros((self.block, m, 2, paths))
            nz[:, :, 1] = self.rng.standard_normal((self.block, m, paths))
            nz[:, :, 1] *= self.sv
        nz[:, :, 0] += (self.h / 2) * nz[:, :, 1]
        self.noise, self.next = nz, 0

    def advance(self, count: int = 1) -> None:
        """Advance ``count`` steps of ``h``."""
        ring, tmp, h, k1 = self.ring, self.tmp, self.h, self.k + 1
        for _ in range(count):
            if self.next == len(self.noise):
                self._draw()
            c = self.cur
            a = c + 1 if c + 1 < k1 else 0  # slot of n-k, overwritten by n+1
            b = a + 1 if a + 1 < k1 else 0  # slot of n-k+1
            new = self.new
            np.matmul(self.ma, ring[a], out=new)
            np.matmul(self.mb, ring[b], out=tmp)
            new += tmp
            new += ring[c]  # (z, v) + (h v, 0): the exact double integrator
            new[:, 0] += h * ring[c][:, 1]
            new += self.noise[self.next]
            self.next += 1
            ring[a], self.new = new, ring[a]  # swap buffers: the old n-k state is no longer needed
            self.cur = a


def mode_groups(ks: np.ndarray, normals: np.ndarray) -> list[np.ndarray]:
    """Indices of the modes sharing a step and a noise, by increasing step then normals."""
    keys = sorted(set(zip(ks.tolist(), normals.tolist())))
    return [np.flatnonzero((ks == k) & (normals == m)) for k, m in keys]


class _Modal:
    """The modal scheme for all modes: groups of modes with their own steps, on a common output grid."""

    def __init__(self, lam: np.ndarray, e_modes: np.ndarray, ks: np.ndarray, normals: np.ndarray, *, tau: float,
                 k_out: int, beta: float, g: float, paths: int, rng: np.random.Generator) -> None:
        self.groups, self.maps, self.sub = [], [], []
        for idx in mode_groups(ks, normals):
            k = int(ks[idx[0]])
            self.groups.append(_ModeGroup(lam[idx], k=k, h=tau / k, beta=beta, g=g, paths=paths, rng=rng,
                                          normals=int(normals[idx[0]])))
            self.maps.append(np.ascontiguousarray(e_modes[:, idx]))
            self.sub.append(k // k_out)
        self.tmp = np.empty((e_modes.shape[0], paths))

    def advance(self, count: int = 1) -> None:
        """Advance ``count`` output steps (each group sub-stepped)."""
        for _ in range(count):
            for grp, sub in zip(self.groups, self.sub):
                grp.advance(sub)

    def distances(self, out: np.ndarray) -> None:
        """``d_j - d = sum_k (e_j^T q_k) z_k`` of every path into ``out`` (shape (n-1, paths))."""
        np.matmul(self.maps[0], self.groups[0].z, out=out)
        for m, grp in zip(self.maps[1:], self.groups[1:]):
            np.matmul(m, grp.z, out=self.tmp)
            out += self.tmp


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


def check_memory(need: float, what: str, advice: str) -> None:
    """Refuse a request whose working memory ``need`` (bytes) exceeds ``MEMORY_LIMIT``, naming both."""
    if need > MEMORY_LIMIT:
        raise rc.InvalidParameterError(
            f"{what} needs about {_size(need)}, above the memory limit of {_size(MEMORY_LIMIT)}; {advice}")


def _size(nbytes: float) -> str:
    if nbytes > 1e300:  # paths = 10**400: an int too large for a float division
        return "more than 1e300 bytes"
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if nbytes >= scale:
            return f"{nbytes / scale:.3g} {unit}"
    return f"{nbytes / 1024:.3g} KiB"


def _check_method(method: object) -> str:
    return check_choice("method", method, METHODS)


def simulate_distances(graph: object, *, tau: float = 0.01, beta: float = 1 / 3, g: float = 1.0,
                       dt: float | None = None, steps: int, paths: int = 1, seed: int | None = 0,
                       record_every: int = 1, method: str = "euler") -> np.ndarray:
    """Raw trajectories of the distance deviations, from the equilibrium (zero state and history).

    Parameters
    ----------
    graph : graph-like
        Any graph (stability is *not* required: transients can be studied).
    tau, beta, g : float
        Platoon parameters.
    dt : float, optional
        ``tau / k``; default ``tau``. The modal scheme uses it for every mode.
    steps : int
        Number of time steps.
    paths : int, default 1
    seed : int or None, default 0
        Seed of ``np.random.default_rng``. Euler: the normal of step ``i``, vehicle ``j``, path ``p`` is
        the ``((i n) + j) paths + p``-th draw of that generator. Modal: step ``i`` uses the ``i``-th
        ``(n-1, 2, paths)`` block of draws (``xi_Z``, ``xi_W`` per mode 2..n, ascending eigenvalues).
    record_every : int, default 1
        Keep every ``record_every``-th step.
    method : {"euler", "modal"}, default "euler"
        Full-network Euler--Maruyama, or the modal scheme of :mod:`risk_core.simulation.scheme`.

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
    method = _check_method(method)
    k = steps_per_delay(tau, tau if dt is None else dt)
    steps = _check_count("steps", steps, 1)
    paths = _check_count("paths", paths, 1)
    record_every = _check_count("record_every", record_every, 1)
    pg = rc.as_graph(graph)
    n = pg.n
    rows = steps // record_every
    check_memory(8.0 * (rows * paths * (n - 1) + (2 * k + 6) * n * paths), f"{rows} records x {paths} paths x "
                 f"{n - 1} pairs with a history of {k} steps", "record fewer steps or paths, or use a coarser dt")
    rng = np.random.default_rng(_check_seed(seed))
    if method == "euler":
        kern = _Euler(_laplacian(pg), k=k, h=tau / k, beta=beta, g=g, paths=paths, rng=rng)
    else:
        ss = rc.steady_state(pg, tau=tau, beta=beta, g=g, method="dense")  # the modal scheme needs every mode
        lam = ss.eigenvalues[1:]
        kern = _Modal(lam, ss._modes[:, 1:], np.full(lam.size, k), np.full(lam.size, 2), tau=tau, k_out=k, beta=beta,
                      g=g, paths=paths, rng=rng)
    out = np.empty((rows, paths, n - 1))
    diff = np.empty((n - 1, paths))
    for r in range(rows):
        kern.advance(record_every)
        kern.distances(diff)
        out[r] = diff.T
    return out
