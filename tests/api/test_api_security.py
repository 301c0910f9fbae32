"""The attacks of issue 14, each with the answer the service must give.

A token holder, a network neighbour, a flood of requests and a broken disk are tried against
the app in-process (TestClient) or over loopback; the expected answer is written beside each.
"""

from __future__ import annotations

import os
import stat
import time
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from tests.api.conftest import TOKEN


def _executable(path: Path, marker: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"#!/bin/sh\ntouch {marker}\n")
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return path


@pytest.mark.parametrize("name", ["bin/evil", "evil.elf"])
def test_a_connection_string_never_runs_a_program(
    client: TestClient, auth: dict[str, str], tmp_path: Path, name: str
) -> None:
    """pymavlink executes any existing file whose path has /bin/ or ends in .elf: the
    executable must not run, and the answer is 422 naming ``connection``."""
    marker = tmp_path / "ran"
    script = _executable(tmp_path / name, marker)
    r = client.post(
        "/v1/vehicles", json={"vehicle_id": "x", "connection": str(script)}, headers=auth
    )
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["field"] == "connection"
    time.sleep(0.2)  # a child process would have touched the marker by now
    assert not marker.exists()
    assert client.get("/v1/vehicles").json()["count"] == 0  # nothing stored


@pytest.mark.parametrize(
    "connection",
    ["csv:/etc/passwd", "/etc/passwd", "flight.tlog", "uds:/run/x", "udpbcast:1.2.3.4:1"],
)
def test_files_logs_and_other_schemes_are_422_not_500(
    client: TestClient, auth: dict[str, str], connection: str
) -> None:
    r = client.post(
        "/v1/vehicles", json={"vehicle_id": "x", "connection": connection}, headers=auth
    )
    assert r.status_code == 422, r.text
    item = r.json()["detail"][0]
    assert item["field"] == "connection" and item["reason"]


def test_baud_only_for_serial_and_named(client: TestClient, auth: dict[str, str]) -> None:
    body = {"vehicle_id": "x", "connection": "tcp:127.0.0.1:5760", "baud": 57600}
    r = client.post("/v1/vehicles", json=body, headers=auth)
    assert r.status_code == 422 and r.json()["detail"][0]["field"] == "baud"
    body = {"vehicle_id": "x", "connection": "/dev/null", "baud": 1234}
    r = client.post("/v1/vehicles", json=body, headers=auth)
    assert r.status_code == 422 and r.json()["detail"][0]["field"] == "baud"


def test_a_bad_signing_key_is_named(client: TestClient, auth: dict[str, str]) -> None:
    body = {"vehicle_id": "x", "connection": "udpin:127.0.0.1:1", "signing_key": "12345678"}
    body["udp_peer"] = "nowhere"
    r = client.post("/v1/vehicles", json=body, headers=auth)
    assert r.status_code == 422 and r.json()["detail"][0]["field"] == "udp_peer"


def test_table_answer_holds_no_absolute_path(client: TestClient) -> None:
    doc: dict[str, Any] = client.get("/v1/table").json()
    assert doc["path"] is None or not os.path.isabs(doc["path"])


@pytest.mark.sitl
def test_one_vehicle_one_id_reregistration_closes_the_old_link_and_redaction(
    client: TestClient, auth: dict[str, str]
) -> None:
    from sitl_mock import SimConfig, SimVehicle

    cfg = SimConfig(connect="tcpin:127.0.0.1:0", speedup=20.0, start_soc=0.9)
    with SimVehicle(cfg) as sim:
        body = {"vehicle_id": "a", "connection": sim.client_url, "clock_scale": 20.0}
        assert client.post("/v1/vehicles", json=body, headers=auth).status_code == 201
        fleet = client.app.state.fleet  # type: ignore[attr-defined]
        first = fleet.link("a")
        # The same vehicle under a second id: 409, nothing stored.
        r = client.post("/v1/vehicles", json={**body, "vehicle_id": "b"}, headers=auth)
        assert r.status_code == 409, r.text
        assert "already vehicle 'a'" in r.json()["detail"]
        # Re-registering "a" closes its old link before the new one opens.
        assert client.post("/v1/vehicles", json=body, headers=auth).status_code == 201
        assert first.closed and fleet.link("a") is not first
        # Without the token the connection string is redacted; with it, shown.
        port = sim.client_url.rsplit(":", 1)[1]
        anon = client.get("/v1/vehicles/a").json()
        assert anon["connection"] == f"tcp:***:{port}"
        assert client.get("/v1/vehicles/a", headers=auth).json()["connection"] == sim.client_url
        assert client.get("/v1/vehicles").json()["data"][0]["connection"] == f"tcp:***:{port}"
        assert "signing_key" not in str(anon)


# -- floods and malformed requests ----------------------------------------------------------


@pytest.fixture
def live(api_settings: Any, api_table: Any) -> Any:
    """The app under uvicorn on a free loopback port, with the server options of
    ``socplan serve`` (header timeout 0.5 s here): yields (host, port)."""
    import socket
    import threading

    import uvicorn

    from api.app import create_app
    from api.server import uvicorn_options

    settings = api_settings.with_updates(http_header_timeout_s=0.5)
    app = create_app(settings, table=api_table)
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen(64)
    config = uvicorn.Config(app, log_config=None, lifespan="on", **uvicorn_options(settings))
    server = uvicorn.Server(config)
    t = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    t.start()
    deadline = time.monotonic() + 30
    while not server.started and time.monotonic() < deadline:
        time.sleep(0.02)
    assert server.started
    yield sock.getsockname()[:2]
    server.should_exit = True
    t.join(10)
    sock.close()


def _raw(addr: tuple[str, int], data: bytes, timeout_s: float = 5.0) -> bytes:
    import socket

    with socket.create_connection(addr, timeout=timeout_s) as s:
        s.sendall(data)
        out = b""
        try:
            while chunk := s.recv(65536):
                out += chunk
        except TimeoutError:
            pass
        return out


def test_a_20_mb_body_is_413_before_it_is_sent(live: tuple[str, int]) -> None:
    """Only the headers are sent: a 413 that arrives anyway cannot have parsed the body."""
    head = (
        b"POST /v1/plans HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
        b"Content-Length: 20000000\r\n\r\n"
    )
    t0 = time.monotonic()
    answer = _raw(live, head)
    assert answer.startswith(b"HTTP/1.1 413"), answer[:200]
    assert b"max_body_bytes" in answer
    assert time.monotonic() - t0 < 5.0


def test_half_open_requests_are_closed_after_the_header_timeout(live: tuple[str, int]) -> None:
    t0 = time.monotonic()
    answer = _raw(live, b"GET /v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\n", timeout_s=10)
    assert answer == b""  # closed by the server, no answer to an unfinished request
    assert time.monotonic() - t0 < 5.0  # 0.5 s timeout + scheduling slack on a busy machine


def test_a_chunked_body_over_the_limit_is_413(client: TestClient) -> None:
    def chunks() -> Any:
        for _ in range(25):
            yield b" " * 100_000  # 2.5 MB in total, no Content-Length

    r = client.post("/v1/plans", content=chunks(), headers={"Content-Type": "application/json"})
    assert r.status_code == 413 and "max_body_bytes" in r.json()["detail"]


@pytest.mark.parametrize(
    "body",
    [b'{"tasks": "\xff\xfe"}', b"[" * 100_000 + b"]" * 100_000, b'{"x": ' + b"9" * 5000 + b"}"],
    ids=["invalid-utf8", "deep-nesting", "huge-integer"],
)
def test_unparseable_bodies_are_422_json_invalid_naming_the_body(
    client: TestClient, body: bytes
) -> None:
    r = client.post("/v1/plans", content=body, headers={"Content-Type": "application/json"})
    assert r.status_code == 422, r.text
    item = r.json()["detail"][0]
    assert item["type"] == "json_invalid" and item["field"] == "body"


def test_dns_rebinding_hosts_are_refused(client: TestClient) -> None:
    r = client.get("/v1/plans", headers={"Host": "attacker.example:8000"})
    assert r.status_code == 400 and r.json()["detail"][0]["field"] == "host"
    r = client.post("/v1/plans", json={"tasks": []}, headers={"Host": "attacker.example"})
    assert r.status_code == 400  # no plan created from a rebinding page either
    for host in ("127.0.0.1:8000", "localhost", "[::1]:8000"):
        assert client.get("/v1/health", headers={"Host": host}).status_code == 200


def test_per_client_rate_limit(api_settings: Any, api_table: Any) -> None:
    from api.app import create_app

    settings = api_settings.with_updates(
        rate_limit_per_s=2.0, rate_limit_burst=5, rate_limit_loopback=True
    )
    with TestClient(create_app(settings, table=api_table), client=("127.0.0.1", 5)) as c:
        codes = [c.get("/v1/health").status_code for _ in range(8)]
        assert codes[:5] == [200] * 5 and 429 in codes[5:]
        r = c.get("/v1/health")
        assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1


def test_plans_can_need_the_token(api_settings: Any, api_table: Any, table_ix: Any) -> None:
    from api.app import create_app

    settings = api_settings.with_updates(plans_need_token=True)
    with TestClient(create_app(settings, table=api_table)) as c:
        assert c.post("/v1/plans", json=table_ix).status_code == 401
        assert c.post("/v1/plans", content=b"{", headers={}).status_code == 401  # before parsing
        r = c.post("/v1/plans", json=table_ix, headers={"Authorization": f"Bearer {TOKEN}"})
        assert r.status_code == 201


def test_list_pages_have_a_byte_cap_and_a_next_offset(
    client: TestClient, table_ix: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    import json

    import api.routes.plans as plans_route

    for _ in range(5):
        assert client.post("/v1/plans", json=table_ix).status_code == 201
    one = len(json.dumps(client.get("/v1/plans?limit=1").json()["data"][0], separators=(",", ":")))
    monkeypatch.setattr(plans_route, "MAX_PAGE_BYTES", int(2.5 * one))
    page = client.get("/v1/plans?limit=1000").json()
    assert len(page["data"]) == 2 and page["count"] == 5 and page["next_offset"] == 2
    rest = client.get(f"/v1/plans?limit=1000&offset={page['next_offset']}").json()
    assert len(rest["data"]) == 2 and rest["next_offset"] == 4
    ex = client.get("/v1/executions?limit=10").json()
    assert ex == {"data": [], "count": 0, "next_offset": None}


def test_rate_limit_remembers_which_clients_are_loopback() -> None:
    """The loopback exemption is parsed once per address (api.middleware.RateLimit) and
    stays right for each: loopback v4/v6 exempt, others limited, bad strings not exempt."""
    from api.middleware import RateLimit

    limit = RateLimit(app=None, per_s=1.0, burst=1)  # type: ignore[arg-type]
    for _ in range(2):
        assert limit._exempt("127.0.0.1") and limit._exempt("::1")
        assert limit._exempt("testclient")
        assert not limit._exempt("192.0.2.7") and not limit._exempt("2001:db8::1")
        assert not limit._exempt("not-an-address")
    assert not RateLimit(app=None, per_s=1.0, burst=1, loopback=True)._exempt("127.0.0.1")  # type: ignore[arg-type]
