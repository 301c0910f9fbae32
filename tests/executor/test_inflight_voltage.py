"""The voltage under load in the in-flight rule (issue 13) against sitl_mock.

The task is a GO on the model's pack (the voltage under load along it stays well above the
cut-off plus the margin). Once the mission is uploaded the mock's truth pack sags: every
resistance ×4 (``SimVehicle.inject(resistance_factor=4)``, as ``Physics.apply_fault``). From
this start SOC the delivery flown as planned would still end far above the reserve — the SOC
projection has nothing to say — but the voltage under load along the rest of the route drops
below the cut-off plus the 0.2 V margin (the planner's ECM with the resistance the executor's
EKF sees). The executor must compare its options on the voltage and act on it, with the
numbers in the event, and the truth must not reach the cut-off. Which option it takes depends
on when the estimator has seen the sag (a loaded machine delays it): RTL when turning back
reaches no cut-off, land where it is (still at base, in the climb) when every mission option
is predicted to reach it.

The autopilot's own voltage failsafe (BATT_LOW_VOLT 10.5 V, which the sagged pack crosses
under load at once) is switched off so that the executor's decision is what is tested (as in
``test_executor_sitl._no_voltage_failsafe``).
"""

from __future__ import annotations

from typing import Any

import pytest
from support.sitl_flight import fine_soc_table, fly_task

from planner.schedule import Task, plan

pytestmark = pytest.mark.sitl

RESERVE = 0.10
TASK = Task(1, 0.2, 500.0)
#: Start SOC [1]: a GO on the model's pack whose flight, with R ×4, ends near SOC 0.38 and
#: reaches about 9.1 V under load (direct simulation, tests/planner/safety/test_voltage.py):
#: above the cut-off (9.0 V), below the cut-off plus the margin.
START_SOC = 0.50
R_FACTOR = 4.0


@pytest.fixture(scope="module")
def table() -> Any:
    return fine_soc_table()


def test_sag_after_take_off_is_acted_on_by_the_voltage_under_load(table: Any) -> None:
    row = plan([TASK], table, policy="given", initial_soc=START_SOC, reserve_soc=RESERVE).tasks[0]
    assert row.go and row.decision_detail.soc_end > RESERVE + 0.2  # premise: SOC is ample
    flight = fly_task(
        table, TASK, START_SOC, reserve_soc=RESERVE, params={"BATT_LOW_VOLT": 0},
        on_mission=lambda veh: veh.inject(resistance_factor=R_FACTOR),  # sags before take-off
    )  # fmt: skip
    events, finished, truth = flight.events, flight.finished, flight.truth
    assert finished, [e.kind for e in events[-5:]]
    decision = next(e for e in events if e.kind == "decision")
    assert decision.decision == "GO", decision.reason
    assert "under load" in decision.reason  # the pre-task voltage, on the model's pack
    acted = [e for e in events if e.kind in ("rtl", "stay", "land", "continue")]
    assert acted, [e.reason for e in events if e.kind in ("prediction", "task_done")]
    # still on the ground at base going on is the only option: when the newest sample already
    # shows the sag there (session 12), a "continue" with that one option comes first
    while acted and [o["kind"] for o in acted[0].data["options"]] == ["continue"]:
        assert acted[0].kind == "continue", acted[0].reason
        acted.pop(0)
    assert acted, [e.reason for e in events if e.kind in ("prediction", "task_done")]
    first = acted[0]
    d = first.data
    print(f"{first.kind}: {first.reason}")
    # the decision was the voltage's: the SOC projection alone was not short
    assert d["voltage_based"] is True and d["margin_soc"] >= 0.0
    assert d["min_voltage_v"] < d["cutoff_v"] + d["voltage_margin_v"]
    assert d["resistance_factor"] > 1.5  # the EKF saw the sag
    assert "V under load" in first.reason or "cut-off under load" in first.reason
    assert "cut-off 9.00 V + 0.20 V margin" in first.reason
    # every option was weighed and is in the event
    kinds = [o["kind"] for o in d["options"]]
    assert kinds[0] == "continue" and d["choice"] in kinds
    assert first.kind in ("rtl", "stay", "land")  # going on was not the safest
    # the rule's critical step: when every mission option reaches the cut-off, land where it is
    mission = [o for o in d["options"] if o["kind"] != "land"]
    if all(o["hit_cutoff"] for o in mission):
        assert first.kind == "land", d["options"]
    else:  # "low": a mission option without a cut-off is kept to, land or not
        assert first.kind != "land", d["options"]
    assert not truth.hit_cutoff
