"""Results of a Monte Carlo run: per-pair estimates with confidence intervals, tail probabilities."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.stats import t as student_t

import risk_core as rc
from risk_core.serialization import Record

__all__ = ["PairSimulation", "SimulationResult", "TailProbability"]


@dataclass(frozen=True)
class TailProbability(Record):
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
        Measured time per path, discarded time per path (the longest, for the modal scheme's
        per-mode burn-in), time step of the output grid (the modal scheme sub-steps stiff modes).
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
        ``n * paths * (burn-in + horizon output steps) / integration seconds``.
    pairs : tuple of PairSimulation
    notes : tuple of str
        Caveats (e.g. batches shorter than ten time constants).
    method : str
        ``"modal"`` or ``"euler"`` (see :func:`simulate`).
    mode_steps_per_delay : tuple of int
        Steps per delay of modes 2..n (ascending eigenvalues); all ``steps_per_delay`` for Euler.
    mode_normals : tuple of int
        Normals drawn per step of modes 2..n: 2 for the exact ``(int (t-s) dW, int dW)``, 1 where
        ``dZ = h dW / 2`` keeps the exact bias within ``BIAS_TOL`` (Euler: 1 per vehicle).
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
    method: str = "modal"
    mode_steps_per_delay: tuple[int, ...] = ()
    mode_normals: tuple[int, ...] = ()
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
                         "sample_interval": self.sample_interval, "seed": self.seed, "method": self.method,
                         "mode_steps_per_delay": list(self.mode_steps_per_delay),
                         "mode_normals": list(self.mode_normals)},
            "slowest_root": [self.slowest_root.real, self.slowest_root.imag],
            "time_constant": self.time_constant,
            "samples_per_pair": self.samples_per_pair,
            "elapsed_s": self.elapsed,
            "vehicle_steps_per_second": self.vehicle_steps_per_second,
            "max_rel_error": self.max_rel_error,
            "pairs": [p.to_dict() for p in self.pairs],
            "notes": list(self.notes),
        })



def _interval(units: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and 95 % Student-t interval of independent unit values along ``axis``."""
    u = units.shape[axis]
    mean = units.mean(axis=axis)
    half = student_t.ppf(0.975, u - 1) * units.std(axis=axis, ddof=1) / math.sqrt(u)
    return mean, mean - half, mean + half

