"""Defaults and limits of the Monte Carlo simulator."""

DEFAULT_PATHS = 1000
"""Independent paths of :func:`simulate` (each contributes one batch mean)."""
DEFAULT_HORIZON = 100.0
"""Measured time per path after the burn-in, in the time unit of ``tau``."""
METHODS = ("modal", "euler")
"""Time-stepping schemes of :func:`simulate`: the per-mode scheme (default) and full-network Euler--Maruyama."""
BIAS_TOL = 2.5e-3
"""Largest relative discretisation bias of a stationary sigma accepted when the steps are chosen automatically."""
MODE_BIAS_TOL = 2e-2
"""Largest relative bias of any single mode's stationary sigma under the automatic modal steps."""
MAX_STEPS = 256
"""Finest step ``tau / MAX_STEPS`` (given or automatic): its exact bias is a Lyapunov equation of dimension 2k+2."""
BURN_IN_TIME_CONSTANTS = 7.0
"""Burn-in as a multiple of the slowest time constant ``1 / r``: the covariance converges like ``exp(-2 r t)``."""
MIN_UNITS = 20
"""Fewest independent units (paths, or batches of few paths) behind a confidence interval."""
RISK_GROUPS = 20
"""Groups of paths whose sample VaR/CVaR/EVaR give the spread behind the risk intervals."""
MEMORY_LIMIT = 2**30
"""Largest working memory (bytes) a run may need: accumulators, recorded samples, kernel state, bias equations."""
_MAX_RECORDED = 20_000_000  # stored distance samples (floats), about 160 MB
_CHUNK_ELEMENTS = 1 << 16  # vehicles (or modes) x paths integrated together
_KERNEL_BYTES = 1 << 27  # history buffers of one chunk of paths
_NOISE_ELEMENTS = 1 << 20  # pre-drawn normals per block
_DENSE_MAX_N = 200
# Rough single-core rates for the up-front run-time estimate (measured on the development machine).
_EULER_RATE = 4e7  # vehicle-steps per second
_MODAL_RATE = 2e7  # mode-steps per second (two normals and ~20 array operations per mode-step)
_MAP_RATE = 5e8  # multiply-adds per second of the modal-to-distance map

