"""Vehicles and executions through the app against an in-process sitl_mock vehicle."""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient

from api.app import create_app
from api.settings import Settings
from sitl_mock import SimConfig, SimVehicle

pytestmark = pytest.mark.sitl

SPEEDUP = 50.0
HOME = (45.0, 7.6, 0.0)


@pytest.fixture
def sim() -> Iterator[SimVehicle]:
    """Requested before ``client`` in the tests, so it stops after the app has shut down."""
    cfg = SimConfig(connect="tcpin:127.0.0.1:0", speedup=SPEEDUP, start_soc=0.9, home_deg=HOME)
    with SimVehicle(cfg) as vehicle:
        yield vehicle


def _register(client: TestClient, sim: SimVehicle, auth: dict[str, str]) -> dict[str, Any]:
    body = {"vehicle_id": "sim", "connection": sim.client_url, "clock_scale": SPEEDUP}
    r = client.post("/v1/vehicles", json=body, headers=auth)
    assert r.status_code == 201, r.text
    doc: dict[str, Any] = r.json()
    return doc


def _wait_state(client: TestClient, execution_id: str, timeout_s: float) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        doc: dict[str, Any] = client.get(f"/v1/executions/{execution_id}").json()
        if doc["state"] != "running":
            return doc
        time.sleep(0.05)
    raise AssertionError(f"execution {execution_id} still running after {timeout_s} s")


def test_register_read_and_stream_a_vehicle(
    sim: SimVehicle, client: TestClient, auth: dict[str, str], api_table: Any
) -> None:
    doc = _register(client, sim, auth)
    assert doc["vehicle_id"] == "sim" and doc["executing"] is None
    deadline = time.monotonic() + 10
    link: dict[str, Any] = {}
    while time.monotonic() < deadline:
        link = client.get("/v1/vehicles/sim").json()["link"]
        if link.get("battery_voltage_v") is not None and link.get("lat_deg") is not None:
            break
        time.sleep(0.05)
    assert link["link_state"] == "alive"
    # Battery in SI: a 3S LiPo at rest lies between 3 × cut-off and 3 × full cell voltage.
    pack = api_table.model.pack
    assert pack.v_cutoff_v < link["battery_voltage_v"] <= pack.v_max_v
    assert link["lat_deg"] == pytest.approx(HOME[0], abs=1e-5)  # on the pad: 1e-5° ≈ 1 m
    assert link["lon_deg"] == pytest.approx(HOME[1], abs=1e-5)
    # At rest the SOC comes from the rest voltage: the simulator started at SOC 0.9; the
    # estimator's own sigma (≥ 0.02) plus the simulator's 1 mV voltage quantisation bound it.
    estimate = client.get("/v1/vehicles/sim").json()["soc_estimate"]
    assert estimate["source"] == "rest_voltage"
    assert estimate["soc"] == pytest.approx(0.9, abs=3 * estimate["soc_std"])
    listing = client.get("/v1/vehicles").json()
    assert listing["count"] == 1 and listing["data"][0]["vehicle_id"] == "sim"

    with client.stream(
        "GET", "/v1/vehicles/sim/stream", params={"count": 3, "interval_s": 0.05}
    ) as r:
        assert r.headers["content-type"].startswith("text/event-stream")
        frames = [line for line in r.iter_lines() if line.startswith("data: ")]
    assert len(frames) == 3
    assert json.loads(frames[-1][len("data: ") :])["vehicle_id"] == "sim"


def test_unreachable_connection_is_422_and_stores_nothing(
    api_settings: Settings, api_table: Any, auth: dict[str, str]
) -> None:
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    app = create_app(api_settings.with_updates(vehicle_connect_timeout_s=1.0), table=api_table)
    with TestClient(app) as client:
        body = {"vehicle_id": "ghost", "connection": f"tcp:127.0.0.1:{port}"}
        r = client.post("/v1/vehicles", json=body, headers=auth)
        assert r.status_code == 422, r.text
        assert r.json()["detail"][0]["field"] == "connection"
        assert client.get("/v1/vehicles").json()["count"] == 0


def test_second_execution_on_a_busy_vehicle_is_409_and_abort_stops_it(
    sim: SimVehicle, client: TestClient, auth: dict[str, str]
) -> None:
    _register(client, sim, auth)
    body = {"tasks": [{"id": "a", "payload_kg": 0.2, "distance_m": 400}]}
    plan_id = client.post("/v1/plans", json=body).json()["plan_id"]
    r = client.post(f"/v1/plans/{plan_id}/execute", json={"vehicle_id": "sim"}, headers=auth)
    assert r.status_code == 202, r.text
    execution_id = r.json()["execution_id"]
    assert r.json()["state"] == "running"
    again = client.post(f"/v1/plans/{plan_id}/execute", json={"vehicle_id": "sim"}, headers=auth)
    assert again.status_code == 409
    assert "already executing" in again.json()["detail"]
    assert client.get("/v1/vehicles/sim").json()["executing"] == execution_id
    no_token = client.post(f"/v1/executions/{execution_id}/abort")
    assert no_token.status_code == 401
    assert client.get(f"/v1/executions/{execution_id}").json()["state"] == "running"
    r = client.post(f"/v1/executions/{execution_id}/abort", headers=auth)
    assert r.status_code == 202, r.text
    doc = _wait_state(client, execution_id, timeout_s=30)
    assert doc["state"] == "aborted"
    kinds = [e["kind"] for e in doc["events"]]
    assert kinds[0] == "accepted" and "abort_requested" in kinds
    assert [e["seq"] for e in doc["events"]] == list(range(len(kinds)))
    assert client.post(f"/v1/executions/{execution_id}/abort", headers=auth).status_code == 409
