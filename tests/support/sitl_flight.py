"""One task flown by the executor against an accelerated sitl_mock ArduPilot, for the in-flight
rule tests (``tests/executor/test_inflight_*.py``): the table they plan on, the vehicle, the
link and the executor, every wait bounded."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import pytest

from api.executor import ExecutionEvent, Executor
from api.link import VehicleLink
from planner.schedule import Task
from planner.table import DroneModel, TableAxes, build_table

#: Simulated seconds per wall second.
SPEEDUP = 100.0
#: Home (lat [deg], lon [deg], alt [m]).
HOME = (45.0, 7.6, 0.0)


def fine_soc_table() -> Any:
    """The table on the paper's payload, distance and speed axes with SOC every 0.02."""
    ax = TableAxes.paper()
    soc = tuple(round(0.02 * i, 10) for i in range(1, 51))
    return build_table(
        DroneModel.default(), TableAxes(ax.payload_kg, ax.distance_m, ax.speed_mps, soc)
    )


@dataclass
class Flight:
    """What :func:`fly_task` saw: the executor's events, whether it finished in time, the
    executor itself and the mock's truth at the end."""

    events: list[ExecutionEvent]
    finished: bool
    executor: Executor
    truth: Any


def fly_task(
    table: Any,
    task: Task,
    start_soc: float,
    *,
    reserve_soc: float,
    on_mission: Callable[[Any], None],
    params: Mapping[str, float] | None = None,
    timeout_s: float = 120.0,
) -> Flight:
    """Fly ``task`` from ``start_soc`` [1] (policy ``given``) on a fresh mock vehicle.

    ``params`` are set on the vehicle first (e.g. ``BATT_LOW_VOLT: 0``); the task's payload is
    loaded on its GO and ``on_mission(vehicle)`` runs once the mission is uploaded (where a test
    injects its fault). A run that does not finish in ``timeout_s`` [wall s] is aborted.
    """
    sitl_mock = pytest.importorskip("sitl_mock")
    cfg = sitl_mock.SimConfig(
        autopilot="ardupilot", connect="tcpin:127.0.0.1:0", home_deg=HOME, speedup=SPEEDUP,
        start_soc=start_soc,
    )  # fmt: skip
    events: list[ExecutionEvent] = []
    with sitl_mock.SimVehicle(cfg) as veh:
        link = VehicleLink(
            veh.client_url, clock_scale=SPEEDUP, retry_timeout_s=0.2, stale_after_s=20.0
        )
        with link.connect(10.0):
            for name, value in (params or {}).items():
                link.set_param(name, value)

            def sink(ev: ExecutionEvent) -> None:
                events.append(ev)
                if ev.kind == "decision" and ev.decision == "GO":
                    veh.set_payload(task.payload_kg)
                if ev.kind == "mission":
                    on_mission(veh)

            ex = Executor(
                [task], link, table, sink=sink, reserve_soc=reserve_soc, policy="given",
                stale_after_s=15.0, link_lost_after_s=20.0, rest_s=3.0,
            )  # fmt: skip
            ex.start()
            finished = ex.join(timeout=timeout_s)
            if not finished:
                ex.abort("test timeout")
                ex.join(5.0)
            truth = veh.truth
    return Flight(events, finished, ex, truth)
