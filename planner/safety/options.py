"""In flight: go on, turn back, stay at the destination, or land where it is (issue 13,
in-flight rule).

When the live projection of the planned route is short (its end SOC minus ``k·σ`` below the
reserve, or its voltage under load below the cut-off plus the margin), the options still
open are compared by their predicted end:

* ``continue`` — go on as planned: deliver and fly back (the SOC projection of the executor,
  and the voltage along the rest of the route);
* ``rtl`` — turn back now with the parcel (only outbound): climb back to cruise height if
  below it, cruise back from where the vehicle is, descend at base — all with the loaded
  power, which is more than the planned empty way back;
* ``stay`` — go on to the destination (or stay there) and stay landed: the rest of the way
  out and the descent at the destination (outbound), nothing more (on the ground there),
  or the descent back from the height reached (climbing away from it);
* ``land`` — land now where it is (whenever the vehicle is in the air, in every stage): the
  descent from the height reached, with the loaded descent power up to the destination
  (segments 0-3) and the empty one after it (segments 4-6). It is not one of the mission's
  landing spots: the vehicle comes down wherever it is.

Each option is simulated on the ECM (:func:`planner.safety.voltage.forecast_voltage`) from
``SOC − k·σ`` with the motor power × (learned multiplier × the flight's measured/planned
ratio) and the resistance the estimator has seen. An option is **safe** when its end SOC is
at or above the reserve and its voltage stays above the cut-off plus the margin. The score
of an option is its smaller margin in units of the margin required (a cut-off scores −∞)::

    score = min((soc_end − reserve) / reserve, (V_min − V_cutoff − ΔV) / ΔV)

(assumption: the two margins made comparable by their own required size).

The choice (:func:`choose`; ties between equal scores go to the larger SOC margin):

1. ``continue`` when it is safe (completing is preferred);
2. else the safe mission option (``continue``, ``rtl``, ``stay``) with the largest score;
3. else ("low") the mission option with the largest score among those that do not reach the
   cut-off (finite score): the margin is eaten but no cut-off is predicted, so the vehicle
   keeps to the mission's landing spots (base or destination);
4. else ("critical": every mission option reaches the cut-off under load) ``land`` when it
   is offered;
5. else (on the ground, no ``land``) the option with the largest score.

This mirrors ArduPilot's two-stage battery failsafe (``BATT_FS_LOW_ACT`` = RTL at the low
threshold, ``BATT_FS_CRT_ACT`` = LAND at the critical one): a shortfall that still reaches a
landing spot is flown to it; one that is predicted to reach the cut-off on the way to every
landing spot lands where the vehicle is, the shortest time under load there is. That landing
at step 4 does not depend on ``land``'s own forecast — it is the least the vehicle can fly
(design choice, our assumption; a landing away from base or the destination is a recovery,
not a delivery, and the executor stops the run after it). ``land`` is never chosen over a
mission option that is safe or does not reach the cut-off, even when ``land`` itself is safe.

Pure computation; the executor (``api.executor``) and the fault matrix
(``benchmarks.faults.inflight``) both call :func:`assess_options` and :func:`choose`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.battery.ecm import battery_power_w, current_from_power
from planner.battery.parameters import PackParams
from planner.safety.voltage import (
    VOLTAGE_MARGIN_V,
    LoadAnchor,
    Piece,
    VoltageForecast,
    forecast_voltage,
)

__all__ = [
    "SCREEN_SOC_SLACK",
    "OptionOutcome",
    "assess_options",
    "choose",
    "land_pieces",
    "open_options",
    "remaining_pieces",
    "rtl_pieces",
    "rtl_rest_pieces",
    "rtl_turn_s",
    "stay_pieces",
    "voltage_screen",
]

#: SOC below the projected end down to which the quick voltage screen looks [1]
#: (assumption: five times the estimate's typical σ; the ECM runs whenever the screen is not
#: certain).
SCREEN_SOC_SLACK = 0.05

#: The effective acceleration of an RTL's turn back and stop over home [m/s²] (assumption,
#: below what the real autopilots showed: from a cruise at 8 and 11 m/s, 200 m out, real
#: ArduCopter 4.7 SITL arrived over home 8.9 and 11.5 s later than the distance at that speed
#: takes, real PX4 1.18 SIH 12.6 and 17.5 s later: 2.5·v/a with a = 2.2-2.4 and 1.6 m/s²;
#: tests/conformance/test_rtl.py).
RTL_TURN_ACCEL_MPS2 = 1.5
#: Over home before and during the descent beyond ``height / vertical speed`` [s]
#: (assumption: ArduCopter with ``RTL_LOIT_TIME`` 0 held 3.5 s before descending and slowed
#: to ``LAND_SPEED`` for the last 10 m, 2 s more; PX4 1.3 s in all).
RTL_HOLD_S = 6.0

#: Words of each option in events.
OPTION_WORDS = {
    "continue": "go on, deliver and fly back",
    "rtl": "turn back now with the parcel",
    "stay": "go on and stay landed at the destination",
    "land": "land now where it is",
}


def _piece(seg: object, duration_s: float, name: str | None = None) -> Piece:
    return Piece(
        str(name or getattr(seg, "name")),  # noqa: B009
        float(getattr(seg, "power_w")),  # noqa: B009
        max(float(duration_s), 0.0),
    )


def remaining_pieces(segments: Sequence[object], seg: int, within: float) -> list[Piece]:
    """The planned route from ``within`` (0-1) of segment ``seg`` to its end."""
    w = min(max(float(within), 0.0), 1.0)
    out = [_piece(segments[seg], float(getattr(segments[seg], "duration_s")) * (1.0 - w))]  # noqa: B009
    out += [_piece(s, float(getattr(s, "duration_s"))) for s in segments[seg + 1 :]]  # noqa: B009
    return [p for p in out if p.duration_s > 0.0]


def rtl_turn_s(away_mps: float) -> float:
    """The time an RTL loses to turning back from ``away_mps`` [m/s] away from base and to
    stopping over home: 2.5·v / :data:`RTL_TURN_ACCEL_MPS2` (braking v/a, accelerating back
    to v past the point of the command v/a, braking over home v/(2a), at a constant
    acceleration a) [s]."""
    return 2.5 * max(float(away_mps), 0.0) / RTL_TURN_ACCEL_MPS2


def _hover_w(segments: Sequence[object], hover_w: float | None) -> float:
    """The loaded hover power of an RTL's turn and hold: ``hover_w`` [W], or when None the
    loaded climb's (segment 0), which is more."""
    return float(getattr(segments[0], "power_w")) if hover_w is None else float(hover_w)  # noqa: B009


def rtl_pieces(
    segments: Sequence[object],
    from_base_m: float,
    alt_m: float,
    speed_mps: float,
    height_m: float,
    vertical_mps: float,
    *,
    away_mps: float = 0.0,
    hover_w: float | None = None,
) -> list[Piece]:
    """Back to base now with the parcel, as the autopilot's RTL flies it with
    :func:`planner.mission.rtl_params` set: the turn (:func:`rtl_turn_s` from ``away_mps``,
    the speed away from base: the cruise speed in the cruise out, else 0) at the loaded
    hover power ``hover_w`` [W] (None: the loaded climb's, more), the loaded climb to
    ``height_m`` from ``alt_m``, the loaded cruise over ``from_base_m`` at ``speed_mps``, the
    hold over home (:data:`RTL_HOLD_S`, hover power) and the loaded descent."""
    climb, cruise, land = segments[0], segments[1], segments[2]
    hover = _hover_w(segments, hover_w)
    out = [
        Piece("rtl_turn", hover, rtl_turn_s(away_mps)),
        _piece(climb, max(height_m - alt_m, 0.0) / vertical_mps, "rtl_climb"),
        _piece(cruise, max(from_base_m, 0.0) / speed_mps, "rtl_cruise"),
        Piece("rtl_hold", hover, RTL_HOLD_S),
        _piece(land, height_m / vertical_mps, "rtl_descent"),
    ]
    return [p for p in out if p.duration_s > 0.0]


def rtl_rest_pieces(
    segments: Sequence[object],
    from_base_m: float,
    alt_m: float,
    speed_mps: float,
    height_m: float,
    vertical_mps: float,
    *,
    turn_left_s: float,
    over_home: bool,
    hover_w: float | None = None,
) -> list[Piece]:
    """The rest of an RTL under way, from where the vehicle is: ``turn_left_s`` [s] of the
    turn still to go (hover power), then :func:`rtl_pieces` from there; over home and below
    the cruise height (``over_home``: the descent has begun) only the hold and the descent
    from ``alt_m`` (the hold counted again: the autopilot may still be in it)."""
    hover = _hover_w(segments, hover_w)
    if over_home and alt_m < height_m - 1.0:
        out = [
            Piece("rtl_hold", hover, RTL_HOLD_S),
            _piece(segments[2], max(alt_m, 0.0) / vertical_mps, "rtl_descent"),
        ]
        return [p for p in out if p.duration_s > 0.0]
    rest = rtl_pieces(segments, from_base_m, alt_m, speed_mps, height_m, vertical_mps,
                      hover_w=hover)  # fmt: skip
    if turn_left_s > 0.0:
        rest = [Piece("rtl_turn", hover, float(turn_left_s)), *rest]
    return rest


def stay_pieces(
    segments: Sequence[object], seg: int, within: float, alt_m: float, vertical_mps: float
) -> list[Piece]:
    """To the destination and down there: the rest of the way out (segments up to the
    descent at the destination); on the ground there nothing; climbing away from it, the
    (empty) descent back from ``alt_m``."""
    if seg <= 2:
        return remaining_pieces(segments[:3], seg, within)
    if seg == 4:
        return [p for p in [_piece(segments[6], max(alt_m, 0.0) / vertical_mps)] if p.duration_s]
    return []


def land_pieces(
    segments: Sequence[object], seg: int, alt_m: float, vertical_mps: float
) -> list[Piece]:
    """Down now where it is: the descent from ``alt_m`` with the loaded descent power
    (``segments[2]``) up to the destination (segments 0-3; the dwell counts as loaded, the
    larger power) and the empty one (``segments[6]``) after it (segments 4-6)."""
    descent = segments[2] if seg <= 3 else segments[6]
    piece = _piece(descent, max(float(alt_m), 0.0) / vertical_mps, "land_descent")
    return [piece] if piece.duration_s > 0.0 else []


def open_options(stage: str, seg: int, grounded: bool) -> tuple[str, ...]:
    """The options still open: outbound in the air go on, turn back or stay; on the ground at
    the destination, or climbing away from it, go on or stay; on the way back go on; and in
    the air, in every stage, land where it is (last)."""
    if stage == "outbound" and not grounded and seg <= 2:
        kinds: tuple[str, ...] = ("continue", "rtl", "stay")
    elif (stage == "destination" and grounded) or (stage == "return" and seg == 4):
        kinds = ("continue", "stay")
    else:
        kinds = ("continue",)
    return kinds if grounded else (*kinds, "land")


_SCREEN: dict[int, tuple[PackParams, np.ndarray, np.ndarray, np.ndarray]] = {}


def _screen_tables(pack: PackParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    hit = _SCREEN.get(id(pack))
    if hit is not None and hit[0] is pack:
        return hit[1], hit[2], hit[3]
    soc = np.linspace(0.0, 1.0, 101)
    r_ts, _c1, r_tl, _c2 = pack.rc(soc)
    r_sum = np.asarray(pack.r_series_ohm(soc)) + np.asarray(r_ts) + np.asarray(r_tl)
    voc = np.asarray(pack.voc_v(soc))
    if len(_SCREEN) > 64:
        _SCREEN.clear()
    _SCREEN[id(pack)] = (pack, soc, voc, r_sum)
    return soc, voc, r_sum


def voltage_screen(
    pack: PackParams,
    pieces: Sequence[Piece],
    soc_low: float,
    soc_high: float,
    power_factor: float,
    resistance_factor: float,
    margin_v: float = VOLTAGE_MARGIN_V,
    anchor: LoadAnchor | None = None,
) -> bool:
    """True when the route's voltage is certainly above the cut-off plus the margin for an
    SOC staying in ``[soc_low, soc_high]``: the lowest open-circuit voltage there minus the
    peak power's current through every resistance (series and both RC branches at their
    largest, steady state, × the resistance factor), minus what ``anchor`` shows the pack
    sags beyond its model (:class:`planner.safety.voltage.LoadAnchor`; a vehicle above its
    model gets no credit here). False: not certain (run the forecast)."""
    if not pieces:
        return True
    soc, voc, r_sum = _screen_tables(pack)
    lo, hi = max(float(soc_low), 0.0), min(max(float(soc_high), 0.0), 1.0)
    if lo >= hi:
        lo = hi
    sel = (soc >= lo - 0.01) & (soc <= hi + 0.01)
    e = float(voc[sel].min())
    r = float(r_sum[soc >= lo - 0.01].max()) * max(float(resistance_factor), 1.0)
    p_peak = max(q.power_w for q in pieces) * float(power_factor)
    p_batt = float(battery_power_w(p_peak, pack.converter_efficiency))
    i, ok = current_from_power(p_batt, e, r)
    if not bool(ok):
        return False
    v = e - float(i) * r
    if anchor is not None and anchor.delta_v < 0.0:  # sags more than its model
        v += anchor.delta_v * max(float(i) / anchor.current_a, 1.0)
    return v >= float(pack.v_cutoff_v) + float(margin_v)


@dataclass(frozen=True, slots=True)
class OptionOutcome:
    """One option's predicted end.

    Attributes
    ----------
    kind : "continue", "rtl", "stay" or "land"
    soc_end : predicted end SOC, already with ``k·σ`` taken off [1]
    soc_margin : ``soc_end − reserve`` [1]
    voltage : its voltage forecast (None: the screen was certain it is fine)
    safe : SOC margin ≥ 0 and the voltage above the cut-off plus the margin
    score : :mod:`module docstring <planner.safety.options>` (−inf after a cut-off)
    """

    kind: str
    soc_end: float
    soc_margin: float
    voltage: VoltageForecast | None
    safe: bool
    score: float

    def describe(self) -> str:
        v = "voltage screen clear" if self.voltage is None else self.voltage.describe()
        return (
            f"{OPTION_WORDS.get(self.kind, self.kind)}: end SOC {self.soc_end:.3f} − k·σ "
            f"(margin {self.soc_margin:+.3f}), {v} — {'safe' if self.safe else 'unsafe'}"
        )


def _outcome(
    kind: str,
    pieces: Sequence[Piece],
    pack: PackParams,
    soc_low: float,
    unavailable_soc: float,
    power_factor: float,
    resistance_factor: float,
    margin_v: float,
    reserve_soc: float,
    soc_end_cap: float | None,
    anchor: LoadAnchor | None = None,
    branches_v: tuple[float, float] | None = None,
) -> OptionOutcome:
    f = forecast_voltage(
        pack, pieces, soc_low, multiplier=power_factor, resistance_factor=resistance_factor,
        unavailable_soc=unavailable_soc, loaded=True, margin_v=margin_v, anchor=anchor,
        branches_v=branches_v,
    )  # fmt: skip
    end = f.soc_end if soc_end_cap is None else min(f.soc_end, soc_end_cap)
    margin = end - reserve_soc
    v_score = -math.inf if f.hit_cutoff else f.headroom_v / max(margin_v, 1e-9)
    score = min(margin / max(reserve_soc, 1e-9), v_score)
    return OptionOutcome(kind, end, margin, f, margin >= 0.0 and f.ok, score)


def assess_options(
    kinds: Sequence[str],
    pack: PackParams,
    routes: dict[str, list[Piece]],
    soc_now: float,
    k_sigma_soc: float,
    unavailable_soc: float,
    power_factor: float,
    resistance_factor: float,
    reserve_soc: float,
    continue_end: float | None = None,
    margin_v: float = VOLTAGE_MARGIN_V,
    anchor: LoadAnchor | None = None,
    branches_v: tuple[float, float] | None = None,
) -> list[OptionOutcome]:
    """The outcome of each option of ``kinds`` (``routes[kind]``: its pieces).

    Parameters
    ----------
    pack : the vehicle's pack model
    routes : the pieces of each option (:func:`remaining_pieces`, :func:`rtl_pieces`,
        :func:`stay_pieces`, :func:`land_pieces`)
    soc_now : the live SOC_eff (capped by the charge count) [1]
    k_sigma_soc : ``k·σ`` of the projection, taken off the start SOC [1]
    unavailable_soc : the estimate's unavailable charge ``soc − soc_eff`` [1]
    power_factor : learned multiplier × the flight's measured/planned ratio [1]
    resistance_factor : the resistance the estimator has seen, × nominal [1]
    reserve_soc : [1]
    continue_end : the executor's SOC projection of ``continue`` minus ``k·σ``; its end SOC
        is the smaller of this and the ECM's [1]
    margin_v : [V]
    anchor : what the vehicle's voltage under load showed (None: the model alone)
    branches_v : the RC branches' voltages now [V] (None: their steady state for each
        option's first piece; :func:`planner.safety.voltage.forecast_voltage`)
    """
    start = float(soc_now) - float(k_sigma_soc)
    out = []
    for kind in kinds:
        cap = continue_end if kind == "continue" else None
        o = _outcome(
            kind, routes.get(kind, []), pack, start, unavailable_soc, power_factor,
            resistance_factor, margin_v, reserve_soc, cap, anchor, branches_v,
        )  # fmt: skip
        out.append(o)
    return out


def _rank(o: OptionOutcome) -> tuple[float, float]:
    return (o.score, o.soc_margin)


def choose(outcomes: Sequence[OptionOutcome]) -> OptionOutcome:
    """The option to carry out, in five steps (module docstring): ``continue`` if safe; the
    safest safe mission option; the best mission option not reaching the cut-off ("low");
    ``land`` when every mission option reaches it ("critical"); else the largest score."""
    if not outcomes:
        raise ValueError("no option to choose from")
    for o in outcomes:
        if o.kind == "continue" and o.safe:
            return o
    mission = [o for o in outcomes if o.kind != "land"]
    safe = [o for o in mission if o.safe]
    if safe:
        return max(safe, key=_rank)
    low = [o for o in mission if o.score > -math.inf]
    if low:
        return max(low, key=_rank)
    for o in outcomes:
        if o.kind == "land":
            return o
    return max(outcomes, key=_rank)
