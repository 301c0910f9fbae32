"""The rested voltage bound (:func:`planner.safety.voltage_bound.rested_voltage_bound`) of a
cell whose curves are all SOC tables, with the same numbers and fewer steps (issue 17: a
re-plan computes a bound for every new row). Pure computation.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from typing import cast

from planner.battery.parameters import PackParams, SocTable
from planner.safety import voltage_bound_compiled
from planner.safety.voltage_ranges import Piece, VoltageBound, interp_linear, lower_bound_walk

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
    *,
    compiled: bool = True,
) -> VoltageBound | None:
    """:func:`rested_voltage_bound` of a cell whose curves are SOC tables: the same numbers,
    with each curve's end at ``s0`` found once per route instead of once per piece, and only
    the side of each range the bound uses (``min`` of a list is its first smallest element
    whichever other elements are compared, so the value is the one ``curve_range`` gives).
    ``compiled``: the walk in one numba call when it can run
    (:mod:`planner.safety.voltage_bound_compiled`, the same numbers); False: in Python."""
    cell = pack.cell
    b = min(max(s0, float(cell.rc_soc_floor)), 1.0)
    if compiled:
        found = voltage_bound_compiled.bound(pack, pieces, s0, b, multiplier, target_v, probe_s)
        if found is not voltage_bound_compiled.NOT_COMPILED:
            return found
    tables = cast(
        tuple[SocTable, SocTable, SocTable, SocTable],
        (cell.voc_v, cell.r_series_ohm, cell.r_ts_ohm, cell.r_tl_ohm),
    )  # the caller checked
    ocv_t, r0_t = _Ends(tables[0], s0), _Ends(tables[1], s0)
    rts_t, rtl_t = _Ends(tables[2], b), _Ends(tables[3], b)

    def ranges(s_lo: float, a: float) -> tuple[float, float, float, float]:
        return ocv_t.low(s_lo), r0_t.high(s_lo), rts_t.high(a), rtl_t.high(a)

    return lower_bound_walk(pack, pieces, s0, multiplier, target_v, probe_s, ranges)
