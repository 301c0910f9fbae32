"""Bad input → 422 naming the field and the reason; no token → 401 and nothing happens;
unknown ids → 404."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient


def _only_error(r: Any) -> dict[str, Any]:
    assert r.status_code == 422, r.text
    items = r.json()["detail"]
    assert len(items) == 1, items
    item: dict[str, Any] = items[0]
    assert item["reason"] and item["field"]
    return item


def test_negative_payload(client: TestClient, table_ix: dict[str, Any]) -> None:
    table_ix["tasks"][2]["payload_kg"] = -0.1
    item = _only_error(client.post("/v1/plans", json=table_ix))
    assert item["field"] == "tasks[2].payload_kg"
    assert "greater than or equal to 0" in item["reason"]


def test_unknown_policy(client: TestClient, table_ix: dict[str, Any]) -> None:
    table_ix["policy"] = "fastest"
    item = _only_error(client.post("/v1/plans", json=table_ix))
    assert item["field"] == "policy"
    assert "'hlf'" in item["reason"] and "'optimal'" in item["reason"]


def test_distance_outside_the_table(
    client: TestClient, api_table: Any, table_ix: dict[str, Any]
) -> None:
    top_m = max(api_table.axes.distance_m)
    table_ix["tasks"][5]["distance_m"] = top_m + 500.0
    item = _only_error(client.post("/v1/plans", json=table_ix))
    assert item["field"] == "tasks[5].distance_m"
    assert "outside the table" in item["reason"] and f"{top_m:g}" in item["reason"]
    # The same check guards go/no-go.
    body = {"payload_kg": 0.2, "distance_m": top_m + 500.0, "soc": 0.5}
    item = _only_error(client.post("/v1/go-no-go", json=body))
    assert item["field"] == "distance_m"


def test_payload_outside_the_table(
    client: TestClient, api_table: Any, table_ix: dict[str, Any]
) -> None:
    table_ix["tasks"][0]["payload_kg"] = max(api_table.axes.payload_kg) + 1.0
    item = _only_error(client.post("/v1/plans", json=table_ix))
    assert item["field"] == "tasks[0].payload_kg"
    assert "outside the table" in item["reason"]


@pytest.mark.parametrize(("path", "key"), [("/v1/plans", "initial_soc"), ("/v1/go-no-go", "soc")])
def test_soc_above_one(client: TestClient, table_ix: dict[str, Any], path: str, key: str) -> None:
    body = table_ix if path == "/v1/plans" else {"payload_kg": 0.2, "distance_m": 400}
    body[key] = 1.5
    item = _only_error(client.post(path, json=body))
    assert item["field"] == key
    assert "less than or equal to 1" in item["reason"]


@pytest.mark.parametrize("raw", [b'{"tasks": [', b"{tasks: 1}", b"NaN", b""])
def test_malformed_json(client: TestClient, raw: bytes) -> None:
    r = client.post("/v1/plans", content=raw, headers={"Content-Type": "application/json"})
    item = _only_error(r)
    assert item["field"] == "body"
    assert item["reason"].startswith(("malformed JSON", "Field required", "Input should be"))


def test_nan_and_infinity_are_refused(client: TestClient, table_ix: dict[str, Any]) -> None:
    raw = b'{"payload_kg": NaN, "distance_m": 400, "soc": 0.5}'
    r = client.post("/v1/go-no-go", content=raw, headers={"Content-Type": "application/json"})
    assert _only_error(r)["field"] == "payload_kg"


def test_duplicate_ids_and_missing_base_name_the_field(
    client: TestClient, table_ix: dict[str, Any]
) -> None:
    table_ix["tasks"][1]["id"] = "1"
    item = _only_error(client.post("/v1/plans", json=table_ix))
    assert item["field"] == "tasks[1].id"
    body = {"tasks": [{"id": "a", "payload_kg": 0.2, "destination": {"lat": 45.0, "lon": 7.0}}]}
    item = _only_error(client.post("/v1/plans", json=body))
    assert item["field"] == "base" and "required" in item["reason"]


def test_unknown_vehicle(
    client: TestClient, table_ix: dict[str, Any], auth: dict[str, str]
) -> None:
    plan_id = client.post("/v1/plans", json=table_ix).json()["plan_id"]
    r = client.post(f"/v1/plans/{plan_id}/execute", json={"vehicle_id": "nope"}, headers=auth)
    item = _only_error(r)
    assert item["field"] == "vehicle_id" and "unknown vehicle" in item["reason"]
    assert client.get("/v1/executions").json()["count"] == 0  # nothing was started


@pytest.mark.parametrize(
    "headers",
    [{}, {"Authorization": "Bearer wrong"}, {"Authorization": "Basic dXNlcjpwdw=="}],
    ids=["missing", "wrong", "not-bearer"],
)
def test_commanding_endpoints_need_the_token(
    client: TestClient, table_ix: dict[str, Any], headers: dict[str, str]
) -> None:
    plan_id = client.post("/v1/plans", json=table_ix).json()["plan_id"]
    calls = [
        ("/v1/vehicles", {"vehicle_id": "v1", "connection": "tcp:127.0.0.1:9"}),
        (f"/v1/plans/{plan_id}/execute", {"vehicle_id": "v1"}),
        ("/v1/executions/e1/abort", None),
    ]
    for path, body in calls:
        r = client.post(path, json=body, headers=headers)
        assert r.status_code == 401, (path, r.text)
        assert r.headers["www-authenticate"] == "Bearer"
    # Even a malformed body gets 401 first: the token is checked before the body is read.
    r = client.post(
        "/v1/vehicles", content=b"{", headers={**headers, "Content-Type": "application/json"}
    )
    assert r.status_code == 401
    # Nothing happened.
    assert client.get("/v1/vehicles").json()["count"] == 0
    assert client.get("/v1/executions").json()["count"] == 0


def test_unknown_ids_are_404(client: TestClient, auth: dict[str, str]) -> None:
    for path in (
        "/v1/plans/0000",
        "/v1/executions/0000",
        "/v1/vehicles/nope",
        "/v1/vehicles/nope/stream",
        "/v1/plans/0000/missions/1",
    ):
        r = client.get(path)
        assert r.status_code == 404, path
        assert "not found" in r.json()["detail"]
    assert client.post("/v1/executions/0000/abort", headers=auth).status_code == 404
    r = client.post("/v1/plans/0000/execute", json={"vehicle_id": "v"}, headers=auth)
    assert r.status_code == 404


def test_unknown_task_of_a_known_plan_is_404(client: TestClient, table_ix: dict[str, Any]) -> None:
    plan_id = client.post("/v1/plans", json=table_ix).json()["plan_id"]
    assert client.get(f"/v1/plans/{plan_id}/missions/99").status_code == 404
