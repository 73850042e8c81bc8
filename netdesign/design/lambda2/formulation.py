"""Which SDP formulation a lambda_2 design uses (dense or sparse), and how long one design takes.

:func:`choose_formulation` picks the sparse formulation (:mod:`netdesign.design.lambda2.sdp_sparse`) for
large sparse candidate sets and the dense one (:mod:`netdesign.design.lambda2.sdp`) otherwise;
:func:`estimate_seconds` is the run-time estimate that the long-run rule of the command line uses.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from netdesign.design.lambda2.sdp_sparse import SparseMaxLambda2Program, SparseMinBudgetProgram
from netdesign.design.spec import DesignSpec

__all__ = [
    "ESTIMATE_NOTICE_SECONDS",
    "FORMULATIONS",
    "SPARSE_MAX_DENSITY",
    "SPARSE_MIN_N",
    "Formulation",
    "choose_formulation",
    "estimate_seconds",
]

Formulation = Literal["dense", "sparse"]
FORMULATIONS: tuple[Formulation, ...] = ("dense", "sparse")

#: The sparse formulation is chosen automatically from this many vehicles on ...
SPARSE_MIN_N = 30
#: ... for candidate sets with at most this fraction of the n(n-1)/2 possible edges.
SPARSE_MAX_DENSITY = 0.25
#: Designs estimated to take longer than this print a one-line estimate on stderr first.
ESTIMATE_NOTICE_SECONDS = 10.0


def _density(spec: DesignSpec) -> float:
    m = spec.m + int(np.count_nonzero(spec.fixed_weights > 0))
    return m / (spec.n * (spec.n - 1) / 2)


def choose_formulation(spec: DesignSpec) -> Formulation:
    """``"sparse"`` for sparse candidate sets (``n >= SPARSE_MIN_N``, density <= ``SPARSE_MAX_DENSITY``), else ``"dense"``.

    Measured in ``benchmarks/bench_design.py``: the sparse formulation is 50-100x faster
    on band candidates; on complete candidates its LMI has no sparsity to exploit and the
    dense one (with SCS) is faster.
    """
    return "sparse" if spec.n >= SPARSE_MIN_N and _density(spec) <= SPARSE_MAX_DENSITY else "dense"


def estimate_seconds(spec: DesignSpec, formulation: Formulation, *,
                     program: SparseMaxLambda2Program | SparseMinBudgetProgram | None = None) -> float:
    """A rough wall-time estimate of one design (2 shared cores; fitted to the benchmark's runs).

    The sparse formulation's cost is set by the cliques of its LMI
    (:meth:`SparseMaxLambda2Program.estimated_seconds`; ``program``: an already built one);
    the dense one's by ``n``.
    """
    if formulation == "sparse":
        return 0.2 + (program or SparseMaxLambda2Program(spec)).estimated_seconds()
    return 2.0 + 7e-5 * spec.n ** 2 * max(1.0, 4.0 / max(_density(spec), 1e-3)) ** 0.5
