"""The validity bound's pack figures for a few rows, in plain floats (issue 17: a re-plan).

:func:`planner.safety.validity.peak_cell_c_rate_bounds` evaluates the pack's curves with numpy
on arrays of a few rows (a plan's new rows: 3-5). On such arrays each numpy call costs more
than its arithmetic, and the bound made ~190 of them. For a pack whose curves are all
:class:`~planner.battery.parameters.SocTable` (the service's default pack), this module does
the same arithmetic on Python floats, in the same order:

* :func:`interp` is ``np.interp`` of one number (numpy's own algorithm: clamped ends, the knot's
  value on a knot, ``slope·(x − x_j) + y_j`` inside), so each value is bit-identical (IEEE
  double arithmetic in the same order; ``tests/planner/safety/test_pack_scalar.py`` compares
  them with ``==`` on random points, the knots and the ends);
* :func:`c_rate_bounds` is ``peak_cell_c_rate_bounds``'s pack part (clip, floors, scales,
  ``current_from_power``) row by row.

Other curve kinds (a Chen fit) return None: the caller keeps numpy. Pure computation.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from typing import Any

from planner.battery.parameters import SocTable
from planner.battery.parameters.cell import RESISTANCE_FLOOR_OHM

__all__ = ["c_rate_bounds", "interp"]


def interp(x: float, xs: tuple[float, ...], ys: tuple[float, ...]) -> float:
    """``float(np.interp(x, xs, ys))`` in plain floats (numpy's algorithm, step by step)."""
    if x != x:  # NaN
        return x
    last = len(xs) - 1
    if x < xs[0]:
        return ys[0]
    if x > xs[last]:
        return ys[last]
    j = bisect.bisect_right(xs, x) - 1  # xs[j] <= x < xs[j + 1], or j = last
    if j == last or xs[j] == x:
        return ys[j]
    slope = (ys[j + 1] - ys[j]) / (xs[j + 1] - xs[j])
    y = slope * (x - xs[j]) + ys[j]
    if y != y:  # numpy tries the other end, then a flat piece
        y = slope * (x - xs[j + 1]) + ys[j + 1]
        if y != y and ys[j] == ys[j + 1]:
            y = ys[j]
    return y


def _floor(x: float, floor: float) -> float:
    """``np.maximum(x, floor)`` (NaN stays NaN)."""
    return floor if x < floor else x


def _clip(x: float, lo: float, hi: float) -> float:
    """``np.clip(x, lo, hi)`` (NaN stays NaN)."""
    return lo if x < lo else (hi if x > hi else x)


def c_rate_bounds(
    pack: Any, p_batt_w: Sequence[float], soc_low: Sequence[float]
) -> tuple[list[float], list[bool]] | None:
    """(per-cell C-rate bound [1/h], deliverable) of each row from its battery power [W] at its
    lowest SOC [1]: the numbers of ``peak_cell_c_rate_bounds``'s pack part, or None when a
    curve is not a :class:`SocTable`."""
    cell = pack.cell
    curves = (cell.voc_v, cell.r_series_ohm, cell.r_ts_ohm, cell.r_tl_ohm)
    if not all(type(c) is SocTable for c in curves):
        return None
    voc, r0, rts, rtl = curves
    floor = float(cell.rc_soc_floor)
    rs = pack._r_scale
    n_series = pack.n_series
    per_c = pack.n_parallel * cell.capacity_ah
    out_c: list[float] = []
    out_ok: list[bool] = []
    for p, s_raw in zip(p_batt_w, soc_low, strict=True):
        s = _clip(s_raw, 0.0, 1.0)
        s_rc = _clip(s, floor, 1.0)
        r_ts = rs * _floor(interp(s_rc, rts.soc, rts.values), RESISTANCE_FLOOR_OHM)
        r_tl = rs * _floor(interp(s_rc, rtl.soc, rtl.values), RESISTANCE_FLOOR_OHM)
        r = rs * _floor(interp(s, r0.soc, r0.values), RESISTANCE_FLOOR_OHM) + r_ts + r_tl
        e = n_series * interp(s, voc.soc, voc.values)
        # planner.battery.ecm.current_from_power of one row
        disc = e * e - 4.0 * r * p
        ok = disc >= 0.0 and e > 0.0
        if ok:
            current = 2.0 * p / (e + math.sqrt(disc))
        else:  # the maximum-power current (r > 0: the floors)
            current = e / (2.0 * r)
        out_c.append(current / per_c)
        out_ok.append(ok)
    return out_c, out_ok
