"""``/v1/plans``: plan a set of deliveries, read stored plans.

``POST /v1/plans`` validates the request (422 naming the field), checks every task against the
table's grid, calls :func:`planner.schedule.plan` with the executor's decision rule
(:mod:`planner.safety`: ``soc_end − k·σ ≥ reserve``, the validity envelope, a latched battery
anomaly; with ``vehicle_id`` that vehicle's airframe, pack, learned multiplier and live SOC,
:func:`api.vehicle_model.decision_context`), stores the request and the plan document
(:meth:`planner.schedule.Plan.to_dict` with a ``plan_id``, ``vehicle_id``, ``soc_source`` and
``planned_with`` added), and answers 201 with it once it is committed.
"""

from __future__ import annotations

import json
import os
from typing import Any

import orjson
from fastapi import APIRouter, Query, Request
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from api.deps import GuardedRoute, OptionalTokenDep, StoreDep, TokenDep
from api.errors import ConflictError, FieldError, NotFoundError
from api.json_body_route import JsonBodyRoute
from api.plan_compute import plan_encoded
from api.plan_quota import store_plan
from api.schemas import Message, PlanList, PlanOut, PlanRequest
from api.taskfile import (  # noqa: F401  (re-exported: go_no_go, deps)
    check_in_table,
    plan_document,
    planner_tasks,
    planner_tasks_from_request,
)

router = APIRouter(tags=["plans"], route_class=GuardedRoute)

#: Example request of the docs: the paper's Table IX task set (seed paper, section VI-D).
TABLE_IX_REQUEST: dict[str, Any] = {
    "tasks": [
        {"id": "1", "payload_kg": 0.3, "distance_m": 100},
        {"id": "2", "payload_kg": 0.1, "distance_m": 200},
        {"id": "3", "payload_kg": 0.4, "distance_m": 300},
        {"id": "4", "payload_kg": 0.3, "distance_m": 400},
        {"id": "5", "payload_kg": 0.4, "distance_m": 600},
        {"id": "6", "payload_kg": 0.2, "distance_m": 900},
    ],
    "initial_soc": 1.0,
    "policy": "hlf",
    "reserve_soc": 0.1,
}


def new_id() -> str:
    """A new random id: 16 bytes of the OS's random source as 32 hex digits (what
    ``uuid.uuid4().hex`` gives but for its six fixed version bits, at a quarter of the cost)."""
    return os.urandom(16).hex()


async def create_plan(body: PlanRequest, request: Request) -> Response:
    """Order the tasks by ``policy``, pick each task's energy-best speed from the table, chain
    the SOC from ``initial_soc``, and decide GO/NO-GO per task on the executor's rule: GO only
    if ``soc_end − k·σ ≥ reserve_soc``, inside the models' validity envelope, and no battery
    anomaly is latched (docs/safety.md). With ``vehicle_id``: that vehicle's airframe, pack,
    learned consumption multiplier and latched anomaly, and without ``initial_soc`` its live
    SOC estimate and σ. The classic (linear, ideal-battery) model's figures are given beside
    the battery-aware ones."""
    from api.vehicle_model import decision_context, needs_build

    # Off app.state, not by dependencies: FastAPI's dependency solving cost more than the
    # three attribute reads (the hot route of the service; issue 17).
    state = request.app.state
    table, store, fleet = state.table, state.store, state.fleet

    soc_given = body.initial_soc
    if body.vehicle_id is not None and "initial_soc" not in body.model_fields_set:
        soc_given = None  # the vehicle's live estimate and its σ
    if needs_build(fleet, body.vehicle_id):  # the vehicle's table: seconds, off the loop
        ctx = await run_in_threadpool(decision_context, fleet, table, body.vehicle_id, soc_given)
    else:
        ctx = decision_context(fleet, table, body.vehicle_id, soc_given)
    if ctx.soc is None:
        raise FieldError(
            ("body", "initial_soc"),
            f"vehicle {body.vehicle_id!r} has no SOC estimate yet (no battery sample at rest): "
            "give initial_soc",
        )
    # On the event loop, or in the work pool (api.plan_compute says which and why).
    encoded = await plan_encoded(body, ctx, request)
    # Stored on the event loop either way (about a millisecond: the committed insert); a
    # thread-pool round trip cost more CPU than it kept off the loop.
    return _store_plan(body, ctx, encoded, store, request)


# The body is validated from its bytes when it is valid JSON (api.json_body_route); any other
# body goes through FastAPI's own handler, which names the field and the reason.
router.add_api_route(
    "/plans",
    create_plan,
    methods=["POST"],
    status_code=201,
    response_model=PlanOut,
    summary="Plan deliveries: order, speeds, SOC per task, go/no-go",
    dependencies=[OptionalTokenDep],
    responses={404: {"description": "No such vehicle", "model": Message}},
    openapi_extra={"requestBody": {"content": {"application/json": {"example": TABLE_IX_REQUEST}}}},
    route_class_override=JsonBodyRoute,
)


def answer_json(plan_id: str, document: bytes, annotations: dict[str, Any]) -> bytes:
    """The answer of ``POST /v1/plans``: ``orjson.dumps({"plan_id": plan_id, **doc,
    **annotations})`` for the document ``doc`` whose encoding is ``document``, made from the
    bytes (the document is never decoded). ``doc`` has none of the other keys
    (:meth:`planner.schedule.Plan.to_dict`; tests/api/test_api_plan_answer.py)."""
    head = b'{"plan_id":' + orjson.dumps(plan_id)
    tail = orjson.dumps(annotations)
    body = document[1:-1]
    if body:
        head += b"," + body
    if tail != b"{}":
        head += b"," + tail[1:-1]
    return head + b"}"


def _store_plan(
    body: PlanRequest, ctx: Any, document: bytes, store: Any, request: Request
) -> Response:
    plan_id = new_id()
    encoded = answer_json(plan_id, document, ctx.annotations())
    # Within the retention settings (api/plan_quota.py): 507/429 naming the limit.
    store_plan(store, plan_id, body.model_dump(mode="json"), encoded, request)
    # The planner's document is JSON-safe already: answer it as is (no second validation),
    # encoded by orjson (a 6.7 kB Table IX document: 14 µs against 250 µs for json.dumps).
    return Response(
        encoded,
        status_code=201,
        media_type="application/json",
        headers={"Location": f"/v1/plans/{plan_id}"},
    )


#: Most bytes of plan documents in one page of ``GET /v1/plans`` (assumption: 4 MB answers
#: in well under a second on loopback; the issue measured 57 MB taking 4.5 s).
MAX_PAGE_BYTES = 4_000_000


@router.get(
    "/plans",
    response_model=PlanList,
    response_model_exclude_unset=True,  # the stored documents as they are
    summary="Stored plans, newest first",
)
def list_plans(
    store: StoreDep,
    limit: int = Query(default=50, ge=1, le=1000),
    offset: int = Query(default=0, ge=0, le=10**9),
) -> Any:
    records, total = store.list_plans(limit=limit, offset=offset)
    # A byte cap on the page: stored plans can be large (a 64-task plan with sorties is tens
    # of kB), so a page stops early rather than answer tens of MB; next_offset says where on.
    data, size = [], 0
    for r in records:
        size += len(json.dumps(r.document, separators=(",", ":")))
        if data and size > MAX_PAGE_BYTES:
            break
        data.append(r.document)
    more = offset + len(data) < total
    return {"data": data, "count": total, "next_offset": offset + len(data) if more else None}


@router.get(
    "/plans/{plan_id}",
    response_model=PlanOut,
    response_model_exclude_unset=True,  # byte for byte the answer of the POST
    summary="One stored plan",
    responses={404: {"description": "No such plan"}},
)
def get_plan(plan_id: str, store: StoreDep) -> Any:
    record = store.get_plan(plan_id)
    if record is None:
        raise NotFoundError("plan", plan_id)
    return record.document


@router.delete(
    "/plans/{plan_id}",
    status_code=204,
    dependencies=[TokenDep],
    summary="Delete a stored plan that no execution refers to",
    responses={
        401: {"description": "Missing or wrong token", "model": Message},
        404: {"description": "No such plan", "model": Message},
        409: {"description": "Executions refer to the plan", "model": Message},
    },
)
def delete_plan(plan_id: str, store: StoreDep) -> Response:
    """Delete the plan. An executed plan stays (409): its executions' record refers to it."""
    used = store.delete_plan(plan_id)
    if used is None:
        raise NotFoundError("plan", plan_id)
    if used:
        raise ConflictError(
            f"plan {plan_id!r} has {used} execution(s) whose record refers to it; it stays"
        )
    return Response(status_code=204)
