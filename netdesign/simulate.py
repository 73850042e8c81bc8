"""Monte Carlo simulation of the delayed stochastic platoon (eq. dyn_platoon).

The closed loop ``dx = v dt``, ``dv = -L v(t-tau) dt - beta L (x(t-tau) - y) dt + g dxi``
is integrated with the Euler--Maruyama scheme on a grid ``dt = tau / k`` (k a
positive integer, so the delay is exactly ``k`` steps), vectorised over
independent paths. With ``e = x - y`` and ``w = v + beta e`` one step reads::

    e[n+1] = e[n] + dt v[n]
    v[n+1] = v[n] - dt L w[n-k] + g sqrt(dt) N(0, I)

``L w`` is kept in a ring buffer of the last ``k`` steps, so a step costs one
product with ``L`` (dense or sparse, whichever is faster for the graph). Paths
start at the equilibrium with an equilibrium history on ``[-tau, 0]``
(``e = v = 0``) and are measured after a burn-in of several time constants of
the slowest closed-loop mode.

The scheme is linear and commutes with the eigenvectors of ``L``, so the exact
stationary variance of the *discrete* chain follows mode by mode from a
discrete Lyapunov equation (:func:`euler_stationary_sigma`); comparing it with
:func:`risk_core.steady_state` gives the discretisation bias of the stationary
sigma without any sampling. For the paper's case study and ``dt = tau`` it is
below 0.2 %.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from scipy.special import lambertw, ndtr
from scipy.stats import t as student_t

import risk_core as rc
from risk_core._validation import check_array, check_platoon, check_positive

__all__ = [
    "DEFAULT_HORIZON",
    "DEFAULT_PATHS",
    "PairSimulation",
    "SimulationResult",
    "TailProbability",
    "euler_stationary_sigma",
    "rightmost_roots",
    "simulate",
    "simulate_distances",
    "steps_per_delay",
]

DEFAULT_PATHS = 2000
"""Independent paths of :func:`simulate` (each contributes one batch mean)."""
DEFAULT_HORIZON = 100.0
"""Measured time per path after the burn-in, in the time unit of ``tau``."""
BIAS_TOL = 2.5e-3
"""Largest relative Euler bias of a stationary sigma accepted when ``dt`` is chosen automatically."""
BURN_IN_TIME_CONSTANTS = 7.0
"""Burn-in as a multiple of the slowest time constant ``1 / r``: the covariance converges like ``exp(-2 r t)``."""
MIN_UNITS = 20
"""Fewest independent units (paths, or batches of few paths) behind a confidence interval."""
RISK_GROUPS = 20
"""Groups of paths whose sample VaR/CVaR/EVaR give the spread behind the risk intervals."""
_MAX_RECORDED = 20_000_000  # stored distance samples (floats), about 160 MB
_CHUNK_ELEMENTS = 1 << 16  # vehicles x paths integrated together
_NOISE_ELEMENTS = 1 << 20  # pre-drawn normals per block
_DENSE_MAX_N = 200


# --------------------------------------------------------------------------- roots


def rightmost_roots(eigenvalues: np.ndarray, *, tau: float, beta: float) -> np.ndarray:
    r"""Rightmost root of the characteristic equation of each closed-loop mode.

    Parameters
    ----------
    eigenvalues : array_like, shape (m,)
        Positive Laplacian eigenvalues ``lambda_k``.
    tau, beta : float
        Delay and position gain.

    Returns
    -------
    ndarray of complex, shape (m,)
        For each ``lambda``, the root ``s`` of
        ``s**2 + lambda s exp(-s tau) + beta lambda exp(-s tau) = 0`` with the
        largest real part (``Im s >= 0``). Its real part is the decay rate of the
        mode's impulse response; ``-1 / Re s`` is the mode's time constant.

    Notes
    -----
    In delay units ``u = s tau``, ``s1 = lambda tau``, ``s2 = beta tau`` the
    equation is ``F(u) = u**2 + s1 (u + s2) exp(-u) = 0``. Dropping the small
    term ``s1 s2 exp(-u)`` leaves ``u (u exp(u) + s1) = 0``: the roots are close
    to ``u = 0`` (which moves to about ``-s2``, the slow position mode) and to the
    Lambert-W branches ``u = W_k(-s1)``, whose real parts decrease with ``|k|``.
    Newton's method on ``F`` is started from ``-s2``, the two delay-free roots
    ``u**2 + s1 u + s1 s2 = 0`` and ``W_k(-s1)`` for ``k = -2..2`` (iterating on
    ``s = u / tau``, which stays well scaled as ``tau -> 0``); the root with the largest
    real part among those with a relative residual below 1e-9 is returned. The tests check
    it against the spectral radius of the time-stepping matrix for a fine grid.

    Examples
    --------
    >>> import numpy as np
    >>> s = rightmost_roots(np.array([2.0]), tau=1e-6, beta=1/3)
    >>> round(float(s[0].real), 3)  # delay-free root (-2 + sqrt(4 - 8/3)) / 2
    -0.423
    """
    tau = check_positive("tau", tau)
    beta = check_positive("beta", beta)
    lam = check_array("eigenvalues", eigenvalues, ndim=1)
    if np.any(lam <= 0):
        raise rc.InvalidParameterError("eigenvalues must be positive (drop the zero mode of a connected graph)")
    s1 = lam * tau
    s2 = beta * tau
    disc = np.sqrt((s1 * s1 - 4 * s1 * s2).astype(complex))
    starts = [np.full(s1.shape, -s2, dtype=complex), (-s1 + disc) / 2, (-s1 - disc) / 2]
    starts += [lambertw(-s1, k) for k in (0, -1, 1, -2, 2)]
    # Newton in physical units s = u / tau, where the equation stays well scaled as tau -> 0.
    best = np.full(s1.shape, -np.inf + 0j)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        best = _newton_best(starts, lam, tau, beta, best)
    return best.real + 1j * np.abs(best.imag)


def _newton_best(starts: list[np.ndarray], lam: np.ndarray, tau: float, beta: float, best: np.ndarray) -> np.ndarray:
    """Newton from every start; keep, per eigenvalue, the converged root with the largest real part."""
    for u in starts:
        s = np.asarray(u, dtype=complex) / tau
        for _ in range(80):
            ex = np.exp(-s * tau)
            g_s = s * s + lam * (s + beta) * ex
            dg = 2 * s + lam * ex - tau * lam * (s + beta) * ex
            step = g_s / dg
            s = s - step
            if np.all(np.abs(step) <= 1e-14 * np.maximum(np.abs(s), 1e-300)):
                break
        ex = np.exp(-s * tau)
        scale = np.abs(s) ** 2 + lam * np.abs(s + beta) * np.abs(ex)
        resid = np.abs(s * s + lam * (s + beta) * ex)
        ok = np.isfinite(s) & (resid <= 1e-9 * scale)
        better = ok & (s.real > best.real + 1e-12 * np.abs(s))
        best = np.where(better, s, best)
    return best


# --------------------------------------------------------------------------- discretisation


def steps_per_delay(tau: float, dt: float) -> int:
    """The integer ``k = tau / dt``; raises unless ``dt`` divides ``tau`` (relative tolerance 1e-9).

    Examples
    --------
    >>> steps_per_delay(0.01, 0.0025)
    4
    """
    tau = check_positive("tau", tau)
    dt = check_positive("dt", dt)
    ratio = tau / dt
    k = round(ratio)
    if k < 1 or abs(ratio - k) > 1e-9 * ratio:
        hint = tau / max(1, math.ceil(ratio - 1e-9))
        raise rc.InvalidParameterError(
            f"dt must be tau/k for a positive integer k so the delay is a whole number of steps; got dt={dt!r}, "
            f"tau={tau!r} (tau/dt = {ratio:.10g}); try dt={hint:.10g}")
    return int(k)


def _mode_chain(lam: float, *, h: float, k: int, beta: float, g: float) -> tuple[np.ndarray, np.ndarray]:
    """Transition matrix and noise covariance of the Euler chain of one mode.

    State ``(z[n], v[n], w[n-1], ..., w[n-k])`` with ``w = v + beta z``.
    """
    m = k + 2
    a = np.zeros((m, m))
    w_now = np.zeros(m)
    w_now[:2] = beta, 1.0
    a[0, 0], a[0, 1] = 1.0, h  # z + h v
    a[1, 1] = 1.0
    a[1, 1 + k] = -h * lam  # - h lam w[n-k]
    a[2] = w_now
    for j in range(3, m):  # shift the history
        a[j, j - 1] = 1.0
    q = np.zeros((m, m))
    q[1, 1] = g * g * h
    return a, q


def _mode_variances(lam: np.ndarray, *, h: float, k: int, beta: float, g: float) -> tuple[np.ndarray, np.ndarray]:
    """Stationary ``Var z`` of the Euler chain of each mode and the chain's spectral radius."""
    uniq, inverse = np.unique(np.round(lam, 12), return_inverse=True)
    var = np.empty(uniq.size)
    rho = np.empty(uniq.size)
    for i, lv in enumerate(uniq):
        a, q = _mode_chain(float(lv), h=h, k=k, beta=beta, g=g)
        rho[i] = float(np.max(np.abs(np.linalg.eigvals(a))))
        var[i] = scipy.linalg.solve_discrete_lyapunov(a, q)[0, 0] if rho[i] < 1 else np.inf
    return var[inverse], rho[inverse]


def euler_stationary_sigma(graph: object, *, tau: float = 0.01, beta: float = 1 / 3, g: float = 1.0,
                           dt: float | None = None) -> np.ndarray:
    """Stationary standard deviation of each distance under the Euler--Maruyama chain.

    Parameters
    ----------
    graph : graph-like
        Anything :func:`risk_core.as_graph` accepts; must be connected.
    tau, beta, g : float
        Platoon parameters.
    dt : float, optional
        Time step, ``tau / k``; default ``tau``.

    Returns
    -------
    ndarray, shape (n-1,)
        ``sqrt(sum_k (e_j^T q_k)**2 V_k)``, ``V_k`` the stationary variance of the
        discrete chain of mode k (discrete Lyapunov equation); ``inf`` if the
        chain is unstable. Tends to :func:`risk_core.steady_state`'s sigma as
        ``dt -> 0``, with an error of order ``dt``.

    Examples
    --------
    >>> import risk_core as rc
    >>> s = euler_stationary_sigma("pcycle:11:4", dt=0.01)
    >>> bool(abs(s / rc.steady_state("pcycle:11:4").sigma - 1).max() < 2e-3)
    True
    """
    tau, beta, g = check_platoon(tau=tau, beta=beta, g=g)
    k = steps_per_delay(tau, tau if dt is None else dt)
    ss = rc.steady_state(graph, tau=tau, beta=beta, g=g)
    if ss.n_components != 1:
        raise rc.InvalidParameterError(f"graph must be connected, it has {ss.n_components} components")
    var, _ = _mode_variances(ss.eigenvalues[1:], h=tau / k, k=k, beta=beta, g=g)
    e = ss._modes[:, 1:]
    with np.errstate(invalid="ignore"):
        return np.sqrt((e * e) @ var)


def _choose_k(lam: np.ndarray, modes: np.ndarray, sigma: np.ndarray, *, tau: float, beta: float, g: float,
              dt: float | None) -> tuple[int, np.ndarray]:
    """Steps per delay (given, or the smallest power of 2 with bias <= BIAS_TOL) and the chain's sigma."""
    e2 = modes * modes
    candidates = [steps_per_delay(tau, dt)] if dt is not None else [2**i for i in range(8)]
    for k in candidates:
        var, rho = _mode_variances(lam, h=tau / k, k=k, beta=beta, g=g)
        if np.any(rho >= 1):
            if dt is not None:
                raise rc.InvalidParameterError(
                    f"the Euler scheme with dt={dt!r} is unstable for this network (spectral radius "
                    f"{rho.max():.8g} >= 1) although the platoon is stable; use a smaller dt, "
                    f"e.g. dt={tau / (2 * k):.6g}")
            continue
        s = np.sqrt(e2 @ var)
        if dt is not None or np.max(np.abs(s / sigma - 1)) <= BIAS_TOL:
            return k, s
    raise rc.InvalidParameterError(
        f"no dt = tau/k with k <= {candidates[-1]} keeps the Euler bias of sigma below {BIAS_TOL:g}; "
        "the network is too close to the stability boundary: give dt explicitly")


# --------------------------------------------------------------------------- kernel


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


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class TailProbability:
    """``P(d_j <= x)``: Monte Carlo, exact Gaussian, and the Chernoff certificate.

    Attributes
    ----------
    label : str
        Where ``x`` comes from: ``"d/c"`` (the edge of the safe set W_0) or
        ``"t_var"``, ``"t_cvar"``, ``"t_evar"`` (the exact thresholds of the measures).
    x : float
        The distance.
    p_mc : float
        Fraction of recorded samples with ``d_j <= x``.
    p_ci : tuple of float
        95 % interval across independent units.
    p_gauss : float
        ``Phi((x - d) / sigma_exact)``.
    chernoff : float
        ``exp(-(d - x)**2 / (2 sigma_exact**2))`` (:func:`risk_core.chernoff_bound`).
    """

    label: str
    x: float
    p_mc: float
    p_ci: tuple[float, float]
    p_gauss: float
    chernoff: float


@dataclass(frozen=True)
class PairSimulation:
    """Monte Carlo statistics of one pair j (1-based), next to the exact values.

    Attributes
    ----------
    pair : int
    sigma_mc : float
        Sample standard deviation (every step after burn-in, all paths).
    sigma_ci : tuple of float
        95 % confidence interval of sigma from independent units (Student t on the
        per-unit second moments, mapped through the square root).
    sigma_exact : float
        :func:`risk_core.steady_state`'s sigma (the continuous-time law).
    sigma_scheme : float
        Exact stationary sigma of the Euler chain (:func:`euler_stationary_sigma`).
    mean_mc : float
        Sample mean of the distance (``d`` in theory).
    mean_ci : tuple of float
    var_mc, cvar_mc, evar_mc : float
        Sample risks (:func:`risk_core.sample_risk`) of the recorded distances.
    var_ci, cvar_ci, evar_ci : tuple of float
        95 % intervals from the spread of the risks of groups of paths.
    var_exact, cvar_exact, evar_exact : float
        Gaussian risks at ``sigma_exact``.
    tail : tuple of TailProbability
    """

    pair: int
    sigma_mc: float
    sigma_ci: tuple[float, float]
    sigma_exact: float
    sigma_scheme: float
    mean_mc: float
    mean_ci: tuple[float, float]
    var_mc: float
    var_ci: tuple[float, float]
    cvar_mc: float
    cvar_ci: tuple[float, float]
    evar_mc: float
    evar_ci: tuple[float, float]
    var_exact: float
    cvar_exact: float
    evar_exact: float
    tail: tuple[TailProbability, ...]

    @property
    def sigma_rel_error(self) -> float:
        """``sigma_mc / sigma_exact - 1``."""
        return self.sigma_mc / self.sigma_exact - 1.0

    def to_dict(self) -> dict:
        """JSON-ready dict (the entries of ``netdesign simulate --json``'s ``pairs``)."""
        out = asdict(self)
        out["tail"] = [asdict(t) for t in self.tail]
        out["sigma_rel_error"] = self.sigma_rel_error
        return rc.json_ready(out)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Outcome of :func:`simulate`.

    Attributes
    ----------
    parameters : PlatoonParameters
    n : int
        Vehicles.
    paths, batches_per_path : int
        Independent paths, and batches each path's measured window is cut into
        (1 unless there are fewer than ``MIN_UNITS`` paths).
    horizon, burn_in, dt : float
        Measured time per path, discarded time per path, time step.
    steps_per_delay : int
        ``k = tau / dt``.
    sample_interval : float
        Time between the recorded samples behind the risks and tail probabilities.
    samples_per_pair : int
        Recorded samples per pair (all paths).
    slowest_root : complex
        Rightmost characteristic root over the modes k >= 2 (:func:`rightmost_roots`).
    time_constant : float
        ``-1 / Re(slowest_root)``.
    seed : int or None
    elapsed : float
        Wall-clock seconds of the integration and the statistics.
    vehicle_steps_per_second : float
        ``n * paths * (burn-in + horizon steps) / integration seconds``.
    pairs : tuple of PairSimulation
    notes : tuple of str
        Caveats (e.g. batches shorter than ten time constants).
    samples : ndarray or None
        With ``return_samples=True``: the recorded distances ``d_j``, shape
        ``(samples_per_pair, n-1)``, grouped by unit (path, batch). Not in :meth:`to_dict`.
    """

    parameters: rc.PlatoonParameters
    n: int
    paths: int
    batches_per_path: int
    horizon: float
    burn_in: float
    dt: float
    steps_per_delay: int
    sample_interval: float
    samples_per_pair: int
    slowest_root: complex
    time_constant: float
    seed: int | None
    elapsed: float
    vehicle_steps_per_second: float
    pairs: tuple[PairSimulation, ...]
    notes: tuple[str, ...] = ()
    samples: np.ndarray | None = None

    @property
    def max_rel_error(self) -> float:
        """``max_j |sigma_mc / sigma_exact - 1|``."""
        return max(abs(p.sigma_rel_error) for p in self.pairs)

    def to_dict(self) -> dict:
        """JSON-ready dict with the keys of ``netdesign simulate --json``."""
        return rc.json_ready({
            "parameters": asdict(self.parameters),
            "n": self.n,
            "settings": {"paths": self.paths, "batches_per_path": self.batches_per_path, "horizon": self.horizon,
                         "burn_in": self.burn_in, "dt": self.dt, "steps_per_delay": self.steps_per_delay,
                         "sample_interval": self.sample_interval, "seed": self.seed},
            "slowest_root": [self.slowest_root.real, self.slowest_root.imag],
            "time_constant": self.time_constant,
            "samples_per_pair": self.samples_per_pair,
            "elapsed_s": self.elapsed,
            "vehicle_steps_per_second": self.vehicle_steps_per_second,
            "max_rel_error": self.max_rel_error,
            "pairs": [p.to_dict() for p in self.pairs],
            "notes": list(self.notes),
        })


# --------------------------------------------------------------------------- driver


class _Progress:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal."""

    def __init__(self, total: int, enabled: bool | None) -> None:
        self.total = max(1, total)
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.start = time.perf_counter()
        self.last = 0.0

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.last < 0.2 and done < self.total:
            return
        self.last = now
        frac = done / self.total
        eta = (now - self.start) * (1 - frac) / frac if frac > 0 else float("nan")
        bar = "=" * int(30 * frac)
        sys.stderr.write(f"\rsimulate [{bar:<30}] {100 * frac:5.1f}%  ETA {eta:5.0f} s")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _interval(units: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and 95 % Student-t interval of independent unit values along ``axis``."""
    u = units.shape[axis]
    mean = units.mean(axis=axis)
    half = student_t.ppf(0.975, u - 1) * units.std(axis=axis, ddof=1) / math.sqrt(u)
    return mean, mean - half, mean + half


def simulate(graph: object, params: rc.PlatoonParameters | None = None, *, paths: int = DEFAULT_PATHS,
             horizon: float = DEFAULT_HORIZON, dt: float | None = None, seed: int | None = 0,
             burn_in: float | None = None, sample_interval: float | None = None,
             thresholds: tuple[float, ...] | None = None, progress: bool | None = None,
             return_samples: bool = False) -> SimulationResult:
    """Monte Carlo estimate of the stationary distance statistics and risks.

    Parameters
    ----------
    graph : graph-like
        Anything :func:`risk_core.as_graph` accepts; the platoon must be stable.
    params : PlatoonParameters, optional
        Defaults to the paper's case study.
    paths : int, default DEFAULT_PATHS
        Independent paths, integrated together.
    horizon : float, default DEFAULT_HORIZON
        Measured time per path after the burn-in.
    dt : float, optional
        Time step ``tau / k``. Default: the largest of ``tau, tau/2, tau/4, ...``
        whose Euler bias of every stationary sigma is below ``BIAS_TOL``
        (computed exactly by :func:`euler_stationary_sigma`); ``tau`` for the case study.
    seed : int or None, default 0
        Seed of the random streams (``np.random.SeedSequence(seed).spawn``, one per
        block of paths), so a run is reproducible.
    burn_in : float, optional
        Discarded time per path. Default ``BURN_IN_TIME_CONSTANTS`` slowest time constants.
    sample_interval : float, optional
        Time between recorded samples for the risks and tail probabilities.
        Default: a quarter of the slowest time constant (coarser if the record
        would exceed about 20 million numbers).
    thresholds : tuple of float, optional
        Distances ``x`` at which to report ``P(d_j <= x)``. Default: ``d/c`` and
        each pair's exact VaR, CVaR and EVaR thresholds.
    progress : bool, optional
        Draw a progress bar on stderr; default: only when stderr is a terminal.
    return_samples : bool, default False
        Keep the recorded distances in ``SimulationResult.samples``.

    Returns
    -------
    SimulationResult

    Raises
    ------
    InvalidParameterError
        Unstable or disconnected network, ``dt`` not dividing ``tau``, bad counts.

    Notes
    -----
    sigma uses every step of the measured window. Its interval treats the
    paths (or, with fewer than ``MIN_UNITS`` paths, contiguous batches of each
    path) as independent units: with ``m_u`` and ``M_u`` a unit's time averages of
    ``d_j - d`` and ``(d_j - d)**2``, ``m`` their grand mean and ``s_m**2`` the sample
    variance of the ``m_u`` over the ``U`` units, ``sigma**2`` is the mean of
    ``y_u = M_u - 2 m m_u + m**2 + s_m**2 / U`` (the last term removes the bias
    ``-Var(m)`` of centring on an estimated mean, which is not small: the distances
    have long correlation times). Its 95 % interval is Student's on the ``y_u``;
    square roots of the endpoints bound sigma. Autocorrelation within a path
    therefore never enters the interval.

    References
    ----------
    Paper, eq. (dyn_platoon); P. E. Kloeden and E. Platen, *Numerical Solution of
    Stochastic Differential Equations*, Springer 1992 (Euler--Maruyama); C. T. H.
    Baker and E. Buckwar, LMS J. Comput. Math. 3 (2000) (delay SDEs).

    Examples
    --------
    >>> r = simulate("complete:2", paths=40, horizon=20.0, seed=1)
    >>> bool(r.pairs[0].sigma_ci[0] < r.pairs[0].sigma_exact < r.pairs[0].sigma_ci[1])
    True
    """
    p = params or rc.PlatoonParameters()
    t_start = time.perf_counter()
    paths = _check_count("paths", paths, 1)
    horizon = check_positive("horizon", horizon)
    seed = _check_seed(seed)
    pg, ss = _connected_stable(graph, tau=p.tau, beta=p.beta, g=p.g)
    n = pg.n
    lam = ss.eigenvalues[1:]
    modes = ss._modes[:, 1:]
    k, sigma_scheme = _choose_k(lam, modes, ss.sigma, tau=p.tau, beta=p.beta, g=p.g, dt=dt)
    h = p.tau / k
    roots = rightmost_roots(lam, tau=p.tau, beta=p.beta)
    slowest = complex(roots[np.argmax(roots.real)])
    if not (np.all(np.isfinite(roots)) and slowest.real < 0):
        raise rc.NetdesignError(f"could not locate the rightmost characteristic roots (got {slowest}); "
                                "give burn_in explicitly")
    t_const = -1.0 / slowest.real
    burn = BURN_IN_TIME_CONSTANTS * t_const if burn_in is None else rc._validation.check_nonnegative("burn_in", burn_in)
    burn_steps = math.ceil(burn / h - 1e-9)
    batches = 1 if paths >= MIN_UNITS else math.ceil(MIN_UNITS / paths)
    batch_steps = max(2, math.ceil(horizon / h / batches - 1e-9))
    meas_steps = batch_steps * batches
    if sample_interval is None:
        rec_every = max(1, round(t_const / 4 / h))
    else:
        rec_every = max(1, round(check_positive("sample_interval", sample_interval) / h))
    longest = max(1, batch_steps // 2)  # at least two recorded samples per unit
    rec_every = min(rec_every, longest)
    while (meas_steps // rec_every) * paths * (n - 1) > _MAX_RECORDED and rec_every < longest:
        rec_every = min(longest, 2 * rec_every)
    recs_per_batch = batch_steps // rec_every
    notes = []
    if batches > 1 and batch_steps * h < 10 * t_const:
        notes.append(f"batches of {batch_steps * h:.4g} time units are shorter than ten slowest time constants "
                     f"({10 * t_const:.4g}); the confidence intervals may be too narrow: "
                     "use more paths or a longer horizon")

    lap = _laplacian(pg)
    chunk = max(1, min(paths, _CHUNK_ELEMENTS // n))
    starts = list(range(0, paths, chunk))
    streams = np.random.SeedSequence(seed).spawn(len(starts))
    s1 = np.zeros((batches, n - 1, paths))
    s2 = np.zeros((batches, n - 1, paths))
    record = np.empty((batches, recs_per_batch, n - 1, paths))
    bar = _Progress(paths * (burn_steps + meas_steps), progress)
    t_int = time.perf_counter()
    done = 0
    for c0, stream in zip(starts, streams):
        c1 = min(paths, c0 + chunk)
        kern = _Euler(lap, k=k, h=h, beta=p.beta, g=p.g, paths=c1 - c0, rng=np.random.default_rng(stream))
        diff = np.empty((n - 1, c1 - c0))
        sq = np.empty_like(diff)
        for i, _ in enumerate(kern.steps(burn_steps + meas_steps)):
            if i % 256 == 0:
                bar.update(done + (c1 - c0) * i)
            if i < burn_steps:
                continue
            j = i - burn_steps
            b = j // batch_steps
            np.subtract(kern.e[1:], kern.e[:-1], out=diff)
            s1[b, :, c0:c1] += diff
            np.multiply(diff, diff, out=sq)
            s2[b, :, c0:c1] += sq
            jb = j - b * batch_steps + 1
            if jb % rec_every == 0 and jb // rec_every <= recs_per_batch:
                record[b, jb // rec_every - 1, :, c0:c1] = diff
        done += (c1 - c0) * (burn_steps + meas_steps)
    bar.update(done)
    bar.close()
    t_int = time.perf_counter() - t_int

    # sigma and mean from per-unit moments; units = (path, batch).
    m1 = (s1 / batch_steps).transpose(2, 0, 1).reshape(-1, n - 1)
    m2 = (s2 / batch_steps).transpose(2, 0, 1).reshape(-1, n - 1)
    grand = m1.mean(axis=0)
    # E[m^2] = mu^2 + Var(m_u) / U, so adding back var(m_u) / U makes sigma^2 unbiased.
    var_hat, var_lo, var_hi = _interval(m2 - 2 * grand * m1 + grand**2 + m1.var(axis=0, ddof=1) / m1.shape[0])
    mean_hat, mean_lo, mean_hi = _interval(m1)
    sigma_mc = np.sqrt(var_hat)
    # recorded distances: units (path, batch) x samples x pairs
    units = record.transpose(3, 0, 1, 2).reshape(paths * batches, recs_per_batch, n - 1) + p.d
    flat = units.reshape(-1, n - 1)
    n_units = units.shape[0]
    groups = min(RISK_GROUPS, n_units)
    bounds = np.linspace(0, n_units, groups + 1).astype(int)
    risks: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for m in rc.MEASURES:
        t_all = rc.sample_threshold(flat, m, eps=p.eps)
        per_group = np.array([rc.sample_threshold(units[a:b].reshape(-1, n - 1), m, eps=p.eps)
                              for a, b in zip(bounds[:-1], bounds[1:])])
        # Batch-means interval centred on the full-sample threshold: small groups bias the
        # sample EVaR (ln of a mean), but their spread still gives the standard error.
        half = student_t.ppf(0.975, groups - 1) * per_group.std(axis=0, ddof=1) / math.sqrt(groups)
        risks[m] = (rc.risk_from_threshold(t_all, d=p.d, c=p.c),
                    np.asarray(rc.risk_from_threshold(t_all + half, d=p.d, c=p.c)),
                    np.asarray(rc.risk_from_threshold(t_all - half, d=p.d, c=p.c)))
    exact = {m: np.atleast_1d(fn(ss.sigma, d=p.d, c=p.c, eps=p.eps)) for m, fn in
             (("var", rc.var), ("cvar", rc.cvar), ("evar", rc.evar))}
    pairs = []
    for j in range(n - 1):
        sig = float(ss.sigma[j])
        if thresholds is None:
            xs = [("d/c", p.d / p.c)] + [(f"t_{m}", float(rc.threshold(m, sig, d=p.d, eps=p.eps))) for m in rc.MEASURES]
        else:
            xs = [(f"x={x:g}", float(rc._validation.check_real("thresholds", x))) for x in thresholds]
        tails = []
        for label, x in xs:
            frac = (units[:, :, j] <= x).mean(axis=1)
            pm, plo, phi = _interval(frac)
            tails.append(TailProbability(label, x, float(pm), (float(max(plo, 0.0)), float(min(phi, 1.0))),
                                         float(ndtr((x - p.d) / sig)), float(rc.chernoff_bound(x, sig, d=p.d))))
        pairs.append(PairSimulation(
            pair=j + 1, sigma_mc=float(sigma_mc[j]),
            sigma_ci=(float(np.sqrt(max(var_lo[j], 0.0))), float(np.sqrt(var_hi[j]))),
            sigma_exact=sig, sigma_scheme=float(sigma_scheme[j]),
            mean_mc=float(mean_hat[j] + p.d), mean_ci=(float(mean_lo[j] + p.d), float(mean_hi[j] + p.d)),
            **{f"{m}_mc": float(risks[m][0][j]) for m in rc.MEASURES},
            **{f"{m}_ci": (float(risks[m][1][j]), float(risks[m][2][j])) for m in rc.MEASURES},
            **{f"{m}_exact": float(exact[m][j]) for m in rc.MEASURES},
            tail=tuple(tails)))
    return SimulationResult(
        parameters=p, n=n, paths=paths, batches_per_path=batches, horizon=meas_steps * h, burn_in=burn_steps * h,
        dt=h, steps_per_delay=k, sample_interval=rec_every * h, samples_per_pair=int(flat.shape[0]),
        slowest_root=slowest, time_constant=t_const, seed=seed, elapsed=time.perf_counter() - t_start,
        vehicle_steps_per_second=n * paths * (burn_steps + meas_steps) / max(t_int, 1e-12),
        pairs=tuple(pairs), notes=tuple(notes), samples=flat if return_samples else None)
