"""Watching a choice the in-flight rule has carried out (:mod:`api.executor.inflight`): the
critical step still holds after it, as ArduPilot's critical battery action lands whatever the
vehicle was doing.

* on the way to a stay at the destination (session 12): when the rest of that way now reaches
  the cut-off under load, land where it is;
* on the way back after our RTL (session 14): every ``VOLTAGE_CHECK_PERIOD_S`` the rest of the
  RTL from where the vehicle is (:func:`planner.safety.options.rtl_rest_pieces`: the turn still
  to go, the cruise back, the hold, the descent) is forecast again; when it now reaches the
  cut-off under load, land where it is. Up to session 13 an RTL, once sent, was never assessed
  again: a sag striking during the return flew it to the cut-off.

Also the forecast's inputs shared with the rule (:func:`forecast_inputs`,
:func:`forecast_anchor`).
"""

from __future__ import annotations

from typing import Any

from planner.safety.flight_meter import FlightMeter, ForecastInputs
from planner.safety.options import (
    OptionOutcome,
    assess_options,
    land_pieces,
    rtl_rest_pieces,
    stay_pieces,
)
from planner.safety.voltage import LoadAnchor, load_anchor

#: How near base an RTL counts as over home (its descent begun below the cruise height) [m]
#: (the executor's default base radius, ``api.executor.runner.BASE_RADIUS_M``).
OVER_HOME_M = 10.0


class WatchMixin:
    """The watches after a stay or an RTL (mixed into the in-flight rule's mixin)."""

    reserve_soc: float
    link: Any
    _emit: Any
    _command: Any

    def _watch_stay(
        self, fl: Any, rm: Any, where: tuple[int, float], soc: tuple[float, float],
        projection: tuple[float, float, float], position: tuple[float | None, ...],
        scale: float, resistance_factor: float, measured: tuple[float | None, float | None],
    ) -> None:  # fmt: skip
        """On the way to the destination to stay there: the critical step still holds. When
        the rest of that way is now predicted to reach the cut-off under load, land where it
        is (as ArduPilot's critical battery action lands whatever the vehicle was doing; until
        session 12 a stay, once chosen, was never assessed again)."""
        seg, within = where
        alt = position[2]
        route = stay_pieces(rm.segments, seg, within, alt or 0.0, rm.vertical_mps)
        said = "on the way to stay at the destination"
        if self._watch_lands(fl, rm, ("stay", route, seg), soc, projection, position, scale,
                             resistance_factor, measured, said):  # fmt: skip
            rm.stay_at_destination = False

    def _watch_rtl(
        self, fl: Any, rm: Any, now: float, soc: tuple[float, float],
        projection: tuple[float, float, float], position: tuple[float | None, ...],
        scale: float, resistance_factor: float, measured: tuple[float | None, float | None],
    ) -> None:  # fmt: skip
        """On the way back after our RTL: land where it is when the rest of the RTL now
        reaches the cut-off under load (module docstring). The parcel is still on board: the
        landing is the loaded descent. The planned route's progress no longer tracks what the
        vehicle spends, so the power and SOC ratios are those at the RTL (``rm.rtl_scale``,
        the meter frozen); the resistance goes on with the samples."""
        del scale  # the live SOC ratio is against the planned route
        from_base, _to_dest, alt = position
        radius = float(getattr(self, "base_radius_m", OVER_HOME_M))
        over_home = from_base is not None and from_base <= radius
        turn_left = max(rm.rtl_turn_s - (now - float(rm.rtl_at_s)), 0.0)
        route = rtl_rest_pieces(
            rm.segments, from_base or 0.0, alt or 0.0, rm.speed_mps, rm.height_m, rm.vertical_mps,
            turn_left_s=turn_left, over_home=over_home, hover_w=rm.hover_w,
        )  # fmt: skip
        self._watch_lands(fl, rm, ("rtl", route, 0), soc, projection, position, rm.rtl_scale,
                          resistance_factor, measured, "on the way back (RTL)",
                          after_rtl=True)  # fmt: skip

    def _watch_lands(
        self, fl: Any, rm: Any, option: tuple[str, list[Any], int], soc: tuple[float, float],
        projection: tuple[float, float, float], position: tuple[float | None, ...],
        scale: float, resistance_factor: float, measured: tuple[float | None, float | None],
        said: str, **extra: Any,
    ) -> bool:  # fmt: skip
        """The watched ``option`` (its kind, the rest of its route, the segment whose descent
        power a land where it is flies) against a land where it is; when the option now
        reaches the cut-off under load: the ``land`` event (``said``: on the way where) and
        LAND now. True when it landed."""
        kind, route, land_seg = option
        soc_now, unavail = soc
        predicted_end, sigma, _margin = projection
        from_base, _to_dest, alt = position
        fi = forecast_inputs(fl, rm, scale, resistance_factor, soc_now, measured)
        pack, pf, rf = fi.pack, fi.power_factor, fi.resistance_factor
        anchor = forecast_anchor(fi, soc_now, measured)
        routes = {kind: route, "land": land_pieces(rm.segments, land_seg, alt or 0.0,
                                                   rm.vertical_mps)}  # fmt: skip
        outcomes = assess_options(
            (kind, "land"), pack, routes, soc_now, fl.k_sigma * sigma, unavail, pf, rf,
            self.reserve_soc, None, rm.margin_v, anchor, fi.branches_v,
        )  # fmt: skip
        watched = outcomes[0]
        if watched.voltage is None or not watched.voltage.hit_cutoff:
            return False
        at = "position unknown" if from_base is None else f"{from_base:.0f} m from base"
        options = "; ".join(o.describe() for o in outcomes)
        self._emit(
            "land",
            f"{said} the rest now reaches the cut-off under load: landing where it is, {at}: "
            f"live estimate SOC {soc_now:.3f}, predicted end {predicted_end:.3f}; "
            f"options: {options}",
            task_id=fl.row.id,
            decision="LAND",
            soc=soc_now,
            predicted_end_soc=predicted_end,
            stage=fl.progress.stage,
            power_factor=pf,
            power_factor_source=fi.source,
            capacity_factor=capacity_factor(rm.pack, pack),
            resistance_factor=rf,
            voltage_anchor_v=None if anchor is None else anchor.delta_v,
            choice="land",
            options=[_option_dict(o) for o in outcomes],
            **extra,
        )
        fl.landing = True
        self._command("LAND where it is", self.link.land, fl.row.id)
        return True


def forecast_inputs(
    fl: Any, rm: Any, scale: float, resistance_factor: float, soc_now: float,
    measured: tuple[float | None, float | None],
) -> ForecastInputs:  # fmt: skip
    """The voltage forecast's power factor, pack and resistance factor: from the flight's
    measured energy when the flight has a meter with a current (``fl.meter``,
    :class:`planner.safety.flight_meter.FlightMeter`), else (and while a sag is being learnt)
    the learned multiplier × the SOC consumption ratio on the vehicle's pack."""
    meter: FlightMeter | None = getattr(fl, "meter", None)
    if meter is None:
        pf = rm.multiplier * max(scale, 1.0)
        return ForecastInputs(pf, rm.pack, max(float(resistance_factor), 1.0), "consumption")
    return meter.inputs(rm.pack, rm.multiplier, scale, resistance_factor, soc_now, *measured)


def forecast_anchor(
    fi: ForecastInputs, soc_now: float, measured: tuple[float | None, float | None]
) -> LoadAnchor | None:
    """The load anchor of the newest sample against the forecast's pack and resistance factor
    (:func:`planner.safety.voltage.load_anchor`). With the sag bound as the resistance factor
    a credit is not taken: the bound is the largest multiple that sample allows, so a voltage
    above the model's series drop at it says the bound is loose, not that the vehicle's pack is
    another (a credit there forecast on the sample's multiple at the lowered SOC, below the
    sag's: four RTLs of the fault matrix reached the cut-off)."""
    anchor = load_anchor(fi.pack, soc_now, measured[0], measured[1], fi.resistance_factor)
    if anchor is not None and fi.source == "sag bound" and anchor.delta_v > 0.0:
        return None
    return anchor


def capacity_factor(pack: Any, faded: Any) -> float:
    """How many times faster the forecast's SOC falls on ``faded`` than on ``pack`` [1]."""
    if faded is pack:
        return 1.0
    return float((1.0 - pack.capacity_fade_frac) / (1.0 - faded.capacity_fade_frac))


def _option_dict(o: OptionOutcome) -> dict[str, Any]:
    v = o.voltage
    return {
        "kind": o.kind,
        "soc_end": o.soc_end,
        "soc_margin": o.soc_margin,
        "min_voltage_v": None if v is None else v.min_voltage_v,
        "hit_cutoff": False if v is None else v.hit_cutoff,
        "safe": o.safe,
        "score": o.score,
    }
