"""VaR, CVaR and EVaR estimated from samples (Monte Carlo output, field data).

Same conventions as :mod:`risk_core.measures`: a threshold ``t`` on the distance,
then ``risk = 0 | d/t - c | inf``. For N samples with order statistics
``x_(1) <= ... <= x_(N)``:

* VaR: ``t = x_(floor(eps N) + 1)``, the largest t with ``#{x_i < t} <= eps N``
  (the definition ``P(X < alpha) <= eps`` applied to the empirical law);
* CVaR: the mean of the lower eps-tail, ``(1/(eps N)) [sum_{i<=k} x_(i) + (eps N - k) x_(k+1)]``,
  ``k = floor(eps N)``;
* EVaR: ``t = sup_{s>0} (ln eps - ln E exp(-s X)) / s`` (Ahmadi-Javid's EVaR of the
  left tail), a one-dimensional problem that is convex in ``u = 1/s``; the
  log-moment is evaluated with log-sum-exp, so neither large tilts nor large
  samples overflow.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import logsumexp

from risk_core._validation import check_array, check_c, check_choice, check_eps, check_positive
from risk_core.exceptions import InvalidParameterError
from risk_core.measures import MEASURES, risk_from_threshold

__all__ = ["sample_risk", "sample_threshold"]


def _columns(samples: object) -> np.ndarray:
    x = check_array("samples", samples)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < 2:
        raise InvalidParameterError(f"samples must have shape (N,) or (N, pairs) with N >= 2, got {x.shape}")
    return x


def _evar_threshold(x: np.ndarray, eps: float) -> float:
    mean, std = float(x.mean()), float(x.std())
    if std == 0.0:
        return mean
    y = (x - mean) / std  # t_x = mean + std * t_y
    n = y.size
    log_eps = math.log(eps)
    y_min = float(y.min())

    def neg_objective(log_u: float) -> float:
        # -(ln eps - ln E exp(-s y)) / s with s = 1/u; ln E exp(-s y) = LSE(-s y) - ln N
        s = math.exp(-log_u)
        return -(log_eps - (float(logsumexp(-s * y)) - math.log(n))) / s

    # Unimodal in log u (convex in u); standardised data puts the optimum near u ~ 1.
    from scipy.optimize import minimize_scalar  # here: scipy.optimize costs 0.4 s to import

    best = minimize_scalar(neg_objective, bounds=(math.log(1e-8), math.log(1e4)), method="bounded",
                           options={"xatol": 1e-12})
    t_y = -float(best.fun)
    # As s -> inf the objective tends to min(y), so the supremum is at least that (and equals it
    # when eps <= #{y = min y} / N).
    return mean + std * max(t_y, y_min)


def sample_threshold(samples: object, measure: str, *, eps: float = 0.1) -> np.ndarray:
    """Threshold t of ``measure`` for each column of ``samples``.

    Parameters
    ----------
    samples : array_like, shape (N,) or (N, pairs)
        Observed distances; finite.
    measure : {"var", "cvar", "evar"}
    eps : float, default 0.1
        Level in (0, 1).

    Returns
    -------
    ndarray, shape (pairs,)

    Examples
    --------
    For Gaussian distances ``N(d, sigma**2)`` the thresholds have closed forms (``z`` the
    ``(1 - eps)``-quantile of the standard normal): VaR ``d - sigma z``, CVaR ``d - sigma phi(z) / eps``,
    EVaR ``d - sigma sqrt(-2 ln eps)``. The estimates from 100 000 seeded samples are within 0.005
    (Monte Carlo estimates: their error shrinks like ``1 / sqrt(N)``):

    >>> import math
    >>> from statistics import NormalDist
    >>> import numpy as np
    >>> d, sigma, eps = 1.01, 0.2, 0.1
    >>> z = NormalDist().inv_cdf(1 - eps)
    >>> exact = {"var": d - sigma * z, "cvar": d - sigma * NormalDist().pdf(z) / eps,
    ...          "evar": d - sigma * math.sqrt(-2 * math.log(eps))}
    >>> x = np.random.default_rng(0).normal(d, sigma, 100_000)
    >>> for measure, t in exact.items():
    ...     print(measure, round(t, 4), bool(abs(sample_threshold(x, measure, eps=eps)[0] - t) < 0.005))
    var 0.7537 True
    cvar 0.659 True
    evar 0.5808 True
    """
    x = _columns(samples)
    eps = check_eps(eps)
    check_choice("measure", measure, MEASURES)
    n = x.shape[0]
    out = np.empty(x.shape[1])
    srt = np.sort(x, axis=0) if measure != "evar" else None
    k = int(math.floor(eps * n))
    for j in range(x.shape[1]):
        if measure == "var":
            out[j] = srt[min(k, n - 1), j]
        elif measure == "cvar":
            frac = eps * n - k
            tail = srt[:k, j].sum() + (frac * srt[k, j] if k < n else 0.0)
            out[j] = tail / (eps * n)
        else:
            out[j] = _evar_threshold(x[:, j], eps)
    return out


def sample_risk(samples: object, measure: str, *, d: float = 1.01, c: float = 1.21, eps: float = 0.1) -> np.ndarray:
    """Dimensionless risk of ``measure`` estimated from samples, per column.

    Parameters
    ----------
    samples : array_like, shape (N,) or (N, pairs)
    measure : {"var", "cvar", "evar"}
    d : float, default 1.01
        The design spacing used in ``alpha(delta) = d / (delta + c)``.
    c : float, default 1.21
    eps : float, default 0.1

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).normal(1.01, 0.2, 200_000)
    >>> from risk_core import evar
    >>> bool(abs(sample_risk(x, "evar")[0] - evar(0.2)) < 0.01)
    True
    """
    d = check_positive("d", d)
    c = check_c(c)
    return np.asarray(risk_from_threshold(sample_threshold(samples, measure, eps=eps), d=d, c=c), dtype=float).reshape(-1)
