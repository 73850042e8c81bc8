r"""Extreme Laplacian eigenpairs without dense eigendecompositions, with certified error bounds.

Used by the sparse exact risk (:mod:`risk_core.sparse_statistics`), and by the sparse lambda_2 formulation
and the certificate of ``netdesign.design`` (which re-exports these names from ``netdesign.design.eigen``).
Small problems (``n <= DENSE_EIG_MAX_N``) use ``numpy``/``scipy`` dense solvers, which are faster there and
exact to rounding.

Certified bounds (:func:`certified_extremes`)
---------------------------------------------
For a symmetric ``L`` with ``L 1 = 0`` and a Ritz pair ``(theta, v)``:

* ``lambda_2 <= rho(v)`` for the Rayleigh quotient ``rho`` of ``v`` projected onto
  ``1^perp`` (Courant-Fischer), and ``lambda_n >= rho(v_n)``;
* ``lambda_2 >= sigma`` if ``L - sigma I`` has exactly one negative eigenvalue (the
  zero one), and ``lambda_n <= sigma`` if ``L - sigma I`` has ``n`` negative
  eigenvalues. The counts come from Sylvester's law of inertia applied to a sparse
  ``L D L^T`` factorisation (SuperLU with diagonal pivots and a symmetric ordering;
  the factorisation is rejected, and the dense solver used instead, if SuperLU had to
  pivot off the diagonal). ``sigma`` is the Ritz value minus (plus) its residual
  norm ``||L v - theta v||``, which bounds the distance to the nearest eigenvalue.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from risk_core.exceptions import InvalidParameterError
from risk_core.serialization import Record

__all__ = ["DENSE_EIG_MAX_N", "CertifiedSpectrum", "certified_extremes", "gershgorin_max", "inertia_below",
           "lowest_on_complement", "spectrum_enclosure"]

#: Up to this many vehicles the dense symmetric eigensolver is used (faster and exact to rounding).
DENSE_EIG_MAX_N = 400


def _check_laplacian(lap: object) -> None:
    """A square matrix (numpy or scipy sparse) of at least 2 x 2 with finite entries, or an error naming it."""
    shape = getattr(lap, "shape", None)
    if not (sp.issparse(lap) or isinstance(lap, np.ndarray)) or shape is None or len(shape) != 2 \
            or shape[0] != shape[1] or shape[0] < 2:
        raise InvalidParameterError(f"lap must be a square Laplacian matrix (numpy or scipy.sparse) of at least "
                                    f"2 x 2, got {type(lap).__name__} of shape {shape}")
    values = lap.data if sp.issparse(lap) else lap
    if values.dtype.kind not in "biuf" or not np.all(np.isfinite(values)):
        raise InvalidParameterError("lap must have finite real entries (no NaN or inf)")


def gershgorin_max(lap: sp.spmatrix) -> float:
    """``max_i 2 L_ii >= lambda_n`` for a Laplacian (Gershgorin discs)."""
    return float(2.0 * lap.diagonal().max(initial=0.0))


def _start_vector(n: int) -> np.ndarray:
    return np.cos(np.arange(n) * 0.7071) + 0.1  # deterministic ARPACK start (no hidden randomness)


def lowest_on_complement(lap: sp.spmatrix, k: int, *, shift: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` smallest eigenpairs of a connected graph's Laplacian on ``1^perp``.

    Returns ``(values, vectors)``; vectors are orthonormal and orthogonal to ``1``.
    ``shift > 0``: the shift-invert pole is ``-shift`` (a guess of ``lambda_2`` helps).
    """
    n = lap.shape[0]
    k = min(k, n - 1)
    if n <= DENSE_EIG_MAX_N or k >= n // 3:
        vals, vecs = sla.eigh(lap.toarray(), subset_by_index=[1, k], driver="evr")
    else:
        sigma = -(shift if shift and shift > 0 else 1e-3 * float(lap.diagonal().mean()))
        vals, vecs = spla.eigsh(lap.tocsc(), k=k + 1, sigma=sigma, which="LM", v0=_start_vector(n), tol=1e-12)
        order = np.argsort(vals)
        vals, vecs = vals[order][1:], vecs[:, order][:, 1:]
    vecs = vecs - vecs.mean(axis=0)
    q, _ = np.linalg.qr(vecs)
    return vals, q


def inertia_below(mat: sp.spmatrix, *, ordering: str = "MMD_AT_PLUS_A") -> int | None:
    """Number of negative eigenvalues of a sparse symmetric matrix (Sylvester), or ``None``.

    ``None`` when SuperLU could not keep a symmetric, diagonal pivoting (then the
    triangular factors do not give the inertia) or the matrix is singular. ``ordering`` is
    SuperLU's ``permc_spec`` (``"NATURAL"`` is faster for matrices that are already banded).
    """
    try:
        lu = spla.splu(sp.csc_matrix(mat), permc_spec=ordering, diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
    except RuntimeError:
        return None
    if not np.array_equal(lu.perm_r, lu.perm_c):
        return None
    d = lu.U.diagonal()
    if np.any(d == 0) or not np.all(np.isfinite(d)):
        return None
    return int(np.count_nonzero(d < 0))


@dataclass(frozen=True)
class CertifiedSpectrum(Record):
    """``lambda_2`` and ``lambda_n`` with certified enclosures.

    Attributes
    ----------
    lambda2, lambda_max : float
        Best estimates (Rayleigh quotients, or dense eigenvalues).
    lambda2_low, lambda2_high, lambda_max_low, lambda_max_high : float
        Certified enclosures (equal to the estimates, up to rounding, for the dense method).
    method : str
        ``"dense"`` (``numpy.linalg.eigvalsh``) or ``"sparse"`` (ARPACK + residual + inertia).
    """

    lambda2: float
    lambda2_low: float
    lambda2_high: float
    lambda_max: float
    lambda_max_low: float
    lambda_max_high: float
    method: str


def _dense(lap: sp.spmatrix) -> CertifiedSpectrum:
    lam = np.linalg.eigvalsh(lap.toarray())
    return CertifiedSpectrum(float(lam[1]), float(lam[1]), float(lam[1]), float(lam[-1]), float(lam[-1]),
                             float(lam[-1]), "dense")


def certified_extremes(lap: sp.spmatrix, *, dense_max_n: int = DENSE_EIG_MAX_N) -> CertifiedSpectrum:
    """``lambda_2`` and ``lambda_n`` of a Laplacian with certified error bounds (see the module notes).

    Falls back to the dense solver when an inertia count is not available or does not
    confirm the Ritz values (e.g. a disconnected graph).

    Parameters
    ----------
    lap : scipy sparse matrix or ndarray, shape (n, n)
        A Laplacian.
    dense_max_n : int, default DENSE_EIG_MAX_N
        Up to this ``n`` the dense solver is used.

    Returns
    -------
    CertifiedSpectrum

    Examples
    --------
    The unweighted path of ``n`` vehicles has ``lambda_k = 4 sin(pi (k - 1) / (2 n))**2``; with
    ``dense_max_n`` below ``n`` the sparse method runs, and its enclosures are narrow:

    >>> import numpy as np
    >>> from risk_core import graph_from_spec
    >>> n = 200
    >>> cs = certified_extremes(graph_from_spec(f"path:{n}").laplacian_sparse(), dense_max_n=100)
    >>> cs.method
    'sparse'
    >>> bool(np.isclose(cs.lambda2, 4 * np.sin(np.pi / (2 * n)) ** 2, rtol=1e-10, atol=0))
    True
    >>> bool(np.isclose(cs.lambda_max, 4 * np.cos(np.pi / (2 * n)) ** 2, rtol=1e-12, atol=0))
    True
    >>> bool(cs.lambda2_high - cs.lambda2_low < 1e-12), bool(cs.lambda_max_high - cs.lambda_max_low < 1e-12)
    (True, True)
    """
    _check_laplacian(lap)
    n = lap.shape[0]
    if n <= dense_max_n:
        return _dense(lap)
    lap = sp.csc_matrix(lap)
    ones = np.ones(n) / np.sqrt(n)
    try:
        _, v2 = lowest_on_complement(lap, 1)
    except (spla.ArpackNoConvergence, RuntimeError, ValueError):
        return _dense(lap)
    v = v2[:, 0] - ones * (ones @ v2[:, 0])
    v /= np.linalg.norm(v)
    rho2 = float(v @ (lap @ v))
    res2 = float(np.linalg.norm(lap @ v - rho2 * v))
    try:
        _, vn = spla.eigsh(lap, k=1, sigma=1.01 * gershgorin_max(lap) + 1e-300, which="LM", v0=_start_vector(n),
                              tol=1e-12)
        x = vn[:, 0] / np.linalg.norm(vn[:, 0])
    except spla.ArpackNoConvergence as exc:
        if exc.eigenvectors.shape[1] == 0:
            return _dense(lap)
        x = exc.eigenvectors[:, 0] / np.linalg.norm(exc.eigenvectors[:, 0])
    rhon = float(x @ (lap @ x))
    resn = float(np.linalg.norm(lap @ x - rhon * x))
    top = gershgorin_max(lap)
    eps = 64 * np.finfo(float).eps * max(top, 1e-300)
    low2 = rho2 - res2 - eps
    eye = sp.identity(n, format="csc")
    # lambda_2 >= low2: exactly one eigenvalue (0) below low2.
    ok2 = low2 > 0 and inertia_below(lap - low2 * eye) == 1
    highn = min(rhon + resn + eps, top)
    okn = highn == top or inertia_below(lap - highn * eye) == n
    if not (ok2 and okn):
        return _dense(lap)
    # The Rayleigh quotients bound lambda_2 from above and lambda_n from below up to their rounding (same pad).
    return CertifiedSpectrum(rho2, float(low2), float(rho2 + eps), rhon, float(max(rhon - eps, low2)), float(highn),
                             "sparse")


def _lambda2_operator(lap: sp.csc_matrix) -> spla.LinearOperator:
    """``L^+`` on ``1^perp`` of a connected graph's Laplacian: ground vehicle 0, solve, centre."""
    n = lap.shape[0]
    lu = spla.splu(sp.csc_matrix(lap[1:, 1:]), permc_spec="MMD_AT_PLUS_A")

    def matvec(x: np.ndarray) -> np.ndarray:
        x = np.ravel(x) - np.mean(x)
        y = np.concatenate([[0.0], lu.solve(x[1:])])
        return y - y.mean()

    return spla.LinearOperator((n, n), matvec=matvec, dtype=float)


def _mohar_lower(lap: sp.csr_matrix) -> float:
    """``lambda_2 >= 4 w_min / (n (n - 1))`` for a connected graph (Mohar's ``4 / (n D)``, ``D <= n - 1``)."""
    n = lap.shape[0]
    off = -sp.triu(lap, 1).data
    off = off[off > 0]
    return 4.0 * float(off.min()) / (n * (n - 1.0)) if off.size else 0.0


def _lanczos_top(lap: sp.csc_matrix, steps: int = 160) -> float:
    """Largest Ritz value of ``steps`` plain Lanczos steps: an estimate of ``lambda_n`` (checked by the caller)."""
    n = lap.shape[0]
    q = _start_vector(n) * np.where(np.arange(n) % 2, -1.0, 1.0)
    q /= np.linalg.norm(q)
    q_prev, beta_prev = np.zeros(n), 0.0
    alphas, betas = [], []
    for _ in range(min(steps, n)):
        w = lap @ q - beta_prev * q_prev
        alpha = float(q @ w)
        w -= alpha * q
        beta = float(np.linalg.norm(w))
        alphas.append(alpha)
        if beta <= 1e-14 * max(abs(alpha), 1e-300):
            break
        betas.append(beta)
        q_prev, q, beta_prev = q, w / beta, beta
    return float(sla.eigvalsh_tridiagonal(np.array(alphas), np.array(betas[:len(alphas) - 1]))[-1])


def _top_by_inertia(lap: sp.csc_matrix, top: float, rtol: float) -> tuple[float, float]:
    """``(low, high)`` with ``low <= lambda_n <= high`` and ``high - low <= rtol high`` where the inertia counts
    allow it: a Lanczos estimate, a bracket confirmed by inertia counts, then bisection."""
    n = lap.shape[0]
    eye = sp.identity(n, format="csc")

    def count(sigma: float) -> int | None:
        return inertia_below(lap - sigma * eye, ordering="NATURAL")

    guess = min(_lanczos_top(lap), top)
    low = guess * (1 - 1e-9)
    if count(low) == n:
        low = 0.0  # the estimate was above lambda_n (rounding): fall back to the whole range
    high, gap = top, 1e-6 * guess
    while gap < top - low:
        c = count(low + gap)
        if c == n:
            high = low + gap
            break
        if c is not None:
            low = low + gap
        gap *= 16
    while high - low > rtol * high:
        mid = 0.5 * (low + high)
        c = count(mid)
        if c is None:
            break
        low, high = (low, mid) if c == n else (mid, high)
    return low, high


def spectrum_enclosure(lap: sp.spmatrix, *, rtol: float = 1e-7, top_rtol: float = 1e-6) -> CertifiedSpectrum:
    """A certified enclosure of ``lambda_2`` and ``lambda_n`` of a **connected** graph, cheaply.

    ``lambda_2`` as in :func:`certified_extremes` (Rayleigh quotient, residual bound, Sylvester inertia),
    but from the largest eigenvalue of ``L^+`` on ``1^perp`` (a grounded sparse LU, tolerance ``rtol``), which
    converges fast even when ``lambda_2`` is tiny; if the inertia does not confirm it, Mohar's analytic
    ``lambda_2 >= 4 w_min / (n (n - 1))``. ``lambda_n`` by bisection on Sylvester inertia counts from a
    Lanczos estimate (within Gershgorin's bound), to relative width ``top_rtol`` (Lanczos alone converges
    slowly on the clustered top of a long path's spectrum).
    ``method`` is ``"enclosure"``.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> n = 500
    >>> lap = sp.diags([-np.ones(n - 1), np.r_[1, 2 * np.ones(n - 2), 1], -np.ones(n - 1)], [-1, 0, 1])
    >>> c = spectrum_enclosure(lap)  # path: lambda_k = 2 - 2 cos(pi (k - 1) / n)
    >>> bool(c.lambda2_low <= 2 - 2 * np.cos(np.pi / n) <= c.lambda2_high)
    True
    >>> bool(c.lambda_max_low <= 2 - 2 * np.cos(np.pi * (n - 1) / n) <= c.lambda_max_high)
    True
    """
    _check_laplacian(lap)
    lap = sp.csc_matrix(lap)
    n = lap.shape[0]
    eye = sp.identity(n, format="csc")
    top = gershgorin_max(lap)
    slack = 64 * np.finfo(float).eps * max(top, 1e-300)
    start = _start_vector(n)
    try:
        _, vec = spla.eigsh(_lambda2_operator(lap), k=1, which="LA", v0=start - start.mean(), tol=rtol)
        v = vec[:, 0] - vec[:, 0].mean()
        v /= np.linalg.norm(v)
        rho2 = float(v @ (lap @ v))
        low2 = rho2 - float(np.linalg.norm(lap @ v - rho2 * v)) - slack
        if not (low2 > 0 and inertia_below(lap - low2 * eye) == 1):
            low2 = _mohar_lower(lap.tocsr())
    except (spla.ArpackNoConvergence, RuntimeError, ValueError):
        rho2, low2 = float("nan"), _mohar_lower(lap.tocsr())
    rhon, highn = _top_by_inertia(lap, top, top_rtol)
    return CertifiedSpectrum(rho2, float(low2), float(rho2 + slack), float(rhon), float(rhon), float(highn), "enclosure")
