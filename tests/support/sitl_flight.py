"""Tasks flown by the executor against an accelerated sitl_mock, for the executor's flight
tests (``tests/executor/test_executor_sitl.py``, ``test_inflight_*.py``): the table they plan
on, the vehicle, the link and the executor, every wait bounded."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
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


def fly(
    table: Any,
    tasks: Sequence[Task],
    start_soc: float,
    *,
    reserve_soc: float,
    autopilot: str = "ardupilot",
    policy: str = "hlf",
    fade: float = 0.0,
    on_event: Callable[[ExecutionEvent, Any], None] | None = None,
    link_setup: Callable[[VehicleLink], None] | None = None,
    timeout_s: float = 120.0,
    **executor_kw: Any,
) -> Flight:
    """Fly ``tasks`` from ``start_soc`` [1] on a fresh mock vehicle (``autopilot``'s
    personality, capacity faded by ``fade`` [1]).

    ``link_setup(link)`` runs once connected (e.g. to set parameters); the ground crew loads
    each task's payload on its GO (or FORCED); ``on_event(event, vehicle)`` sees every event.
    Executor windows in vehicle seconds, wide enough for scheduler jitter at 100× (0.01 s wall
    ≈ 1 s): stale after 15 s, link lost after 20 s, rest 3 s, unless ``executor_kw`` says
    otherwise. A run that does not finish in ``timeout_s`` [wall s] is aborted.
    """
    sitl_mock = pytest.importorskip("sitl_mock")
    cfg = sitl_mock.SimConfig(
        autopilot=autopilot, connect="tcpin:127.0.0.1:0", home_deg=HOME, speedup=SPEEDUP,
        start_soc=start_soc, capacity_fade_frac=fade,
    )  # fmt: skip
    events: list[ExecutionEvent] = []
    kw = {"stale_after_s": 15.0, "link_lost_after_s": 20.0, "rest_s": 3.0} | executor_kw
    payloads = {t.id: t.payload_kg for t in tasks}
    with sitl_mock.SimVehicle(cfg) as veh:
        link = VehicleLink(
            veh.client_url, clock_scale=SPEEDUP, retry_timeout_s=0.2, stale_after_s=20.0
        )
        with link.connect(10.0):
            if link_setup is not None:
                link_setup(link)

            def sink(ev: ExecutionEvent) -> None:
                events.append(ev)
                if ev.kind == "decision" and ev.decision in ("GO", "FORCED"):
                    veh.set_payload(payloads[ev.task_id])
                if on_event is not None:
                    on_event(ev, veh)

            ex = Executor(
                list(tasks), link, table, sink=sink, reserve_soc=reserve_soc, policy=policy, **kw
            )
            ex.start()
            finished = ex.join(timeout=timeout_s)
            if not finished:
                ex.abort("test timeout")
                ex.join(5.0)
            truth = veh.truth
    return Flight(events, finished, ex, truth)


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
    """Fly one ``task`` from ``start_soc`` [1] (policy ``given``) on a fresh mock ArduPilot.

    ``params`` are set on the vehicle first (e.g. ``BATT_LOW_VOLT: 0``); ``on_mission(vehicle)``
    runs once the mission is uploaded (where a test injects its fault).
    """

    def setup(link: VehicleLink) -> None:
        for name, value in (params or {}).items():
            link.set_param(name, value)

    def on_event(ev: ExecutionEvent, veh: Any) -> None:
        if ev.kind == "mission":
            on_mission(veh)

    return fly(
        table, [task], start_soc, reserve_soc=reserve_soc, policy="given",
        on_event=on_event, link_setup=setup, timeout_s=timeout_s,
    )  # fmt: skip
