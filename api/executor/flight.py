"""Following one delivery in the air: where the vehicle is, the live projection, RTL / stay /
land, and how the task ended (delivered and home, returned early, stayed or stranded).

Every loop: link drop check → battery estimate → stage and progress from position, height
and reached items (:class:`api.executor.projection.Progress`) → projection from progress and
measured consumption → first "is it down?" (landed or disarmed: classify where), only then
the in-flight decisions, which apply only to a vehicle in the air or on the ground at the
destination:

the route as planned is short when the projected end minus ``k·σ`` (the GO's ``k``; σ from
the live estimator, the learned multiplier's σ and the remaining share of the task,
:func:`api.executor.projection.projection_sigma`) is below the reserve, or when its voltage
under load falls below the cut-off plus the margin; then the options still open (go on, RTL
with the parcel, stay at the destination, land where it is) are compared by their predicted
end and the safest is carried out (:mod:`api.executor.inflight`). The events give k, σ, the
margins and the voltages.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

from api.executor.events import MISSION_STATE_COMPLETE
from api.executor.inflight import InFlightMixin, RouteModel, flight_meter, route_model
from api.executor.projection import (
    Progress,
    consumption_scale,
    in_flight_rule,
    planned_curve,
    projection_sigma,
    route_plan,
)
from api.executor.recorder import FlightRecorder, RecorderMixin
from api.executor.vehicle import AIRBORNE_ALT_M, LANDED_ON_GROUND
from api.link import LinkError, LinkTimeout, convert
from planner import mission as pm
from planner.safety import resistance_from_state
from planner.safety.flight_meter import FlightMeter

#: Below this height above home a vehicle without a landed state counts as on the ground [m];
#: assumption: PX4 SIH's rel_alt wanders about ±1 m on the ground.
GROUND_ALT_M = 1.5


@dataclass(slots=True)
class _Flight:
    """What the follower knows about the delivery in progress."""

    row: Any
    dest: tuple[float, float]
    last_seq: int
    home_wp_seq: int
    progress: Progress
    soc0: float
    planned_delta: float
    k_sigma: float = 0.0
    relative_sigma: float = 0.0
    model_error_abs_soc: float = 0.0
    rtl_sent: bool = False
    stayed: bool = False
    landing: bool = False  # our LAND where it is (every option reached the cut-off)
    took_over: bool = False
    armed_seen: bool = False
    complete_seen: bool = False
    route: RouteModel | None = None
    meter: FlightMeter | None = None  # the flight's measured energy (the voltage forecast's)


def on_ground(snap: Any) -> bool:
    """Landed: EXTENDED_SYS_STATE says so, or (without it) the height above home is small."""
    if snap.landed_state not in (None, 0):
        return bool(snap.landed_state == LANDED_ON_GROUND)
    return snap.rel_alt_m is not None and snap.rel_alt_m < GROUND_ALT_M


class FlightMixin(RecorderMixin, InFlightMixin):
    """Start the uploaded mission and follow it until the vehicle is down."""

    link: Any

    def _distances(self, snap: Any, dest: tuple[float, float]) -> tuple[float | None, ...]:
        if snap.lat_deg is None or snap.lon_deg is None:
            return None, None
        pos = (snap.lat_deg, snap.lon_deg)
        return pm.geodesic_distance_m(self.base, pos), pm.geodesic_distance_m(dest, pos)

    def _fly(self, row: Any, speed_mps: float, items: list[Any], dest: tuple[float, float]) -> str:
        """Start the mission and follow it until the vehicle is down.

        Returns "done" (delivered, landed at base, last item reached), "rtl" (back at base
        early: RTL or LAND sent, or the autopilot took over), "stayed" (kept at the destination
        by this executor) or "stranded" (down anywhere else, or at base without the mission
        done)."""
        link = self.link
        self._command("arm and start the mission", link.start_mission, row.id)
        t0 = link.now_s()
        recorder = FlightRecorder(link, t0)  # the flight's telemetry, for calibration
        self._feed_estimator()
        soc0, sigma0 = self._soc()
        self._flight_started(row, soc0, sigma0, speed_mps)  # type: ignore[attr-defined]
        plan = route_plan(self.table, row, speed_mps, self.config)
        duration = plan.duration_s
        limit = self.flight_timeout_s or (3.0 * duration + 120.0)
        land_seq = next(
            i.seq for i in items if i.command in (pm.MAV_CMD_NAV_LAND, pm.MAV_CMD_NAV_PAYLOAD_PLACE)
        )
        climb_seq = next(
            (
                i.seq
                for i in items
                if i.seq > land_seq
                and i.command in (pm.MAV_CMD_NAV_TAKEOFF, pm.MAV_CMD_NAV_WAYPOINT)
            ),
            None,
        )
        fl = _Flight(
            row=row,
            dest=dest,
            last_seq=items[-1].seq,
            home_wp_seq=items[-2].seq,
            progress=Progress(plan, land_seq, climb_seq, self.arrive_radius_m),
            soc0=soc0,
            planned_delta=float(row.delta_soc) if row.delta_soc is not None else 1.0,
            **in_flight_rule(row.decision_detail),
        )
        fl.route = route_model(self.table, row, speed_mps, getattr(self, "pack", None))
        window_s = max(60.0, duration / 4.0)
        fl.meter = flight_meter(fl.route, window_s)
        self._emit(
            "takeoff",
            f"mission started; expected {duration:.0f} s",
            task_id=row.id,
            soc_start=soc0,
            expected_duration_s=duration,
        )
        ap = self.autopilot or "ardupilot"
        own_modes = {convert.mode_name(ap, convert.custom_mode_of(ap, m)) for m in ("rtl", "land")}
        history: deque[tuple[float, float, float]] = deque()  # (time, soc, planned frac)
        lost_since: float | None = None
        next_report = t0
        while True:
            self._check_abort()
            self._sleep(self.poll_s)
            now = link.now_s()
            snap = link.snapshot()
            hb_age = snap.heartbeat_age_s
            # link drop (an accelerated simulator gets twice the link's jitter floor, as its
            # telemetry state does: one stalled scheduler tick is not a lost link)
            if hb_age is None or hb_age > max(
                self.link_lost_after_s, 2.0 * getattr(link, "jitter_floor_s", 0.0)
            ):
                if lost_since is None:
                    lost_since = now
                    self._emit(
                        "link_lost",
                        f"no heartbeat for {hb_age:.1f} s in flight"
                        if hb_age is not None
                        else "no heartbeat in flight",
                        task_id=row.id,
                        heartbeat_age_s=hb_age,
                    )
                self._watch_silence(now)  # type: ignore[attr-defined]
                if now - lost_since > self.link_lost_timeout_s:
                    raise LinkTimeout(
                        f"link lost for {now - lost_since:.0f} s during task {row.id!r}"
                    )
                continue
            if lost_since is not None:
                self._emit(
                    "link_restored",
                    f"heartbeat back after {now - lost_since:.1f} s",
                    task_id=row.id,
                    outage_s=now - lost_since,
                )
                lost_since = None
            if snap.armed:
                fl.armed_seen = True
            if fl.armed_seen and snap.mission_state == MISSION_STATE_COMPLETE:
                fl.complete_seen = True
            # where: stage and progress from position, height and reached items
            from_base, to_dest = self._distances(snap, dest)
            grounded = on_ground(snap)
            seg, within = fl.progress.update(
                now, snap.last_reached_seq, from_base, to_dest, snap.rel_alt_m, grounded
            )
            frac = plan.used_frac(seg, within)
            recorder.mark(now, fl.progress.stage)
            # live estimate and projection from progress and measured consumption
            self._feed_estimator()
            soc_now, soc_std = self._soc()
            history.append((now, soc_now, frac))
            while len(history) > 2 and history[0][0] < now - window_s:
                history.popleft()
            _t_old, soc_old, f_old = history[0]
            scale = consumption_scale(soc0, soc_now, fl.planned_delta, frac, (soc_old, f_old))
            # decide on the estimate capped by the charge count (safety._charge_offset)
            soc_now += self._charge_offset()  # type: ignore[attr-defined]
            if fl.meter is not None:
                fl.meter.add(now, snap.battery_voltage_v, snap.battery_current_a, frac,
                             self._resistance_live(), soc_now)  # fmt: skip
            left = fl.planned_delta * (1.0 - frac) * scale
            predicted_end = soc_now - left
            sigma = projection_sigma(
                soc_std, left, fl.relative_sigma, 1.0 - frac, fl.model_error_abs_soc
            )
            margin = predicted_end - fl.k_sigma * sigma - self.reserve_soc
            if now >= next_report:
                next_report = now + max(duration / 20.0, 1.0)
                self._emit(
                    "prediction",
                    f"SOC {soc_now:.3f}, predicted end {predicted_end:.3f} "
                    f"− {fl.k_sigma:g}·σ {sigma:.3f} (margin {margin:+.3f}; "
                    f"{fl.progress.stage}, {frac:.0%} of the planned energy by progress)",
                    task_id=row.id,
                    soc=soc_now,
                    soc_std=soc_std,
                    predicted_end_soc=predicted_end,
                    k_sigma=fl.k_sigma,
                    sigma_soc=sigma,
                    margin_soc=margin,
                    planned_end_soc=row.soc_end,
                    progress_frac=frac,
                    consumption_scale=scale,
                    stage=fl.progress.stage,
                    segment=seg,
                    from_base_m=from_base,
                    to_destination_m=to_dest,
                    rel_alt_m=snap.rel_alt_m,
                    mission_seq=snap.mission_seq,
                    reached_seq=fl.progress.max_reached,
                    voltage_v=snap.battery_voltage_v,
                    current_a=snap.battery_current_a,
                )
            # 1. down? (before any command: never RTL a landed or disarmed vehicle)
            down = fl.armed_seen and (
                snap.armed is False
                or (
                    grounded
                    and fl.progress.stage != "destination"
                    and (fl.complete_seen or fl.progress.max_reached >= fl.last_seq)
                )
            )
            if down:
                self._flight_landed()  # type: ignore[attr-defined]
                outcome = self._finish(fl, snap, from_base, to_dest)
                self._record_flight(recorder, row)
                return outcome
            # the safety hook's incident watch (battery cut-off, fall) on the stage
            self._watch_incident(  # type: ignore[attr-defined]
                now, snap, "destination" if seg == 2 else fl.progress.stage
            )
            # 2. the autopilot left the mission on its own (failsafe, geofence, pilot)
            if (
                not fl.took_over
                and not fl.rtl_sent
                and not fl.stayed
                and not fl.landing
                and snap.mode in own_modes
                and snap.armed
            ):
                fl.took_over = True
                self._emit(
                    "autopilot",
                    f"autopilot switched to {snap.mode} on its own; not commanding",
                    task_id=row.id,
                    mode=snap.mode,
                    statustext=list(snap.statustext[-3:]),
                    soc=soc_now,
                )
            # 3. in-flight decisions (go on, RTL, stay, land), and the watch after our RTL
            acting = not (fl.stayed or fl.landing or fl.took_over) and snap.armed
            if acting and row.id not in self.force_task_ids:
                self._in_flight_rule(
                    fl, now, (seg, within, grounded), (soc_now, self._unavailable_soc()),
                    (predicted_end, sigma, margin), (from_base, to_dest, snap.rel_alt_m),
                    scale, self._resistance_seen(),
                    (snap.battery_voltage_v, snap.battery_current_a),
                )  # fmt: skip
            if now - t0 > limit:
                raise LinkTimeout(f"task {row.id!r} not finished within {limit:.0f} s")

    def _finish(
        self, fl: _Flight, snap: Any, from_base: float | None, to_dest: float | None
    ) -> str:
        """Classify how the vehicle came down, report it, and return the outcome."""
        row = fl.row
        soc_end, _ = self._soc()
        at_base = from_base is not None and from_base <= self.base_radius_m
        at_dest = to_dest is not None and to_dest <= self.arrive_radius_m
        reached = fl.progress.max_reached
        # the mission is done when its end was seen, or when the vehicle is down at base after
        # flying back from the destination: on a loaded link the last ITEM_REACHED can be lost
        # (real PX4 under load: "mission item 6 of 8 reached", landed 0 m from base)
        last_done = (
            fl.complete_seen
            or reached >= fl.last_seq
            or (at_base and (reached >= fl.home_wp_seq or fl.progress.stage == "return"))
        )
        airborne = snap.rel_alt_m is not None and snap.rel_alt_m > AIRBORNE_ALT_M
        where = "position unknown" if from_base is None else f"{from_base:.0f} m from base"
        common = {
            "soc_end_estimate": soc_end,
            "planned_soc_end": row.soc_end,
            "rtl": fl.rtl_sent,
            "stayed": fl.stayed,
            "landed_where_it_was": fl.landing,
            "autopilot_took_over": fl.took_over,
            "from_base_m": from_base,
            "to_destination_m": to_dest,
            "reached_seq": reached,
            "last_seq": fl.last_seq,
            "armed": snap.armed,
            "mode": snap.mode,
            "statustext": list(snap.statustext[-3:]),
        }
        # down at base: delivered, or back early (our RTL, our LAND where it was, or the
        # autopilot's own mode; at most one of them: each stops the other two)
        early = fl.rtl_sent or fl.landing or fl.took_over
        if at_base and not airborne and (last_done or early):
            self._emit(
                "task_done",
                f"landed at base ({where}); estimated SOC {soc_end:.3f} (planned {row.soc_end})"
                + (" after RTL" if fl.rtl_sent else "")
                + (" after LAND where it was" if fl.landing else "")
                + (" after the autopilot took over" if fl.took_over else ""),
                task_id=row.id,
                **common,
            )
            self._disarm_if_armed(row.id)
            return "rtl" if early else "done"
        if fl.stayed and at_dest:
            self._emit(
                "task_done",
                f"stayed at the destination, {where}; estimated SOC {soc_end:.3f}",
                task_id=row.id,
                **common,
            )
            return "stayed"
        place = "at the destination" if at_dest else ("at base" if at_base else "away from base")
        why = "disarmed" if snap.armed is False else "landed"
        if airborne:
            why = f"disarmed {snap.rel_alt_m:.0f} m above home"
        detail = "" if last_done else f"; mission item {reached} of {fl.last_seq} reached"
        if fl.landing:  # deliberate: every option was predicted to reach the cut-off
            why = f"{why} after our LAND where it was, every option predicted to reach the cut-off"
        self._emit(
            "stranded",
            f"stranded {place}, {where} ({why} in mode {snap.mode}{detail}); "
            f"estimated SOC {soc_end:.3f}",
            task_id=row.id,
            decision="HOLD",
            **common,
        )
        return "stranded"

    def _disarm_if_armed(self, task_id: Any) -> None:
        """Landed at base with the mission done: disarm now rather than after DISARM_DELAY."""
        if not self.link.snapshot().armed:
            return
        try:
            self.link.disarm()
            self.link.wait_for(lambda s: s.armed is False, 5.0, "disarmed heartbeat")
        except LinkError as exc:
            self._emit("autopilot", f"disarm at base not confirmed: {exc}", task_id=task_id)

    def _unavailable_soc(self) -> float:
        """The live estimate's unavailable charge ``soc − soc_eff`` [1]."""
        est = getattr(getattr(self, "_estimator", None), "estimate", None)
        if est is None:
            return 0.0
        return max(float(getattr(est, "soc", 0.0)) - float(getattr(est, "soc_eff", 0.0)), 0.0)

    def _resistance_live(self) -> float | None:
        """The live estimator's resistance factor, or None (no estimate yet) [1]."""
        est = getattr(getattr(self, "_estimator", None), "estimate", None)
        live = getattr(est, "resistance_factor", None) if est is not None else None
        return None if live is None or live != live else float(live)

    def _resistance_seen(self) -> float:
        """The resistance factor the live estimator sees, or the vehicle's stored one
        (whichever is larger; ≥ 1) [1]."""
        live = self._resistance_live()
        memory = getattr(self, "safety_memory", None)
        stored = resistance_from_state(memory.load()) if memory is not None else 1.0
        return max(1.0 if live is None else live, stored, 1.0)

    def _planned_curve(self, row: Any, speed_mps: float) -> tuple[float, Any]:
        """Expected flight time [s] and the planned energy fraction used after ``t`` s if every
        segment took its planned time (:func:`api.executor.projection.planned_curve`)."""
        return planned_curve(self.table, row, speed_mps, self.config)
