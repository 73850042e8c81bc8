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

import numpy as np
from scipy.special import ndtr
from scipy.stats import t as student_t

import risk_core as rc
from risk_core._validation import check_positive
from risk_core.characteristic_roots import rightmost_roots
from risk_core.simulation.constants import (
    _CHUNK_ELEMENTS,
    _MAX_RECORDED,
    BURN_IN_TIME_CONSTANTS,
    DEFAULT_HORIZON,
    DEFAULT_PATHS,
    MIN_UNITS,
    RISK_GROUPS,
)
from risk_core.simulation.estimates import PairSimulation, SimulationResult, TailProbability, _interval
from risk_core.simulation.euler_bias import _choose_k
from risk_core.simulation.scheme import _check_count, _check_seed, _connected_stable, _Euler, _laplacian

__all__ = ["simulate"]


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
