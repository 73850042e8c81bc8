"""Defaults and limits of the Monte Carlo simulator."""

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

