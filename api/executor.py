"""Runs a plan on a vehicle, one delivery at a time, re-planning from the measured battery.

Before each task: wait for fresh battery telemetry (else HOLD) → estimate the SOC from voltage
and current (:mod:`planner.battery.estimator`) → re-plan the remaining tasks from that SOC
(same policy, :func:`planner.schedule.plan`) → go/no-go on the first task → build its mission
(:mod:`planner.mission`) → upload, download and compare → arm and start → follow the flight.
In flight the live estimate is projected to the end of the task; if it falls below the reserve
while the vehicle is still outbound, the executor commands RTL and says why. A link drop is
detected (heartbeat age) and reported. Every decision is an :class:`ExecutionEvent` handed to
``sink``.

Times in events are link seconds (``VehicleLink.now_s``: wall seconds × the link's
``clock_scale``), so an accelerated simulator and a real vehicle use the same windows.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from api.link import LinkError, LinkTimeout, MissionRejected, VehicleLink, convert
from planner import mission as pm
from planner import schedule

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())

STATES = ("idle", "running", "done", "aborted", "failed")
#: MAV_LANDED_STATE_ON_GROUND (EXTENDED_SYS_STATE).
LANDED_ON_GROUND = 1
#: MISSION_CURRENT.mission_state COMPLETE (mavlink.md 1.1).
MISSION_STATE_COMPLETE = 5
#: MAV_BATTERY_CHARGE_STATE_CRITICAL; at or above it no task starts (mavlink.md 5.5).
CHARGE_CRITICAL = 3


@dataclass(frozen=True, slots=True)
class ExecutionEvent:
    """One thing the executor decided or saw.

    Attributes
    ----------
    time_s : float
        Link time [s] (vehicle seconds; scaled wall clock for simulators).
    iso_time : str
        Wall-clock UTC time, ISO 8601.
    kind : str
        ``start``, ``hold``, ``estimate``, ``replan``, ``decision``, ``mission``, ``upload``,
        ``verify``, ``takeoff``, ``progress``, ``prediction``, ``rtl``, ``link_lost``,
        ``link_restored``, ``stay``, ``autopilot``, ``task_done``, ``params``, ``abort``,
        ``done``, ``failed``.
    task_id : str, int or None
        The task concerned.
    decision : str or None
        ``GO``, ``NO-GO``, ``HOLD``, ``RTL``, ``LAND``, ``FORCED`` where a decision was made.
    reason : str
        Human-readable, with the numbers.
    data : dict
        Inputs and predictions (SI; SOC as fractions).
    """

    time_s: float
    iso_time: str
    kind: str
    task_id: Any
    decision: str | None
    reason: str
    data: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "time_s": self.time_s,
            "iso_time": self.iso_time,
            "kind": self.kind,
            "task_id": self.task_id,
            "decision": self.decision,
            "reason": self.reason,
            "data": self.data,
        }


class ExecutorAborted(Exception):
    """Raised inside the run loop when :meth:`Executor.abort` was called."""


def _expected_duration_s(task: Any, speed_mps: float, cfg: pm.DeliveryConfig) -> float:
    """Flight time of one delivery at ``speed_mps`` (eq 11 profile, constant speeds). [s]

    Four vertical legs of ``cruise_height_m`` at ``vertical_speed_mps``, two cruise legs and
    the dwell; accelerations are ignored (assumption; used only to place the live estimate on
    the planned SOC curve).
    """
    vertical = 4.0 * cfg.cruise_height_m / cfg.vertical_speed_mps
    dwell = float(getattr(task, "dwell_s", 0.0) or cfg.dwell_s)
    return vertical + 2.0 * float(task.distance_m) / speed_mps + dwell


class RestVoltageEstimator:
    """Fallback SOC estimator: RC-corrected open-circuit voltage at rest, coulomb counting
    under load.

    Used only when :mod:`planner.battery.estimator` (the EKF) offers no ``for_executor``.
    The two RC branches of the pack's ECM are propagated from the measured current (exact
    step, zero-order hold); at rest (|I| below ``rest_current_a`` for ``rest_window_s``) the
    SOC is re-anchored by inverting Voc(SOC) = V + I·R_s + v_TS + v_TL, so a battery that holds
    less charge than its nominal capacity shows up after each flight. Under load it integrates
    the current over the pack's capacity. Uncertainty (assumption): 0.02 at an anchor, growing
    by 0.01 per 10 % of capacity counted since.

    Parameters
    ----------
    pack : PackParams
        ``voc_v(soc)``, ``r_series_ohm(soc)``, ``rc(soc)``, ``capacity_ah``.
    voltage_v, current_a : float
        First sample [V], [A] (discharge positive), taken at rest.
    """

    name = "RC-corrected rest voltage + coulomb counting (fallback)"

    def __init__(
        self,
        pack: Any,
        voltage_v: float,
        current_a: float,
        *,
        rest_current_a: float = 0.5,
        rest_window_s: float = 3.0,
    ) -> None:
        self.pack = pack
        self.rest_current_a = rest_current_a
        self.rest_window_s = rest_window_s
        self._rest_s = 0.0
        self._counted_frac = 0.0
        self.v_ts_v = 0.0
        self.v_tl_v = 0.0
        self.soc = self._from_voltage(voltage_v, current_a)

    def _from_voltage(self, voltage_v: float, current_a: float) -> float:
        lo, hi = 0.0, 1.0
        for _ in range(40):  # bisection: Voc rises with SOC
            mid = 0.5 * (lo + hi)
            emf = (
                voltage_v
                + current_a * float(self.pack.r_series_ohm(mid))
                + self.v_ts_v
                + self.v_tl_v
            )
            if float(self.pack.voc_v(mid)) < emf:
                lo = mid
            else:
                hi = mid
        self._counted_frac = 0.0
        return 0.5 * (lo + hi)

    @property
    def soc_std(self) -> float:
        return 0.02 + 0.1 * self._counted_frac

    def update(self, dt_s: float, voltage_v: float, current_a: float) -> None:
        """Advance by one sample interval [s] with the sample's voltage [V] and current [A]."""
        # RC values near empty come from fits that degrade there: look up no lower than 5 %.
        r_ts, c_ts, r_tl, c_tl = (float(x) for x in self.pack.rc(max(self.soc, 0.05)))
        for attr, r, c in (("v_ts_v", r_ts, c_ts), ("v_tl_v", r_tl, c_tl)):
            v = getattr(self, attr)
            decay = math.exp(-dt_s / (r * c)) if r > 0 and c > 0 else 0.0
            r = max(r, 0.0)
            setattr(self, attr, current_a * r + (v - current_a * r) * decay)
        dq = current_a * dt_s / (float(self.pack.capacity_ah) * 3600.0)
        self.soc = min(max(self.soc - dq, 0.0), 1.0)
        self._counted_frac += abs(dq)
        if abs(current_a) < self.rest_current_a:
            self._rest_s += dt_s
            if self._rest_s >= self.rest_window_s:
                self.soc = self._from_voltage(voltage_v, current_a)
        else:
            self._rest_s = 0.0


class Executor:
    """Fly a plan on one vehicle, re-planning before each task from the measured SOC.

    Parameters
    ----------
    plan : planner.schedule.Plan or sequence of planner.schedule.Task
        What to deliver. A Plan gives its tasks, policy and reserve as defaults.
    link : VehicleLink
        A connected link to the vehicle.
    table : SocTable or CostModel
        The ΔSOC model the plan was made with (used for every re-plan).
    sink : callable, optional
        ``sink(ExecutionEvent)``; exceptions in the sink are logged and ignored.
    reserve_soc : float, optional
        Go/no-go reserve [1]; default the plan's, else 0.10.
    policy : str, optional
        Re-plan policy; default the plan's, else "hlf".
    autopilot : {"ardupilot", "px4"}, optional
        Mission pattern; default from the vehicle's heartbeat.
    base : (float, float), optional
        Base (lat_deg, lon_deg); default the vehicle's home position.
    pack : PackParams, optional
        Battery pack for the SOC estimator; default ``table.model.pack``.
    stale_after_s : float
        GO only if a battery message arrived within this window [link s].
    hold_timeout_s : float
        How long to HOLD for fresh telemetry before failing [link s].
    rest_s : float
        Battery rest before each estimate, so the voltage is near open circuit [link s].
    link_lost_after_s : float
        Heartbeat age that counts as a link drop in flight [link s].
    flight_timeout_s : float
        Upper bound on one delivery [link s]; default 3 × the expected flight time + 120 s.
    mission_config : planner.mission.DeliveryConfig, optional
    estimator_factory : callable, optional
        ``estimator_factory(pack, voltage_v, current_a)`` → an estimator with
        ``update(dt_s, voltage_v, current_a)`` and ``soc`` / ``soc_std``; default: the EKF of
        :mod:`planner.battery.estimator`.
    force_task_ids : sequence, optional
        Tasks flown even on NO-GO (for demonstrations against a simulator only).
    set_params : bool
        Set the delivery parameters (:func:`planner.mission.delivery_params`) before the first
        task.
    """

    def __init__(
        self,
        plan: Any,
        link: VehicleLink,
        table: Any,
        *,
        sink: Callable[[ExecutionEvent], None] | None = None,
        reserve_soc: float | None = None,
        policy: str | None = None,
        autopilot: str | None = None,
        base: Sequence[float] | None = None,
        pack: Any = None,
        stale_after_s: float = 5.0,
        hold_timeout_s: float = 60.0,
        rest_s: float = 5.0,
        link_lost_after_s: float = 5.0,
        link_lost_timeout_s: float = 120.0,
        flight_timeout_s: float | None = None,
        mission_config: pm.DeliveryConfig | None = None,
        estimator_factory: Callable[..., Any] | None = None,
        force_task_ids: Sequence[Any] = (),
        set_params: bool = True,
        upload_timeout_s: float = 30.0,
        poll_s: float = 0.01,
    ) -> None:
        if isinstance(plan, schedule.Plan):
            self.tasks = [row.task for row in plan.tasks]
            policy = policy or plan.policy
            reserve_soc = plan.reserve_soc if reserve_soc is None else reserve_soc
        else:
            self.tasks = list(plan)
        if not self.tasks:
            raise ValueError("plan: no tasks to execute")
        self.link = link
        self.table = table
        self.sink = sink
        self.reserve_soc = 0.10 if reserve_soc is None else float(reserve_soc)
        self.policy = policy or "hlf"
        self.autopilot = autopilot
        self.base = None if base is None else (float(base[0]), float(base[1]))
        self.pack = (
            pack if pack is not None else getattr(getattr(table, "model", None), "pack", None)
        )
        self.stale_after_s = stale_after_s
        self.hold_timeout_s = hold_timeout_s
        self.rest_s = rest_s
        self.link_lost_after_s = link_lost_after_s
        self.link_lost_timeout_s = link_lost_timeout_s
        self.flight_timeout_s = flight_timeout_s
        self.config = mission_config or pm.DeliveryConfig()
        self.estimator_factory = estimator_factory
        self.force_task_ids = set(force_task_ids)
        self.set_params = set_params
        self.upload_timeout_s = upload_timeout_s
        self.poll_s = poll_s
        self.events: list[ExecutionEvent] = []
        self.flown: list[Any] = []
        self.skipped: list[Any] = []
        self.returned: list[Any] = []  # started, then sent home by the in-flight check
        self.state = "idle"
        self.error: BaseException | None = None
        self._abort = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._estimator: Any = None
        self._est_t: float | None = None
        self._land_seq = 0
        self._takeoff2_seq: int | None = None
        self._abort_reason = "abort"

    # ------------------------------------------------------------------ public

    def start(self) -> Executor:
        """Run in a background thread; returns at once."""
        if self._thread is not None:
            raise RuntimeError("executor already started")
        self.state = "running"
        self._thread = threading.Thread(target=self._run_safe, name="executor", daemon=True)
        self._thread.start()
        return self

    def run(self) -> str:
        """Run in the calling thread; returns the final state."""
        self.state = "running"
        self._run_safe()
        return self.state

    def abort(self, reason: str = "operator abort") -> None:
        """Stop after commanding RTL if the vehicle is flying."""
        self._abort_reason = reason
        self._abort.set()

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the run to end; True if it ended."""
        if self._thread is None:
            return self.state != "running"
        self._thread.join(timeout)
        return not self._thread.is_alive()

    # ------------------------------------------------------------------ events

    def _emit(
        self,
        kind: str,
        reason: str,
        *,
        task_id: Any = None,
        decision: str | None = None,
        **data: Any,
    ) -> ExecutionEvent:
        ev = ExecutionEvent(
            time_s=self.link.now_s(),
            iso_time=datetime.now(UTC).isoformat(timespec="milliseconds"),
            kind=kind,
            task_id=task_id,
            decision=decision,
            reason=reason,
            data=data,
        )
        with self._lock:
            self.events.append(ev)
        log.info("%s %s %s: %s", kind, task_id, decision or "", reason)
        if self.sink is not None:
            try:
                self.sink(ev)
            except Exception:
                log.exception("event sink failed")
        return ev

    def events_of(self, kind: str) -> list[ExecutionEvent]:
        with self._lock:
            return [e for e in self.events if e.kind == kind]

    # ------------------------------------------------------------------ helpers

    def _check_abort(self) -> None:
        if self._abort.is_set():
            raise ExecutorAborted(getattr(self, "_abort_reason", "abort"))

    def _sleep(self, wall_s: float) -> None:
        if self._abort.wait(wall_s):
            raise ExecutorAborted(getattr(self, "_abort_reason", "abort"))

    def _wait_link_s(self, link_s: float) -> None:
        end = self.link.now_s() + link_s
        while self.link.now_s() < end:
            self._sleep(self.poll_s)

    def _make_estimator(self, voltage_v: float, current_a: float) -> Any:
        if self.estimator_factory is not None:
            return self.estimator_factory(self.pack, voltage_v, current_a)
        if self.pack is None:
            raise ValueError("pack: the SOC estimator needs the battery pack (table.model.pack)")
        try:
            from planner.battery import estimator as est  # the EKF (issue 6, item 3)
        except ImportError:
            est = None
        factory = getattr(est, "for_executor", None) if est is not None else None
        if factory is not None:
            return factory(self.pack, voltage_v, current_a)
        return RestVoltageEstimator(self.pack, voltage_v, current_a)

    def _feed_estimator(self) -> None:
        """Feed every battery sample since the last one to the estimator."""
        after = -1.0 if self._est_t is None else self._est_t
        for s in self.link.battery_samples(after):
            if s.voltage_v is None or s.current_a is None:
                continue
            if self._estimator is None:
                self._estimator = self._make_estimator(s.voltage_v, s.current_a)
            else:
                dt = s.time_s - (self._est_t if self._est_t is not None else s.time_s)
                if dt > 0:
                    self._estimator.update(dt, s.voltage_v, s.current_a)
            self._est_t = s.time_s

    def _soc(self) -> tuple[float, float]:
        est = self._estimator
        return float(est.soc), float(getattr(est, "soc_std", float("nan")))

    def _fresh(self) -> tuple[bool, float | None]:
        age = self.link.snapshot().battery_age_s
        limit = max(self.stale_after_s, getattr(self.link, "jitter_floor_s", 0.0))
        return (age is not None and age <= limit), age

    def _wait_fresh(self, task_id: Any) -> None:
        """HOLD until a battery message is fresh; fail after ``hold_timeout_s``."""
        ok, age = self._fresh()
        if ok:
            return
        self._emit(
            "hold",
            f"no battery telemetry within {self.stale_after_s:.1f} s "
            f"(last {'never' if age is None else f'{age:.1f} s ago'}): holding, not GO",
            task_id=task_id,
            decision="HOLD",
            battery_age_s=age,
            stale_after_s=self.stale_after_s,
        )
        end = self.link.now_s() + self.hold_timeout_s
        while self.link.now_s() < end:
            self._sleep(self.poll_s)
            ok, age = self._fresh()
            if ok:
                self._emit(
                    "hold",
                    "battery telemetry fresh again; hold released",
                    task_id=task_id,
                    battery_age_s=age,
                )
                return
        raise LinkTimeout(
            f"battery telemetry stale for {self.hold_timeout_s:.0f} s before task {task_id!r}"
        )

    def _resolve_base(self) -> tuple[float, float]:
        if self.base is not None:
            return self.base
        snap = self.link.wait_for(
            lambda s: s.home_lat_deg is not None or s.lat_deg is not None,
            timeout_s=10.0,
            what="home or position (no base given)",
        )
        if snap.home_lat_deg is not None and snap.home_lon_deg is not None:
            self.base = (snap.home_lat_deg, snap.home_lon_deg)
        else:
            assert snap.lat_deg is not None and snap.lon_deg is not None
            self.base = (snap.lat_deg, snap.lon_deg)
        return self.base

    # ------------------------------------------------------------------ the loop

    def _run_safe(self) -> None:
        try:
            self._run()
            if self.state == "running":
                self.state = "done"
        except ExecutorAborted as exc:
            self._emit("abort", f"aborted: {exc}", decision="RTL")
            try:
                if self.link.snapshot().armed:
                    self.link.rtl()
            except LinkError as err:
                self._emit("abort", f"RTL after abort failed: {err}")
            self.state = "aborted"
        except (LinkError, ValueError) as exc:
            self.error = exc
            self.state = "failed"
            self._emit("failed", f"{type(exc).__name__}: {exc}")
        except Exception as exc:  # keep the service alive; report
            log.exception("executor crashed")
            self.error = exc
            self.state = "failed"
            self._emit("failed", f"unexpected {type(exc).__name__}: {exc}")

    def _run(self) -> None:
        link = self.link
        self.autopilot = self.autopilot or link.autopilot
        if self.autopilot not in pm.AUTOPILOTS:
            raise ValueError(f"autopilot: unknown personality {self.autopilot!r}")
        base = self._resolve_base()
        self._emit(
            "start",
            f"{len(self.tasks)} tasks, policy {self.policy}, reserve {self.reserve_soc:.2f}, "
            f"{self.autopilot}",
            tasks=[t.id for t in self.tasks],
            base=list(base),
        )
        if self.set_params:
            current = None
            if self.autopilot == "ardupilot":
                current = int(link.get_param("MIS_OPTIONS"))
            for name, value in pm.delivery_params(self.autopilot, current).items():
                got = link.set_param(name, value)
                self._emit("params", f"{name} = {got:g}", name=name, value=got)
        remaining = list(self.tasks)
        while remaining:
            self._check_abort()
            remaining = self._one_task(remaining, base)
        self._emit(
            "done",
            f"delivered {self.flown}, NO-GO {self.skipped}, returned early {self.returned}",
            flown=self.flown,
            skipped=self.skipped,
            returned=self.returned,
        )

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
            raise LinkError("no battery sample with voltage and current to estimate the SOC")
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
        if snap.battery_charge_state is not None and snap.battery_charge_state >= CHARGE_CRITICAL:
            # mavlink.md 5.5: the autopilot's own battery state is a hard no-go signal.
            self._emit(
                "decision",
                f"autopilot reports battery charge state {snap.battery_charge_state} "
                "(CRITICAL or worse): no further task",
                task_id=head,
                decision="NO-GO",
                charge_state=snap.battery_charge_state,
            )
            self.skipped.extend(t.id for t in remaining)
            return []
        # 3. re-plan the remaining tasks from the measured SOC.
        soc_plan = min(max(soc, 0.0), 1.0)
        p = schedule.plan(
            remaining,
            self.table,
            policy=self.policy,
            initial_soc=soc_plan,
            reserve_soc=self.reserve_soc,
            sorties=False,
        )
        self._emit(
            "replan",
            f"order {p.order} from SOC {soc_plan:.3f}; predicted final {p.final_soc}",
            task_id=p.tasks[0].id,
            order=p.order,
            speeds_mps=[r.speed_mps for r in p.tasks],
            soc_end=[r.soc_end for r in p.tasks],
            decisions=[r.decision for r in p.tasks],
            initial_soc=soc_plan,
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
        self._land_seq = next(
            i.seq for i in items if i.command in (pm.MAV_CMD_NAV_LAND, pm.MAV_CMD_NAV_PAYLOAD_PLACE)
        )
        self._takeoff2_seq = next(
            (
                i.seq
                for i in items
                if i.command == pm.MAV_CMD_NAV_TAKEOFF and i.seq > self._land_seq
            ),
            None,
        )
        # 6. upload and verify.
        try:
            got = link.upload_mission(items, timeout_s=self.upload_timeout_s)
        except MissionRejected as exc:
            self._emit(
                "upload",
                str(exc),
                task_id=row.id,
                decision="NO-GO",
                result=exc.result,
                result_name=exc.result_name,
            )
            raise
        read_back = pm.planned_speeds_mps(got)
        self._emit(
            "verify",
            f"downloaded mission matches ({len(got)} items); speeds {read_back}",
            task_id=row.id,
            speeds_mps=read_back,
            planned_speed_mps=speed,
        )
        # 7-8. fly and follow.
        outcome = self._fly(row, speed)
        if outcome == "done":
            self.flown.append(row.id)
            return rest
        self.returned.append(row.id)
        if outcome == "stayed":
            self.skipped.extend(r.id for r in rest)
            self._emit(
                "hold",
                f"vehicle stays at the destination of task {row.id!r}; "
                f"tasks {[r.id for r in rest]} not flown (recover the vehicle)",
                task_id=row.id,
                decision="HOLD",
            )
            return []
        return rest

    def _fly(self, row: Any, speed_mps: float) -> str:
        """Start the mission and follow it until the vehicle is down.

        Returns "done", "rtl" (sent home early) or "stayed" (kept at the destination)."""
        link = self.link
        link.start_mission()
        t0 = link.now_s()
        self._feed_estimator()
        soc0, _ = self._soc()
        planned_delta = float(row.delta_soc) if row.delta_soc is not None else 1.0
        duration, energy_frac = self._planned_curve(row, speed_mps)
        limit = self.flight_timeout_s or (3.0 * duration + 120.0)
        self._emit(
            "takeoff",
            f"mission started; expected {duration:.0f} s",
            task_id=row.id,
            soc_start=soc0,
            expected_duration_s=duration,
        )
        rtl_sent = False
        stayed = False
        took_over = False
        ap = self.autopilot or "ardupilot"
        own_modes = {convert.mode_name(ap, convert.custom_mode_of(ap, m)) for m in ("rtl", "land")}
        history: deque[tuple[float, float]] = deque()
        window_s = max(60.0, duration / 4.0)
        lost_since: float | None = None
        next_report = t0
        armed_seen = False
        while True:
            self._check_abort()
            self._sleep(self.poll_s)
            now = link.now_s()
            snap = link.snapshot()
            hb_age = snap.heartbeat_age_s
            # link drop
            # (an accelerated simulator gets twice the link's jitter floor, as its telemetry
            # state does: one stalled scheduler tick is not a lost link)
            if hb_age is None or hb_age > max(
                self.link_lost_after_s, 2.0 * getattr(link, "jitter_floor_s", 0.0)
            ):
                if lost_since is None:
                    lost_since = now
                    self._emit(
                        "link_lost",
                        f"no heartbeat for {hb_age:.1f} s in flight",
                        task_id=row.id,
                        heartbeat_age_s=hb_age,
                    )
                elif now - lost_since > self.link_lost_timeout_s:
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
                armed_seen = True
            # live estimate and projection to the end of the task
            self._feed_estimator()
            soc_now, soc_std = self._soc()
            frac = energy_frac(now - t0)
            # Projection: the plan's remaining drop, scaled by how much faster than planned the
            # SOC is falling, over the whole flight so far and over a recent window (a sudden
            # fault shows in the latter first); the larger of the two.
            history.append((now, soc_now))
            while len(history) > 2 and history[0][0] < now - window_s:
                history.popleft()
            scale = 1.0
            planned_so_far = planned_delta * frac
            if planned_so_far > 0.02:
                scale = (soc0 - soc_now) / planned_so_far
            t_old, soc_old = history[0]
            planned_recent = planned_delta * (frac - energy_frac(t_old - t0))
            if planned_recent > 0.01 and frac > 0.15:
                scale = max(scale, (soc_old - soc_now) / planned_recent)
            scale = min(max(scale, 0.5), 3.0)
            predicted_end = soc_now - planned_delta * (1.0 - frac) * scale
            if now >= next_report:
                next_report = now + max(duration / 20.0, 1.0)
                self._emit(
                    "prediction",
                    f"SOC {soc_now:.3f}, predicted end {predicted_end:.3f}",
                    task_id=row.id,
                    soc=soc_now,
                    soc_std=soc_std,
                    predicted_end_soc=predicted_end,
                    planned_end_soc=row.soc_end,
                    progress_frac=frac,
                    mission_seq=snap.mission_seq,
                    voltage_v=snap.battery_voltage_v,
                    current_a=snap.battery_current_a,
                )
            phase = self._phase(snap)
            if (
                not took_over
                and not rtl_sent
                and not stayed
                and snap.mode in own_modes
                and snap.armed
            ):
                # The autopilot left the mission on its own (battery failsafe, geofence, pilot):
                # record it and stop commanding; follow it down.
                took_over = True
                self._emit(
                    "autopilot",
                    f"autopilot switched to {snap.mode} on its own; not commanding",
                    task_id=row.id,
                    mode=snap.mode,
                    statustext=list(snap.statustext[-3:]),
                    soc=soc_now,
                )
            short = predicted_end < self.reserve_soc and row.id not in self.force_task_ids
            if (
                short
                and not stayed
                and not rtl_sent
                and phase == "destination"
                and snap.landed_state == LANDED_ON_GROUND
            ):
                # Landed at the destination: taking off again (or RTL, which PX4 refuses on
                # the ground) would not reach home above the reserve. Stay here.
                reason = (
                    f"on the ground at the destination; live estimate SOC {soc_now:.3f} "
                    f"projects end SOC {predicted_end:.3f} < reserve {self.reserve_soc:.2f}: "
                    "staying (LAND) instead of flying back"
                )
                self._emit(
                    "stay",
                    reason,
                    task_id=row.id,
                    decision="LAND",
                    soc=soc_now,
                    predicted_end_soc=predicted_end,
                )
                link.land()
                stayed = True
            if short and not rtl_sent and not stayed and phase == "outbound" and frac > 0.1:
                reason = (
                    f"live estimate SOC {soc_now:.3f} projects end SOC {predicted_end:.3f} "
                    f"< reserve {self.reserve_soc:.2f} (plan said {row.soc_end})"
                )
                self._emit(
                    "rtl",
                    reason,
                    task_id=row.id,
                    decision="RTL",
                    soc=soc_now,
                    predicted_end_soc=predicted_end,
                )
                link.rtl()
                rtl_sent = True
            # finished: disarmed on the ground after having flown
            complete = (
                armed_seen
                and snap.mission_state == MISSION_STATE_COMPLETE
                and snap.landed_state == LANDED_ON_GROUND
            )
            if (armed_seen and snap.armed is False) or complete:
                soc_end, _ = self._soc()
                self._emit(
                    "task_done",
                    f"landed; estimated SOC {soc_end:.3f} (planned {row.soc_end})"
                    + (" after RTL" if rtl_sent else ""),
                    task_id=row.id,
                    soc_end_estimate=soc_end,
                    planned_soc_end=row.soc_end,
                    rtl=rtl_sent,
                    stayed=stayed,
                    autopilot_took_over=took_over,
                )
                if stayed:
                    return "stayed"
                return "rtl" if (rtl_sent or took_over) else "done"
            if now - t0 > limit:
                raise LinkTimeout(f"task {row.id!r} not finished within {limit:.0f} s")

    def _planned_curve(self, row: Any, speed_mps: float) -> tuple[float, Callable[[float], float]]:
        """Expected flight time [s] and the planned fraction of the task's energy used after
        ``t`` seconds (from the table's drone model, eq 11 profile; linear in time when the
        table carries no model)."""
        model = getattr(self.table, "model", None)
        try:
            from planner.drone.profile import delivery_profile

            prof = delivery_profile(
                model.airframe,
                float(row.payload_kg),
                float(row.distance_m),
                speed_mps,
                model.mission,
            )
            energy = [0.0]
            for p_w in prof.power_w:
                energy.append(energy[-1] + float(p_w) * float(prof.dt_s))
            total = energy[-1]
            dt = float(prof.dt_s)
            duration = float(prof.duration_s)

            def frac(t: float) -> float:
                if t <= 0 or total <= 0:
                    return 0.0
                k = t / dt
                i = int(k)
                if i >= len(energy) - 1:
                    return 1.0
                return (energy[i] + (energy[i + 1] - energy[i]) * (k - i)) / total

            return duration, frac
        except (AttributeError, TypeError, ValueError):
            duration = _expected_duration_s(row, speed_mps, self.config)
            return duration, lambda t: min(max(t / duration, 0.0), 1.0)

    def _phase(self, snap: Any) -> str:
        """ "outbound" (before the destination landing), "destination" (landing there up to
        the second take-off) or "return"."""
        seq = snap.mission_seq
        if seq is None or int(seq) < self._land_seq:
            return "outbound"
        if self._takeoff2_seq is not None and int(seq) < self._takeoff2_seq:
            return "destination"
        return "return"


def wait_until(pred: Callable[[], bool], timeout_s: float, poll_s: float = 0.01) -> bool:
    """Poll ``pred`` until true or ``timeout_s`` [wall s]; returns the last value."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(poll_s)
    return pred()
