"""A closed-form lower bound of the ECM forecast's minimum voltage under load (issue 17).

:func:`planner.safety.voltage.forecast_voltage` steps the ECM along a route: tens of steps,
each evaluating the cell's curves. Most rows of a plan clear the cut-off by volts; for them a
bound that needs no simulation gives the same decision. This module computes it for a
**rested** pack (the pre-task forecast: RC branches at 0, no unavailable charge, no anchor).

The claim, for a route of constant-power pieces ``j`` (battery power ``P_j = m·P_motor/η``,
duration ``d_j``), a target voltage ``V_T = V_cutoff + margin`` and a start SOC_eff ``s0``:
if every step of the simulation so far drew its power at a terminal voltage ``≥ V_T`` then

* every step's current is ``i = P/v ≤ P_j/V_T`` (``I_j``), so the charge drawn up to the
  end of piece ``j`` is at most ``Σ_{j'≤j} P_j'·(d_j' + probe)/V_T``;
* the unavailable charge is at most its steady state at the largest current so far
  (Kim–Qiao: ``((1 − c)/c)·I/k'`` — each step is a convex combination of the old value and
  that; a usable-capacity table: its largest loss at C-rates up to ``I/Q``);
* so SOC_eff in piece ``j`` lies in ``[s_j, s0]`` with ``s_j = s0 − (charge + unavailable)/Q``;
* each RC voltage is a convex combination of its old value and ``i·R_RC(SOC_eff)``, hence at
  most ``max_{j'≤j} I_j' · R_RC,max`` (``R_RC,max``: the largest ``R_TS + R_TL`` on
  ``[s_j, s0]``);
* the step's voltage is the larger root of ``v² − e·v + R_0·P = 0`` with
  ``e = OCV − V_TS − V_TL``, increasing in ``e`` and decreasing in ``R_0·P``, so it is at
  least the larger root ``V_j`` of ``v² − e_j·v + R_0,max·P_j = 0`` with
  ``e_j = OCV_min − max_{j'≤j} I_j'·R_RC,max`` (``OCV_min``, ``R_0,max`` on ``[s_j, s0]``).

When every ``V_j ≥ V_T`` (plus :data:`BOUND_SLACK_V` for the floating point of both
computations) and ``s_j > 0``, the hypothesis holds at every step by induction: the ECM
reaches no cut-off, delivers every step's power and its minimum voltage is ``≥ min_j V_j ≥
V_T`` — the same GO the simulation gives. Otherwise the bound says nothing and the ECM runs.

The curves' ranges on an SOC interval are closed forms: a Chen fit
``a0·e^(−a1·s) + (a2 + a3·s − a4·s² + a5·s³)`` is bounded by the exponential's values at the
ends plus the cubic's values at the ends and its stationary points; a SOC table by its values
at the ends and the knots inside.

:func:`rested_voltage_upper` is the mirror image: an upper bound of the same minimum (every
step draws at least ``P/V_max``), so that a route certainly below the cut-off plus the margin
is a NO-GO without the simulation. The ranges and the slack are in
:mod:`planner.safety.voltage_ranges`; a cell whose curves are all SOC tables takes
:mod:`planner.safety.voltage_bound_tables` (the same numbers, fewer steps). Pure computation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from planner.battery.parameters import PackParams, SocTable
from planner.battery.parameters.cell import CAPACITANCE_FLOOR_F, RESISTANCE_FLOOR_OHM
from planner.safety.voltage_bound_tables import bound_on_tables
from planner.safety.voltage_ranges import (
    BOUND_SLACK_V,
    VoltageBound,
    curve_range,
    lower_bound_walk,
)
from planner.safety.voltage_ranges import Piece as _Piece

__all__ = [
    "BOUND_SLACK_V",
    "VoltageBound",
    "curve_range",
    "rested_voltage_bound",
    "rested_voltage_upper",
]


def rested_voltage_bound(
    pack: PackParams,
    pieces: Sequence[_Piece],
    soc_eff: float,
    multiplier: float,
    target_v: float,
    probe_s: float,
) -> VoltageBound | None:
    """The lower bound of the module docstring, or None when it cannot show that the ECM's
    forecast from a rested pack at ``soc_eff`` stays at or above ``target_v`` [V] (then the
    simulation must decide).

    Parameters
    ----------
    pack : the pack the forecast runs on (resistances already scaled)
    pieces : the route, in order (``power_w`` motor-side [W], ``duration_s`` [s])
    soc_eff : start SOC_eff of a rested pack [1]
    multiplier : motor-power factor [1]
    target_v : the voltage every step must keep, ``V_cutoff + margin`` [V] (> 0)
    probe_s : the forecast's probe step at the end of each piece [s]
    """
    cell = pack.cell
    if target_v <= 0.0 or not pieces:
        return None
    s0 = min(max(float(soc_eff), 0.0), 1.0)
    tables = (cell.voc_v, cell.r_series_ohm, cell.r_ts_ohm, cell.r_tl_ohm)
    if all(type(c) is SocTable for c in tables):
        return bound_on_tables(pack, pieces, s0, multiplier, target_v, probe_s)
    b = min(max(s0, float(cell.rc_soc_floor)), 1.0)

    def ranges(s_lo: float, a: float) -> tuple[float, float, float, float] | None:
        ocv = curve_range(cell.voc_v, s_lo, s0)
        r0 = curve_range(cell.r_series_ohm, s_lo, s0)
        rts = curve_range(cell.r_ts_ohm, a, b)
        rtl = curve_range(cell.r_tl_ohm, a, b)
        if ocv is None or r0 is None or rts is None or rtl is None:
            return None
        return ocv[0], r0[1], rts[1], rtl[1]

    return lower_bound_walk(pack, pieces, s0, multiplier, target_v, probe_s, ranges)


def rested_voltage_upper(
    pack: PackParams,
    pieces: Sequence[_Piece],
    soc_eff: float,
    multiplier: float,
) -> VoltageBound | None:
    """An upper bound of the ECM forecast's minimum voltage from a rested pack at
    ``soc_eff`` (None: not bounded here). ``soc_low`` is then the highest SOC_eff the route can
    be at when it ends [1]; ``min_voltage_v`` −inf means the power cannot be delivered at all.

    Every step's voltage is at most ``V_max``, the largest OCV on ``[0, s0]``, so each draws at
    least ``P/V_max``: the SOC_eff at the end of piece ``j`` is at most ``s_j = s0 −
    Σ_{j'≤j} P_j'·d_j'/(V_max·Q)`` (the unavailable charge only lowers it). Within the piece
    each RC voltage starts ≥ 0 and moves towards ``i·R ≥ (P_j/V_max)·R_min`` with a decay at
    most ``e^(−dt/τ_max)`` per step, so at its end it is at least
    ``(P_j/V_max)·R_min·(1 − e^(−d_j/τ_max))`` (``R_min``, ``τ_max = R_max·C_max`` on the SOC
    interval). The probe step at the piece's end then has ``e ≤ OCV_max − V_TS − V_TL`` and
    ``R_0 ≥ R_0,min`` on ``[0, s_j]``, and its voltage is at most the larger root of
    ``v² − e·v + R_0,min·P_j = 0`` (no real root: the power cannot be delivered there).
    The ECM's minimum over the steps that draw power is at most the lowest of these (if it
    stops earlier, it reached the cut-off).
    """
    cell = pack.cell
    s0 = min(max(float(soc_eff), 0.0), 1.0)
    q = float(pack.capacity_as)
    r_scale = pack.n_series / pack.n_parallel * (1.0 + pack.resistance_growth_frac)
    c_scale = pack.n_parallel / pack.n_series / (1.0 + pack.resistance_growth_frac)
    floor_rc = float(cell.rc_soc_floor)
    inv_eta = 1.0 / float(pack.converter_efficiency)
    top = curve_range(cell.voc_v, 0.0, s0)
    if top is None or not pieces:
        return None
    v_max = pack.n_series * top[1]
    if not v_max > 0.0:
        return None
    energy = 0.0
    v_high, where, s_hi = math.inf, "", s0
    for piece in pieces:
        d = float(piece.duration_s)
        if d <= 0.0:
            continue
        p = float(piece.power_w) * float(multiplier) * inv_eta
        if not (math.isfinite(p) and p >= 0.0):
            return None
        energy += p * d
        s_hi = s0 - energy / (v_max * q)
        if p == 0.0:
            continue
        if not s_hi > 0.0:  # the route can empty the pack: the forecast stops (cut-off)
            return VoltageBound(-math.inf, str(piece.name), 0.0)
        ocv = curve_range(cell.voc_v, 0.0, s_hi)
        r0 = curve_range(cell.r_series_ohm, 0.0, s_hi)
        a, b = floor_rc, max(s_hi, floor_rc)
        ranges = [curve_range(c, a, b) for c in (cell.r_ts_ohm, cell.c_ts_f, cell.r_tl_ohm,
                                                  cell.c_tl_f)]  # fmt: skip
        if ocv is None or r0 is None or any(x is None for x in ranges):
            return None
        (rts_lo, rts_hi), (_, cts_hi), (rtl_lo, rtl_hi), (_, ctl_hi) = (
            x for x in ranges if x is not None
        )
        i_lo = p / v_max
        rc = 0.0
        for r_lo, r_hi, c_hi in ((rts_lo, rts_hi, cts_hi), (rtl_lo, rtl_hi, ctl_hi)):
            tau = (
                r_scale * max(r_hi, RESISTANCE_FLOOR_OHM) * c_scale * max(c_hi, CAPACITANCE_FLOOR_F)
            )
            rc += i_lo * r_scale * max(r_lo, RESISTANCE_FLOOR_OHM) * -math.expm1(-d / tau)
        e = pack.n_series * ocv[1] - rc
        r0_min = r_scale * max(r0[0], RESISTANCE_FLOOR_OHM)
        disc = e * e - 4.0 * r0_min * p
        if not (e > 0.0 and disc >= 0.0):
            return VoltageBound(-math.inf, str(piece.name), s_hi)
        v_j = 0.5 * (e + math.sqrt(disc))
        if v_j < v_high:
            v_high, where = v_j, str(piece.name)
    if not math.isfinite(v_high):
        return None
    return VoltageBound(v_high + BOUND_SLACK_V, where, s_hi)
