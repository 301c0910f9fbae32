"""The answer of ``POST /v1/plans`` made from encoded bytes (api/routes/plans.py).

A plan computed in a worker comes back encoded, and the answer is spliced from those bytes
(``answer_json``): it must be byte for byte what encoding the whole document would give, and
the same whether the plan was computed in a worker, from the request's bytes or from a pickle
of its model, or on the event loop.
"""

from __future__ import annotations

from typing import Any

import orjson
import pytest
from fastapi.testclient import TestClient

from api.app import create_app
from api.plan_compute import plan_job
from api.routes.plans import answer_json
from api.schemas import PlanRequest
from api.taskfile import plan_document
from api.vehicle_model import no_vehicle_safety
from planner.schedule.subset_memo import clear_memo
from tests.api.conftest import TABLE_IX_TASKS

JSON = {"headers": {"content-type": "application/json"}}
ANNOTATIONS = {"vehicle_id": None, "soc_source": {"source": "request"}, "planned_with": {"a": 1}}


def _request(policy: str, soc: float, n: int = 6) -> dict[str, Any]:
    tasks = [{**t, "id": f"{t['id']}-{i}"} for i in range(2) for t in TABLE_IX_TASKS][:n]
    return {"tasks": tasks, "initial_soc": soc, "policy": policy, "reserve_soc": 0.1}


@pytest.mark.parametrize(
    ("policy", "soc", "n"), [("hlf", 1.0, 6), ("hlf", 0.47, 6), ("optimal", 0.6, 8)]
)
def test_the_spliced_answer_is_the_encoded_document(
    api_table: Any, policy: str, soc: float, n: int
) -> None:
    body = PlanRequest.model_validate(_request(policy, soc, n))
    doc = plan_document(body, api_table, no_vehicle_safety(), soc)
    # the planner's document has none of the keys the answer adds (a clash would repeat a key)
    assert not {"plan_id", *ANNOTATIONS} & set(doc)
    got = answer_json("0123abcd", orjson.dumps(doc), ANNOTATIONS)
    assert got == orjson.dumps({"plan_id": "0123abcd", **doc, **ANNOTATIONS})
    # the edge cases of the splice: an empty document, no annotations
    assert answer_json("x", b"{}", {}) == orjson.dumps({"plan_id": "x"})
    assert answer_json("x", b'{"a":1}', {}) == b'{"plan_id":"x","a":1}'


def test_a_worker_given_the_bytes_answers_what_it_answers_given_the_model(
    api_table: Any,
) -> None:
    from api.worker_process import LOCAL_JOB

    raw = orjson.dumps(_request("optimal", 0.55, 8))
    body = PlanRequest.model_validate_json(raw)
    token = LOCAL_JOB.set({"table": api_table, "settings": None, "tables": {}})
    try:
        from_bytes, _ = plan_job((raw, no_vehicle_safety(), 0.55, None, False))
        from_model, _ = plan_job((body, no_vehicle_safety(), 0.55, None, False))
    finally:
        LOCAL_JOB.reset(token)
    assert from_bytes == from_model
    assert orjson.loads(from_bytes) == plan_document(body, api_table, no_vehicle_safety(), 0.55)


def _answers(client: TestClient, requests: list[dict[str, Any]], **kw: Any) -> list[Any]:
    out = []
    for req in requests:
        r = client.post("/v1/plans", content=orjson.dumps(req), **kw)
        assert r.status_code == 201, r.text
        doc = r.json()
        assert r.headers["location"] == f"/v1/plans/{doc['plan_id']}"
        assert client.get(r.headers["location"]).json() == doc  # stored as answered
        out.append({k: v for k, v in doc.items() if k != "plan_id"})
    return out


def test_pooled_and_inline_plans_answer_the_same(api_settings: Any, api_table: Any) -> None:
    clear_memo()  # no DP of these tasks held in this (the service's) process: all four pooled
    requests = [_request("optimal", 0.6, 8), _request("hlf", 0.47, 12)]
    # application/*+json takes FastAPI's way (api/json_body_route.py): the worker is then
    # handed a pickle of the model instead of the bytes
    other_type = {"headers": {"content-type": "application/x-plan+json"}}
    pooled = api_settings.with_updates(work_pool_size=1)
    with TestClient(create_app(pooled, table=api_table)) as client:
        from_bytes = _answers(client, requests, **JSON)
        from_model = _answers(client, requests, **other_type)
        assert client.app.state.work_pool.stats["done"] == 4  # type: ignore[attr-defined]
    inline = api_settings.with_updates(work_pool_size=0)
    with TestClient(create_app(inline, table=api_table)) as client:
        in_process = _answers(client, requests, **JSON)
    assert from_bytes == from_model == in_process


def test_an_exact_plan_moves_to_the_event_loop_once_a_worker_hands_its_dps(
    api_settings: Any, api_table: Any
) -> None:
    # api/plan_compute.py: the service plans an exact policy itself only from DPs it holds; a
    # worker that answered from its memo alone hands them back. Counted by the pool's jobs.
    clear_memo()
    twelve = _request("optimal", 0.6, 12)
    pooled = api_settings.with_updates(work_pool_size=1)
    with TestClient(create_app(pooled, table=api_table)) as client:
        stats = client.app.state.work_pool.stats  # type: ignore[attr-defined]
        answers, jobs = [], []
        for _ in range(4):
            answers += _answers(client, [twelve], **JSON)
            jobs.append(stats["done"])
        # 1: computed in the worker; 2: answered from its memo, DPs handed; 3, 4: event loop
        assert jobs == [1, 2, 2, 2]
        assert answers[1:] == answers[:1] * 3
        # a re-plan from a SOC not planned before needs its own DP: in the pool again, and the
        # worker computed part of a DP, so it hands nothing (the next one is pooled too)
        replan = {**twelve, "initial_soc": 0.58}
        first, again = _answers(client, [replan, replan], **JSON)
        assert stats["done"] == 4 and first == again
        # a worst-order plan shares nothing with the optimal one's DPs: pooled
        _answers(client, [{**twelve, "policy": "worst"}], **JSON)
        assert stats["done"] == 5
    # the same requests planned in the service's process from nothing (no pool): the same plans
    clear_memo()
    inline = api_settings.with_updates(work_pool_size=0)
    with TestClient(create_app(inline, table=api_table)) as client:
        assert _answers(client, [twelve, replan], **JSON) == [answers[0], first]
