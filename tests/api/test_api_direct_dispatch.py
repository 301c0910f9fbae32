"""``POST /v1/plans`` dispatched ahead of FastAPI's router (api.direct_dispatch) answers
exactly what the route answers through FastAPI.

Two services on the same table, with the same settings but ``direct_dispatch`` on and off, each
on its own store, get the same requests in the same order: valid plans, bad JSON, wrong types,
out-of-range values, unknown fields, unknown vehicles, tasks outside the table, missing and
wrong tokens, bodies over the limit, other content types, other methods, query strings, a
trailing slash, the per-client quota, a store full of executed plans, a full disk, a deleted
database, an internal error, a client that goes away. Plan ids are drawn from one counter set
before each pair, so the two answers can be compared byte for byte: status, every header
(content-type, location, retry-after, www-authenticate, ...) and body. The stores must then
hold the same plans. Each test also checks that the short way was taken where it should be, so
a layer that passed everything on would fail.
"""

from __future__ import annotations

import asyncio
import json
import os
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import anyio
import pytest
from fastapi.testclient import TestClient

import api.plan_compute as plan_compute
import api.routes.plans as plans
from api.app import create_app
from api.direct_dispatch import DirectDispatch
from api.settings import Settings
from tests.api.conftest import TABLE_IX_TASKS, TOKEN
from tests.api.test_api_json_body import _random_bodies

GOOD = {"tasks": [{"id": "a", "payload_kg": 0.2, "distance_m": 400}], "initial_soc": 0.9}
JSON = {"content-type": "application/json"}
TEXT = {"content-type": "text/plain"}
VND_JSON = {"content-type": "application/vnd.x+json"}  # FastAPI reads it as JSON


class Pair:
    """The same requests to the direct and the plain service; compares their answers."""

    def __init__(self, fast: TestClient, plain: TestClient) -> None:
        self.fast, self.plain = fast, plain
        self.n = 0
        self.statuses: list[int] = []

    def send(self, method: str, url: str, **kw: Any) -> Any:
        self.n += 1
        answers = []
        for client in (self.fast, self.plain):
            plans.new_id = lambda n=self.n: f"{n:032x}"  # type: ignore[misc]
            streamed = callable(kw.get("content"))  # a fresh chunked body for each
            once = {**kw, "content": kw["content"]()} if streamed else kw
            answers.append(bounded(client.request, method, url, **once))
        a, b = answers
        what = f"{method} {url} {kw}"[:300]
        assert a.status_code == b.status_code, (what, a.text, b.text)
        assert a.headers.raw == b.headers.raw, what
        assert a.content == b.content, what
        self.statuses.append(a.status_code)
        return a

    def post(self, body: Any = None, url: str = "/v1/plans", **kw: Any) -> Any:
        if body is not None and "content" not in kw:
            kw["content"] = body if isinstance(body, bytes | str) else json.dumps(body)
            kw["headers"] = {**JSON, **kw.get("headers", {})}
        return self.send("POST", url, **kw)

    def same_store(self, removed: bool = False) -> None:
        """Both services hold the same plans: ids, requests and documents (every plan
        answered 201 unless the retention ``removed`` some)."""
        held = []
        for client in (self.fast, self.plain):
            records = client.app.state.store.list_plans(limit=10_000)[0]  # type: ignore[attr-defined]
            held.append([(r.plan_id, r.request, r.document) for r in records])
        assert held[0] == held[1]
        assert held[0] and (removed or len(held[0]) == self.statuses.count(201))


def bounded(call: Any, *args: Any, **kw: Any) -> Any:
    """``call(*args, **kw)`` in a daemon thread: a request left waiting (a body not handed on)
    fails the test after 60 s instead of hanging it."""
    out: list[Any] = []
    thread = threading.Thread(target=lambda: out.append(call(*args, **kw)), daemon=True)
    thread.start()
    thread.join(60)
    if not out:
        pytest.fail(f"no answer in 60 s (or the client raised): {args}")
    return out[0]


def dispatch_layer(app: Any) -> DirectDispatch | None:
    layer = app.middleware_stack
    while layer is not None:
        if isinstance(layer, DirectDispatch):
            return layer
        layer = getattr(layer, "app", None)
    return None


@pytest.fixture
def make_pair(tmp_path: Path, api_table: Any, monkeypatch: Any) -> Iterator[Any]:
    monkeypatch.setattr(plans, "new_id", plans.new_id)  # restored after the test
    clients: list[TestClient] = []

    def make(**settings: Any) -> Pair:
        made = []
        for on in (True, False):
            data = tmp_path / f"{len(clients)}-{'direct' if on else 'plain'}"
            s = Settings(
                data_dir=data, token=TOKEN, database_url=None, direct_dispatch=on, **settings
            )
            client = TestClient(create_app(s, table=api_table), raise_server_exceptions=False)
            client.__enter__()
            clients.append(client)
            made.append(client)
        assert dispatch_layer(made[1].app) is None
        return Pair(*made)

    yield make
    for client in clients:
        client.__exit__(None, None, None)


def taken(pair: Pair) -> int:
    layer = dispatch_layer(pair.fast.app)
    assert layer is not None
    return layer.taken


def test_valid_and_invalid_plan_requests_answer_the_same_byte_for_byte(make_pair: Any) -> None:
    pair = make_pair()
    table_ix = {"tasks": TABLE_IX_TASKS, "initial_soc": 0.47, "policy": "hlf"}
    valid = [
        GOOD,
        table_ix,
        {**table_ix, "initial_soc": 1.0, "reserve_soc": 0.2},
        {**table_ix, "policy": "given"},
        {**table_ix, "policy": "optimal"},  # the work pool (or the thread pool)
        TABLE_IX_TASKS,  # a bare list of tasks
        {"tasks": [{"id": 1, "payload_kg": "0.3", "distance_m": 250}]},  # lax spellings
    ]
    for body in valid:
        assert pair.post(body).status_code == 201
    assert taken(pair) == len(valid)
    r = pair.post(GOOD, url="/v1/plans?dry=1&x=%20")  # a query string: the same route
    assert r.status_code == 201 and taken(pair) == len(valid) + 1
    pair.post(GOOD, headers={"content-type": "application/json; charset=utf-8"})
    pair.post(GOOD, headers={"content-type": "Application/JSON"})
    assert taken(pair) == len(valid) + 3

    endpoint_refusals = [
        {**GOOD, "vehicle_id": "no-such-vehicle"},  # 404
        {"tasks": [{"id": "a", "payload_kg": 0.2, "distance_m": 1e5}]},  # outside the table
        {"tasks": [{"id": "a", "payload_kg": 9.0, "distance_m": 400}]},
        {"tasks": [{"id": "a", "payload_kg": 0.2, "destination": {"lat_deg": 1, "lon_deg": 2}}]},
    ]
    for body in endpoint_refusals:
        assert 400 <= pair.post(body).status_code < 500
    assert taken(pair) == len(valid) + 3 + len(endpoint_refusals)

    before = taken(pair)
    refused = [
        b"",
        b"{",
        b"[1, 2",
        b"\xff\xfe not utf-8",
        b"[" * 5000 + b"]" * 5000,
        b'{"tasks": [{"id": "a", "payload_kg": 0.2, "distance_m": 1' + b"1" * 5000 + b"}]}",
        b"null",
        b'"tasks"',
        {"tasks": "abc"},
        {"tasks": []},
        {"tasks": [{"id": "a", "payload_kg": -1, "distance_m": 400}]},
        {"tasks": [{"id": "a", "payload_kg": 0.2, "distance_m": 400, "speed": 3}]},
        {**GOOD, "initial_sco": 0.5},  # a misspelled field is never a full battery
        {**GOOD, "initial_soc": 1.5},
        {**GOOD, "policy": "fastest"},
        {"tasks": [{"id": "a", "payload_kg": 0.2}]},
        {"tasks": [{"id": "a", "payload_kg": 0.2, "distance_m": 4, "id2": None}]},
    ]
    for body in refused:
        assert pair.post(body).status_code in (400, 422)
    assert taken(pair) == before  # FastAPI's way for every one

    others = [
        ("POST", "/v1/plans", {"content": json.dumps(GOOD)}),  # no content type
        ("POST", "/v1/plans", {"content": json.dumps(GOOD), "headers": TEXT}),
        ("POST", "/v1/plans", {"content": json.dumps(GOOD), "headers": VND_JSON}),
        ("POST", "/v1/plans", {"data": {"tasks": "x"}}),  # a form
        ("POST", "/v1/plans/", {"json": GOOD, "follow_redirects": False}),  # 307
        ("POST", "/v1/plansx", {"json": GOOD}),
        ("POST", "/v1/plan", {"json": GOOD}),
        ("POST", "/V1/PLANS", {"json": GOOD}),
        ("PUT", "/v1/plans", {"json": GOOD}),
        ("PATCH", "/v1/plans", {"json": GOOD}),
        ("DELETE", "/v1/plans", {}),
        ("HEAD", "/v1/plans", {}),
        ("OPTIONS", "/v1/plans", {}),
        ("GET", "/v1/plans", {}),
        ("GET", "/v1/plans?limit=0", {}),
    ]
    for method, url, kw in others:
        pair.send(method, url, **kw)
        assert taken(pair) == before, (method, url, kw)
    assert {307, 405}.issubset(pair.statuses), pair.statuses

    # A random corpus of odd spellings, valid and not (tests/api/test_api_json_body.py).
    for text in _random_bodies(60, seed=7):
        pair.post(text)
    assert taken(pair) > before + 20
    pair.same_store()
    assert pair.send("GET", "/openapi.json").json()["paths"]["/v1/plans"]["post"]


def test_token_and_limits_answer_the_same(make_pair: Any) -> None:
    pair = make_pair(plans_need_token=True, max_body_bytes=2048)
    auth = {"Authorization": f"Bearer {TOKEN}"}
    assert pair.post(GOOD).status_code == 401  # before the body is read
    assert pair.post(b"{", headers={"Authorization": "Bearer wrong"}).status_code == 401
    assert pair.post(GOOD, headers={"Authorization": "Basic abc"}).status_code == 401
    assert pair.post(GOOD, headers={"Authorization": TOKEN}).status_code == 401
    assert taken(pair) == 0
    assert pair.post(GOOD, headers=auth).status_code == 201
    assert pair.post(GOOD, headers={"Authorization": f"bearer  {TOKEN} "}).status_code == 201
    assert taken(pair) == 2
    assert pair.post(b"{", headers=auth).status_code == 422
    big = {"tasks": [{"id": "x" * 3000, "payload_kg": 0.2, "distance_m": 400}]}
    assert pair.post(big, headers=auth).status_code == 413
    chunks = [json.dumps(big).encode()[i : i + 500] for i in range(0, 3100, 500)]
    assert (
        pair.post(None, content=lambda: iter(chunks), headers={**auth, **JSON}).status_code == 413
    )
    small = json.dumps(GOOD).encode()
    assert (
        pair.post(None, content=lambda: iter([small[:10], small[10:]]), headers={**auth, **JSON})
    ).status_code == 201
    assert pair.post(GOOD, headers={**auth, "content-length": "x1"}).status_code == 400
    pair.send("POST", "/v1/plans", json=GOOD, headers={**auth, "host": "evil.example"})
    assert pair.statuses[-1] == 400
    assert taken(pair) == 3
    pair.same_store()


def test_rate_limit_and_quota_answer_the_same(make_pair: Any) -> None:
    pair = make_pair(
        rate_limit_loopback=True,
        rate_limit_per_s=0.01,
        rate_limit_burst=6,
        plans_max_bytes_per_client=4000,  # one small plan (about 3 kB stored)
    )
    table_ix = {"tasks": TABLE_IX_TASKS, "initial_soc": 1.0}  # about 9 kB stored
    codes = [pair.post(GOOD).status_code, pair.post(GOOD).status_code]
    codes += [pair.post(table_ix).status_code for _ in range(2)]
    codes += [pair.post(GOOD).status_code for _ in range(4)]
    # The client's bytes (429 naming plans_max_bytes_per_client), then the rate limit (429
    # with Retry-After; headers compared byte for byte).
    assert codes == [201, 201, 429, 429, 201, 201, 429, 429], codes
    assert taken(pair) == 6
    pair.same_store(removed=True)


def test_store_full_of_executed_plans_answers_the_same(make_pair: Any) -> None:
    pair = make_pair(plans_max_kept=2)
    for _ in range(2):
        assert pair.post(GOOD).status_code == 201
    for client in (pair.fast, pair.plain):
        store = client.app.state.store  # type: ignore[attr-defined]
        for record in store.list_plans()[0]:
            store.add_execution(f"e-{record.plan_id}", record.plan_id, "none", state="failed")
    assert pair.post(GOOD).status_code == 507
    assert taken(pair) == 3
    pair.same_store()


def test_store_faults_and_internal_errors_answer_the_same(make_pair: Any, monkeypatch: Any) -> None:
    from tests.api.test_api_faults import fill_the_disk

    pair = make_pair()
    for client in (pair.fast, pair.plain):  # before the first insert opens its connection
        fill_the_disk(client.app.state.store)  # type: ignore[attr-defined]
    codes = [pair.post(GOOD).status_code for _ in range(20)]
    assert codes[-3:] == [507, 507, 507], codes

    def broken(*_: Any, **__: Any) -> Any:
        raise RuntimeError("a bug")

    with monkeypatch.context() as m:
        m.setattr(plan_compute, "plan_document", broken)
        r = pair.post(GOOD)
        assert r.status_code == 500 and r.json() == {"detail": "internal error (RuntimeError)"}
    for client in (pair.fast, pair.plain):
        os.unlink(client.app.state.store.path)  # type: ignore[attr-defined]
    assert pair.post(GOOD).status_code == 503
    assert taken(pair) == 20 + 1 + 1


def _asgi(client: TestClient, scope: dict[str, Any], messages: list[dict[str, Any]]) -> Any:
    """One raw ASGI call on the running app: (what it sent, the exception it raised)."""
    sent: list[Any] = []
    pending = list(messages)

    async def receive() -> dict[str, Any]:
        if pending:
            return pending.pop(0)
        await asyncio.sleep(3600)
        raise AssertionError("unreachable")

    async def send(message: Any) -> None:
        sent.append(message)

    async def call() -> Any:
        try:
            with anyio.fail_after(20):  # bounded: an app waiting for more body fails here
                await client.app(scope, receive, send)
        except TimeoutError:
            raise AssertionError(f"no answer in 20 s; sent {sent}") from None
        except Exception as exc:
            return sent, type(exc).__name__
        return sent, None

    assert client.portal is not None
    return client.portal.call(call)


def test_a_client_that_goes_away_and_a_root_path_take_fastapis_way(make_pair: Any) -> None:
    pair = make_pair()
    body = json.dumps(GOOD).encode()
    scope = {
        "type": "http",
        "asgi": {"version": "3.0", "spec_version": "2.4"},
        "http_version": "1.1",
        "method": "POST",
        "scheme": "http",
        "path": "/v1/plans",
        "raw_path": b"/v1/plans",
        "query_string": b"",
        "root_path": "",
        "headers": [
            (b"host", b"testserver"),
            (b"content-type", b"application/json"),
            (b"content-length", str(len(body)).encode()),  # else the body limit reads it all
        ],
        "client": ("127.0.0.1", 5000),
        "server": ("testserver", 80),
    }
    cases = [
        [
            {"type": "http.request", "body": body[:9], "more_body": True},
            {"type": "http.disconnect"},
        ],
        [{"type": "http.disconnect"}],
        [
            {"type": "http.request", "body": body[:9], "more_body": True},
            {"type": "http.request", "body": b"", "more_body": True},
            {"type": "http.request", "body": body[9:], "more_body": False},
        ],
    ]
    answers = []
    for messages in cases:
        for client in (pair.fast, pair.plain):
            plans.new_id = lambda: "d" * 32  # type: ignore[misc]
            answers.append(_asgi(client, dict(scope), [dict(m) for m in messages]))
    for a, b in zip(answers[::2], answers[1::2], strict=True):
        assert a == b
    # FastAPI's way raises ClientDisconnect reading the body (answered to nobody, logged):
    # the short way hands the messages over, so it is the same.
    assert answers[0][1] == answers[2][1] == "ClientDisconnect"
    assert answers[4][0][0]["status"] == 201 and taken(pair) == 1
    mounted = {**scope, "root_path": "/api", "path": "/api/v1/plans"}
    msgs = [{"type": "http.request", "body": body}]
    a = _asgi(pair.fast, dict(mounted), [dict(m) for m in msgs])
    b = _asgi(pair.plain, dict(mounted), [dict(m) for m in msgs])
    assert a[0][0]["status"] == b[0][0]["status"] and taken(pair) == 1
