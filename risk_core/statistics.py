"""Exact steady-state statistics of the inter-vehicle distances.

With ``L = Q diag(lambda) Q^T`` and ``c1 = g**2 tau**3 / (2 pi)`` the distances
``d_j = x_j - x_{j-1}`` (pair j = 1..n-1) are jointly Gaussian with mean ``d``
and covariance ``Sigma = c1 E diag(f_k) E^T``, ``E[j, k] = q_k[j] - q_k[j-1]``,
``f_k = f(lambda_k tau, beta tau)``, summed over the non-zero modes.
"""

from __future__ import annotations

import numpy as np

from risk_core._limits import check_memory, dense_eigh_bytes
from risk_core._validation import check_choice, check_platoon
from risk_core.delay_integral import delay_integral
from risk_core.exceptions import InvalidParameterError
from risk_core.graphs import PlatoonGraph, as_graph
from risk_core.stability import StabilityReport, check_spectrum, stability_ceiling
from risk_core.steady_state_result import SteadyState, unstable_state, variance_constant

__all__ = ["METHODS", "SPARSE_MIN_N", "SteadyState", "distance_covariance", "steady_state", "variance_constant"]

#: ``method=`` values of :func:`steady_state`.
METHODS = ("auto", "dense", "sparse")
#: ``method="auto"`` uses the sparse method from this many vehicles on (when it applies).
SPARSE_MIN_N = 1500


def steady_state(graph: object, *, tau: float = 0.01, beta: float = 1 / 3, g: float = 1.0,
                 method: str = "auto") -> SteadyState:
    """Stationary statistics of every inter-vehicle distance (eq. steady_state_var).

    Parameters
    ----------
    graph : graph-like
        Anything :func:`risk_core.as_graph` accepts (Laplacian, adjacency matrix,
        networkx graph, edge list, SPEC string).
    tau : float, default 0.01
        Communication delay.
    beta : float, default 1/3
        Position-feedback gain.
    g : float, default 1.0
        Disturbance intensity.
    method : {"auto", "dense", "sparse"}, default "auto"
        ``"dense"``: eigendecomposition of the Laplacian, ``O(n^3)`` time and ``O(n^2)`` memory, exact to
        rounding. ``"sparse"``: pair coordinates with a certified expansion of f
        (:mod:`risk_core.sparse_statistics`), ``O(n b^2)`` for graphs whose edges link vehicles at most
        :data:`risk_core.sparse_statistics.MAX_SPAN` places apart (plus a few long edges), every sigma_j^2
        within a proven relative ``error_bound`` (about 1e-10). ``"auto"``: sparse from
        :data:`SPARSE_MIN_N` vehicles on where it applies, dense otherwise.

    Returns
    -------
    SteadyState

    Notes
    -----
    ``sigma_j**2 = c1 sum_{k>=2} (e_j^T q_k)**2 f(lambda_k tau, beta tau)``. When the
    spectrum is unstable every sigma is ``inf``. When the graph is disconnected,
    pairs whose vehicles lie in different components have ``sigma = inf`` (their
    distance drifts like a random walk); pairs inside a component keep their
    finite stationary variance.

    References
    ----------
    Paper, eq. (steady_state_var).

    Examples
    --------
    >>> s = steady_state("complete:2", tau=0.01, beta=1/3, g=1.0)
    >>> from risk_core import delay_integral
    >>> c1 = 0.01**3 / (2 * 3.141592653589793)
    >>> bool(abs(s.sigma[0]**2 - 2 * c1 * delay_integral(2 * 0.01, 0.01 / 3)) < 1e-12)
    True
    """
    tau, beta, g = check_platoon(tau=tau, beta=beta, g=g)
    check_choice("method", method, METHODS)
    c1 = variance_constant(tau=tau, g=g)
    pg: PlatoonGraph = as_graph(graph)
    check_memory(f"the sparse Laplacian of {pg.n} vehicles", 64.0 * pg.n + 64.0 * len(pg.weights),
                 hint="vehicles are numbered 0..n-1, so n is the largest node number + 1")
    degree = pg.degrees()
    if not np.all(np.isfinite(degree)):
        i = int(np.argmax(~np.isfinite(degree)))
        raise InvalidParameterError(f"edge weights up to {pg.weights.max():.3g} overflow: the weighted degree of "
                                    f"vehicle {i} is not finite in floating point; use smaller weights")
    if pg.n > 2 and len(pg.weights) and (method == "sparse" or (method == "auto" and pg.n >= SPARSE_MIN_N)):
        from risk_core.sparse_steady_state import sparse_steady_state  # scipy only when it can apply

        sparse = sparse_steady_state(pg, tau=tau, beta=beta, g=g, c1=c1, forced=method == "sparse")
        if sparse is not None:
            return sparse
    early = _unstable_before_eigh(pg, tau=tau, beta=beta, g=g)
    if early is not None:
        return early
    check_memory(f"the exact risk of {pg.n} vehicles (a dense {pg.n} x {pg.n} eigendecomposition)",
                 dense_eigh_bytes(pg.n), hint="the exact statistics need every eigenvector of the Laplacian")
    lam, q = np.linalg.eigh(pg.laplacian())
    labels = pg.components()
    n_comp = int(labels.max()) + 1
    lam[:n_comp] = 0.0  # exactly as many zero modes as components
    lam = np.maximum(lam, 0.0)
    modes = q[1:, :] - q[:-1, :]
    f = np.full(pg.n, np.inf)
    try:
        f[n_comp:] = delay_integral(lam[n_comp:] * tau, beta * tau)
    except InvalidParameterError as exc:
        raise InvalidParameterError(f"tau = {tau:g}, beta = {beta:g} with lambda_{n_comp + 1} = {lam[n_comp]:.6g}: "
                                    f"{exc}") from None
    if n_comp > 1:
        # no links at all (n components): the whole spectrum, whose check says so ([0.0] alone was refused)
        report = check_spectrum(np.concatenate([[0.0], lam[n_comp:]]) if n_comp < pg.n else lam, beta=beta, tau=tau)
        detail = report.message if not report.stable else "each component is stable on its own"
        report = StabilityReport(False, report.ceiling, 2, 0.0,
                                 f"the graph has {n_comp} connected components; {detail}")
    else:
        report = check_spectrum(lam, beta=beta, tau=tau)
    notes = [""] * (pg.n - 1)
    unstable_modes = ~np.isfinite(f[n_comp:])
    if unstable_modes.any():
        sigma = np.full(pg.n - 1, np.inf)
        notes = [f"unstable: {report.message}"] * (pg.n - 1)
    else:
        e = modes[:, n_comp:]
        sigma = np.sqrt(c1 * (e * e) @ f[n_comp:])
        for j in range(pg.n - 1):
            if labels[j] != labels[j + 1]:
                sigma[j] = np.inf
                notes[j] = (f"vehicles {j} and {j + 1} are in different connected components: "
                            "their distance has no stationary distribution")
    return SteadyState(lam, f, sigma, report, tuple(notes), n_comp, modes, c1)


_EARLY_CHECK_MIN_N = 64  # below this the dense eigendecomposition is instant: no shortcut needed


def _largest_eigenvalue(pg: PlatoonGraph) -> float | None:
    """``lambda_n`` of the sparse Laplacian by Lanczos (ARPACK); None if it does not converge."""
    from scipy.sparse.linalg import ArpackError, eigsh

    try:
        return float(eigsh(pg.laplacian_sparse(), k=1, which="LA", return_eigenvectors=False, tol=1e-12)[0])
    except (ArpackError, RuntimeError):
        return None


def _unstable_before_eigh(pg: PlatoonGraph, *, tau: float, beta: float, g: float) -> SteadyState | None:
    """An unstable verdict from cheap bounds on ``lambda_n``, before any dense work; None when not decided.

    Gershgorin gives ``lambda_n <= 2 max_i d_i`` (weighted degrees): below the ceiling, the spectrum is
    stable as far as ``lambda_n`` goes and the dense path decides the rest. Otherwise ``lambda_n`` of the
    sparse Laplacian (Lanczos) decides. Only for connected graphs with at least ``_EARLY_CHECK_MIN_N``
    vehicles; the eigenvalues other than ``lambda_1 = 0`` and ``lambda_n`` are then not computed (NaN).
    """
    if pg.n < _EARLY_CHECK_MIN_N or len(pg.weights) == 0:
        return None
    ceiling = stability_ceiling(beta, tau)
    degree = pg.degrees()
    if 0 < ceiling and 2.0 * degree.max() < ceiling:
        return None
    if int(pg.components().max()) > 0:
        return None  # disconnected: the dense path reports the components
    lam_n = _largest_eigenvalue(pg)
    if lam_n is None or (ceiling > 0 and lam_n < ceiling * (1 + 1e-9)):
        return None
    return unstable_state(pg, lam_n, tau=tau, beta=beta, g=g)


def distance_covariance(graph: object, *, tau: float = 0.01, beta: float = 1 / 3, g: float = 1.0) -> np.ndarray:
    """Covariance of the n-1 inter-vehicle distances, shape (n-1, n-1), by the dense method. See :func:`steady_state`.

    Examples
    --------
    >>> cov = distance_covariance("complete:3")
    >>> cov.shape, bool(np.allclose(cov, cov.T))
    ((2, 2), True)
    """
    return steady_state(graph, tau=tau, beta=beta, g=g, method="dense").covariance()
