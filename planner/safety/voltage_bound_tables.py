"""The rested voltage bound (:func:`planner.safety.voltage_bound.rested_voltage_bound`) of a
cell whose curves are all SOC tables, with the same numbers and fewer steps (issue 17: a
re-plan computes a bound for every new row). Pure computation.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from typing import cast

from planner.battery.parameters import PackParams, SocTable
from planner.battery.parameters.cell import RESISTANCE_FLOOR_OHM
from planner.safety.voltage_ranges import (
    BOUND_SLACK_V,
    Piece,
    VoltageBound,
    interp_linear,
    unavailable_max_as,
)

__all__ = ["bound_on_tables"]


class _Ends:
    """One SOC table's range on intervals ``[lo, hi]`` with a fixed ``hi``: ``curve_range``'s
    points (the value at ``lo``, the value at ``hi``, the knots inside, in that order), its
    value and knot index at ``hi`` found once."""

    __slots__ = ("hi_index", "hi_value", "xs", "ys")

    def __init__(self, table: SocTable, hi: float) -> None:
        self.xs, self.ys = table.soc, table.values
        self.hi_value = interp_linear(hi, self.xs, self.ys)
        self.hi_index = bisect.bisect_left(self.xs, hi)

    def _lo(self, lo: float) -> tuple[float, int]:
        xs, ys = self.xs, self.ys
        k = bisect.bisect_right(xs, lo)  # the knots inside start here (and _interp's k)
        if lo <= xs[0]:
            return ys[0], k
        if lo >= xs[-1]:
            return ys[-1], k
        x0, x1, y0, y1 = xs[k - 1], xs[k], ys[k - 1], ys[k]
        return y0 + (y1 - y0) * (lo - x0) / (x1 - x0), k

    def low(self, lo: float) -> float:
        """``curve_range(table, lo, hi)[0]``: the same comparisons as ``min`` of its points."""
        m, k = self._lo(lo)
        if self.hi_value < m:
            m = self.hi_value
        inside = self.ys[k : self.hi_index]
        if inside:
            y = min(inside)
            if y < m:
                m = y
        return m

    def high(self, lo: float) -> float:
        """``curve_range(table, lo, hi)[1]``: the same comparisons as ``max`` of its points."""
        m, k = self._lo(lo)
        if self.hi_value > m:
            m = self.hi_value
        inside = self.ys[k : self.hi_index]
        if inside:
            y = max(inside)
            if y > m:
                m = y
        return m


def bound_on_tables(
    pack: PackParams,
    pieces: Sequence[Piece],
    s0: float,
    multiplier: float,
    target_v: float,
    probe_s: float,
) -> VoltageBound | None:
    """:func:`rested_voltage_bound` of a cell whose curves are SOC tables: the same numbers,
    with each curve's end at ``s0`` found once per route instead of once per piece, and only
    the side of each range the bound uses (``min`` of a list is its first smallest element
    whichever other elements are compared, so the value is the one ``curve_range`` gives)."""
    cell = pack.cell
    q = float(pack.capacity_as)
    r_scale = pack.n_series / pack.n_parallel * (1.0 + pack.resistance_growth_frac)
    floor_rc = float(cell.rc_soc_floor)
    inv_eta = 1.0 / float(pack.converter_efficiency)
    b = min(max(s0, floor_rc), 1.0)
    tables = cast(
        tuple[SocTable, SocTable, SocTable, SocTable],
        (cell.voc_v, cell.r_series_ohm, cell.r_ts_ohm, cell.r_tl_ohm),
    )  # the caller checked
    ocv_t, r0_t = _Ends(tables[0], s0), _Ends(tables[1], s0)
    rts_t, rtl_t = _Ends(tables[2], b), _Ends(tables[3], b)
    charge = 0.0
    i_prev = 0.0  # largest current bound so far [A]
    v_low, where = math.inf, ""
    s_lo = s0
    for piece in pieces:
        d = float(piece.duration_s)
        if d <= 0.0:
            continue
        p = float(piece.power_w) * float(multiplier) * inv_eta
        if not (math.isfinite(p) and p >= 0.0):
            return None  # regeneration or a bad number: not bounded here
        i_j = p / target_v
        i_prev = max(i_prev, i_j)
        charge += p * (d + probe_s) / target_v
        unavail = unavailable_max_as(pack, i_prev)
        if unavail is None:
            return None
        s_lo = s0 - (charge + unavail) / q
        if not s_lo > 0.0:
            return None
        a = min(max(s_lo, floor_rc), 1.0)
        ocv_min = pack.n_series * ocv_t.low(s_lo)
        r0_max = r_scale * max(r0_t.high(s_lo), RESISTANCE_FLOOR_OHM)
        rrc_max = r_scale * (
            max(rts_t.high(a), RESISTANCE_FLOOR_OHM) + max(rtl_t.high(a), RESISTANCE_FLOOR_OHM)
        )
        e = ocv_min - i_prev * rrc_max
        disc = e * e - 4.0 * r0_max * p
        if not (e > 0.0 and disc >= 0.0):
            return None
        v_j = 0.5 * (e + math.sqrt(disc))
        if not v_j >= target_v + BOUND_SLACK_V:
            return None
        if p > 0.0 and v_j < v_low:
            v_low, where = v_j, str(piece.name)
    if not math.isfinite(v_low):
        return None
    return VoltageBound(v_low - BOUND_SLACK_V, where, s_lo)
