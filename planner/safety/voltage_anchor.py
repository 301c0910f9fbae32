"""What the vehicle's own voltage under load says of the pack model (issue 13, in flight).

One telemetry sample taken under load — a pack voltage and a current — either agrees with the
ECM's voltage at that current and the live SOC (between its highest, no RC drop built up, and
its lowest, both RC branches at their steady state), or contradicts it: a :class:`LoadAnchor`
says by how much. :func:`measured_min_voltage` extrapolates a route's minimum voltage from the
sample itself when the vehicle is above anything the model gives. Used by
:func:`planner.safety.voltage.forecast_voltage`; re-exported by :mod:`planner.safety.voltage`.
Pure computation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.battery.ecm import current_from_power
from planner.battery.parameters import PackParams
from planner.safety.voltage_pieces import Piece

__all__ = [
    "ANCHOR_MAX_CREDIT_PER_CELL_V",
    "ANCHOR_MIN_C_RATE",
    "MIN_RESISTANCE_MULTIPLE",
    "LoadAnchor",
    "load_anchor",
    "loaded_sample",
    "measured_min_voltage",
    "rc_resistances",
]

#: Smallest measured current, as a C-rate of the pack model, at which the voltage under load
#: the vehicle shows anchors the forecast [1/h] (assumption: below it the drop is too small
#: against the voltage sensor's noise to say anything about the resistance).
ANCHOR_MIN_C_RATE = 0.5
#: Smallest multiple of the model's resistances a vehicle's own scale may take [1]
#: (assumption: a pack with a twentieth of its model's resistance is a sample error).
MIN_RESISTANCE_MULTIPLE = 0.05
#: Largest credit the anchor may give, per cell [V] (assumption: 0.5 V per cell is more than
#: a healthy pack's whole drop under load; the forecast's cut-off is lowered by at most this).
ANCHOR_MAX_CREDIT_PER_CELL_V = 0.5


@dataclass(frozen=True, slots=True)
class LoadAnchor:
    """What the vehicle's own voltage under load says of the model's drop (in flight).

    ``delta_v`` [V]: the measured voltage minus the model's at the measured current
    ``current_a`` [A] and the live SOC. Positive only by as much as the model's voltage with
    *no* RC drop built up (its highest) is below the measurement: the model certainly
    overstates the drop by that much. Negative only by as much as the measurement is below
    the model's voltage with both RC branches at their steady state (its lowest): the pack
    certainly sags more than its model. Zero in between (the model is not contradicted).

    How :func:`forecast_voltage` uses it: a negative ``delta_v`` is charged to every step
    drawing ``i`` [A] as ``delta_v·max(1, i/current_a)``; a positive one means the model's
    drop is not this vehicle's, and the forecast is extrapolated from the sample itself
    (:func:`measured_min_voltage`).
    """

    delta_v: float
    current_a: float
    measured_v: float

    def describe(self) -> str:
        sign = "above" if self.delta_v >= 0.0 else "below"
        return (
            f"the vehicle showed {self.measured_v:.2f} V at {self.current_a:.1f} A, "
            f"{abs(self.delta_v):.2f} V {sign} the model"
        )


def load_anchor(
    pack: PackParams,
    soc_eff: float,
    voltage_v: float | None,
    current_a: float | None,
    resistance_factor: float = 1.0,
) -> LoadAnchor | None:
    """The :class:`LoadAnchor` of one telemetry sample taken under load (None: no voltage,
    no current — PX4 SIH reports none — or too little current to tell).

    Parameters
    ----------
    pack : the vehicle's pack model
    soc_eff : the live SOC_eff [1]
    voltage_v, current_a : the sample's pack voltage [V] and current (> 0 discharging) [A]
    resistance_factor : the resistance already assumed (× nominal, < 1 taken as 1) [1]
    """
    sample = loaded_sample(pack, voltage_v, current_a)
    if sample is None:
        return None
    v, i = sample
    rf = max(float(resistance_factor), 1.0)
    s = min(max(float(soc_eff), 0.0), 1.0)
    voc = float(pack.voc_v(s))
    r_s = float(pack.r_series_ohm(s)) * rf
    r_ts, r_tl = rc_resistances(pack, s)
    if v >= voc:  # no drop at all under load: the SOC estimate, not the pack, is off
        return None
    highest = voc - i * r_s
    lowest = voc - i * (r_s + (r_ts + r_tl) * rf)
    if v > highest:
        cap = ANCHOR_MAX_CREDIT_PER_CELL_V * int(pack.n_series)
        return LoadAnchor(min(v - highest, cap), i, v)
    if v < lowest:
        return LoadAnchor(v - lowest, i, v)
    return LoadAnchor(0.0, i, v)


def loaded_sample(
    pack: PackParams, voltage_v: float | None, current_a: float | None
) -> tuple[float, float] | None:
    """(voltage [V], current [A]) of a battery sample that can say something about the pack
    under load: both given and finite, a positive voltage and at least
    :data:`ANCHOR_MIN_C_RATE` of current; else None (PX4 SIH reports no current; below that
    current the drop is too small against the sensor's noise)."""
    if voltage_v is None or current_a is None:
        return None
    v, i = float(voltage_v), float(current_a)
    if not (math.isfinite(v) and math.isfinite(i) and v > 0.0):
        return None
    if i < ANCHOR_MIN_C_RATE * float(pack.capacity_ah):
        return None
    return v, i


def measured_min_voltage(
    pack: PackParams, pieces: Sequence[Piece], soc_eff: float, anchor: LoadAnchor
) -> tuple[float, str, float]:
    """The route's minimum voltage on this vehicle's own scale, when its voltage under load
    (``anchor``) is above anything the model gives at that current.

    The sample bounds the vehicle's resistance: its whole drop ``OCV(SOC) − V`` is at least
    its series part, so with every resistance a common multiple ``g`` of the model's (as a
    sag scales them), ``g ≤ (OCV(SOC) − V) / (I · R_series)`` (< 1 here). Each piece then
    draws the sample's battery power ``V·I`` × its motor power over the first piece's, at
    the steady state of that largest ``g`` (every RC branch fully built:
    ``V = OCV(SOC) − I·g·(R_s + R_TS + R_TL)``, the current solved from the power), at the
    SOC the charge drawn so far leaves (the end of each piece, its lowest).
    Returns (minimum voltage [V] — the cut-off when the power cannot be delivered —, where,
    SOC_eff at the end [1])."""
    q = float(pack.capacity_as)
    s = min(max(float(soc_eff), 0.0), 1.0)
    voc0 = float(pack.voc_v(s))
    g = max(voc0 - anchor.measured_v, 0.0) / (anchor.current_a * float(pack.r_series_ohm(s)))
    p_now = anchor.measured_v * anchor.current_a
    p0 = max(pieces[0].power_w, 1e-9)
    v_min, where = math.inf, pieces[0].name
    for piece in pieces:
        p_batt = p_now * max(piece.power_w, 0.0) / p0
        if p_batt <= 0.0:
            continue
        for first in (True, False):  # at the piece's start SOC, then at its end SOC
            r_ts, r_tl = rc_resistances(pack, s)
            r = max(g, MIN_RESISTANCE_MULTIPLE) * (float(pack.r_series_ohm(s)) + r_ts + r_tl)
            e = float(pack.voc_v(s))
            i, ok = current_from_power(p_batt, e, r)
            if not bool(ok):
                return float(pack.v_cutoff_v), piece.name, s
            v = e - float(i) * r
            if v < v_min:
                v_min, where = v, piece.name
            if first:
                s = max(s - float(i) * piece.duration_s / q, 0.0)
    return v_min, where, s


def rc_resistances(pack: PackParams, soc: float) -> tuple[float, float]:
    """The pack's two RC branch resistances at ``soc`` as numbers [Ω]."""
    r_ts, _c_ts, r_tl, _c_tl = (float(np.asarray(x).reshape(-1)[0]) for x in pack.rc(soc))
    return r_ts, r_tl
