"""The rows of the risk lower bound at the reference design and their tangent certificates (:mod:`.lower_bound`).

First the aggregate row with the segment ``X`` (:func:`.bound_rows._segment_x`); where its certificate is not
within ``_CLOSE`` of the reference, the tangent-optimal ``X`` rows of :mod:`.bound_xsdp` with their
second-order certificate (:mod:`.bound_descent`), then segment rows with larger pair-weight floors (not where
the saddle stage of :mod:`.bound_saddle` follows from the SDP row).
"""

from __future__ import annotations

import numpy as np

from netdesign.design.riskmin.bound_certificate import _certified_at, _Setup
from netdesign.design.riskmin.bound_descent import certified_minimum
from netdesign.design.riskmin.bound_multipliers import with_floor
from netdesign.design.riskmin.bound_newton import NEWTON_MAX_M
from netdesign.design.riskmin.bound_rows import _aggregate_parts, _pair_rows, _Row, _row_from_x, _segment_x
from netdesign.design.riskmin.bound_saddle import SaddleStart
from netdesign.design.riskmin.bound_xsdp import XSDP_MAX_N, xsdp_candidates
from netdesign.design.spec import DesignSpec

__all__: list[str] = []

#: Stop the cutting-plane rounds once the bound is within this relative distance of the reference design.
_CLOSE = 5e-3
#: Pair-weight floors tried for the tangent-optimal ``X`` rows (:mod:`.bound_xsdp`).
_XSDP_FLOORS = (0.1,)
#: Pair-weight floors tried for further segment-X rows when the first is not close.
_SEGMENT_FLOORS = (0.5, 1.0)


#: Work budget (flops, estimated) of the projected-Newton row minimisations; the first row is always minimised
#: (:func:`_newton_rows_count`).
_NEWTON_FLOPS = 3e11


def minimises_rows(spec: DesignSpec) -> bool:
    """Whether the bound minimises its reference rows over the polytope by projected Newton (:mod:`.bound_newton`):
    above the sizes of the tangent-optimal ``X`` and its SLSQP descent, up to ``NEWTON_MAX_M`` free edges."""
    return spec.n > XSDP_MAX_N and spec.m <= NEWTON_MAX_M


def _newton_rows_count(spec: DesignSpec) -> int:
    """How many rows :func:`_newton_rows` may minimise: at least one, more while ``6 (m^3 / 3 + 12 n^3)`` flops
    each (six Newton steps) stay within ``_NEWTON_FLOPS`` (band:300:5: all three; band:1000:5: one)."""
    if not minimises_rows(spec):
        return 0
    return max(1, int(_NEWTON_FLOPS // (6.0 * (spec.m**3 / 3.0 + 12.0 * spec.n**3))))


def _close(st: _Setup, value: float) -> bool:
    """Whether ``value`` is within ``_CLOSE`` of the feasible reference design (``st``: the bound's setup)."""
    return st.feasible_ref and value >= (1 - _CLOSE) * st.reference_value()


def _reference_rows(spec: DesignSpec, budget: float, st: _Setup, p_ref: np.ndarray, *, saddle_next: bool = False
                    ) -> tuple[list[_Row], list[float], bool, SaddleStart | None]:
    """The rows at the reference design and the certified value of each one's tangent there (no relaxation).

    First the aggregate row with the segment ``X``; if its certificate is not within ``_CLOSE`` of
    the reference, the tangent-optimal ``X`` rows (:mod:`.bound_xsdp`, small ``n``), then the
    segment rows with larger pair-weight floors, unless the saddle stage follows from the SDP row (``saddle_next``:
    its free pair weights contain them; on ``geometric:30:6:S`` they certified nothing). Falls back to
    the per-pair rows when no aggregate minorant can be fitted (then ``pair_rounds``). The last item
    is where the saddle stage may start (the SDP row, its minimiser and its certified value), or None.
    """
    agg = _aggregate_parts(spec, st.ref, p_ref, st.grid, st.poles, st.ell)
    row = None if agg is None else _row_from_x(spec, agg, _segment_x(agg))
    if row is None:
        return _pair_rows(spec, st.ref, st.grid, st.poles), [], True, None
    rows = [row]
    values = [st.to_value(min(_certified_at(spec, budget, rows, st.poles, st.s, st.ref), st.split))]
    if _close(st, values[0]) or st.objective != "worst" or _newton_rows_count(spec) == 1:
        return rows, values, False, None  # (the one row the projected Newton minimises is this one)
    warm = None
    # the SDP row even where the saddle stage could start from the segment row (its SCS master, above 40 vehicles:
    # geometric:60:6:1 / :2 8.16 / 10.55 % from it, 8.13 / 10.54 % from the SDP row, which costs 10-12 s CPU): the
    # stage stops at its 5 % goal, and communities:48:3:1 (budget 300) certified 2.34 % so, 1.56 % with the SDP row
    if spec.n <= XSDP_MAX_N:
        warm = _add_xsdp_rows(spec, budget, st, p_ref, rows, values)
    if _close(st, max(values)) or (saddle_next and warm is not None):
        return rows, values, False, warm
    # more weight on every pair: the weighting loses a little, the segment X gains much where the
    # active pairs' measure is spread (band:1000:5: h(w0) from 0.29 to 0.81 of the objective)
    for floor in _SEGMENT_FLOORS:
        agg_f = _aggregate_parts(spec, st.ref, with_floor(p_ref, floor), st.grid, st.poles, st.ell)
        row = None if agg_f is None else _row_from_x(spec, agg_f, _segment_x(agg_f))
        if row is not None:
            rows.append(row)
            values.append(st.to_value(min(_certified_at(spec, budget, [row], st.poles, st.s, st.ref), st.split)))
    return rows, values, False, warm


def _add_xsdp_rows(spec: DesignSpec, budget: float, st: _Setup, p_ref: np.ndarray, rows: list[_Row],
                   values: list[float]) -> SaddleStart | None:
    """Rows with the SDP's ``X`` (:func:`.bound_xsdp.xsdp_candidates`) and their certified values, appended in place.

    Their tangent at the reference, and the second-order certificate at the minimiser of their
    maximum (:mod:`.bound_descent`). Returns the saddle stage's warm start (the last floor's aggregate,
    the SDP's ``X``, the minimiser and the certified value there, ``/ c1`` units), or None.
    """
    warm = None
    for floor in _XSDP_FLOORS:
        agg_f = _aggregate_parts(spec, st.ref, with_floor(p_ref, floor), st.grid, st.poles, st.ell)
        xs = [] if agg_f is None else xsdp_candidates(spec, budget, st.ref, agg_f, st.ref_obj)
        new = [(xr, row) for xr in xs if (row := _row_from_x(spec, agg_f, xr)) is not None]
        for _, row in new:
            rows.append(row)
            values.append(st.to_value(min(_certified_at(spec, budget, [row], st.poles, st.s, st.ref), st.split)))
        if new:
            g, w_min = certified_minimum(spec, budget, [row for _, row in new], st.poles, st.s, st.ref)
            values.append(st.to_value(min(g, st.split)))
            warm = SaddleStart(agg_f, new[0][0], w_min, g)
    return warm
