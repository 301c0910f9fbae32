"""The pieces the closed-form voltage bounds share (:mod:`planner.safety.voltage_bound`): the
floating-point slack, the bound's result, and closed-form ranges of a cell's curves on an SOC
interval (a Chen fit by the exponential's ends and the cubic's ends and stationary points; a
SOC table by its ends and the knots inside) and of the unavailable charge. Pure computation.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Protocol

from planner.battery.parameters import (
    ChenExpFit,
    KimQiaoRateCapacity,
    PackParams,
    SocTable,
    UsableCapacityTable,
)

__all__ = [
    "BOUND_SLACK_V",
    "Piece",
    "VoltageBound",
    "curve_range",
    "interp_linear",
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
