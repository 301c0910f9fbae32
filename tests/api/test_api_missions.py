"""GET /v1/plans/{id}/missions/{task}: the planned speed and destination reach the file."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient

from planner import mission as pm

BASE = {"lat": 45.0, "lon": 7.6}


def _plan(client: TestClient, table_ix: dict[str, Any], **extra: Any) -> dict[str, Any]:
    r = client.post("/v1/plans", json={**table_ix, **extra})
    assert r.status_code == 201, r.text
    doc: dict[str, Any] = r.json()
    return doc


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_wpl_export_flies_the_planned_speed_to_the_planned_distance(
    client: TestClient, table_ix: dict[str, Any], autopilot: str
) -> None:
    doc = _plan(client, table_ix, base=BASE)
    row = doc["tasks"][0]
    r = client.get(
        f"/v1/plans/{doc['plan_id']}/missions/{row['id']}",
        params={"format": "qgc-wpl", "autopilot": autopilot},
    )
    assert r.status_code == 200, r.text
    assert r.text.startswith("QGC WPL 110")
    items = pm.from_qgc_wpl(r.text)
    # Out and back at the planned speed (planner.mission.planned_speeds_mps).
    assert pm.planned_speeds_mps(items) == pytest.approx([row["speed_mps"]] * 2, abs=1e-6)
    dest = next(i for i in items if i.command == pm.MAV_CMD_NAV_LAND)
    distance = pm.geodesic_distance_m((BASE["lat"], BASE["lon"]), (dest.lat_deg, dest.lon_deg))
    assert distance == pytest.approx(row["distance_m"], abs=0.01)  # 1 cm: WPL prints 8 decimals


def test_qgc_plan_export_equals_the_builder_output(
    client: TestClient, table_ix: dict[str, Any]
) -> None:
    doc = _plan(client, table_ix)  # no base in the plan: given in the query
    row = doc["tasks"][1]
    url = f"/v1/plans/{doc['plan_id']}/missions/{row['id']}"
    missing = client.get(url)
    assert missing.status_code == 422
    assert missing.json()["detail"][0]["field"] == "base_lat_deg"
    r = client.get(url, params={"base_lat_deg": 45.0, "base_lon_deg": 7.6})
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("application/json")

    class _Row:
        distance_m = row["distance_m"]
        speed_mps = row["speed_mps"]

    expected = pm.to_qgc_plan(pm.build_delivery_mission(_Row(), (45.0, 7.6)), home=(45.0, 7.6))
    assert r.json() == expected
