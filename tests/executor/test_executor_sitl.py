"""Executor against sitl_mock (accelerated): re-planning, go/no-go, holds, link drops, faults.

Table IX task set: seed paper, Section VI-D, Table IX (W in g, D in m); its HLF order is
5 → 3 → 4 → 1 → 6 → 2. The truth battery of the mock is physics (planner.battery through
planner.drone), so whether the battery reaches cut-off is judged from the mock's truth log,
not from anything the executor says.
"""

from __future__ import annotations

import bisect
import itertools
from collections.abc import Iterator
from typing import Any

import pytest
from support.sitl_flight import HOME, SPEEDUP, fine_soc_table, fly

from api.executor import ExecutionEvent, Executor
from api.link import MissionRejected, VehicleLink
from planner.mission import build_delivery_mission, planned_speeds_mps
from planner.schedule import Task, plan

sitl_mock = pytest.importorskip("sitl_mock")
SimConfig = sitl_mock.SimConfig
SimVehicle = sitl_mock.SimVehicle

pytestmark = pytest.mark.sitl

RESERVE = 0.10
#: Table IX scenario as the paper states it (Section VI-D, Fig 12): classic "15 % left" against
#: the battery-aware model running flat during the last task — decided on cut-off, no reserve.
IX_RESERVE = 0.0


def _no_voltage_failsafe(link: VehicleLink) -> None:
    """The same scenario on the autopilot side: no battery failsafe of its own.

    Like the real ArduCopter, the mock latches its battery failsafe once the voltage under load
    stays below BATT_LOW_VOLT (10.5 V) and then refuses to arm; at the Table IX start SOC
    that happens during task 6 (10.39 V), so task 2 would be refused by the autopilot before
    the executor's own decision could be seen (and could not be forced). BATT_LOW_VOLT = 0
    disables that check (ArduPilot AP_BattMonitor); the executor's decision is what is tested.
    """
    if link.autopilot == "ardupilot":
        link.set_param("BATT_LOW_VOLT", 0)


TABLE_IX = [  # seed Table IX: (task, payload g, distance m)
    Task(1, 0.3, 100.0),
    Task(2, 0.1, 200.0),
    Task(3, 0.4, 300.0),
    Task(4, 0.3, 400.0),
    Task(5, 0.4, 600.0),
    Task(6, 0.2, 900.0, bearing_deg=135.0),
]
HLF_IX = [5, 3, 4, 1, 6, 2]  # seed paper, Section VI-D
#: Wall-clock hang guard for one Table IX execution (not a speed check). Six deliveries plus
#: parameter set-up, uploads and rests take ~1400-1600 vehicle s. sitl_mock's 0.1 s step costs
#: ~1.4 ms CPU (measured), so it cannot reach SPEEDUP = 100 even on an idle core (~60-70x);
#: on the loaded 2-core machine it was measured at 7-12x, and the earlier 90 s guard ended
#: healthy runs mid-task 4. 400 s covers ~4x at the measured worst.
IX_TIMEOUT_S = 400.0


@pytest.fixture(scope="module")
def table() -> Any:
    # Same airframe and pack as the mock's defaults ("ardrone2", "ecker3s1p"); Algorithm 1's
    # grid but SOC every 0.02 (not 0.1), so the cut-off flag is resolved near empty.
    return fine_soc_table()


def _delta(table: Any, task: Task, soc: float) -> float:
    """Table ΔSOC of one task from ``soc`` (the whole remaining SOC below the table's range)."""
    if soc <= 0.02:
        return max(soc, 0.0)
    row = plan([task], table, policy="given", initial_soc=soc, reserve_soc=0.0).tasks[0]
    return soc if row.delta_soc is None else float(row.delta_soc)


@pytest.fixture(scope="module")
def baseline(table: Any) -> tuple[Executor, Any, list[ExecutionEvent]]:
    """Table IX from a full, healthy battery (HLF, reserve 0.10, ArduPilot)."""
    return _healthy(_run(table, TABLE_IX, start_soc=1.0, reserve=RESERVE, timeout_s=IX_TIMEOUT_S))


@pytest.fixture(scope="module")
def baseline_px4(table: Any) -> tuple[Executor, Any, list[ExecutionEvent]]:
    """The same with the PX4 personality (its own landing speeds and mission pattern)."""
    return _healthy(
        _run(
            table, TABLE_IX, autopilot="px4", start_soc=1.0, reserve=RESERVE, timeout_s=IX_TIMEOUT_S
        )
    )


def _healthy(
    run: tuple[Executor, Any, list[ExecutionEvent]],
) -> tuple[Executor, Any, list[ExecutionEvent]]:
    """The baseline's own claim, checked in the fixture: a healthy full pack flies all six
    Table IX tasks in HLF order (at reserve 0.10 the last one starts near SOC 0.46, far above
    it). Checked here rather than by its users so that a failure is the fixture's: the
    rerun of a test on a loaded machine (tests/conftest.py) then flies the baseline again
    instead of reusing a failed one, and the message tells the whole execution."""
    ex, _truth, events = run
    assert ex.state == "done" and ex.flown == HLF_IX, _story(ex, events)
    return run


def _mock_ratios(table: Any, run: tuple[Executor, Any, list[ExecutionEvent]]) -> dict[Any, float]:
    """Measured ΔSOC on the mock over the table's ΔSOC, per Table IX task, from the baseline
    run: the drop of the mock's true SOC_eff (its truth log) from each task's decision to the
    next, against the table's prediction from the same start.

    The mock flies with accelerations, its own landing stages and idle power, so its energy
    per delivery need not equal the table's eq-11 profile; placing the scenario with measured
    ratios keeps it valid whatever the mock's physics are. Measured on the truth, not on the
    executor's rested estimates: those were 0.001-0.003 below SOC_eff after the baseline's
    first task in 4 local runs, and in one CI run far enough off to place the scenario 0.007
    high (start 0.617 against 0.609-0.611), so that task 6 arrived at the voltage rule's edge
    and was flown. The scenario's own estimate at task 6 was within 0.001 of SOC_eff in the 4
    local runs.
    """
    ex, truth, events = run
    assert ex.flown[:5] == HLF_IX[:5], _story(ex, events)
    samples = truth.samples
    times = [s.time_s for s in samples]

    def soc_eff_at(t: float) -> float:  # the sample nearest t (on the ground, at rest)
        i = bisect.bisect_left(times, t)
        near = min((j for j in (i - 1, i) if 0 <= j < len(times)), key=lambda j: abs(times[j] - t))
        return float(samples[near].soc_eff)

    before = [soc_eff_at(d.time_s) for d in _of(events, "decision")]
    by_id = {t.id: t for t in TABLE_IX}
    return {
        tid: (before[k] - before[k + 1]) / _delta(table, by_id[tid], before[k])
        for k, tid in enumerate(HLF_IX[:5])
    }


def _task6_cutoff_edge(table: Any) -> float:
    """Lowest start SOC [1] from which the table flies task 6 alone at reserve 0 (below it the
    battery-aware plan predicts cut-off during task 6), to 0.001."""
    a, b = 0.05, 0.6  # NO-GO at a, GO at b (checked)
    task6 = TABLE_IX[5]

    def go(s: float) -> bool:
        return plan([task6], table, initial_soc=s, reserve_soc=IX_RESERVE).tasks[0].go

    assert not go(a) and go(b)
    while b - a > 1e-3:
        mid = 0.5 * (a + b)
        a, b = (a, mid) if go(mid) else (mid, b)
    return b


#: Where the scenario puts the executor before task 6: this far above the table's cut-off edge
#: of task 6 (0.220 on this module's table) [1]. Measured on the PX4 personality, 10 runs from
#: SOC 0.621, quiet and at load 4: the executor reached task 6 at 0.248-0.249, right at the
#: edge of its voltage rule (9.19-9.20 V predicted in the final descent against the 9.00 V
#: cut-off + 0.20 V margin). There it refused task 6 in 4 runs, flew it in 2, and flew it and
#: turned back (RTL, on a consumption ratio of 1.08 read early in the flight) in 4: a CI run
#: that placed the scenario there failed. 0.015 above the cut-off edge keeps the arrival
#: (scatter ±0.001 in those runs) 0.013 below the voltage edge and 0.015 above the cut-off one.
TASK6_ABOVE_EDGE = 0.015


def _ix_start_soc(table: Any, ratios: dict[Any, float]) -> float:
    """Start SOC at which, with the mock's measured consumption, the executor reaches task 6
    :data:`TASK6_ABOVE_EDGE` above the table's cut-off edge of task 6: the classic model flies
    both remaining tasks (6, then 2), the table flies 6 but then predicts cut-off during 2
    (:func:`_last_task_band`), and the voltage under load at the end of task 6 is below the
    cut-off plus its margin."""
    by_id = {t.id: t for t in TABLE_IX}

    def before_task6(s0: float) -> float:
        s = s0
        for tid in HLF_IX[:4]:
            s -= ratios[tid] * _delta(table, by_id[tid], s)
        return s

    target = _task6_cutoff_edge(table) + TASK6_ABOVE_EDGE
    a, b = 0.3, 1.0
    for _ in range(25):
        mid = 0.5 * (a + b)
        a, b = (mid, b) if before_task6(mid) < target else (a, mid)
    return 0.5 * (a + b)


def _last_task_band(table: Any) -> tuple[float, float]:
    """SOC band before task 2 where classic says GO and battery-aware says NO-GO."""
    band = []
    for i in range(5, 80):
        s = i / 400
        row = plan([TABLE_IX[1]], table, initial_soc=s, reserve_soc=IX_RESERVE).tasks[0]
        if not row.go and row.classic.decision == "GO":
            band.append(s)
    assert band, "the table has no SOC where classic and battery-aware disagree on task 2"
    return min(band), max(band)


def _run(
    table: Any,
    tasks: list[Task],
    *,
    start_soc: float = 1.0,
    timeout_s: float = 60.0,
    reserve: float = RESERVE,
    **kw: Any,
) -> tuple[Executor, Any, list[ExecutionEvent]]:
    """``tasks`` flown in HLF order on a fresh mock (:func:`support.sitl_flight.fly`)."""
    f = fly(table, tasks, start_soc, reserve_soc=reserve, timeout_s=timeout_s, **kw)
    assert f.finished, f"executor did not finish; last events {[e.kind for e in f.events[-5:]]}"
    return f.executor, f.truth, f.events


def _story(ex: Executor, events: list[ExecutionEvent]) -> str:
    """What an execution did, in one line per event that is not telemetry: for the message of
    a failed assertion (a run on a loaded CI machine cannot be re-run by hand)."""
    lines = [f"flown {ex.flown} skipped {ex.skipped} state {ex.state} error {ex.error}"]
    lines += [
        f"{e.kind} task={e.task_id} {e.decision or ''} {e.reason or ''}"
        for e in events
        if e.kind not in ("estimate", "progress", "telemetry", "param")
    ]
    return "\n".join(lines)


def _of(events: list[ExecutionEvent], kind: str) -> list[ExecutionEvent]:
    return [e for e in events if e.kind == kind]


@pytest.fixture(scope="module")
def ix_soc(table: Any, baseline: tuple[Executor, Any, list[ExecutionEvent]]) -> float:
    return _ix_start_soc(table, _mock_ratios(table, baseline))


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_table_ix_replans_and_says_no_go_before_the_last(
    table: Any, autopilot: str, request: pytest.FixtureRequest
) -> None:
    base = request.getfixturevalue("baseline" if autopilot == "ardupilot" else "baseline_px4")
    ix_soc = _ix_start_soc(table, _mock_ratios(table, base))
    ex, truth, events = _run(
        table,
        TABLE_IX,
        autopilot=autopilot,
        start_soc=ix_soc,
        reserve=IX_RESERVE,
        timeout_s=IX_TIMEOUT_S,
        link_setup=_no_voltage_failsafe,
    )
    assert ex.state == "done", ex.error
    replans = _of(events, "replan")
    assert len(replans) == 6, _story(ex, events)  # one re-plan before every task
    assert [r.data["order"][0] for r in replans] == HLF_IX
    decisions = _of(events, "decision")
    no_go = [d for d in decisions if d.decision == "NO-GO"]
    assert len(no_go) == 1, _story(ex, events)
    refused = no_go[0]
    # Task 6 is the one refused: the classic model would fly it, and so would the table (its
    # ΔSOC ends above the reserve), but at the end of it (near SOC_eff 0.05, where the
    # open-circuit voltage falls steeply) the voltage under load from the start SOC minus k·σ
    # reaches the cut-off plus its margin (planner.safety.voltage). The lighter task 2 is then
    # flown instead.
    assert refused.task_id == 6 and refused.data["classic_decision"] == "GO", _story(ex, events)
    assert refused.reason.startswith("voltage:") and "under load" in refused.reason
    start6 = refused.data["soc_start"]
    assert plan([TABLE_IX[5]], table, initial_soc=start6, reserve_soc=IX_RESERVE).tasks[0].go
    # ... and after it the table would have predicted cut-off during task 2 (the paper's
    # scenario: classic GO, battery-aware NO-GO on the last task).
    both = plan([TABLE_IX[5], TABLE_IX[1]], table, policy="given", initial_soc=start6,
                reserve_soc=IX_RESERVE)  # fmt: skip
    assert [r.go for r in both.tasks] == [True, False]
    assert ex.flown == [*HLF_IX[:4], 2] and ex.skipped == [6], _story(ex, events)
    # Planned speeds read back from the vehicle's own copy of each mission.
    gos = [d for d in decisions if d.decision == "GO"]
    verifies = _of(events, "verify")
    assert [v.task_id for v in verifies] == [d.task_id for d in gos]
    for dec, ver in zip(gos, verifies, strict=True):
        assert ver.data["speeds_mps"] == pytest.approx([dec.data["speed_mps"]] * 2, rel=1e-6)
    assert not truth.hit_cutoff


def test_table_ix_forced_last_task_reaches_cutoff(table: Any, ix_soc: float) -> None:
    # task 6 is forced too: at this start the voltage under load refuses it (see above),
    # and the scenario is the HLF order with only the last task's decision overridden
    ex, truth, events = _run(
        table,
        TABLE_IX,
        start_soc=ix_soc,
        reserve=IX_RESERVE,
        force_task_ids=[6, 2],
        timeout_s=IX_TIMEOUT_S,
        link_setup=_no_voltage_failsafe,
    )
    flown_last = [e for e in _of(events, "decision") if e.task_id == 2]
    assert flown_last and flown_last[-1].decision in ("FORCED", "GO")
    # where the classic model says GO and the table predicts cut-off during task 2
    lo, hi = _last_task_band(table)
    assert lo <= flown_last[-1].data["soc_start"] <= hi, _story(ex, events)
    assert truth.hit_cutoff  # truth log of the mock, not the executor's opinion
    assert truth.cutoff_time_s is not None


def test_capacity_fade_estimate_diverges_and_replan_adapts(
    table: Any, baseline: tuple[Executor, Any, list[ExecutionEvent]]
) -> None:
    # From SOC 0.75 the plan (which knows nothing of the fade) flies every Table IX task.
    # Start SOC re-derived for the default pack (ecker3s1p, issue 9; it was 0.85 on
    # lipo3s5000, whose Table IX costs ≈ 10 % SOC more): on this module's table the unaware
    # plan ends at 0.176, 7.6 % SOC above the reserve (lipo3s5000 from 0.85: 0.185), while on
    # a table of the 15 %-faded pack the last task is a NO-GO (5 tasks fit, 0.065 before the
    # last). From 0.85 the faded ecker3s1p pack still flies all six (ends at 0.18).
    start = 0.75
    original = plan(TABLE_IX, table, policy="hlf", initial_soc=start, reserve_soc=RESERVE)
    assert all(r.go for r in original.tasks)
    ex, truth, events = _run(table, TABLE_IX, start_soc=start, fade=0.15, timeout_s=IX_TIMEOUT_S)
    _base_ex, _base_truth, base_events = baseline

    def drops(evs: list[ExecutionEvent]) -> list[float]:
        est = [e.data["soc"] for e in _of(evs, "estimate")]
        return [a - b for a, b in itertools.pairwise(est)]

    # Within the first task the estimate parts from the plan: the delivery costs about
    # 1/0.85 ≈ 1.18× the SOC it costs the healthy battery of the baseline run (≥ 1.08× allowed
    # for estimator noise and the lower start SOC).
    assert drops(events)[0] >= 1.08 * drops(base_events)[0]
    first = _of(events, "task_done")[0]
    assert first.data["soc_end_estimate"] < original.tasks[0].soc_end - 0.02
    # The re-plan starts from the measured SOC ...
    replans, estimates = _of(events, "replan"), _of(events, "estimate")
    assert replans[1].data["initial_soc"] == pytest.approx(estimates[1].data["soc"], abs=1e-9)
    assert replans[1].data["initial_soc"] < original.tasks[1].soc_start - 0.02
    # ... and adapts (speeds, order or feasibility) where the unaware plan would fly on.
    orig_v = {r.id: r.speed_mps for r in original.tasks}
    fade_v = {e.task_id: e.data["speed_mps"] for e in _of(events, "decision") if e.decision == "GO"}
    new_speed = any(abs(fade_v[k] - orig_v[k]) > 0.01 for k in fade_v)
    new_order = [r.data["order"] for r in replans] != [
        original.order[k:] for k in range(len(replans))
    ]
    assert ex.skipped or ex.returned or new_speed or new_order
    assert ex.skipped or ex.returned  # here: a task the unaware plan calls GO is not flown
    # After the first flight the executor's battery check sees the faded capacity and stops
    # every further task until an operator acknowledges it (safety hook), so only one flight
    # is flown: the faded pack is never flown on as if healthy.
    assert _of(events, "battery_anomaly")
    # The autopilot's charge counting (nominal capacity) stays optimistic; the estimate does not.
    # Its error is fade × ΔSOC used: 0.15 × ≈ 0.16 ≈ 0.024 after that one flight (it was more
    # than 0.03 when further tasks were flown); the estimate's σ is ≈ 0.005, so > 0.015.
    last = estimates[-1].data
    assert last["autopilot_remaining_frac"] - last["soc"] > 0.015
    assert not truth.hit_cutoff  # the faded battery is never run flat


#: Blackout injected at landing [vehicle s]. The executor first commands the disarm at base
#: and retries it through the silence (5 sends, 0.2 s wall each: up to ~100 vehicle s at 100×)
#: before its rest and freshness check, so the blackout must outlast that (it was 80 s,
#: before the executor disarmed at base, and the HOLD then raced the retries).
BLACKOUT_S = 200.0
DISARM_RETRIES_S = 5 * 0.2 * SPEEDUP


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_blackout_before_a_task_holds(table: Any, autopilot: str) -> None:
    tasks = [Task(1, 0.1, 200.0), Task(2, 0.1, 100.0)]
    state: dict[str, float] = {}

    def on_event(ev: ExecutionEvent, veh: Any) -> None:
        if ev.kind == "task_done" and "blackout" not in state:
            state["blackout"] = ev.time_s
            veh.inject(blackout_s=BLACKOUT_S)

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
    # Held through the blackout: its length minus the disarm retries, the 20 s rest and the
    # 15 s window, less 10 s for the link clock's extrapolation while nothing arrives.
    held_s = released[0].time_s - holds[0].time_s
    assert held_s >= BLACKOUT_S - DISARM_RETRIES_S - 20.0 - 15.0 - 10.0
    assert ex.state == "done"


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_link_drop_mid_flight_detected(table: Any, autopilot: str) -> None:
    def on_event(ev: ExecutionEvent, veh: Any) -> None:
        if ev.kind == "takeoff":
            veh.inject(link_drop_s=80.0)

    # The executor's give-up (link_lost_timeout_s, 120 s by default) is not what is tested
    # here, and through a silence an accelerated mock's clock is extrapolated at the rate it
    # ran before it: on a loaded machine the mock slows down inside the 80 s drop and the
    # executor counted 121 s of it in one of three runs flown alone at load 5. So the
    # give-up is set far beyond the drop; detection (20 s) and restoration are what is checked.
    ex, _truth, events = _run(
        table,
        [Task(1, 0.2, 300.0)],
        autopilot=autopilot,
        on_event=on_event,
        link_lost_timeout_s=900.0,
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


def test_heavier_parcel_in_flight_triggers_rtl(table: Any) -> None:
    # The parcel weighs 0.4 kg but was declared as 0.1 kg: the planned GO was made for the
    # wrong load. In flight the vehicle draws more power than planned and its live estimate
    # falls faster: the projection to the end of the task crosses the reserve, or (session 12)
    # the voltage forecast on the measured power reaches the cut-off, while outbound, and the
    # executor sends it home.
    def on_event(ev: ExecutionEvent, veh: Any) -> None:
        if ev.kind == "mission":
            veh.set_payload(0.4)

    ex, truth, events = _run(
        table, [Task(1, 0.1, 900.0)], start_soc=0.34, on_event=on_event, timeout_s=60.0
    )
    decision = _of(events, "decision")[0]
    assert decision.decision == "GO" and decision.data["soc_end"] >= RESERVE
    rtl = _of(events, "rtl")
    assert rtl and rtl[0].decision == "RTL"
    first = rtl[0].data
    if first.get("voltage_based"):  # the measured power: (0.82 / 0.52 kg)^1.5 ≈ 2 in the hover
        assert first["power_factor_source"] == "power" and first["power_factor"] > 1.3, first
        assert "cut-off" in rtl[0].reason
    else:
        assert first["predicted_end_soc"] < RESERVE and "reserve" in rtl[0].reason
    assert ex.returned == [1] and ex.flown == []
    landings = [e for e in truth.events if e.kind == "landed"]
    assert len(landings) == 1  # home, without landing at the destination
    assert not truth.hit_cutoff


def test_autopilot_failsafe_taking_over_is_recorded(table: Any) -> None:
    # ArduCopter battery failsafe set to RTL (BATT_FS_LOW_ACT = 2, BATT_LOW_VOLT 10.5 V held
    # 10 s): a heavy task from a low SOC sags the voltage below it; the autopilot switches to
    # RTL on its own, and the executor records that and stops commanding.
    def setup(link: VehicleLink) -> None:
        link.set_param("BATT_FS_LOW_ACT", 2)

    ex, _truth, events = _run(
        table, [Task(1, 0.4, 600.0)], start_soc=0.3, reserve=0.0, link_setup=setup
    )
    took = _of(events, "autopilot")
    assert took and took[0].data["mode"] == "RTL"
    assert not _of(events, "rtl")  # the executor itself did not command it
    assert ex.returned == [1] and ex.state == "done"


def test_abort_in_flight_sends_rtl(table: Any) -> None:
    cfg = SimConfig(autopilot="px4", connect="tcpin:127.0.0.1:0", home_deg=HOME, speedup=SPEEDUP)
    with SimVehicle(cfg) as veh:
        link = VehicleLink(veh.client_url, clock_scale=SPEEDUP, retry_timeout_s=0.2)
        with link.connect(10.0):
            events: list[ExecutionEvent] = []
            ex = Executor(
                [Task(1, 0.2, 900.0)],
                link,
                table,
                sink=events.append,
                rest_s=2.0,
                stale_after_s=15.0,
                link_lost_after_s=20.0,
            )
            ex.start()
            assert link.wait_for(lambda s: (s.rel_alt_m or 0.0) > 20.0, 30.0, "climb")
            ex.abort("test abort")
            assert ex.join(30.0)
            assert ex.state == "aborted"
            # The abort is the executor's last decision; since the executor sets delivery
            # parameters it puts them back on every exit, abort included, so a
            # params_restored record may follow it (nothing else may).
            kinds = [e.kind for e in events]
            assert [k for k in kinds if k != "params_restored"][-1] == "abort", kinds
            assert kinds.index("abort") >= len(kinds) - 2
            assert veh.wait_until(lambda v: v.mode_name == "AUTO.RTL" or not v.armed, 10.0)
