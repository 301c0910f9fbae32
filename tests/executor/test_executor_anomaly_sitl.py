"""The executor names the battery's fault by its cause, on sitl_mock (issue 13, item 4).

A sudden 4× series resistance (a sag) or a 50 % capacity fade strikes the mock's truth pack
while the first Table IX delivery is in the air (at the first in-flight prediction that has a
third of the planned energy used). The executor's estimator sees it through the voltage; its
anomaly latch must then name R for the sag and capacity for the fade, each with its ratio, and
block the next task until the operator acknowledges it. The mock's truth pack is physics
(an independent simulation), so whether it was a sag or a fade is the test's, not the
executor's, knowledge.
"""

from __future__ import annotations

import re
from typing import Any

import pytest

from api.executor import ExecutionEvent
from planner.table import DroneModel, TableAxes, build_table
from tests.executor.test_executor_sitl import TABLE_IX, _no_voltage_failsafe, _of, _run

pytestmark = pytest.mark.sitl


@pytest.fixture(scope="module")
def table() -> Any:
    ax = TableAxes.paper()
    soc = tuple(round(0.02 * i, 10) for i in range(1, 51))
    return build_table(
        DroneModel.default(), TableAxes(ax.payload_kg, ax.distance_m, ax.speed_mps, soc)
    )


def _strike(**fault: float) -> Any:
    """An ``on_event`` that injects ``fault`` once, a third of the way through flight 1."""
    done: list[bool] = []

    def on_event(ev: ExecutionEvent, veh: Any) -> None:
        if done or ev.kind != "prediction":
            return
        if float(ev.data.get("progress_frac") or 0.0) >= 1.0 / 3.0:
            done.append(True)
            veh.inject(**fault)

    return on_event


def _latched(events: list[ExecutionEvent]) -> tuple[ExecutionEvent, list[ExecutionEvent]]:
    anomalies = _of(events, "battery_anomaly")
    assert anomalies, [e.reason for e in events if e.kind in ("learn", "decision")]
    first_done = _of(events, "task_done")[0]
    later = [e for e in _of(events, "decision") if e.time_s > first_done.time_s]
    return anomalies[-1], later


@pytest.mark.slow
def test_sag_in_flight_is_named_r_with_its_ratio(table: Any) -> None:
    # the autopilot's own low-voltage failsafe would take the sagged flight over (10.25 V
    # under load): off, so that the executor's decision after the flight is what is seen
    _ex, truth, events = _run(
        table,
        TABLE_IX,
        start_soc=1.0,
        on_event=_strike(resistance_factor=4.0),
        timeout_s=400.0,
        link_setup=_no_voltage_failsafe,
    )
    if not _of(events, "battery_anomaly"):
        # the in-flight rule may act on the sag first: the vehicle's voltage under load is below
        # anything its model gives (the anchor), so it turns back, stays at the destination or,
        # when every mission option is predicted to reach the cut-off, lands where it is, on the
        # voltage, and a flight not flown whole teaches nothing (no latch). Then that in-flight
        # decision must have been made on the voltage, and the pack never cut off.
        acted = [e for e in events if e.kind in ("rtl", "stay", "land")]
        assert acted, [e.reason for e in events if e.kind in ("learn", "decision")]
        assert any(
            e.data.get("voltage_based") or (e.data.get("voltage_anchor_v") or 0.0) < 0.0
            for e in acted
        ), [e.reason for e in acted]
        assert not truth.hit_cutoff
        return
    anomaly, later = _latched(events)
    assert anomaly.data["anomaly_kind"] == "resistance", anomaly.reason
    m = re.match(r"battery behaves unlike its model: R (\d+\.\d)× nominal", anomaly.reason)
    assert m is not None, anomaly.reason
    # the filter's resistance factor has seen part of the 4× (1.5× is the finding's limit)
    assert 1.5 < float(m.group(1)) <= 4.5
    assert later and all(e.decision == "NO-GO" for e in later)
    assert all(e.reason.startswith("battery behaves unlike its model: R") for e in later)
    assert not truth.hit_cutoff


@pytest.mark.slow
def test_fade_in_flight_is_named_capacity_with_its_ratio(table: Any) -> None:
    _ex, truth, events = _run(
        table,
        TABLE_IX,
        start_soc=1.0,
        on_event=_strike(capacity_fade_frac=0.5),
        timeout_s=400.0,
    )
    anomaly, later = _latched(events)
    assert anomaly.data["anomaly_kind"] == "capacity", anomaly.reason
    m = re.match(r"battery behaves unlike its model: capacity (\d\.\d\d)× nominal", anomaly.reason)
    assert m is not None, anomaly.reason
    # the pack holds 0.5 of its charge from the strike on; the flight's ratio mixes the third
    # flown before it (1.0) with the rest (0.5), the filter's state lags: between the two
    assert 0.4 <= float(m.group(1)) <= 0.85
    assert later and all(e.decision == "NO-GO" for e in later)
    assert not truth.hit_cutoff
