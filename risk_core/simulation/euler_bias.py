"""Exact stationary statistics of the Euler--Maruyama chain, mode by mode: the discretisation bias of sigma
without sampling, and the choice of the time step."""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

import risk_core as rc
from risk_core._validation import check_platoon, check_positive
from risk_core.simulation.constants import BIAS_TOL

__all__ = ["euler_stationary_sigma", "steps_per_delay"]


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

