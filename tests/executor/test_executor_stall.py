"""A stall of this process in flight is not the vehicle's (api/link/clock.py, issue 13's
anomaly check): Table IX's first delivery flown on an accelerated sitl_mock (PX4 and
ArduPilot personalities) while the interpreter is held for 1 wall s mid-flight, as a long
garbage collection or the machine's scheduler does.

Seen on CI before the fix (a ~0.6 s stall): the link clock ran ~60 vehicle s ahead, the
executor reported a 39 s heartbeat loss and a 47 s telemetry gap the vehicle never had, the
flight's counted charge lost the samples stamped while the clock held still, and the healthy
pack read 0.79× its capacity: NO-GO for the rest of the task set until an operator
acknowledged a fade that did not exist.
"""

from __future__ import annotations

from typing import Any

import pytest
from support.sitl_flight import fine_soc_table, fly
from support.stall import hold_the_interpreter

from planner.schedule import Task

pytestmark = pytest.mark.sitl

TASK = Task(5, 0.4, 600.0)  # seed Table IX, task 5 (the first of its HLF order)
STALL_S = 1.0


@pytest.fixture(scope="module")
def table() -> Any:
    return fine_soc_table()


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_a_stall_in_flight_is_neither_a_link_loss_nor_a_fade(table: Any, autopilot: str) -> None:
    seen = {"predictions": 0, "stalled": False}

    def on_event(ev: Any, _veh: Any) -> None:
        if ev.kind == "prediction":
            seen["predictions"] += 1
            if seen["predictions"] == 4:  # outbound, about a fifth of the flight
                hold_the_interpreter(STALL_S)
                seen["stalled"] = True

    flight = fly(table, [TASK], 1.0, reserve_soc=0.10, autopilot=autopilot, on_event=on_event)
    ev = flight.events
    assert flight.finished and seen["stalled"], [e.kind for e in ev[-5:]]
    kinds = [e.kind for e in ev]
    assert "link_lost" not in kinds, [e.reason for e in ev if e.kind == "link_lost"]
    assert "battery_anomaly" not in kinds, [e.reason for e in ev if e.kind == "battery_anomaly"]
    assert flight.executor.flown == [TASK.id]
    # The link clock may run on for RX_HORIZON_S (5 vehicle s at 100×) through the stall;
    # anything longer than the 15 s staleness window would be the stall counted as flight.
    gaps = [e.data["gap_s"] for e in ev if e.kind == "telemetry_gap"]
    assert all(g < 15.0 for g in gaps), gaps
    learn = next(e for e in ev if e.kind == "learn")
    # measured/predicted ΔSOC of a healthy pack: 1.14 in the failure; the mock's own flight
    # differs from eq 11's profile by a few per cent (test_executor_sitl's _mock_ratios)
    assert 0.9 <= learn.data["observed_ratio"] <= 1.1, learn.reason
