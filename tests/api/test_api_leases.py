"""Vehicle leases between two service instances in one process (fast; no flight).

Two apps on one database (a fresh PostgreSQL database, and one SQLite file opened without the
data-directory lock, which would otherwise admit one service only): the instance that
registers a vehicle holds its lease; the other shows the holder's view and answers commanding
requests 409 naming it.
When the lease is taken from the holder (as an instance whose lease expired would find it), the
old holder closes its link at its next round and refuses to command the vehicle.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from support.app_pair import BACKENDS, app_pair, database_url

from sitl_mock import SimConfig, SimVehicle

TOKEN = "lease-token-0123456789"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
HOME = (45.0, 7.6, 0.0)

pytestmark = pytest.mark.sitl


@pytest.fixture
def sim() -> Iterator[SimVehicle]:
    cfg = SimConfig(connect="tcpin:127.0.0.1:0", speedup=10.0, start_soc=0.9, home_deg=HOME)
    with SimVehicle(cfg) as vehicle:
        yield vehicle


@pytest.fixture(params=BACKENDS)
def pair(
    request: pytest.FixtureRequest, tmp_path: Path, default_table: Any, sim: SimVehicle
) -> Iterator[tuple[TestClient, TestClient]]:
    url = database_url(request, request.param, tmp_path)
    with app_pair(
        url, tmp_path, default_table, TOKEN, sqlite_without_lock=True,
        lease_ttl_s=10.0, lease_renew_s=0.5,
    ) as instances:  # fmt: skip
        yield instances


def _wait(what: str, check: Any, timeout_s: float = 20.0) -> Any:
    deadline = time.monotonic() + timeout_s
    while not (got := check()):
        assert time.monotonic() < deadline, f"no {what} within {timeout_s} s"
        time.sleep(0.05)
    return got


def test_the_holder_commands_the_other_instance_answers_409_naming_it(
    pair: tuple[TestClient, TestClient], sim: SimVehicle
) -> None:
    a, b = pair
    body = {"vehicle_id": "d1", "connection": sim.client_url, "clock_scale": 10.0}
    assert a.post("/v1/vehicles", json=body, headers=AUTH).status_code == 201
    view = a.get("/v1/vehicles/d1").json()
    assert view["lease"]["holder"] == "A" and view["lease"]["this_instance"]
    # B: the holder's view from the lease row, refreshed at A's renewals
    remote = _wait(
        "A's view on B",
        lambda: (lambda v: v if v["link"].get("armed") is False else None)(
            b.get("/v1/vehicles/d1").json()
        ),
    )
    assert remote["link"]["link_state"] == "remote" and remote["lease"]["holder"] == "A"
    assert remote["link"]["lat_deg"] == pytest.approx(HOME[0], abs=1e-4)
    r = b.post("/v1/vehicles", json=body, headers=AUTH)
    assert r.status_code == 409 and "'A'" in r.json()["detail"], r.text
    plan = b.post("/v1/plans", json={"tasks": [{"id": "t", "payload_kg": 0.1, "distance_m": 100}],
                                     "initial_soc": 0.9}).json()  # fmt: skip
    r = b.post(f"/v1/plans/{plan['plan_id']}/execute", json={"vehicle_id": "d1"}, headers=AUTH)
    assert r.status_code == 409 and "'A'" in r.json()["detail"], r.text
    r = b.delete("/v1/vehicles/d1", headers=AUTH)
    assert r.status_code == 409 and "'A'" in r.json()["detail"], r.text
    assert a.get("/v1/vehicles/d1").json()["link"]["link_state"] == "alive"


def test_a_holder_whose_lease_was_taken_stops_commanding(
    pair: tuple[TestClient, TestClient], sim: SimVehicle
) -> None:
    a, b = pair
    body = {"vehicle_id": "d1", "connection": sim.client_url, "clock_scale": 10.0}
    assert a.post("/v1/vehicles", json=body, headers=AUTH).status_code == 201
    fleet_a = a.app.state.fleet  # type: ignore[attr-defined]
    store = a.app.state.store  # type: ignore[attr-defined]
    # as B would after A's lease expired: the row now names B
    assert store.acquire_lease("d1", "B", 3.0, take_live=True).acquired
    _wait("A to drop the vehicle", lambda: not fleet_a.holds("d1") and fleet_a.link("d1") is None)
    plan = a.post("/v1/plans", json={"tasks": [{"id": "t", "payload_kg": 0.1, "distance_m": 100}],
                                     "initial_soc": 0.9}).json()  # fmt: skip
    r = a.post(f"/v1/plans/{plan['plan_id']}/execute", json={"vehicle_id": "d1"}, headers=AUTH)
    assert r.status_code == 409 and "'B'" in r.json()["detail"], r.text
    # B holds the row: its own lease thread renews it and connects
    _wait("B's link", lambda: b.get("/v1/vehicles/d1").json()["link"]["link_state"] == "alive")
