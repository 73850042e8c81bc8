"""Delay margin: the largest communication delay for which a network stays stable.

One Laplacian mode with eigenvalue ``lambda > 0`` has the characteristic equation
``s**2 + lambda exp(-s tau) (s + beta) = 0``. A root lies on the imaginary axis, ``s = i omega``,
exactly when ``|lambda (beta + i omega)| = omega**2`` and ``omega tau = arctan(omega / beta) + 2 pi k``:

    omega(lambda)**2 = (lambda**2 + sqrt(lambda**4 + 4 beta**2 lambda**2)) / 2,
    tau*(lambda) = arctan(omega / beta) / omega.

``tau*`` is strictly decreasing in ``lambda`` and every crossing is from left to right
(``docs/theory/delay-margin.rst``), so the mode is stable exactly for ``tau < tau*(lambda)``, and a
connected network is stable exactly for ``tau < tau*(lambda_n)``: the largest eigenvalue binds.
``tau*`` is the inverse of the stability ceiling: ``tau*(stability_ceiling(beta, tau)) = tau``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from risk_core._validation import check_array, check_positive
from risk_core.exceptions import InvalidParameterError
from risk_core.graphs import as_graph
from risk_core.stability import stability_ceiling

__all__ = ["DelayMargin", "crossing_frequency", "delay_margin", "delay_margin_ceiling", "mode_delay_margin",
           "report_delay_margin"]


def crossing_frequency(lam: np.ndarray | float, beta: float) -> np.ndarray | float:
    """Frequency ``omega`` at which a root of mode ``lam`` sits on the imaginary axis.

    Parameters
    ----------
    lam : array_like
        Laplacian eigenvalues, positive.
    beta : float
        Position gain, positive.

    Returns
    -------
    ndarray or float
        ``omega = sqrt((lam**2 + sqrt(lam**4 + 4 beta**2 lam**2)) / 2)``, written as
        ``sqrt(lam) sqrt(lam / 2 + hypot(lam / 2, beta))`` so that it neither overflows nor cancels (the
        former ``lam sqrt((1 + sqrt(1 + 4 (beta / lam)**2)) / 2)`` overflowed in ``(beta / lam)**2`` for
        ``beta = 1e300``: omega = inf and a delay margin of 0 instead of about 1e-300, with a RuntimeWarning).

    Examples
    --------
    At the mode's delay margin ``tau*`` the root ``s = i omega`` solves the characteristic equation
    ``s**2 + lam exp(-s tau*) (s + beta) = 0``, and ``|lam (beta + i omega)| = omega**2``:

    >>> import numpy as np
    >>> from risk_core import mode_delay_margin
    >>> lam, beta = 3.0, 1 / 3
    >>> omega, tau_star = crossing_frequency(lam, beta), mode_delay_margin(lam, beta)
    >>> s = 1j * omega
    >>> round(omega, 6), bool(abs(s**2 + lam * np.exp(-s * tau_star) * (s + beta)) < 1e-12)
    (3.01824, True)
    >>> round(abs(lam * (beta + 1j * omega)) / omega**2, 12)
    1.0
    """
    beta = check_positive("beta", beta)
    x = _positive_array("lam", lam)
    omega = np.sqrt(x) * np.sqrt(0.5 * x + np.hypot(0.5 * x, beta))
    return float(omega) if np.ndim(lam) == 0 else omega


def mode_delay_margin(lam: np.ndarray | float, beta: float) -> np.ndarray | float:
    """First crossing delay ``tau*(lam) = arctan(omega / beta) / omega`` of each mode (vectorised).

    The mode ``s**2 + lam exp(-s tau) (s + beta) = 0`` is stable for ``0 <= tau < tau*`` and
    unstable for every ``tau > tau*``.

    Parameters
    ----------
    lam : array_like
        Positive Laplacian eigenvalues.
    beta : float
        Position gain, positive.

    Returns
    -------
    ndarray or float
        ``tau*``, strictly decreasing in ``lam``, in ``(0, 1 / beta)``; ``pi / (2 lam)`` as ``beta -> 0``.

    Examples
    --------
    >>> from risk_core import stability_ceiling
    >>> lam = stability_ceiling(1/3, 0.01)
    >>> round(mode_delay_margin(lam, 1/3), 12)
    0.01
    """
    beta = check_positive("beta", beta)
    x = _positive_array("lam", lam)
    omega = np.asarray(crossing_frequency(x, beta))
    tau = np.arctan2(omega, beta) / omega
    return float(tau) if np.ndim(lam) == 0 else tau


def delay_margin_ceiling(beta: float, min_delay_margin: float) -> float:
    """The largest ``lambda`` with ``tau*(lambda) >= T``: every mode up to it is stable for all ``tau < T``.

    Equal to :func:`risk_core.stability_ceiling` at ``tau = T`` (``tau*`` inverts the ceiling); 0.0 when
    ``beta T >= 1`` (no network has that delay margin, since ``tau* < 1 / beta``).

    Examples
    --------
    >>> round(delay_margin_ceiling(1/3, 0.02), 4)
    78.3263
    """
    beta = check_positive("beta", beta)
    t = check_positive("min_delay_margin", min_delay_margin)
    return stability_ceiling(beta, t)


@dataclass(frozen=True)
class DelayMargin:
    """Delay margin of a network at gain ``beta``.

    Attributes
    ----------
    tau_max : float
        The delay margin: the network is stable for every ``tau < tau_max`` and unstable for every
        ``tau > tau_max`` (exact, closed form). 0.0 for a disconnected network.
    lambda_max : float
        ``lambda_n``, the eigenvalue that binds.
    crossing_frequency : float
        ``omega`` of the root that reaches the imaginary axis at ``tau_max`` (None if disconnected).
    beta, tau : float
        Position gain, and the operating delay the margin is compared with.
    stable_at_tau : bool
        ``tau < tau_max``.
    ratio : float
        ``tau_max / tau``: the factor by which the delay may grow (< 1: unstable now).
    ceiling_at_tau : float
        The stability ceiling at the operating delay, ``stability_ceiling(beta, tau)``.
    note : str
        ``""`` or why the margin is 0.
    tau_max_upper : float or None
        None when ``lambda_n`` is exact (dense eigenvalues) and so is ``tau_max``. When ``lambda_n`` is known
        only within a certified enclosure ``[low, high]`` (the sparse method), ``tau_max = tau*(high)`` and
        ``tau_max_upper = tau*(low)``: stable for every ``tau < tau_max``, unstable for every
        ``tau > tau_max_upper`` (``tau*`` decreases in ``lambda``).
    """

    tau_max: float
    lambda_max: float
    crossing_frequency: float | None
    beta: float
    tau: float
    stable_at_tau: bool
    ratio: float
    ceiling_at_tau: float
    note: str = ""
    tau_max_upper: float | None = None

    def to_dict(self) -> dict:
        """JSON-ready dict (the ``delay_margin`` object of ``netdesign risk --json``)."""
        from risk_core.serialization import json_ready

        return json_ready(asdict(self))

    def describe(self) -> str:
        """One line for a report."""
        if self.note:
            return f"delay margin: 0 ({self.note})"
        verdict = (f"{self.ratio:.4g} x the delay tau = {self.tau:g}" if self.stable_at_tau
                   else f"BELOW the delay tau = {self.tau:g}: unstable now")
        how = ("exact: stable for every tau < tau_max" if self.tau_max_upper is None else
               f"certified from the enclosure of lambda_n: stable for every tau < tau_max, unstable for every tau > "
               f"{self.tau_max_upper:.9g}")
        return (f"delay margin: tau_max = {self.tau_max:.6g} (lambda_n = {self.lambda_max:.6g} binds; {verdict}; "
                f"{how})")


def delay_margin(graph_or_eigenvalues: object, *, beta: float = 1 / 3, tau: float = 0.01) -> DelayMargin:
    """Delay margin ``tau_max = tau*(lambda_n)`` of a network.

    Parameters
    ----------
    graph_or_eigenvalues : graph-like or 1-D array
        Anything :func:`risk_core.as_graph` accepts, or the Laplacian eigenvalues (any order; a
        1-D float array is read as eigenvalues).
    beta : float, default 1/3
        Position gain.
    tau : float, default 0.01
        Operating delay, for the comparison fields of the result.

    Returns
    -------
    DelayMargin

    Notes
    -----
    ``tau*(lambda)`` is decreasing in ``lambda`` and crossings are to the right, so the network is
    stable exactly for ``tau < min_k tau*(lambda_k) = tau*(lambda_n)`` when it is connected. A
    disconnected network has a second zero mode (a drifting distance) at every delay: margin 0.

    Examples
    --------
    >>> dm = delay_margin("pcycle:11:4")
    >>> round(dm.tau_max, 6), dm.stable_at_tau
    (0.244215, True)
    """
    beta = check_positive("beta", beta)
    tau = check_positive("tau", tau)
    lam = _eigenvalues(graph_or_eigenvalues)
    ceiling = stability_ceiling(beta, tau)
    lam_n = float(lam[-1]) if lam.size else 0.0
    if lam.size < 2:
        raise InvalidParameterError(f"a platoon needs at least 2 vehicles, got {lam.size} eigenvalue(s)")
    if lam_n <= 0 or lam[1] <= 1e-9 * lam_n:  # relative, as in check_spectrum: tiny weights are not zero
        return DelayMargin(0.0, lam_n, None, beta, tau, False, 0.0, ceiling,
                           "the graph is disconnected: lambda_2 = 0 at every delay")
    t_max = float(mode_delay_margin(lam_n, beta))
    return DelayMargin(t_max, lam_n, float(crossing_frequency(lam_n, beta)), beta, tau, tau < t_max,
                       t_max / tau, ceiling)


def report_delay_margin(report: object) -> DelayMargin:
    """The delay margin of the network of a :class:`risk_core.RiskReport` (its eigenvalues and parameters).

    Eigenvalues the report did not compute (NaN: ``lambda_n`` alone proved instability) are not needed:
    only ``lambda_2 > 0`` (connected) and ``lambda_n`` matter.

    Parameters
    ----------
    report : RiskReport
        From :func:`risk_core.assess_risk`; its ``eigenvalues`` and ``parameters`` (``beta``, ``tau``).

    Returns
    -------
    DelayMargin

    Examples
    --------
    The unweighted path of 4 vehicles has ``lambda_n = 2 + sqrt(2)``; the stability ceiling at the delay
    margin is that eigenvalue again (``tau*`` inverts the ceiling):

    >>> import numpy as np
    >>> from risk_core import assess_risk, stability_ceiling
    >>> dm = report_delay_margin(assess_risk("path:4"))
    >>> round(dm.tau_max, 6), dm.stable_at_tau, round(dm.ratio, 2)
    (0.429679, True, 42.97)
    >>> bool(np.isclose(dm.lambda_max, 2 + np.sqrt(2), rtol=1e-14, atol=0))
    True
    >>> round(stability_ceiling(dm.beta, dm.tau_max) / dm.lambda_max, 12)
    1.0
    """
    if not (hasattr(report, "eigenvalues") and hasattr(report, "parameters")):
        raise InvalidParameterError(f"report must be a RiskReport (risk_core.assess_risk), got {type(report).__name__}")
    lam = np.asarray(report.eigenvalues, dtype=float)
    lam = np.where(np.isnan(lam), np.nanmax(lam), lam)
    p = report.parameters
    spectrum = getattr(getattr(report, "steady", None), "spectrum", None)
    if spectrum is None:
        return delay_margin(lam, beta=p.beta, tau=p.tau)
    # the sparse method's lambda_n is a Rayleigh quotient (a lower estimate): the margin from the enclosure's ends
    lam[-1] = spectrum.lambda_max_high
    dm = delay_margin(lam, beta=p.beta, tau=p.tau)
    return dm if dm.note else replace(dm, tau_max_upper=float(mode_delay_margin(spectrum.lambda_max_low, p.beta)))


def _eigenvalues(obj: object) -> np.ndarray:
    if isinstance(obj, np.ndarray) and obj.ndim == 1 and obj.dtype.kind == "f":
        lam = np.sort(check_array("eigenvalues", obj, ndim=1))
        if lam.size and lam[0] < -1e-9 * max(1.0, float(lam[-1])):
            raise InvalidParameterError(f"eigenvalues of a Laplacian must be >= 0, got {float(lam[0])!r}")
        return lam
    pg = as_graph(obj)
    return np.linalg.eigvalsh(pg.laplacian())


def _positive_array(name: str, value: object) -> np.ndarray:
    x = check_array(name, value)
    if np.any(x <= 0):
        bad = float(x[x <= 0].flat[0])
        raise InvalidParameterError(f"{name} must be positive (drop the zero mode), got {bad!r}")
    return x
