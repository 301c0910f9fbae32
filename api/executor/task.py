"""One task of the run loop: estimate at rest → autopilot battery state → re-plan → go/no-go →
mission → upload and verify → battery check again right before arming → fly."""

from __future__ import annotations

from typing import Any

from api.executor.events import CHARGE_CRITICAL
from api.link import LinkError, MissionRejected
from planner import mission as pm
from planner import schedule

#: MAV_BATTERY_CHARGE_STATE_LOW: ArduPilot latches it with its battery failsafe (BATT_LOW_VOLT
#: under load) and then refuses to arm ("Arm: Battery failsafe") until reboot.
CHARGE_LOW = 2
#: Mission uploads tried before the execution fails, and the pause between them [wall s];
#: assumption: PX4 SIH answered MAV_MISSION_RESULT ERROR ("WPM: IGN MISSION_COUNT: Busy") after
#: a landing; its mission protocol times out after 5 s.
UPLOAD_ATTEMPTS = 4
UPLOAD_RETRY_S = 5.0
#: The SOC may fall this much between the GO and the arming before the decision is made again
#: [1]; assumption: about the estimator's 1-sigma at rest.
REDECIDE_SOC_DROP = 0.02


class TaskMixin:
    """Decide, upload and fly one task (the head of the re-planned order)."""

    link: Any

    def _battery_no_go(self, head: Any, remaining: list[Any], snap: Any) -> bool:
        """The autopilot's own battery state forbids any further task (mavlink.md 5.5)."""
        cs = snap.battery_charge_state
        limit = CHARGE_LOW if self.autopilot == "ardupilot" else CHARGE_CRITICAL
        if cs is None or cs < limit:
            return False
        words = self._texts.matching("batt", "failsafe", "voltage")
        said = "; ".join(words) if words else "no battery STATUSTEXT seen"
        name = {2: "LOW", 3: "CRITICAL", 4: "EMERGENCY", 5: "FAILED", 6: "UNHEALTHY"}.get(cs, cs)
        why = (
            "ArduPilot latches its battery failsafe at LOW and refuses to arm until reboot"
            if self.autopilot == "ardupilot"
            else "CRITICAL or worse"
        )
        self._emit(
            "decision",
            f"autopilot reports battery charge state {name} ({why}): no further task "
            f"(autopilot: {said})",
            task_id=head,
            decision="NO-GO",
            charge_state=cs,
            statustext=words,
        )
        self.skipped.extend(t.id for t in remaining)
        return True

    def _at_base(self, head: Any, remaining: list[Any], snap: Any) -> bool:
        """Every task starts at base: a vehicle elsewhere (or in the air) flies nothing."""
        if snap.lat_deg is None or snap.lon_deg is None:
            return True  # no position streamed: the flight follower will not count it done
        off = pm.geodesic_distance_m(self.base, (snap.lat_deg, snap.lon_deg))
        if off <= self.base_radius_m:
            return True
        self._emit(
            "hold",
            f"vehicle is {off:.0f} m from base (more than {self.base_radius_m:.0f} m): "
            f"tasks {[t.id for t in remaining]} not flown (recover the vehicle)",
            task_id=head,
            decision="HOLD",
            from_base_m=off,
        )
        self.skipped.extend(t.id for t in remaining)
        self.held.append(head)
        return False

    def _one_task(self, remaining: list[Any], base: tuple[float, float]) -> list[Any]:
        link = self.link
        head = remaining[0].id
        # 1. never on stale telemetry.
        self._wait_fresh(head)
        # 2. estimate SOC at rest.
        self._wait_link_s(self.rest_s)
        self._wait_fresh(head)
        self._feed_estimator()
        if self._estimator is None:
            raise LinkError("no battery sample with a voltage to estimate the SOC")
        soc, soc_std = self._soc()
        snap = link.snapshot()
        self._emit(
            "estimate",
            f"SOC {soc:.3f} ± {soc_std:.3f} from {snap.battery_voltage_v} V, "
            f"{snap.battery_current_a} A (autopilot says {snap.battery_remaining_frac})",
            task_id=head,
            soc=soc,
            soc_std=soc_std,
            voltage_v=snap.battery_voltage_v,
            current_a=snap.battery_current_a,
            autopilot_remaining_frac=snap.battery_remaining_frac,
            estimator=getattr(self._estimator, "name", type(self._estimator).__name__),
            charge_state=snap.battery_charge_state,
        )
        if self._battery_no_go(head, remaining, snap) or not self._at_base(head, remaining, snap):
            return []
        # 3. learn from the previous flight (the battery has rested), then re-plan the
        # remaining tasks from the measured SOC on the uncertain-estimate rule.
        self._learn_from_flight(soc, soc_std)
        safety = self._safety_inputs(soc_std, head)
        # the estimate capped by the charge count (a voltage curve unlike the model's)
        offset = self._charge_offset()
        soc_plan = min(max(soc + offset, 0.0), 1.0)
        capped = (
            f" (the estimate {soc:.3f} capped by the charge count {soc + offset:.3f}: a pack "
            "holds no more than its charge drawn allows; its voltage curve is not the model's)"
            if offset < 0
            else ""
        )
        from planner.schedule.mission_cost import cost_model_for

        p = schedule.plan(
            remaining,
            cost_model_for(self.table, remaining),  # own profile for a task at another height
            policy=self.policy,
            initial_soc=soc_plan,
            reserve_soc=self.reserve_soc,
            sorties=False,
            safety=safety,
        )
        self._emit(
            "replan",
            f"order {p.order} from SOC {soc_plan:.3f}{capped}; predicted final {p.final_soc}",
            task_id=p.tasks[0].id,
            order=p.order,
            speeds_mps=[r.speed_mps for r in p.tasks],
            soc_end=[r.soc_end for r in p.tasks],
            decisions=[r.decision for r in p.tasks],
            initial_soc=soc_plan,
            charge_offset_soc=offset,
            final_soc=p.final_soc,
            classic_final_soc=p.classic_final_soc,
        )
        row = p.tasks[0]
        rest = [r.task for r in p.tasks[1:]]
        # 4. go / no-go.
        forced = not row.go and row.id in self.force_task_ids
        data = {
            "soc_start": row.soc_start,
            "soc_end": row.soc_end,
            "delta_soc": row.delta_soc,
            "speed_mps": row.speed_mps,
            "hits_cutoff": row.hits_cutoff,
            "margin_soc": row.decision_detail.margin_soc,
            "classic_soc_end": row.classic.soc_end,
            "classic_decision": row.classic.decision,
            "reserve_soc": self.reserve_soc,
            "k_sigma": row.decision_detail.k_sigma,
            "sigma_soc": row.decision_detail.sigma_soc,
            "consumption_multiplier": row.decision_detail.multiplier,
            "consumption_multiplier_sigma": row.decision_detail.multiplier_sigma,
            "validity": (
                None
                if row.decision_detail.validity is None
                else row.decision_detail.validity.to_dict()
            ),
        }
        if not row.go and not forced:
            self._emit("decision", row.reason, task_id=row.id, decision="NO-GO", **data)
            self.skipped.append(row.id)
            return rest
        self._emit(
            "decision",
            row.reason if not forced else f"FORCED despite NO-GO: {row.reason}",
            task_id=row.id,
            decision="FORCED" if forced else "GO",
            **data,
        )
        self._check_recording()  # a GO that is not on record is not acted on
        speed = row.speed_mps
        if speed is None:  # forced without a prediction: the fastest table speed is unknown
            raise ValueError(f"task {row.id!r}: no planned speed to fly ({row.reason})")
        # 5. mission.
        items = pm.build_delivery_mission(row, base, self.autopilot or "", config=self.config)
        self._emit(
            "mission",
            f"{len(items)} items, speed {speed:.2f} m/s",
            task_id=row.id,
            commands=[i.command for i in items],
            speeds_mps=pm.planned_speeds_mps(items),
        )
        # 6. the autopilot's own RTL as the in-flight rule forecasts a turn back (speed,
        # height, no wait over home), then upload and verify.
        if self.set_params:
            self._set_rtl_params(row, speed)
        got = self._upload(items, row.id)
        read_back = pm.planned_speeds_mps(got)
        self._emit(
            "verify",
            f"downloaded mission matches ({len(got)} items); speeds {read_back}",
            task_id=row.id,
            speeds_mps=read_back,
            planned_speed_mps=speed,
        )
        # 7. right before arming: fresh battery telemetry, and the SOC still where the GO was.
        redo = self._check_before_arming(row, soc)
        if redo:
            return [row.task, *rest]
        # 8. fly and follow.
        dest = pm.destination_of(row, base, tolerance_m=self.config.distance_tolerance_m)
        outcome = self._fly(row, speed, items, dest)
        self._flight_outcome(outcome)  # learning takes whole deliveries only
        if outcome == "done":
            self.flown.append(row.id)
            return rest
        if outcome == "rtl":
            self.returned.append(row.id)
            return rest
        # stayed / stranded: the vehicle is not at base; nothing more is flown.
        self.returned.append(row.id)
        self.held.append(row.id)
        self.skipped.extend(r.id for r in rest)
        self._emit(
            "hold",
            f"vehicle {'stays' if outcome == 'stayed' else 'is stranded'} after task {row.id!r}; "
            f"tasks {[r.id for r in rest]} not flown (recover the vehicle)",
            task_id=row.id,
            decision="HOLD",
            outcome=outcome,
        )
        return []

    def _set_rtl_params(self, row: Any, speed_mps: float) -> None:
        """:func:`planner.mission.rtl_params` for this task, set (and read back) unless this
        execution already set those values."""
        height = float(row.cruise_alt_m or self.config.cruise_height_m)  # as the mission's
        wanted = pm.rtl_params(self.autopilot or "", float(speed_mps), height)
        todo = {n: v for n, v in wanted.items() if self.changed_params.get(n, (0.0, None))[1] != v}
        if todo:
            self._apply_params(todo, task_id=row.id)

    def _upload(self, items: list[Any], task_id: Any) -> list[Any]:
        """Upload and verify; a rejection is retried after a pause (PX4 answered ERROR once
        right after a landing), and reported with its result code each time."""
        for attempt in range(1, UPLOAD_ATTEMPTS + 1):
            try:
                return list(self.link.upload_mission(items, timeout_s=self.upload_timeout_s))
            except MissionRejected as exc:
                self._emit(
                    "upload",
                    f"{exc} (attempt {attempt} of {UPLOAD_ATTEMPTS})",
                    task_id=task_id,
                    decision="NO-GO" if attempt == UPLOAD_ATTEMPTS else "HOLD",
                    result=exc.result,
                    result_name=exc.result_name,
                    statustext=self._texts.matching("mission", "misson", "dataman", last=3),
                )
                if attempt == UPLOAD_ATTEMPTS:
                    raise
                self._wait_link_s(UPLOAD_RETRY_S * max(1.0, getattr(self.link, "clock_scale", 1.0)))
        raise AssertionError("unreachable")

    def _check_before_arming(self, row: Any, soc_at_go: float) -> bool:
        """Battery telemetry fresh again (HOLD until it is) and the live SOC not below the one
        the GO was made on by more than :data:`REDECIDE_SOC_DROP`; True = decide again."""
        self._wait_fresh(row.id)
        self._feed_estimator()
        soc_now, soc_std = self._soc()
        age = self.link.snapshot().battery_age_s
        drop = soc_at_go - soc_now
        redo = drop > max(REDECIDE_SOC_DROP, soc_std)
        self._emit(
            "arm_check",
            f"battery telemetry {age:.1f} s old, SOC {soc_now:.3f} (GO made on {soc_at_go:.3f})"
            + ("; fell since the GO: deciding again" if redo else ""),
            task_id=row.id,
            decision="HOLD" if redo else None,
            battery_age_s=age,
            soc=soc_now,
            soc_std=soc_std,
            soc_at_go=soc_at_go,
        )
        self._redecisions = getattr(self, "_redecisions", 0) + (1 if redo else 0)
        if redo and self._redecisions > 3:
            raise LinkError(
                f"SOC kept falling between GO and arming for task {row.id!r} "
                f"({soc_at_go:.3f} -> {soc_now:.3f}); not flying on a moving estimate"
            )
        return redo
