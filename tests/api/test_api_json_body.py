"""``POST /v1/plans`` validates a JSON body from its bytes (api.json_body_route), and the
start-up heap of ``socplan serve`` is frozen out of the garbage collector (api.server).

The short way must answer what FastAPI's way answers: the same model from the same body, the
same refusals (never more lenient), the same plan document, the same 4xx. FastAPI's way is
reached on the same app with the content type ``application/vnd.socplan+json``, which FastAPI
reads as JSON and the short way leaves to it.
"""

from __future__ import annotations

import json
import random
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError

from api.app import create_app
from api.json_body_route import is_json_content_type
from api.schemas import PlanRequest
from api.settings import Settings
from tests.api.conftest import TABLE_IX_TASKS, TOKEN

ROOT = Path(__file__).resolve().parents[2]
JSON = {"content-type": "application/json"}
FASTAPI_WAY = {"content-type": "application/vnd.socplan+json"}  # FastAPI reads it as JSON


def _random_bodies(n: int, seed: int) -> list[str]:
    """Valid and invalid plan requests written as JSON text, with the odd spellings a client
    may send: integer ids, numbers as strings, integers for floats, bare lists, duplicate
    keys, extra fields, out-of-range values, floats of 17 significant digits."""
    rng = random.Random(seed)

    def pick(good: list[Any], bad: list[Any]) -> Any:
        return rng.choice(bad) if rng.random() < 0.04 else rng.choice(good)

    out = []
    for _ in range(n):
        tasks = []
        for i in range(pick([1, 2, 3, 4], [0])):
            payload = round(rng.uniform(0.0, 0.4), rng.choice([1, 3, 17]))
            task: dict[str, Any] = {"id": pick([f"t{i}", i, f"{i}"], [True, "", "é", 1.5])}
            task["payload_kg"] = pick([payload, str(payload), 0], [None, "x", -0.1, True])
            if rng.random() > 0.03:
                task["distance_m"] = pick([rng.uniform(1, 900), 400, "250"], [0, -5, 2e6])
            if rng.random() < 0.1:
                task["dwell_s"] = pick([0, 10.5, "3"], [-1])
            if rng.random() < 0.03:
                task["extra"] = 1
            tasks.append(task)
        body: Any = {"tasks": tasks}
        if rng.random() < 0.7:
            body["initial_soc"] = pick([1, 0.47, "0.5", 0.123456789012345678], [1.5, None])
        if rng.random() < 0.3:
            body["policy"] = pick(["hlf", "given", "optimal"], ["HLF", 3])
        if rng.random() < 0.2:
            body["reserve_soc"] = pick([0.1, 0.25, "0.2"], [1])
        if rng.random() < 0.1:
            body["vehicle_id"] = pick(["sim-1"], ["bad id", 7])
        if rng.random() < 0.1:
            body = tasks  # the task-file format: a bare list
        text = json.dumps(body)
        if rng.random() < 0.05 and isinstance(body, dict):
            text = text[:-1] + ', "initial_soc": 0.3}'  # a duplicate key: the last one counts
        out.append(text)
    return out


def _python_way(text: str) -> PlanRequest:
    return PlanRequest.model_validate(json.loads(text))


@pytest.mark.parametrize("seed", [1, 2])
def test_bytes_and_python_objects_validate_to_the_same_request(seed: int) -> None:
    accepted = refused = 0
    for text in _random_bodies(400, seed):
        try:
            expected = _python_way(text)
        except ValidationError:
            expected = None
        try:
            got = PlanRequest.model_validate_json(text.encode())
        except ValidationError:
            got = None
        if expected is None:
            assert got is None, f"the short way accepts what FastAPI refuses: {text}"
            refused += 1
            continue
        # a refusal by the short way goes to FastAPI's way: only the accepted ones must agree
        if got is not None:
            assert got.model_dump() == expected.model_dump(), text
            assert got.model_fields_set == expected.model_fields_set, text
            for a, b in zip(got.tasks, expected.tasks, strict=True):
                assert a.model_fields_set == b.model_fields_set, text
                assert repr(a.payload_kg) == repr(b.payload_kg)  # the same float, bit for bit
            accepted += 1
    assert accepted > 50 and refused > 50  # both kinds were tried


def test_strange_json_is_refused_by_both_ways() -> None:
    strange = [
        '{"tasks": [{"id": "a", "payload_kg": NaN, "distance_m": 100}]}',
        '{"tasks": [{"id": "a", "payload_kg": 0.1, "distance_m": Infinity}]}',
        *['{"tasks": []}', "[]", "{}", "null", '"tasks"', '{"tasks": [1]} x', ""],
    ]
    for text in strange:
        with pytest.raises((ValidationError, ValueError)):
            _python_way(text)
        with pytest.raises(ValidationError):
            PlanRequest.model_validate_json(text.encode())


def test_only_application_json_takes_the_short_way() -> None:
    assert is_json_content_type("application/json")
    assert is_json_content_type("Application/JSON; charset=utf-8")
    for other in (None, "", "text/plain", "application/vnd.socplan+json", "application/jsonx"):
        assert not is_json_content_type(other)


def _without_id(document: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in document.items() if k != "plan_id"}


@pytest.mark.parametrize("soc", [1.0, 0.47, 0.2])
def test_the_plan_is_the_same_either_way(client: TestClient, soc: float) -> None:
    body = json.dumps({"tasks": TABLE_IX_TASKS, "initial_soc": soc, "policy": "hlf"})
    short = client.post("/v1/plans", content=body, headers=JSON)
    fastapi = client.post("/v1/plans", content=body, headers=FASTAPI_WAY)
    assert short.status_code == fastapi.status_code == 201
    assert _without_id(short.json()) == _without_id(fastapi.json())
    assert short.headers["location"] == f"/v1/plans/{short.json()['plan_id']}"
    stored = client.get(short.headers["location"])
    assert stored.content == short.content  # stored byte for byte as answered


@pytest.mark.parametrize(
    "body",
    [
        '{"tasks": [{"id": "a", "payload_kg": 0.1}]}',  # neither distance nor destination
        '{"tasks": [{"id": "a", "payload_kg": 9, "distance_m": 100}]}',  # outside the table
        '{"tasks": [{"id": "a", "payload_kg": 0.1, "distance_m": 100}], "initial_soc": 2}',
        '{"tasks": [{"id": "a", "payload_kg": 0.1, "distance_m": 100},'
        ' {"id": "a", "payload_kg": 0.2, "distance_m": 200}]}',  # duplicate id (the route)
        '{"tasks": [{"id": "a", "payload_kg": 0.1, "distance_m": 100}], "colour": 1}',
        '{"tasks": [{"id": "a", "payload_kg": 0.1, "distance_m": 100}',  # cut short
        "",
    ],
)
def test_a_refused_body_is_answered_as_fastapi_answers_it(client: TestClient, body: str) -> None:
    short = client.post("/v1/plans", content=body, headers=JSON)
    fastapi = client.post("/v1/plans", content=body, headers=FASTAPI_WAY)
    assert short.status_code == 422
    assert short.json() == fastapi.json()
    detail = short.json()["detail"]
    assert detail and all(item["field"] and item["reason"] for item in detail)


def test_json_body_route_answers_every_refusal_with_the_field(client: TestClient) -> None:
    r = client.post(
        "/v1/plans", content='{"tasks": [{"id": "a", "payload_kg": 0.1, "distance_m": 0}]}',
        headers=JSON,
    )  # fmt: skip
    assert r.status_code == 422
    (item,) = r.json()["detail"]
    assert item["field"] == "tasks[0].distance_m"
    assert "greater than 0" in item["reason"]
    r = client.post(
        "/v1/plans", content='{"tasks": [{"id": "a", "payload_kg": 0.5, "distance_m": 100}]}',
        headers=JSON,
    )  # fmt: skip
    assert r.status_code == 422
    (item,) = r.json()["detail"]
    assert item["field"] == "tasks[0].payload_kg" and item["type"] == "out_of_table"


def test_the_token_is_checked_before_the_body_is_read(tmp_path: Path, api_table: Any) -> None:
    settings = Settings(data_dir=tmp_path, token=TOKEN, database_url=None, plans_need_token=True)
    with TestClient(create_app(settings, table=api_table)) as c:
        body = json.dumps({"tasks": TABLE_IX_TASKS})
        for content in (body, "not json"):
            r = c.post("/v1/plans", content=content, headers=JSON)
            assert r.status_code == 401, r.text
        r = c.post("/v1/plans", content=body, headers={**JSON, "Authorization": f"Bearer {TOKEN}"})
        assert r.status_code == 201


def test_on_ready_runs_once_before_the_first_request(tmp_path: Path, api_table: Any) -> None:
    calls: list[int] = []
    settings = Settings(data_dir=tmp_path, token=TOKEN, database_url=None)
    app = create_app(settings, table=api_table, on_ready=lambda: calls.append(1))
    assert calls == []
    with TestClient(app) as c:
        assert calls == [1]
        assert c.get("/v1/health").status_code == 200
    assert calls == [1]


FREEZE_CHECK = """
import gc, weakref
from api.server import freeze_heap

class Node:
    pass

kept = Node()
garbage = Node()
garbage.self = garbage  # a cycle: only the collector frees it
dead = weakref.ref(garbage)
del garbage
gc.disable()  # no automatic collection: freeze_heap's own collect must free it
before = gc.get_freeze_count()
freeze_heap()
assert dead() is None, "freeze_heap froze garbage instead of collecting it"
assert gc.get_freeze_count() > before + 1000, gc.get_freeze_count()
assert not any(o is kept for o in gc.get_objects()), "a start-up object is still tracked"
young = [Node() for _ in range(10)]
assert sum(1 for o in gc.get_objects() if type(o) is Node) == 10  # only what came after
print("ok", gc.get_freeze_count())
"""


def test_freeze_heap_collects_then_freezes_what_is_alive() -> None:
    out = subprocess.run(
        [sys.executable, "-c", FREEZE_CHECK],
        cwd=ROOT,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ok ")
