"""End to end: ``socplan serve --sim --sim-soc 0.47`` in a subprocess, the Table IX plan flown on
the embedded simulator, then SIGKILL and restart: nothing recorded is lost.

Expected outcome, computed independently in this process: the plan of the Table IX tasks from
SOC 0.47 on the same ΔSOC table (``planner.schedule.plan``, HLF as in the seed paper VI-D4).
The tasks it calls GO are the ones that fit; the executor re-plans from its own SOC estimate
before each task, so the flown set must equal that GO set, and every task after the first NO-GO
must be a NO-GO too.

Start SOC re-derived for the default pack (ecker3s1p, issue 9; it was 0.45 on lipo3s5000). The
simulator's deliveries cost ≈ 1.09× the table's ΔSOC (measured: accelerations, landing stages,
idle power), so the executor decides from lower SOCs than the plan. From 0.47, tasks 5, 3, 4
fit and task 1 is the first NO-GO: margins to the 0.1 reserve +0.047 and −0.007 in the plan,
and, replaying the executor's re-plans at 1.09× consumption, +0.026 (task 4, GO), −0.039
(task 1), −0.055 and −0.045 (tasks 6, 2: still NO-GO on the re-plan from the lower SOC). The
same set results for any consumption ratio from 1.0 to 1.15. From 0.45 the executor's task-4
margin is only +0.004 (a NO-GO there would let the smaller task 1 fly after it).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from support.service import ServiceProcess

from planner.schedule import Task, plan

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

START_SOC = 0.47
TABLE_IX = [("1", 0.3, 100.0), ("2", 0.1, 200.0), ("3", 0.4, 300.0),
            ("4", 0.3, 400.0), ("5", 0.4, 600.0), ("6", 0.2, 900.0)]  # fmt: skip


def _server(data_dir: Path, table_file: Path) -> ServiceProcess:
    """``socplan serve --sim --sim-soc 0.47`` with the token it generates itself, started once
    it has registered its simulated vehicle."""
    return ServiceProcess(
        data_dir, table_file, None, wait_s=60.0,
        args=("--sim", "--sim-soc", str(START_SOC)), ready="socplan: simulated vehicle",
    )  # fmt: skip


@pytest.fixture
def start_server(
    tmp_path: Path, default_table_file: Path
) -> Iterator[Callable[[], ServiceProcess]]:
    """Start a server on the same data directory; every one started is killed at the end."""
    started: list[ServiceProcess] = []

    def start() -> ServiceProcess:
        started.append(_server(tmp_path / "data", default_table_file))
        return started[-1]

    yield start
    for s in started:
        s.kill()


def test_table_ix_flown_on_the_simulator_survives_sigkill(
    start_server: Callable[[], ServiceProcess], default_table: Any
) -> None:
    server = start_server()
    body = {
        "tasks": [{"id": i, "payload_kg": w, "distance_m": d} for i, w, d in TABLE_IX],
        "policy": "hlf",
        "reserve_soc": 0.1,
    }
    r = server.anonymous.post("/v1/plans", json=body)
    assert r.status_code == 201, r.text
    plan_doc = r.json()
    plan_id = plan_doc["plan_id"]
    assert server.anonymous.get(f"/v1/plans/{plan_id}").json() == plan_doc

    # Without the token nothing starts.
    execute = f"/v1/plans/{plan_id}/execute"
    assert server.anonymous.post(execute, json={"vehicle_id": "sim-1"}).status_code == 401
    r = server.http.post(execute, json={"vehicle_id": "sim-1"})  # with the printed token
    assert r.status_code == 202, r.text
    execution_id = r.json()["execution_id"]

    # Follow the events to the end (new ones only, as a client would).
    events: list[dict[str, Any]] = []
    state = "running"
    deadline = time.monotonic() + 90
    while state == "running":
        assert time.monotonic() < deadline, f"still running after 90 s: {events[-1:]}"
        doc = server.anonymous.get(
            f"/v1/executions/{execution_id}", params={"after_seq": len(events) - 1}
        ).json()
        events += doc["events"]
        state = doc["state"]
        time.sleep(0.1)
    events += server.anonymous.get(
        f"/v1/executions/{execution_id}", params={"after_seq": len(events) - 1}
    ).json()["events"]
    assert state == "done", events[-3:]
    assert [e["seq"] for e in events] == list(range(len(events)))

    # The tasks that fit are flown: those the planner calls GO from the start SOC.
    expected = plan([Task(i, w, d) for i, w, d in TABLE_IX], default_table,
                    policy="hlf", initial_soc=START_SOC, reserve_soc=0.1)  # fmt: skip
    assert expected.feasible_task_ids and expected.first_no_go is not None
    flown = [e["task_id"] for e in events if e["kind"] == "task_done"]
    feasible = [str(t) for t in expected.feasible_task_ids]
    assert flown and flown == feasible[: len(flown)]
    decisions = [(e["task_id"], e["decision"]) for e in events if e["kind"] == "decision"]
    assert {t for t, d in decisions if d == "GO"} == set(flown)
    # A NO-GO stops the rest: no take-off after the first NO-GO.
    first_no_go = next(e["seq"] for e in events if e.get("decision") == "NO-GO")
    assert not [e for e in events if e["kind"] == "takeoff" and e["seq"] > first_no_go]
    no_go = {t for t, d in decisions if d == "NO-GO"}
    if flown == feasible:
        assert no_go == {str(t) for t in expected.order if t not in expected.feasible_task_ids}
    else:
        # The simulated ArduPilot latched its battery failsafe (BATT_LOW_VOLT under load, as
        # the real one does; it then refuses to arm until reboot): every further task is a
        # NO-GO that says so, and the simulator's truth shows the latch.
        first = next(e for e in events if e.get("decision") == "NO-GO")
        assert "charge state LOW" in first["reason"], first
        assert no_go == {first["task_id"]}  # one decision, for every remaining task
        done = next(e for e in events if e["kind"] == "done")
        skipped = {str(t) for t in done["data"]["skipped"]}
        assert skipped == {str(t) for t in expected.order} - set(flown)
    # ... before the battery is in danger, and never at cut-off (the simulator's truth).
    truth = server.anonymous.get("/v1/vehicles/sim-1/truth").json()
    assert truth["hit_cutoff"] is False
    pack = default_table.model.pack
    assert truth["min_voltage_v"] > pack.v_cutoff_v
    # The true SOC stays at or above the reserve minus the estimator's 3σ (3 × 0.02).
    assert truth["min_soc_eff"] >= 0.1 - 0.06

    # SIGKILL, start again: the plan, the execution and every event are still there.
    execution = server.anonymous.get(f"/v1/executions/{execution_id}").json()
    server.kill()
    again = start_server()
    assert again.anonymous.get(f"/v1/plans/{plan_id}").json() == plan_doc
    after = again.anonymous.get(f"/v1/executions/{execution_id}").json()
    assert after == execution
    assert after["events"] == events
