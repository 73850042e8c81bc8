"""Monte Carlo simulation of the delayed stochastic platoon (eq. dyn_platoon): the driver.

The closed loop ``dx = v dt``, ``dv = -L v(t-tau) dt - beta L (x(t-tau) - y) dt + g dxi`` is integrated
on grids ``h = tau / k`` (k a positive integer, so the delay is exactly ``k`` steps), vectorised over
independent paths, with one of two schemes (:mod:`~risk_core.simulation.scheme`):

* ``"modal"`` (default): the modes of ``L`` decouple; each is integrated with a scheme that is exact for
  the undelayed dynamics and the noise and fourth order in the delayed feedback, with its own step
  (fine only for the stiff modes near the stability boundary), on a common output grid where the
  modal coordinates are mapped back to the distances.
* ``"euler"``: Euler--Maruyama on the whole network, the check that does not rely on the decoupling;
  affordable only away from the stability boundary.

Both chains are linear and commute with the eigenvectors of ``L``, so the exact stationary variance of the
*discrete* chain follows mode by mode from a discrete Lyapunov equation (:mod:`~risk_core.simulation.euler_bias`);
comparing it with :func:`risk_core.steady_state` gives the discretisation bias of every sigma without sampling,
and the default steps keep it below ``BIAS_TOL``. Paths start at the equilibrium with an equilibrium history
on ``[-tau, 0]`` and are measured after a burn-in of several time constants (per mode for the modal scheme).

The driver runs in four stages: :func:`_plan` (set-up, step choice, memory and run-time estimate),
:func:`_burn_in`, :func:`_measure` (the measured run, accumulating per-unit moments and recording samples)
and :func:`_statistics` (estimates and intervals).
"""

from __future__ import annotations

import itertools
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr
from scipy.stats import t as student_t
from tqdm import tqdm

import risk_core as rc
from risk_core._validation import check_nonnegative, check_positive, check_run_time, duration_text
from risk_core.characteristic_roots import rightmost_roots
from risk_core.simulation.constants import (
    _CHUNK_ELEMENTS,
    _EULER_RATE,
    _KERNEL_BYTES,
    _MAP_RATE,
    _MAX_RECORDED,
    _MODAL_RATE,
    _NOISE_ELEMENTS,
    BURN_IN_TIME_CONSTANTS,
    DEFAULT_HORIZON,
    DEFAULT_PATHS,
    MEMORY_LIMIT,
    MIN_UNITS,
    RISK_GROUPS,
)
from risk_core.simulation.estimates import PairSimulation, SimulationResult, TailProbability, _interval
from risk_core.simulation.euler_bias import _choose_k, choose_mode_steps
from risk_core.simulation.scheme import (
    _check_count,
    _check_method,
    _check_seed,
    _connected_stable,
    _Euler,
    _laplacian,
    _Modal,
    check_memory,
    mode_groups,
)

__all__ = ["simulate"]

_UPDATE_EVERY = 256  # output steps between progress updates
#: Time steps a simulation may have (2**53: beyond it step counts are no longer exact integers in a float);
#: a horizon of 1e308 used to end in an OverflowError.
MAX_HORIZON_STEPS = 2.0 ** 53
#: With fewer than MIN_UNITS paths each path is cut into batches; a batch shorter than this many slowest
#: time constants gives correlated batch means and intervals that miss the truth (2 paths x 1 time unit on
#: pcycle:11:4, time constant 2.83: sigma 88.1 [73.1, 100.8] against the exact 400.25 at g = 1000).
MIN_BATCH_TIME_CONSTANTS = 1.0


@dataclass(frozen=True, eq=False)
class _Plan:
    """Everything fixed before the first step: grids, burn-in, batches, recording, chunks, estimates."""

    params: rc.PlatoonParameters
    ss: rc.SteadyState
    lap: object
    method: str
    ks: np.ndarray  # steps per delay of each mode (Euler: all equal)
    normals: np.ndarray  # normals per step of each mode (modal: 1 or 2; Euler: 1)
    k_out: int  # steps per delay of the output grid
    h: float  # output step
    sigma_scheme: np.ndarray
    slowest: complex
    t_const: float
    burn: tuple[int, ...]  # burn-in output steps per kernel group (Euler: one)
    batches: int
    batch_steps: int
    rec_every: int
    chunk: int
    work: float  # mode- or vehicle-steps of the whole run
    seconds: float  # estimated run time
    notes: tuple[str, ...]

    @property
    def n(self) -> int:
        return self.ss.eigenvalues.size

    @property
    def meas_steps(self) -> int:
        return self.batch_steps * self.batches

    @property
    def recs_per_batch(self) -> int:
        return self.batch_steps // self.rec_every

    def kernel(self, paths: int, rng: np.random.Generator) -> _Euler | _Modal:
        p = self.params
        if self.method == "euler":
            return _Euler(self.lap, k=self.k_out, h=self.h, beta=p.beta, g=p.g, paths=paths, rng=rng)
        return _Modal(self.ss.eigenvalues[1:], self.ss._modes[:, 1:], self.ks, self.normals, tau=p.tau,
                      k_out=self.k_out, beta=p.beta, g=p.g, paths=paths, rng=rng)

    def describe(self, paths: int) -> str:
        steps = (f"dt = tau/{self.k_out}" if self.method == "euler" or np.all(self.ks == self.k_out)
                 else f"output dt = tau/{self.k_out}, modes at tau/{int(self.ks.min())}..tau/{int(self.ks.max())}")
        return (f"simulate: {self.method} scheme, {paths} paths x {self.meas_steps * self.h:.4g} time units "
                f"(+ burn-in up to {max(self.burn) * self.h:.4g}), {steps}; estimated run time "
                f"{duration_text(self.seconds)}")


def _steps(p: rc.PlatoonParameters, ss: rc.SteadyState, method: str,
           dt: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps per delay and normals per step of each mode, and the chain's exact sigma."""
    lam, modes = ss.eigenvalues[1:], ss._modes[:, 1:]
    if method == "euler":
        k, sigma_scheme = _choose_k(lam, modes, ss.sigma, tau=p.tau, beta=p.beta, g=p.g, dt=dt)
        return np.full(lam.size, k), np.ones(lam.size, dtype=int), sigma_scheme
    return choose_mode_steps(ss, tau=p.tau, beta=p.beta, g=p.g, dt=dt)


def _plan(graph: object, p: rc.PlatoonParameters, *, paths: int, horizon: float, dt: float | None,
          burn_in: float | None, sample_interval: float | None, method: str) -> _Plan:
    """Set-up and step choice; refuses what does not fit in ``MEMORY_LIMIT``."""
    pg, ss = _connected_stable(graph, tau=p.tau, beta=p.beta, g=p.g)
    n = pg.n
    ks, normals, sigma_scheme = _steps(p, ss, method, dt)
    k_out = int(ks.min())
    h = p.tau / k_out
    roots = rightmost_roots(ss.eigenvalues[1:], tau=p.tau, beta=p.beta)
    slowest = complex(roots[np.argmax(roots.real)])
    if not (np.all(np.isfinite(roots)) and slowest.real < 0):
        raise rc.NetdesignError(f"could not locate the rightmost characteristic roots (got {slowest}); "
                                "give burn_in explicitly")
    t_const = -1.0 / slowest.real
    groups = mode_groups(ks, normals) if method == "modal" else [np.arange(n - 1)]
    if burn_in is None:  # the modes are independent: each needs only its own time constants
        burn_t = [BURN_IN_TIME_CONSTANTS / -roots[idx].real.max() for idx in groups]
    else:
        burn_t = [check_nonnegative("burn_in", burn_in)] * len(groups)
    burn = tuple(math.ceil(b / h - 1e-9) for b in burn_t)
    batches = 1 if paths >= MIN_UNITS else math.ceil(MIN_UNITS / paths)
    if not horizon / h <= MAX_HORIZON_STEPS:
        raise rc.InvalidParameterError(f"horizon = {horizon:g} is {horizon / h:.3g} steps of dt = {h:.6g}; at most "
                                       f"{MAX_HORIZON_STEPS:.3g} steps (horizon <= {MAX_HORIZON_STEPS * h:.6g})")
    batch_steps = max(2, math.ceil(horizon / h / batches - 1e-9))
    if batches > 1 and batch_steps * h < MIN_BATCH_TIME_CONSTANTS * t_const:
        raise rc.InvalidParameterError(
            f"horizon = {horizon:g} with {paths} path{'s' if paths > 1 else ''}: the 95 % intervals need "
            f"{MIN_UNITS} units, so each path is cut into {batches} batches of {batch_steps * h:.3g} time units, "
            f"shorter than the slowest time constant {t_const:.3g} of the platoon: the batch means would be "
            f"correlated and the intervals too narrow; give at least {MIN_UNITS} paths, or a horizon >= "
            f"{MIN_BATCH_TIME_CONSTANTS * t_const * batches:.3g}")
    meas_steps = batch_steps * batches
    step = t_const / 4 if sample_interval is None else check_positive("sample_interval", sample_interval)
    longest = max(1, batch_steps // 2)  # at least two recorded samples per unit
    rec_every = min(max(1, round(step / h)), longest)
    while (meas_steps // rec_every) * paths * (n - 1) > _MAX_RECORDED and rec_every < longest:
        rec_every = min(longest, 2 * rec_every)

    # memory: accumulators (and their copies in the statistics), record (x3), one chunk's kernel state
    hist = (8 * sum(2 * (int(ks[idx[0]]) + 1) * idx.size for idx in groups) if method == "modal"
            else 8 * (int(k_out) + 4) * n)
    chunk = max(1, min(paths, _CHUNK_ELEMENTS // n, _KERNEL_BYTES // hist))
    per_path = 8 * batches * (n - 1) * (4 + 3 * (batch_steps // rec_every))
    fixed = hist * chunk + 8 * _NOISE_ELEMENTS + 8 * (n - 1) ** 2 * 4
    fit = max(0, int((MEMORY_LIMIT - fixed) // (8 * batches * (n - 1) * 10)))
    check_memory(per_path * paths + fixed,
                 f"{paths} paths x {n - 1} pairs ({batches * paths} units of {batch_steps // rec_every} recorded "
                 "samples)",
                 f"use at most about {fit} paths" if fit >= 1 else "use a coarser dt or a smaller network")
    if method == "euler":
        work = n * paths * float(burn[0] + meas_steps)
        seconds = work / _EULER_RATE
    else:
        work = paths * float(sum(idx.size * (int(ks[idx[0]]) // k_out) * (b + meas_steps)
                                 for idx, b in zip(groups, burn)))
        cost = paths * float(sum(idx.size * (int(ks[idx[0]]) // k_out) * (b + meas_steps) * (1 + normals[idx[0]]) / 3
                                 for idx, b in zip(groups, burn)))
        seconds = cost / _MODAL_RATE + paths * meas_steps * float(n - 1) ** 2 / _MAP_RATE
    notes = []
    if batches > 1 and batch_steps * h < 10 * t_const:
        notes.append(f"batches of {batch_steps * h:.4g} time units are shorter than ten slowest time constants "
                     f"({10 * t_const:.4g}); the confidence intervals may be too narrow: "
                     "use more paths or a longer horizon")
    lap = _laplacian(pg) if method == "euler" else None
    return _Plan(p, ss, lap, method, ks, normals, k_out, h, sigma_scheme, slowest, t_const, burn, batches, batch_steps,
                 rec_every, chunk, work, seconds, tuple(notes))


def _burn_in(kern: _Euler | _Modal, plan: _Plan, bar: tqdm, paths: int) -> None:
    """Discard the burn-in from the zero start: all modes (or the whole network) reach t = 0 together."""
    if plan.method == "euler":
        left = plan.burn[0]
        while left > 0:
            s = min(left, _UPDATE_EVERY)
            kern.burn(s)
            left -= s
            bar.update(plan.n * paths * s)
        return
    for i, (grp, sub) in enumerate(zip(kern.groups, kern.sub)):
        left = plan.burn[i]
        while left > 0:
            s = min(left, _UPDATE_EVERY)
            grp.advance(sub * s)
            left -= s
            bar.update(grp.z.shape[0] * sub * paths * s)


def _measure(kern: _Euler | _Modal, plan: _Plan, bar: tqdm, s1: np.ndarray, s2: np.ndarray,
             record: np.ndarray) -> None:
    """The measured run of one chunk: per-unit sums of ``d_j - d`` and its square, and the recorded samples."""
    n, paths = plan.n, s1.shape[-1]
    per_step = (n * paths if plan.method == "euler"
                else paths * sum(g.z.shape[0] * sub for g, sub in zip(kern.groups, kern.sub)))
    diff = np.empty((n - 1, paths))
    sq = np.empty_like(diff)
    recs = plan.recs_per_batch
    for b in range(plan.batches):
        for jb in range(1, plan.batch_steps + 1):
            kern.advance()
            kern.distances(diff)
            s1[b] += diff
            np.multiply(diff, diff, out=sq)
            s2[b] += sq
            if jb % plan.rec_every == 0 and jb // plan.rec_every <= recs:
                record[b, jb // plan.rec_every - 1] = diff
            if jb % _UPDATE_EVERY == 0:
                bar.update(per_step * _UPDATE_EVERY)
        bar.update(per_step * (plan.batch_steps % _UPDATE_EVERY))


def _run(plan: _Plan, *, paths: int, seed: int | None, progress: bool | None,
         describe: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Integrate every chunk of paths; returns the per-unit sums, the record and the integration seconds."""
    n = plan.n
    starts = list(range(0, paths, plan.chunk))
    streams = np.random.SeedSequence(seed).spawn(len(starts))
    s1 = np.zeros((plan.batches, n - 1, paths))
    s2 = np.zeros((plan.batches, n - 1, paths))
    record = np.empty((plan.batches, plan.recs_per_batch, n - 1, paths))
    enabled = sys.stderr.isatty() if progress is None else bool(progress)
    if enabled and describe:
        sys.stderr.write(plan.describe(paths) + "\n")
    t0 = time.perf_counter()
    with tqdm(total=plan.work, disable=not enabled, file=sys.stderr, desc="simulate", unit="step", unit_scale=True,
              bar_format="{desc} [{bar:30}] {percentage:5.1f}%  {elapsed} elapsed, ETA {remaining}",
              ascii=" =", mininterval=0.5, leave=False) as bar:
        for c0, stream in zip(starts, streams):
            c1 = min(paths, c0 + plan.chunk)
            kern = plan.kernel(c1 - c0, np.random.default_rng(stream))
            _burn_in(kern, plan, bar, c1 - c0)
            _measure(kern, plan, bar, s1[:, :, c0:c1], s2[:, :, c0:c1], record[..., c0:c1])
    return s1, s2, record, time.perf_counter() - t0


def _statistics(plan: _Plan, s1: np.ndarray, s2: np.ndarray, record: np.ndarray,
                thresholds: tuple[float, ...] | None) -> tuple[tuple[PairSimulation, ...], np.ndarray]:
    """Per-pair estimates with 95 % intervals from the per-unit moments and the recorded samples."""
    p, ss, n = plan.params, plan.ss, plan.n
    paths = s1.shape[-1]
    # sigma and mean from per-unit moments; units = (path, batch).
    m1 = (s1 / plan.batch_steps).transpose(2, 0, 1).reshape(-1, n - 1)
    m2 = (s2 / plan.batch_steps).transpose(2, 0, 1).reshape(-1, n - 1)
    grand = m1.mean(axis=0)
    # E[m^2] = mu^2 + Var(m_u) / U, so adding back var(m_u) / U makes sigma^2 unbiased.
    var_hat, var_lo, var_hi = _interval(m2 - 2 * grand * m1 + grand**2 + m1.var(axis=0, ddof=1) / m1.shape[0])
    mean_hat, mean_lo, mean_hi = _interval(m1)
    sigma_mc = np.sqrt(var_hat)
    # recorded distances: units (path, batch) x samples x pairs
    units = record.transpose(3, 0, 1, 2).reshape(paths * plan.batches, plan.recs_per_batch, n - 1) + p.d
    flat = units.reshape(-1, n - 1)
    n_units = units.shape[0]
    groups = min(RISK_GROUPS, n_units)
    bounds = np.linspace(0, n_units, groups + 1).astype(int)
    risks: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for m in rc.MEASURES:
        t_all = rc.sample_threshold(flat, m, eps=p.eps)
        per_group = np.array([rc.sample_threshold(units[a:b].reshape(-1, n - 1), m, eps=p.eps)
                              for a, b in itertools.pairwise(bounds)])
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
            sigma_exact=sig, sigma_scheme=float(plan.sigma_scheme[j]),
            mean_mc=float(mean_hat[j] + p.d), mean_ci=(float(mean_lo[j] + p.d), float(mean_hi[j] + p.d)),
            **{f"{m}_mc": float(risks[m][0][j]) for m in rc.MEASURES},
            **{f"{m}_ci": (float(risks[m][1][j]), float(risks[m][2][j])) for m in rc.MEASURES},
            **{f"{m}_exact": float(exact[m][j]) for m in rc.MEASURES},
            tail=tuple(tails)))
    return tuple(pairs), flat


def _short_burn_in_note(given: float | None, burn_in: float, time_constant: float) -> tuple[str, ...]:
    """A note when a given ``burn_in`` is below the default number of slowest time constants.

    The paths start at rest (zero deviations), so the early samples have less than the stationary variance:
    ``sigma_mc`` is biased low and its interval, which measures only the sampling error, does not cover the
    bias (path:3, ``burn_in=0``, 20 paths x 10: -21 % with an interval that excludes the exact sigma).
    """
    if given is None or burn_in >= BURN_IN_TIME_CONSTANTS * time_constant:
        return ()
    return (f"the burn-in {burn_in:.6g} is {burn_in / time_constant:.3g} x the slowest time constant "
            f"{time_constant:.4g}, below the default {BURN_IN_TIME_CONSTANTS:g} x: the paths start at rest, so sigma_mc "
            "is biased low and the 95 % intervals do not cover that bias; leave burn_in out (--burn-in in the CLI) "
            "for the default",)


def simulate(graph: object, params: rc.PlatoonParameters | None = None, *, paths: int = DEFAULT_PATHS,
             horizon: float = DEFAULT_HORIZON, dt: float | None = None, seed: int | None = 0,
             burn_in: float | None = None, sample_interval: float | None = None,
             thresholds: tuple[float, ...] | None = None, progress: bool | None = None,
             return_samples: bool = False, method: str = "modal", max_seconds: float | None = None,
             on_plan: Callable[[str, float], None] | None = None) -> SimulationResult:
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
        Time step ``tau / k``, for every mode (modal, exact noise) or the network (Euler). Default, modal:
        per-mode steps ``tau / 2**i`` and normals per step, refined (exactly, :func:`modal_stationary_sigma`)
        until the bias of every stationary sigma is below ``BIAS_TOL``, on an output grid of the coarsest
        step (``tau`` unless every mode needs a finer one). Default, Euler: the largest of ``tau, tau/2, ..., tau/128`` whose
        bias is below ``BIAS_TOL`` (:func:`euler_stationary_sigma`); ``tau`` for the case study.
    seed : int or None, default 0
        Seed of the random streams (``np.random.SeedSequence(seed).spawn``, one per
        block of paths), so a run is reproducible.
    burn_in : float, optional
        Discarded time per path. Default ``BURN_IN_TIME_CONSTANTS`` slowest time constants (modal: of
        each group of modes sharing a step, which are independent of the others).
    sample_interval : float, optional
        Time between recorded samples for the risks and tail probabilities.
        Default: a quarter of the slowest time constant (coarser if the record
        would exceed about 20 million numbers).
    thresholds : tuple of float, optional
        Distances ``x`` at which to report ``P(d_j <= x)``. Default: ``d/c`` and
        each pair's exact VaR, CVaR and EVaR thresholds.
    progress : bool, optional
        Print the plan with its estimated run time and draw a progress bar (tqdm) on stderr; default:
        only when stderr is a terminal.
    return_samples : bool, default False
        Keep the recorded distances in ``SimulationResult.samples``.
    method : {"modal", "euler"}, default "modal"
        The per-mode scheme, or Euler--Maruyama on the whole network (independent of the decoupling).
    max_seconds : float, optional
        Refuse (before the first step) a run whose estimated wall time exceeds this many seconds;
        default: no limit. ``netdesign simulate`` refuses estimates above an hour unless given
        ``--yes`` or ``--time-limit``.
    on_plan : callable, optional
        Called with the plan's one-line description (scheme, paths, steps, estimated run time) and
        the estimate in seconds, after the set-up and before the first step; it may raise to stop
        the run. When given, the plan is not printed again with the progress bar.

    Returns
    -------
    SimulationResult

    Raises
    ------
    InvalidParameterError
        Unstable or disconnected network, ``dt`` not dividing ``tau``, bad counts, an unstable or too
        biased scheme, or a run whose memory exceeds ``MEMORY_LIMIT`` (the message says what fits).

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
    Stochastic Differential Equations*, Springer 1992 (Euler--Maruyama, and the exact
    ``(int dW, int (t - s) dW)`` increments of Section 10.4); C. T. H.
    Baker and E. Buckwar, LMS J. Comput. Math. 3 (2000) (delay SDEs).

    Examples
    --------
    >>> r = simulate("complete:2", paths=40, horizon=20.0, seed=2)
    >>> bool(r.pairs[0].sigma_ci[0] < r.pairs[0].sigma_exact < r.pairs[0].sigma_ci[1])
    True
    """
    p = params or rc.PlatoonParameters()
    t_start = time.perf_counter()
    paths = _check_count("paths", paths, 1)
    if paths > MAX_HORIZON_STEPS:  # the memory check would refuse it, with a 400-digit number in its message
        raise rc.InvalidParameterError(f"paths must be at most {MAX_HORIZON_STEPS:.3g}, got an integer of "
                                       f"{len(str(paths))} digits")
    horizon = check_positive("horizon", horizon)
    seed = _check_seed(seed)
    method = _check_method(method)
    plan = _plan(graph, p, paths=paths, horizon=horizon, dt=dt, burn_in=burn_in, sample_interval=sample_interval,
                 method=method)
    if on_plan is not None:
        on_plan(plan.describe(paths), plan.seconds)
    check_run_time("simulate", plan.seconds, max_seconds,
                   how="raise max_seconds, or use fewer paths, a shorter horizon or burn-in, or a coarser dt")
    s1, s2, record, t_int = _run(plan, paths=paths, seed=seed, progress=progress, describe=on_plan is None)
    pairs, flat = _statistics(plan, s1, s2, record, thresholds)
    n, h = plan.n, plan.h
    return SimulationResult(
        parameters=p, n=n, paths=paths, batches_per_path=plan.batches, horizon=plan.meas_steps * h,
        burn_in=max(plan.burn) * h, dt=h, steps_per_delay=plan.k_out, sample_interval=plan.rec_every * h,
        samples_per_pair=int(flat.shape[0]), slowest_root=plan.slowest, time_constant=plan.t_const, seed=seed,
        elapsed=time.perf_counter() - t_start,
        vehicle_steps_per_second=n * paths * (max(plan.burn) + plan.meas_steps) / max(t_int, 1e-12),
        pairs=pairs, notes=(*plan.notes, *_short_burn_in_note(burn_in, max(plan.burn) * h, plan.t_const)),
        method=method, mode_steps_per_delay=tuple(int(k) for k in plan.ks),
        mode_normals=tuple(int(m) for m in plan.normals),
        samples=flat if return_samples else None)
