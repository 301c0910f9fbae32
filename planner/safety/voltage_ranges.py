"""The pieces the closed-form voltage bounds share (:mod:`planner.safety.voltage_bound`): the
floating-point slack, the bound's result, and closed-form ranges of a cell's curves on an SOC
interval (a Chen fit by the exponential's ends and the cubic's ends and stationary points; a
SOC table by its ends and the knots inside) and of the unavailable charge. Pure computation.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from planner.battery.parameters import (
    ChenExpFit,
    KimQiaoRateCapacity,
    PackParams,
    SocTable,
    UsableCapacityTable,
)
from planner.battery.parameters.cell import RESISTANCE_FLOOR_OHM

__all__ = [
    "BOUND_SLACK_V",
    "Piece",
    "Ranges",
    "VoltageBound",
    "curve_range",
    "interp_linear",
    "lower_bound_walk",
    "unavailable_max_as",
]

#: Room left for floating point between the bound and the simulation [V] (assumption: both
#: are sums of a few dozen double-precision terms of ~10 V, each exact to ~1e-15 relative;
#: 1 µV is nine orders of magnitude above that and far below any decision's resolution).
BOUND_SLACK_V = 1e-6


class Piece(Protocol):
    @property
    def name(self) -> str: ...
    @property
    def power_w(self) -> float: ...
    @property
    def duration_s(self) -> float: ...


@dataclass(frozen=True, slots=True)
class VoltageBound:
    """The bound: ``min_voltage_v`` [V], ``where`` (the piece it is lowest in) and
    ``soc_low``, the lowest SOC_eff the route can reach under the hypothesis [1]."""

    min_voltage_v: float
    where: str
    soc_low: float


def interp_linear(x: float, xs: tuple[float, ...], ys: tuple[float, ...]) -> float:
    """``np.interp`` of one number (linear, clamped at the ends) in plain floats."""
    if x <= xs[0]:
        return ys[0]
    if x >= xs[-1]:
        return ys[-1]
    k = bisect.bisect_right(xs, x)
    x0, x1, y0, y1 = xs[k - 1], xs[k], ys[k - 1], ys[k]
    return y0 + (y1 - y0) * (x - x0) / (x1 - x0)


def curve_range(curve: object, lo: float, hi: float) -> tuple[float, float] | None:
    """``(min, max)`` bounds of a cell curve on the SOC interval ``[lo, hi]`` (None: a curve
    kind this module cannot bound)."""
    if isinstance(curve, SocTable):
        xs, ys = curve.soc, curve.values
        a, b = bisect.bisect_right(xs, lo), bisect.bisect_left(xs, hi)
        pts = [
            interp_linear(lo, xs, ys),
            interp_linear(hi, xs, ys),
            *ys[a:b],
        ]  # the ends, the knots inside
        return min(pts), max(pts)
    if isinstance(curve, ChenExpFit):
        e_lo = curve.a0 * math.exp(-curve.a1 * lo)
        e_hi = curve.a0 * math.exp(-curve.a1 * hi)
        a2, a3, a4, a5 = curve.a2, curve.a3, curve.a4, curve.a5

        def cubic(s: float) -> float:
            return a2 + s * (a3 + s * (-a4 + s * a5))

        pts = [cubic(lo), cubic(hi)]
        # stationary points of the cubic: a3 − 2·a4·s + 3·a5·s² = 0
        if a5 != 0.0:
            disc = 4.0 * a4 * a4 - 12.0 * a5 * a3
            if disc >= 0.0:
                r = math.sqrt(disc)
                pts += [cubic(s) for s in ((2.0 * a4 - r) / (6.0 * a5),
                                           (2.0 * a4 + r) / (6.0 * a5)) if lo < s < hi]  # fmt: skip
        elif a4 != 0.0:
            s = a3 / (2.0 * a4)
            if lo < s < hi:
                pts.append(cubic(s))
        return min(e_lo, e_hi) + min(pts), max(e_lo, e_hi) + max(pts)
    return None


def unavailable_max_as(pack: PackParams, current_a: float) -> float | None:
    """Largest unavailable charge at currents up to ``current_a`` from a rested pack [A·s]."""
    rc = pack.cell.rate_capacity
    if rc is None:
        return 0.0
    if isinstance(rc, KimQiaoRateCapacity):
        return (1.0 - rc.c) / rc.c * current_a / rc.k_per_s
    if isinstance(rc, UsableCapacityTable):
        r_max = current_a / pack.capacity_ah
        xs, ys = rc.c_rate, rc.usable_frac
        fr = [interp_linear(0.0, xs, ys), interp_linear(r_max, xs, ys)]
        fr += [f for x, f in zip(xs, ys, strict=True) if x <= r_max]
        return (1.0 - min(fr)) * pack.capacity_as
    return None


#: The cell's ranges the lower bound needs on the SOC interval of one piece, given its lowest
#: SOC_eff ``s_lo`` and ``a`` (``s_lo`` clamped to the RC curves' floor): the OCV's minimum on
#: ``[s_lo, s0]``, the series resistance's maximum there, and the two RC resistances' maxima on
#: ``[a, b]`` [V, Ω, Ω, Ω]; None when a range is not known in closed form.
Ranges = Callable[[float, float], tuple[float, float, float, float] | None]


def lower_bound_walk(
    pack: PackParams,
    pieces: Sequence[Piece],
    s0: float,
    multiplier: float,
    target_v: float,
    probe_s: float,
    ranges: Ranges,
) -> VoltageBound | None:
    """The walk of :func:`planner.safety.voltage_bound.rested_voltage_bound` along the route,
    the cell's ranges on each piece's SOC interval given by ``ranges`` (the generic
    ``curve_range``, or the SOC tables' quicker look-ups with the same numbers)."""
    cell = pack.cell
    q = float(pack.capacity_as)
    r_scale = pack.n_series / pack.n_parallel * (1.0 + pack.resistance_growth_frac)
    floor_rc = float(cell.rc_soc_floor)
    inv_eta = 1.0 / float(pack.converter_efficiency)
    floor_ohm = RESISTANCE_FLOOR_OHM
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
        got = ranges(s_lo, min(max(s_lo, floor_rc), 1.0))
        if got is None:
            return None
        ocv_low, r0_high, rts_high, rtl_high = got
        ocv_min = pack.n_series * ocv_low
        r0_max = r_scale * max(r0_high, floor_ohm)
        rrc_max = r_scale * (max(rts_high, floor_ohm) + max(rtl_high, floor_ohm))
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
