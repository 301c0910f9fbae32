"""The in-flight decision: go on, turn back, stay at the destination, or land where it is
(issue 13).

Called by :class:`api.executor.flight.FlightMixin` on every loop of a flight in the air or on
the ground at the destination (and by the fault matrix, ``benchmarks.faults.inflight``,
through a minimal host). Two checks of the route as planned:

* the SOC projection (``predicted_end − k·σ < reserve``: short), every loop;
* the voltage under load along the rest of the route (:mod:`planner.safety.voltage`: the ECM
  with the power × the flight's measured power factor, its pack faded by what the SOC ratio
  has beyond it, and the larger of the resistance the estimator has seen and the one the
  newest sample shows — :mod:`planner.safety.flight_meter`; while a sag is still being learnt,
  at least the largest multiple it can have, :mod:`planner.safety.sag_bound`; without a
  current, the power × learned multiplier × the SOC consumption ratio), every
  :data:`VOLTAGE_CHECK_PERIOD_S`; a quick bound
  (:func:`planner.safety.options.voltage_screen`) skips the ECM when it is certainly fine.

When either is short, the options still open are compared by their predicted end
(:func:`planner.safety.options.assess_options` and :func:`~planner.safety.options.choose`):
go on and deliver and return, RTL now with the parcel, go on and stay landed at the
destination, land now where it is (in the air, when every other option reaches the cut-off
under load: ArduPilot's critical battery action). The choice is carried out: RTL; LAND at the
destination (now when on the ground there or climbing away from it, else on landing there,
the rest of the way watched every :data:`VOLTAGE_CHECK_PERIOD_S`: LAND where it is when it now
reaches the cut-off); LAND where it is (event ``land``); or nothing (going on is the best there
is; said once in an event). Every event gives the numbers of every option.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from api.executor.inflight_watch import (
    WatchMixin,
    _option_dict,
    capacity_factor,
    forecast_anchor,
    forecast_inputs,
)
from planner.drone.power import hover_power_w
from planner.drone.profile import delivery_profile
from planner.errors import InfeasibleError
from planner.safety.flight_meter import FlightMeter
from planner.safety.options import (
    SCREEN_SOC_SLACK,
    assess_options,
    choose,
    land_pieces,
    open_options,
    remaining_pieces,
    rtl_pieces,
    rtl_turn_s,
    stay_pieces,
    voltage_screen,
)
from planner.safety.sag_bound import SagBound
from planner.safety.voltage import VOLTAGE_MARGIN_V

#: Seconds between two voltage checks of the route (and between two re-assessments once
#: going on was chosen while short) [s] (assumption: the voltage under load moves by less
#: than 0.1 V in 10 s at the default pack's discharge rates; a cut-off needs more).
VOLTAGE_CHECK_PERIOD_S = 10.0


@dataclass(slots=True)
class RouteModel:
    """What the in-flight rule needs of the planned delivery: the profile's segments, the
    speed, the cruise height and vertical speed, the pack and the learned multiplier."""

    segments: tuple[Any, ...]
    speed_mps: float
    height_m: float
    vertical_mps: float
    pack: Any
    multiplier: float
    margin_v: float = VOLTAGE_MARGIN_V
    hover_w: float | None = None  # the loaded hover power (an RTL's turn and hold) [W]
    rtl_at_s: float | None = None  # when our RTL was sent [s]
    rtl_turn_s: float = 0.0  # the turn its forecast counted then (rtl_turn_s) [s]
    rtl_scale: float = 1.0  # the SOC consumption ratio then (the plan's progress stops there)
    last_check_s: float = float("-inf")
    last_choice: str | None = None
    stay_at_destination: bool = False
    choice_message: str = ""
    choice_data: dict[str, Any] = field(default_factory=dict)


def route_model(table: Any, row: Any, speed_mps: float, pack: Any) -> RouteModel | None:
    """The :class:`RouteModel` of ``row`` flown at ``speed_mps`` (None without a drone model
    or a pack: the rule is then the SOC projection alone)."""
    model = getattr(table, "model", None)
    if model is None or pack is None:
        return None
    try:
        prof = delivery_profile(
            model.airframe, float(row.payload_kg), float(row.distance_m), float(speed_mps),
            model.mission,
        )  # fmt: skip
    except (AttributeError, TypeError, ValueError, InfeasibleError):
        return None
    detail = getattr(row, "decision_detail", None)
    mult = float(getattr(detail, "multiplier", 1.0) or 1.0)
    m = model.mission
    hover = float(hover_power_w(model.airframe, float(row.payload_kg)))
    return RouteModel(
        tuple(prof.segments), float(speed_mps), float(m.cruise_height_m),
        float(m.vertical_speed_mps), pack, mult, hover_w=hover if math.isfinite(hover) else None,
    )  # fmt: skip


def flight_meter(rm: RouteModel | None, window_s: float) -> FlightMeter | None:
    """The :class:`~planner.safety.flight_meter.FlightMeter` of the route ``rm`` (its plan's
    battery energy on the nominal model, a sag bound on its pack), with the recent window
    ``window_s`` [s]; None without a route model."""
    if rm is None:
        return None
    motor_j = sum(max(float(s.energy_j), 0.0) for s in rm.segments)
    return FlightMeter(
        motor_j / float(rm.pack.converter_efficiency), float(window_s), sag=SagBound(rm.pack)
    )


class InFlightMixin(WatchMixin):
    """The decision and its commands (mixed into the flight follower)."""

    reserve_soc: float
    link: Any
    _emit: Any  # provided by the executor (and the fault matrix's host)
    _command: Any

    def _in_flight_rule(
        self, fl: Any, now: float, where: tuple[int, float, bool], soc: tuple[float, float],
        projection: tuple[float, float, float], position: tuple[float | None, ...],
        scale: float, resistance_factor: float,
        measured: tuple[float | None, float | None] = (None, None),
    ) -> None:  # fmt: skip
        """One loop's decision (module docstring). ``where``: (segment, fraction within it,
        on the ground); ``soc``: (the live SOC_eff capped by the charge count, its
        unavailable charge); ``projection``: (predicted end, σ, margin); ``position``:
        (from base [m], to the destination [m], height [m]); ``measured``: the newest
        battery sample (voltage [V], current [A]), which anchors the voltage forecast to what
        the vehicle shows under load (:func:`planner.safety.voltage.load_anchor`; None: the
        model alone)."""
        seg, within, grounded = where
        rm: RouteModel | None = getattr(fl, "route", None)
        stage = fl.progress.stage
        predicted_end, sigma, margin = projection
        soc_now, unavail = soc
        if getattr(fl, "rtl_sent", False):  # our RTL under way: the critical step still holds
            if (
                rm is not None and rm.rtl_at_s is not None and not grounded
                and now - rm.last_check_s >= VOLTAGE_CHECK_PERIOD_S
            ):  # fmt: skip
                rm.last_check_s = now
                self._watch_rtl(fl, rm, now, soc, projection, position, scale,
                                resistance_factor, measured)  # fmt: skip
            return
        if rm is not None and rm.stay_at_destination:
            # down at the destination (or already climbing away from it: land back)
            if stage == "destination" or (stage == "return" and seg == 4):
                self._stay(fl, "at the destination", rm.choice_message, rm.choice_data)
            elif not grounded and now - rm.last_check_s >= VOLTAGE_CHECK_PERIOD_S:
                rm.last_check_s = now
                self._watch_stay(fl, rm, (seg, within), soc, projection, position, scale,
                                 resistance_factor, measured)  # fmt: skip
            return
        soc_short = margin < 0.0
        if rm is None:
            if soc_short:
                self._act_soc_only(fl, seg, grounded, soc_now, projection, position[1])
            return
        due = now - rm.last_check_s >= VOLTAGE_CHECK_PERIOD_S
        if not due and not (soc_short and rm.last_choice != "continue"):
            return
        k = fl.k_sigma
        fi = forecast_inputs(fl, rm, scale, resistance_factor, soc_now, measured)
        pack, pf, resistance_factor = fi.pack, fi.power_factor, fi.resistance_factor
        anchor = forecast_anchor(fi, soc_now, measured)
        routes = {"continue": remaining_pieces(rm.segments, seg, within)}
        if not soc_short:
            rm.last_check_s = now
            low = predicted_end - k * sigma - SCREEN_SOC_SLACK
            if voltage_screen(pack, routes["continue"], low, soc_now, pf, resistance_factor,
                              rm.margin_v, anchor):  # fmt: skip
                return
            cont = assess_options(
                ("continue",), pack, routes, soc_now, k * sigma, unavail, pf,
                resistance_factor, self.reserve_soc, predicted_end - k * sigma, rm.margin_v,
                anchor, fi.branches_v,
            )[0]  # fmt: skip
            if cont.safe:
                return
        rm.last_check_s = now
        kinds = open_options(stage, seg, grounded)
        from_base, to_dest, alt = position
        away = rm.speed_mps if seg == 1 else 0.0  # away from base: in the cruise out
        if "rtl" in kinds:
            routes["rtl"] = rtl_pieces(rm.segments, from_base or 0.0, alt or 0.0, rm.speed_mps,
                                       rm.height_m, rm.vertical_mps, hover_w=rm.hover_w,
                                       away_mps=away)  # fmt: skip
        if "stay" in kinds:
            routes["stay"] = stay_pieces(rm.segments, seg, within, alt or 0.0, rm.vertical_mps)
        if "land" in kinds:
            routes["land"] = land_pieces(rm.segments, seg, alt or 0.0, rm.vertical_mps)
        outcomes = assess_options(
            kinds, pack, routes, soc_now, k * sigma, unavail, pf, resistance_factor,
            self.reserve_soc, predicted_end - k * sigma, rm.margin_v, anchor, fi.branches_v,
        )  # fmt: skip
        best = choose(outcomes)
        cont = outcomes[0]
        why = (
            f"live estimate SOC {soc_now:.3f} projects end SOC {predicted_end:.3f} − "
            f"{k:g}·σ {sigma:.3f} = {predicted_end - k * sigma:.3f} "
            f"{'<' if soc_short else '≥'} reserve {self.reserve_soc:.2f} (margin {margin:+.3f})"
        )
        if cont.voltage is not None and not cont.voltage.ok:
            why += f"; going on: {cont.voltage.describe()}"
        options = "; ".join(o.describe() for o in outcomes)
        data = {
            "soc": soc_now,
            "predicted_end_soc": predicted_end,
            "stage": stage,
            "k_sigma": k,
            "sigma_soc": sigma,
            "margin_soc": margin,
            "plain_projection_short": predicted_end < self.reserve_soc,
            "voltage_based": not soc_short,
            "power_factor": pf,
            "power_factor_source": fi.source,
            "capacity_factor": capacity_factor(rm.pack, pack),
            "resistance_factor": resistance_factor,
            "voltage_anchor_v": None if anchor is None else anchor.delta_v,
            "choice": best.kind,
            "options": [_option_dict(o) for o in outcomes],
        }
        if cont.voltage is not None:
            data["min_voltage_v"] = cont.voltage.min_voltage_v
            data["cutoff_v"] = cont.voltage.cutoff_v
            data["voltage_margin_v"] = cont.voltage.margin_v
        message = f"{why}; options: {options}"
        if best.kind == "continue":
            if rm.last_choice != "continue":
                self._emit("continue", f"going on, the best option: {message}",
                           task_id=fl.row.id, decision="CONTINUE", **data)  # fmt: skip
            rm.last_choice = "continue"
            return
        rm.last_choice = best.kind
        if best.kind == "rtl":
            self._emit("rtl", f"{message} (plan said {fl.row.soc_end})", task_id=fl.row.id,
                       decision="RTL", **data)  # fmt: skip
            fl.rtl_sent = True
            rm.rtl_at_s, rm.rtl_turn_s = now, rtl_turn_s(away)
            rm.rtl_scale = scale  # the ratios against the plan, kept for the watch on the way
            if getattr(fl, "meter", None) is not None:
                fl.meter.freeze()
            self._command("RTL", self.link.rtl, fl.row.id)
            return
        if best.kind == "land":
            at = "position unknown" if from_base is None else f"{from_base:.0f} m from base"
            self._emit(
                "land",
                f"every option reaches the cut-off under load: landing where it is, {at}: "
                f"{message}",
                task_id=fl.row.id,
                decision="LAND",
                **data,
            )
            fl.landing = True
            self._command("LAND where it is", self.link.land, fl.row.id)
            return
        if stage == "destination" and grounded:
            self._stay(fl, "on the ground at the destination", message, data)
        elif stage == "return" and seg == 4:
            self._stay(fl, f"climbing at the destination ({to_dest or 0:.0f} m from it)",
                       message, data)  # fmt: skip
        else:  # outbound: go on to the destination and stay there once landed
            rm.stay_at_destination = True
            rm.choice_message, rm.choice_data = message, data
            self._emit("stay", f"going on to the destination to stay landed there: {message}",
                       task_id=fl.row.id, decision="STAY", **data)  # fmt: skip

    def _stay(self, fl: Any, where: str, message: str, data: dict[str, Any]) -> None:
        self._emit("stay", f"{where}; {message}: staying (LAND) instead of flying back",
                   task_id=fl.row.id, decision="LAND", **data)  # fmt: skip
        fl.stayed = True
        self._command("LAND at the destination", self.link.land, fl.row.id)

    def _act_soc_only(
        self, fl: Any, seg: int, grounded: bool, soc_now: float,
        projection: tuple[float, float, float], to_dest: float | None,
    ) -> None:  # fmt: skip
        """Without a drone model: RTL outbound, stay at the destination (no comparison)."""
        predicted_end, sigma, margin = projection
        stage = fl.progress.stage
        k = fl.k_sigma
        numbers = (
            f"live estimate SOC {soc_now:.3f} projects end SOC {predicted_end:.3f} − "
            f"{k:g}·σ {sigma:.3f} = {predicted_end - k * sigma:.3f} < reserve "
            f"{self.reserve_soc:.2f} (margin {margin:+.3f})"
        )
        data = {"soc": soc_now, "predicted_end_soc": predicted_end, "stage": stage,
                "k_sigma": k, "sigma_soc": sigma, "margin_soc": margin,
                "plain_projection_short": predicted_end < self.reserve_soc}  # fmt: skip
        if stage == "destination" and grounded:
            self._stay(fl, "on the ground at the destination", numbers, data)
        elif stage == "return" and seg == 4:
            self._stay(fl, f"climbing at the destination ({to_dest or 0:.0f} m from it)",
                       numbers, data)  # fmt: skip
        elif stage == "outbound" and not grounded and fl.progress.plan.used_frac(seg, 0) > 0:
            self._emit("rtl", f"{numbers} (plan said {fl.row.soc_end})", task_id=fl.row.id,
                       decision="RTL", **data)  # fmt: skip
            fl.rtl_sent = True
            self._command("RTL", self.link.rtl, fl.row.id)
