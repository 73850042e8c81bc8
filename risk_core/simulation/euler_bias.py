"""Exact stationary statistics of the discrete chains, mode by mode: the discretisation bias of sigma without
sampling, and the choice of the time steps.

Both schemes (:mod:`~risk_core.simulation.scheme`) are linear and commute with the eigenvectors of ``L``,
so each mode ``k`` is a scalar chain whose stationary covariance solves a discrete Lyapunov equation
``P = A P A^T + Q``. The Euler--Maruyama chain has state ``(z[n], v[n], w[n-1], ..., w[n-k])``; the modal
chain has state ``(z[n], v[n], ..., z[n-k], v[n-k])``. With ``V_k`` the chain's ``Var z`` the distance
sigma of the chain is ``sqrt(sum_k (e_j^T q_k)**2 V_k)``, against ``c1 f(lambda_k tau, beta tau)`` for
the continuous law.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

import risk_core as rc
from risk_core._validation import check_platoon, check_positive
from risk_core.simulation.constants import BIAS_TOL, MAX_STEPS, MODE_BIAS_TOL

__all__ = ["euler_stationary_sigma", "modal_stationary_sigma", "steps_per_delay"]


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


def check_chain_size(k: int, *, method: str, tau: float, dt: float | None = None) -> None:
    """Refuse a step finer than ``tau / MAX_STEPS``: its exact bias needs a dense Lyapunov equation per mode."""
    if k <= MAX_STEPS:
        return
    dim = (2 * k + 2) if method == "modal" else (k + 2)
    raise rc.InvalidParameterError(
        f"dt={dt!r} is tau/{_big(k)}, finer than tau/{MAX_STEPS}, the finest step whose exact discretisation bias "
        f"is computed (the {method} scheme's chain needs a dense Lyapunov equation of dimension {_big(dim)} per mode, "
        f"{_mib(dim)} MiB and ~{_big(dim)}^3 operations); use dt >= tau/{MAX_STEPS} = "
        f"{tau / MAX_STEPS:.6g}")


def _big(count: int) -> str:
    """An integer for a message: in full up to 20 digits, else its order of magnitude."""
    text = str(count)
    return text if len(text) <= 20 else f"about 1e{len(text) - 1}"


def _mib(dim: int) -> str:
    """The MiB of a dense ``dim x dim`` float64 matrix, for a message (``dim`` may be beyond floating point)."""
    return f"{8 * dim * dim / 2**20:.3g}" if dim < 1e150 else "more than 1e300"


def modal_coefficients(lam: np.ndarray | float, *, h: float, beta: float) -> tuple:
    """Weights of ``(z_a, v_a, z_b, v_b)`` (states at ``n-k`` and ``n-k+1``) in the modal step.

    Returns ``(cza, cva, czb, cvb, dza, dva, dzb, dvb)``: ``v[n+1] - v[n] = cza z_a + cva v_a + czb z_b + cvb v_b``
    and ``z[n+1] - z[n] - h v[n] = dza z_a + ...`` (plus the noise). See
    :mod:`risk_core.simulation.scheme` for the derivation.
    """
    lb = beta * lam
    return (lam - lb * h / 2, -lb * h * h / 12, -lam - lb * h / 2, lb * h * h / 12,
            lam * h / 2 - 7 * lb * h * h / 20, -lam * h * h / 12 - lb * h**3 / 20,
            -lam * h / 2 - 3 * lb * h * h / 20, lam * h * h / 12 + lb * h**3 / 30)


def _euler_chain(lam: float, *, h: float, k: int, beta: float, g: float) -> tuple[np.ndarray, np.ndarray]:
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


def _modal_chain(lam: float, *, h: float, k: int, beta: float, g: float,
                 normals: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Transition matrix and noise covariance of the modal chain of one mode.

    State ``(z[n], v[n], z[n-1], v[n-1], ..., z[n-k], v[n-k])``. With two normals per step the noise is the
    exact ``(int (t_{n+1} - s) g dW, int g dW)``, covariance ``g**2 [[h**3/3, h**2/2], [h**2/2, h]]``; with
    one, ``dZ = h dW / 2`` (its conditional mean given ``dW``), covariance ``g**2 [[h**3/4, h**2/2], ...]``.
    """
    m = 2 * (k + 1)
    a = np.zeros((m, m))
    za, zb = 2 * k, 2 * (k - 1)
    cza, cva, czb, cvb, dza, dva, dzb, dvb = modal_coefficients(lam, h=h, beta=beta)
    a[0, 0], a[0, 1], a[1, 1] = 1.0, h, 1.0
    for row, (wza, wva, wzb, wvb) in ((0, (dza, dva, dzb, dvb)), (1, (cza, cva, czb, cvb))):
        a[row, za] += wza
        a[row, za + 1] += wva
        a[row, zb] += wzb
        a[row, zb + 1] += wvb
    idx = np.arange(2, m)
    a[idx, idx - 2] = 1.0  # shift the history
    q = np.zeros((m, m))
    q[:2, :2] = g * g * np.array([[h**3 / (3 if normals == 2 else 4), h * h / 2], [h * h / 2, h]])
    return a, q


_CHAINS = {"euler": _euler_chain, "modal": _modal_chain}


def mode_variance(lam: float, *, h: float, k: int, beta: float, g: float, method: str,
                  normals: int = 2) -> tuple[float, float]:
    """Stationary ``Var z`` of one mode's chain and the chain's spectral radius (``inf`` variance if >= 1)."""
    extra = {"normals": normals} if method == "modal" else {}
    a, q = _CHAINS[method](float(lam), h=h, k=k, beta=beta, g=g, **extra)
    rho = float(np.max(np.abs(np.linalg.eigvals(a))))
    if rho >= 1:
        return math.inf, rho
    return float(scipy.linalg.solve_discrete_lyapunov(a, q)[0, 0]), rho


def _mode_variances(lam: np.ndarray, *, h: float, k: int, beta: float, g: float,
                    method: str = "euler") -> tuple[np.ndarray, np.ndarray]:  # exact noise for the modal chain
    """``mode_variance`` for every mode (repeated eigenvalues solved once)."""
    uniq, inverse = np.unique(np.round(lam, 12), return_inverse=True)
    out = np.array([mode_variance(lv, h=h, k=k, beta=beta, g=g, method=method) for lv in uniq]).reshape(-1, 2)
    return out[inverse, 0], out[inverse, 1]


def _connected(graph: object, *, tau: float, beta: float, g: float) -> rc.SteadyState:
    ss = rc.steady_state(graph, tau=tau, beta=beta, g=g)
    if ss.n_components != 1:
        raise rc.InvalidParameterError(f"graph must be connected, it has {ss.n_components} components")
    return ss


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
    check_chain_size(k, method="euler", tau=tau, dt=dt)
    ss = _connected(graph, tau=tau, beta=beta, g=g)
    var, _ = _mode_variances(ss.eigenvalues[1:], h=tau / k, k=k, beta=beta, g=g)
    e = ss._modes[:, 1:]
    with np.errstate(invalid="ignore"):
        return np.sqrt((e * e) @ var)


def modal_stationary_sigma(graph: object, *, tau: float = 0.01, beta: float = 1 / 3, g: float = 1.0,
                           dt: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stationary standard deviation of each distance under the modal scheme, its steps and normals per step.

    Parameters
    ----------
    graph : graph-like
        Anything :func:`risk_core.as_graph` accepts; must be connected and stable.
    tau, beta, g : float
        Platoon parameters.
    dt : float, optional
        One step ``tau / k`` for every mode, exact noise (two normals per step). Default: the per-mode
        choice of :func:`simulate` (:func:`choose_mode_steps`).

    Returns
    -------
    sigma : ndarray, shape (n-1,)
        Exact stationary sigma of the modal chain (discrete Lyapunov equation per mode).
    steps : ndarray of int, shape (n-1,)
        Steps per delay of modes 2..n (ascending eigenvalues).
    normals : ndarray of int, shape (n-1,)
        Normals drawn per step of each mode (1: ``dZ = h dW / 2``; 2: exact ``dZ``).

    Examples
    --------
    >>> import risk_core as rc
    >>> s, k, normals = modal_stationary_sigma("pcycle:11:4")
    >>> bool(abs(s / rc.steady_state("pcycle:11:4").sigma - 1).max() < 1e-4), int(k.max()), int(normals.max())
    (True, 1, 1)
    """
    tau, beta, g = check_platoon(tau=tau, beta=beta, g=g)
    ss = _connected(graph, tau=tau, beta=beta, g=g)
    if not ss.stability.stable:
        raise rc.InvalidParameterError(f"the modal chain has no stationary law: {ss.stability.message}")
    ks, normals, sig = choose_mode_steps(ss, tau=tau, beta=beta, g=g, dt=dt)
    return sig, ks, normals


def choose_mode_steps(ss: rc.SteadyState, *, tau: float, beta: float, g: float,
                      dt: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps per delay and normals per step of each mode of the modal scheme, and the chain's sigma.

    With ``dt`` every mode gets ``tau / dt`` and the exact noise. Otherwise each mode climbs the ladder
    (``tau``, one normal), (``tau``, two normals), (``tau/2``, two), (``tau/4``, two), ...: it starts on the
    lowest rung where its chain is stable and its own sigma is within ``MODE_BIAS_TOL``; then, while the worst
    pair's bias exceeds ``BIAS_TOL``, the mode
    that contributes most to that pair's bias climbs one rung (up to ``tau / MAX_STEPS``). The bias is exact
    (a Lyapunov equation per rung) throughout.
    """
    lam = ss.eigenvalues[1:]
    e2 = ss._modes[:, 1:] ** 2
    v_exact = ss._c1 * ss.f_values[1:]
    uniq, inverse = np.unique(np.round(lam, 12), return_inverse=True)
    if dt is not None:
        k = steps_per_delay(tau, dt)
        check_chain_size(k, method="modal", tau=tau, dt=dt)
        var, rho = _mode_variances(lam, h=tau / k, k=k, beta=beta, g=g, method="modal")
        if np.any(rho >= 1):
            raise rc.InvalidParameterError(
                f"the modal scheme with dt={dt!r} is unstable for this network (spectral radius {rho.max():.8g} "
                f">= 1); use a smaller dt, e.g. dt={tau / (2 * k):.6g}")
        return np.full(lam.size, k), np.full(lam.size, 2), np.sqrt(e2 @ var)
    rungs = [(1, 1)] + [(2**i, 2) for i in range(int(math.log2(MAX_STEPS)) + 1)]
    level = np.zeros(uniq.size, dtype=int)
    var = np.empty(uniq.size)

    def solve(i: int) -> None:
        while level[i] < len(rungs):
            k, normals = rungs[level[i]]
            var[i], rho = mode_variance(uniq[i], h=tau / k, k=k, beta=beta, g=g, method="modal", normals=normals)
            if rho < 1:
                return
            level[i] += 1
        raise rc.InvalidParameterError(
            f"the modal scheme is unstable for lambda={uniq[i]:.8g} at every dt >= tau/{MAX_STEPS}; "
            "the network is too close to the stability boundary")

    v_uniq = np.zeros(uniq.size)
    np.maximum.at(v_uniq, inverse, v_exact)
    for i in range(uniq.size):
        solve(i)
        while abs(math.sqrt(var[i] / v_uniq[i]) - 1) > MODE_BIAS_TOL and level[i] + 1 < len(rungs):
            level[i] += 1  # every mode's own sigma within MODE_BIAS_TOL: the covariances stay honest too
            solve(i)
    sigma = np.sqrt(e2 @ v_exact)
    while True:
        s = np.sqrt(e2 @ var[inverse])
        bias = np.abs(s / sigma - 1)
        j = int(np.argmax(bias))
        if bias[j] <= BIAS_TOL:
            k_n = np.array(rungs)[level]
            return k_n[inverse, 0], k_n[inverse, 1], s
        contrib = np.zeros(uniq.size)
        np.add.at(contrib, inverse, e2[j] * np.abs(var[inverse] - v_exact))
        i = int(np.argmax(contrib))
        if level[i] + 1 >= len(rungs):
            raise rc.InvalidParameterError(
                f"no dt = tau/k with k <= {MAX_STEPS} per mode keeps the bias of sigma below {BIAS_TOL:g} "
                f"(pair {j + 1}: {bias[j]:.3g}); the network is too close to the stability boundary: "
                "give dt explicitly")
        level[i] += 1
        solve(i)


def _choose_k(lam: np.ndarray, modes: np.ndarray, sigma: np.ndarray, *, tau: float, beta: float, g: float,
              dt: float | None) -> tuple[int, np.ndarray]:
    """Euler: steps per delay (given, or the smallest power of 2 with bias <= BIAS_TOL) and the chain's sigma."""
    e2 = modes * modes
    candidates = [steps_per_delay(tau, dt)] if dt is not None else [2**i for i in range(8)]
    if dt is not None:
        check_chain_size(candidates[0], method="euler", tau=tau, dt=dt)
    for k in candidates:
        var, rho = _mode_variances(lam, h=tau / k, k=k, beta=beta, g=g)
        if np.any(rho >= 1):
            if dt is not None:
                raise rc.InvalidParameterError(
                    f"the Euler scheme with dt={dt!r} is unstable for this network (spectral radius "
                    f"{rho.max():.8g} >= 1) although the platoon is stable; use a smaller dt, "
                    f"e.g. dt={tau / (2 * k):.6g}, or the modal scheme")
            continue
        s = np.sqrt(e2 @ var)
        if dt is not None or np.max(np.abs(s / sigma - 1)) <= BIAS_TOL:
            return k, s
    raise rc.InvalidParameterError(
        f"no dt = tau/k with k <= {candidates[-1]} keeps the Euler bias of sigma below {BIAS_TOL:g}; "
        "the network is too close to the stability boundary: give dt explicitly or use the modal scheme")
