"""``/v1/plans``: plan a set of deliveries, read stored plans.

``POST /v1/plans`` validates the request (422 naming the field), checks every task against the
table's grid, calls :func:`planner.schedule.plan`, stores the request and the plan document
(:meth:`planner.schedule.Plan.to_dict` with a ``plan_id`` added), and answers 201 with it once
it is committed.
"""

from __future__ import annotations

import uuid
from typing import Any

from fastapi import APIRouter, Query
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool

from api.deps import GuardedRoute, StoreDep, TableDep
from api.errors import FieldError, NotFoundError
from api.schemas import MAX_EXACT_POLICY_TASKS, PlanList, PlanOut, PlanRequest, TaskIn
from planner.mission import geodesic_distance_m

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


def _axis_range(values: Any) -> tuple[float, float]:
    seq = [float(v) for v in values]
    return min(seq), max(seq)


def check_in_table(
    table: Any,
    prefix: tuple[str | int, ...],
    payload_kg: float,
    distance_m: float,
    distance_field: str = "distance_m",
) -> None:
    """Raise :class:`FieldError` when a task's payload or distance is outside the table grid."""
    p_lo, p_hi = _axis_range(table.axes.payload_kg)
    d_lo, d_hi = _axis_range(table.axes.distance_m)
    if not p_lo <= payload_kg <= p_hi:
        raise FieldError(
            (*prefix, "payload_kg"),
            f"{payload_kg:g} kg is outside the table ({p_lo:g}–{p_hi:g} kg)",
            type_="out_of_table",
        )
    if not d_lo <= distance_m <= d_hi:
        raise FieldError(
            (*prefix, distance_field),
            f"{distance_m:.1f} m is outside the table ({d_lo:g}–{d_hi:g} m)",
            type_="out_of_table",
        )


def planner_tasks(body: PlanRequest, table: Any) -> list[Any]:
    """Request tasks → :class:`planner.schedule.Task`, checked against the table.

    Raises
    ------
    FieldError
        Duplicate id, a destination without ``base``, payload or distance outside the table.
    """
    from planner.schedule import Task

    if body.policy in ("optimal", "worst") and len(body.tasks) > MAX_EXACT_POLICY_TASKS:
        raise FieldError(
            ("body", "tasks"),
            f"policy {body.policy!r} takes at most {MAX_EXACT_POLICY_TASKS} tasks per request "
            f"(its exact search grows as 2^n), got {len(body.tasks)}; use 'hlf' or split the set",
            type_="too_long",
        )
    seen: dict[str, int] = {}
    tasks = []
    for i, task in enumerate(body.tasks):
        if task.id in seen:
            raise FieldError(
                ("body", "tasks", i, "id"), f"task id {task.id!r} is also task {seen[task.id]}"
            )
        seen[task.id] = i
        tasks.append(_planner_task(body, table, i, task, Task))
    return tasks


def planner_tasks_from_request(
    request: dict[str, Any], table: Any
) -> tuple[list[Any], PlanRequest]:
    """A stored plan request → its planner tasks and the validated request."""
    body = PlanRequest.model_validate(request)
    return planner_tasks(body, table), body


def _planner_task(body: PlanRequest, table: Any, i: int, task: TaskIn, task_cls: Any) -> Any:
    destination = None
    field = "distance_m"
    distance_m = task.distance_m
    if task.destination is not None:
        if body.base is None:
            raise FieldError(("body", "base"), "required when a task gives a destination")
        destination = task.destination.as_tuple()
        geo_m = geodesic_distance_m(body.base.as_tuple(), destination)
        if distance_m is not None and abs(geo_m - distance_m) > max(5.0, 0.02 * distance_m):
            raise FieldError(
                ("body", "tasks", i, "distance_m"),
                f"{distance_m:g} m disagrees with the destination, {geo_m:.1f} m from the base",
            )
        if distance_m is None:
            distance_m, field = geo_m, "destination"
    assert distance_m is not None  # TaskIn guarantees distance_m or destination
    check_in_table(table, ("body", "tasks", i), task.payload_kg, distance_m, field)
    return task_cls(
        id=task.id,
        payload_kg=task.payload_kg,
        distance_m=distance_m,
        bearing_deg=0.0 if task.bearing_deg is None else task.bearing_deg,
        destination=destination,
        dwell_s=task.dwell_s,
    )


#: Plans of at most this many tasks with a cheap policy are computed on the event loop (measured
#: on the default table: 6 tasks ≈ 0.5 ms including sorties); bigger ones in the thread pool so
#: that a long plan never stalls the other requests.
INLINE_MAX_TASKS = 6


def new_id() -> str:
    """A new random id (32 hex digits)."""
    return uuid.uuid4().hex


@router.post(
    "/plans",
    status_code=201,
    response_model=PlanOut,
    summary="Plan deliveries: order, speeds, SOC per task, go/no-go",
    openapi_extra={"requestBody": {"content": {"application/json": {"example": TABLE_IX_REQUEST}}}},
)
async def create_plan(body: PlanRequest, table: TableDep, store: StoreDep) -> Any:
    """Order the tasks by ``policy``, pick each task's energy-best speed from the table, chain
    the SOC from ``initial_soc``, and decide GO/NO-GO per task against ``reserve_soc``. The
    classic (linear, ideal-battery) model's figures are given beside the battery-aware ones."""
    if body.policy in ("hlf", "given") and len(body.tasks) <= INLINE_MAX_TASKS:
        # About a millisecond of CPU: cheaper on the event loop than a thread-pool round trip.
        return _create_plan(body, table, store)
    return await run_in_threadpool(_create_plan, body, table, store)


def _create_plan(body: PlanRequest, table: Any, store: Any) -> JSONResponse:
    from planner.schedule import plan

    tasks = planner_tasks(body, table)
    result = plan(
        tasks,
        table,
        policy=body.policy,
        initial_soc=body.initial_soc,
        reserve_soc=body.reserve_soc,
    )
    plan_id = new_id()
    document = {"plan_id": plan_id, **result.to_dict()}
    store.add_plan(plan_id, body.model_dump(mode="json"), document)
    # The planner's document is JSON-safe already: answer it as is (no second validation).
    return JSONResponse(document, status_code=201, headers={"Location": f"/v1/plans/{plan_id}"})


@router.get("/plans", response_model=PlanList, summary="Stored plans, newest first")
def list_plans(
    store: StoreDep,
    limit: int = Query(default=50, ge=1, le=1000),
    offset: int = Query(default=0, ge=0, le=10**9),
) -> Any:
    records, total = store.list_plans(limit=limit, offset=offset)
    return {"data": [r.document for r in records], "count": total}


@router.get(
    "/plans/{plan_id}",
    response_model=PlanOut,
    summary="One stored plan",
    responses={404: {"description": "No such plan"}},
)
def get_plan(plan_id: str, store: StoreDep) -> Any:
    record = store.get_plan(plan_id)
    if record is None:
        raise NotFoundError("plan", plan_id)
    return record.document
