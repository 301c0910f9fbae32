"""Executor against sitl_mock (accelerated): re-planning, go/no-go, holds, link drops, faults.

Table IX task set: seed paper, Section VI-D, Table IX (W in g, D in m); its HLF order is
5 → 3 → 4 → 1 → 6 → 2. The truth battery of the mock is physics (planner.battery through
planner.drone), so whether the battery reaches cut-off is judged from the mock's truth log,
not from anything the executor says.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest

from api.executor import ExecutionEvent, Executor
from api.link import MissionRejected, VehicleLink
from planner.mission import build_delivery_mission, planned_speeds_mps
from planner.schedule import Task, plan
from planner.table import DroneModel, TableAxes, build_table

sitl_mock = pytest.importorskip("sitl_mock")
SimConfig = sitl_mock.SimConfig
SimVehicle = sitl_mock.SimVehicle

pytestmark = pytest.mark.sitl

SPEEDUP = 100.0
HOME = (45.0, 7.6, 0.0)
RESERVE = 0.10
TABLE_IX = [  # seed Table IX: (task, payload g, distance m)
    Task(1, 0.3, 100.0),
    Task(2, 0.1, 200.0),
    Task(3, 0.4, 300.0),
    Task(4, 0.3, 400.0),
    Task(5, 0.4, 600.0),
    Task(6, 0.2, 900.0, bearing_deg=135.0),
]
HLF_IX = [5, 3, 4, 1, 6, 2]  # seed paper, Section VI-D


@pytest.fixture(scope="module")
def table() -> Any:
    # Same airframe and pack as the mock's defaults ("ardrone2", "lipo3s5000").
    return build_table(DroneModel.default(), TableAxes.paper())


def _critical_soc(table: Any) -> float:
    """A start SOC at which the classic model says GO for the last Table IX task but the
    battery-aware model predicts cut-off during it (all earlier tasks GO)."""
    for i in range(100, 40, -1):
        soc0 = i / 100
        p = plan(TABLE_IX, table, policy="hlf", initial_soc=soc0, reserve_soc=RESERVE)
        rows = p.tasks
        if (
            p.order == HLF_IX
            and all(r.go for r in rows[:-1])
            and rows[-1].hits_cutoff
            and rows[-1].classic.decision == "GO"
        ):
            return soc0
    raise AssertionError("no start SOC separates classic GO from battery-aware cut-off")


def _run(
    table: Any,
    tasks: list[Task],
    *,
    autopilot: str = "ardupilot",
    start_soc: float = 1.0,
    fade: float = 0.0,
    on_event: Callable[[ExecutionEvent, Any], None] | None = None,
    timeout_s: float = 60.0,
    **kw: Any,
) -> tuple[Executor, Any, list[ExecutionEvent]]:
    cfg = SimConfig(
        autopilot=autopilot,
        connect="tcpin:127.0.0.1:0",
        home_deg=HOME,
        speedup=SPEEDUP,
        start_soc=start_soc,
        capacity_fade_frac=fade,
    )
    events: list[ExecutionEvent] = []
    # Windows in vehicle seconds, wide enough for scheduler jitter at 100× (0.01 s wall ≈ 1 s).
    kw = {"stale_after_s": 15.0, "link_lost_after_s": 20.0, "rest_s": 3.0} | kw
    with SimVehicle(cfg) as veh:
        link = VehicleLink(
            veh.client_url, clock_scale=SPEEDUP, retry_timeout_s=0.2, stale_after_s=20.0
        )
        with link.connect(10.0):
            payloads = {t.id: t.payload_kg for t in tasks}

            def sink(ev: ExecutionEvent) -> None:
                events.append(ev)
                if ev.kind == "decision" and ev.decision in ("GO", "FORCED"):
                    veh.set_payload(payloads[ev.task_id])  # the ground crew loads the parcel
                if on_event is not None:
                    on_event(ev, veh)

            ex = Executor(tasks, link, table, sink=sink, reserve_soc=RESERVE, policy="hlf", **kw)
            ex.start()
            finished = ex.join(timeout=timeout_s)
            if not finished:
                ex.abort("test timeout")
                ex.join(5.0)
            truth = veh.truth
    assert finished, f"executor did not finish; last events {[e.kind for e in events[-5:]]}"
    return ex, truth, events


def _of(events: list[ExecutionEvent], kind: str) -> list[ExecutionEvent]:
    return [e for e in events if e.kind == kind]


@pytest.fixture(scope="module")
def ix_soc(table: Any) -> float:
    return _critical_soc(table)


def test_table_ix_replans_and_says_no_go_before_the_last(table: Any, ix_soc: float) -> None:
    ex, truth, events = _run(table, TABLE_IX, start_soc=ix_soc, timeout_s=90.0)
    assert ex.state == "done", ex.error
    assert ex.flown == HLF_IX[:-1]  # HLF order, replanned each time
    assert ex.skipped == [2]
    assert len(_of(events, "replan")) == 6  # one re-plan before every task
    decisions = _of(events, "decision")
    last = decisions[-1]
    assert last.task_id == 2 and last.decision == "NO-GO"
    assert last.data["classic_decision"] == "GO"  # the classic model would have flown it
    assert "cut-off" in last.reason or "reserve" in last.reason
    # Planned speeds read back from the vehicle's own copy of each mission.
    for dec, ver in zip(
        [d for d in decisions if d.decision == "GO"], _of(events, "verify"), strict=True
    ):
        assert ver.task_id == dec.task_id
        assert ver.data["speeds_mps"] == pytest.approx([dec.data["speed_mps"]] * 2, rel=1e-6)
    assert not truth.hit_cutoff


def test_table_ix_forced_last_task_reaches_cutoff(table: Any, ix_soc: float) -> None:
    _ex, truth, events = _run(table, TABLE_IX, start_soc=ix_soc, force_task_ids=[2], timeout_s=90.0)
    forced = [e for e in _of(events, "decision") if e.decision == "FORCED"]
    assert [e.task_id for e in forced] == [2]
    assert truth.hit_cutoff  # truth log of the mock, not the executor's opinion
    assert truth.cutoff_time_s is not None
    assert truth.cutoff_time_s > forced[0].time_s - 30.0


def test_capacity_fade_estimate_diverges_and_replan_adapts(table: Any) -> None:
    tasks = TABLE_IX
    original = plan(tasks, table, policy="hlf", initial_soc=1.0, reserve_soc=RESERVE)
    ex, truth, events = _run(
        table, tasks, autopilot="px4", start_soc=1.0, fade=0.15, timeout_s=90.0
    )
    replans = _of(events, "replan")
    planned_second_start = original.tasks[1].soc_start
    # After the first task the measured SOC is below what the plan predicted (15 % fade).
    assert replans[1].data["initial_soc"] < planned_second_start - 0.01
    orig_go = sum(r.go for r in original.tasks)
    assert len(ex.flown) < orig_go or any(
        r.data["initial_soc"] < original.tasks[i].soc_start - 0.01
        for i, r in enumerate(replans)
        if i < len(original.tasks)
    )
    assert not truth.hit_cutoff


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_blackout_before_a_task_holds(table: Any, autopilot: str) -> None:
    tasks = [Task(1, 0.1, 200.0), Task(2, 0.1, 100.0)]
    state: dict[str, float] = {}

    def on_event(ev: ExecutionEvent, veh: Any) -> None:
        if ev.kind == "task_done" and "blackout" not in state:
            state["blackout"] = ev.time_s
            veh.inject(blackout_s=80.0)

    # The battery rests 20 s before the estimate, longer than the 15 s freshness window.
    ex, _truth, events = _run(
        table, tasks, autopilot=autopilot, on_event=on_event, rest_s=20.0, hold_timeout_s=300.0
    )
    holds = [e for e in _of(events, "hold") if e.decision == "HOLD"]
    assert holds, "no HOLD during the blackout"
    second_go = [e for e in _of(events, "decision") if e.task_id != ex.flown[0]]
    assert second_go and second_go[0].time_s > holds[0].time_s
    released = [e for e in _of(events, "hold") if e.decision is None]
    assert released and holds[0].time_s < released[0].time_s <= second_go[0].time_s
    # Held through the blackout: 80 s minus the 20 s rest minus the 15 s window, less 10 s
    # for the link clock's extrapolation at 100× while nothing arrives.
    assert released[0].time_s - holds[0].time_s >= 80.0 - 20.0 - 15.0 - 10.0
    assert ex.state == "done"


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_link_drop_mid_flight_detected(table: Any, autopilot: str) -> None:
    def on_event(ev: ExecutionEvent, veh: Any) -> None:
        if ev.kind == "takeoff":
            veh.inject(link_drop_s=80.0)

    ex, _truth, events = _run(
        table,
        [Task(1, 0.2, 300.0)],
        autopilot=autopilot,
        on_event=on_event,
    )
    lost, back = _of(events, "link_lost"), _of(events, "link_restored")
    assert lost and back and back[0].time_s > lost[0].time_s
    assert ex.state == "done" and ex.flown == [1]


@pytest.fixture(params=["ardupilot", "px4"])
def vehicle(request: pytest.FixtureRequest) -> Iterator[tuple[Any, VehicleLink]]:
    cfg = SimConfig(
        autopilot=request.param, connect="tcpin:127.0.0.1:0", home_deg=HOME, speedup=SPEEDUP
    )
    with SimVehicle(cfg) as veh:
        link = VehicleLink(veh.client_url, clock_scale=SPEEDUP, retry_timeout_s=0.2, max_retries=8)
        with link.connect(10.0):
            yield veh, link


def test_upload_under_20_percent_loss_verifies(
    vehicle: tuple[Any, VehicleLink], table: Any
) -> None:
    veh, link = vehicle
    row = plan([Task(1, 0.2, 500.0)], table, policy="hlf").tasks[0]
    items = build_delivery_mission(row, HOME[:2], link.autopilot or "")
    veh.inject(loss_frac=0.2)
    got = link.upload_mission(items, timeout_s=30.0)
    assert planned_speeds_mps(got) == pytest.approx([row.speed_mps] * 2, rel=1e-6)
    assert len(got) == len(items)


def test_rejected_mission_is_typed(vehicle: tuple[Any, VehicleLink], table: Any) -> None:
    veh, link = vehicle
    row = plan([Task(1, 0.2, 500.0)], table, policy="hlf").tasks[0]
    items = build_delivery_mission(row, HOME[:2], link.autopilot or "")
    veh.inject(second_uploader=True)  # another GCS holds the transfer: DENIED (AP) / ERROR (PX4)
    with pytest.raises(MissionRejected) as err:
        link.upload_mission(items, timeout_s=10.0)
    expected = 14 if link.autopilot == "ardupilot" else 1  # MAV_MISSION_DENIED / _ERROR
    assert err.value.result == expected
