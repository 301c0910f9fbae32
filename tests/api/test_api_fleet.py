"""``POST /v1/fleet-plans`` (issue 17): every task once, every leg GO, bad input → 422 naming
the field. Reference: the scheduler's single-task go/no-go on the same table (and, for a vehicle
with another pack, on that pack's own table)."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient

from planner.schedule import go_no_go
from tests.api.conftest import TABLE_IX_TASKS

TWELVE = [{**t, "id": f"{t['id']}{k}"} for k in "ab" for t in TABLE_IX_TASKS]

VEHICLES = [
    {"id": "uav-1", "initial_soc": 1.0},
    {"id": "uav-2", "initial_soc": 0.47},
    {"id": "uav-3", "initial_soc": 0.3},
]


def _legs_go(doc: dict[str, Any], table: Any, reserve: float) -> None:
    for v in doc["vehicles"]:
        soc = None
        for leg in v["tasks"]:
            if soc is not None and leg["sortie"] == 1:
                assert leg["soc_start"] == soc
            d = go_no_go(table, leg["payload_kg"], leg["distance_m"], leg["soc_start"], reserve)
            assert d.go and leg["decision"] == "GO"
            assert leg["soc_end"] == pytest.approx(d.soc_end, abs=1e-12)
            soc = leg["soc_end"]


@pytest.mark.parametrize("objective", ["makespan", "swaps"])
def test_fleet_plan_table_ix_twice(client: TestClient, api_table: Any, objective: str) -> None:
    tasks = [dict(t) for t in TABLE_IX_TASKS]
    tasks += [{**t, "id": f"{t['id']}b"} for t in TABLE_IX_TASKS]
    r = client.post(
        "/v1/fleet-plans", json={"vehicles": VEHICLES, "tasks": tasks, "objective": objective}
    )
    assert r.status_code == 200, r.text
    doc = r.json()
    served = [t for v in doc["vehicles"] for t in v["order"]]
    assert sorted(served) == sorted(t["id"] for t in tasks)
    assert [v["vehicle_id"] for v in doc["vehicles"]] == ["uav-1", "uav-2", "uav-3"]
    assert doc["makespan_s"] == max(v["time_s"] for v in doc["vehicles"])
    _legs_go(doc, api_table, 0.1)


def test_fleet_plan_exact_small(client: TestClient, api_table: Any) -> None:
    body = {"vehicles": VEHICLES[:2], "tasks": TABLE_IX_TASKS[:5], "exact": True}
    r = client.post("/v1/fleet-plans", json=body)
    assert r.status_code == 200, r.text
    assert r.json()["method"] == "exact"
    heur = client.post("/v1/fleet-plans", json={**body, "exact": False}).json()
    assert heur["makespan_s"] >= r.json()["makespan_s"] * (1 - 1e-12)


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"vehicles": [VEHICLES[0], VEHICLES[0]]}, "vehicles[1].id"),
        ({"vehicles": [{"id": "a", "initial_soc": 1.0, "pack": "nope"}]}, "vehicles[0].pack"),
        ({"tasks": [{"id": "x", "payload_kg": 0.3, "distance_m": 5000}]}, "tasks[0].distance_m"),
        ({"tasks": [dict(TABLE_IX_TASKS[0]), dict(TABLE_IX_TASKS[0])]}, "tasks[1].id"),
        ({"objective": "fastest"}, "objective"),
        ({"exact": True, "tasks": TWELVE}, "exact"),
    ],
)
def test_fleet_plan_bad_input(client: TestClient, change: dict[str, Any], field: str) -> None:
    body = {"vehicles": VEHICLES, "tasks": TABLE_IX_TASKS, **change}
    r = client.post("/v1/fleet-plans", json=body)
    assert r.status_code == 422, r.text
    assert field in [d["field"] for d in r.json()["detail"]], r.text


def test_fleet_plan_vehicle_with_its_own_pack(client: TestClient, api_table: Any) -> None:
    # uav-2 flies the lipo3s5000 pack: its legs are checked on that pack's own table
    vehicles = [VEHICLES[0], {"id": "lipo", "initial_soc": 0.8, "pack": "lipo3s5000"}]
    r = client.post("/v1/fleet-plans", json={"vehicles": vehicles, "tasks": TABLE_IX_TASKS})
    assert r.status_code == 200, r.text
    doc = r.json()
    # The worker built the lipo table and cached it in the data directory: the same file here.
    from api.app import load_table

    settings = client.app.state.settings  # type: ignore[attr-defined]
    lipo_table = load_table(settings.with_updates(pack="lipo3s5000", table_path=None))[0]
    assert lipo_table.content_hash != api_table.content_hash
    _legs_go({"vehicles": [doc["vehicles"][0]]}, api_table, 0.1)
    _legs_go({"vehicles": [doc["vehicles"][1]]}, lipo_table, 0.1)
    assert sorted(t for v in doc["vehicles"] for t in v["order"]) == [str(i) for i in range(1, 7)]
