"""``GET /v1/health``: is the service up, with its table and database?"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request, Response

import planner
from api.deps import GuardedRoute
from api.schemas import Health

router = APIRouter(tags=["health"], route_class=GuardedRoute)


@router.get(
    "/health",
    response_model=Health,
    summary="Service status",
    responses={
        503: {"description": "Degraded: the store cannot record (file deleted, corrupt, ...)"},
        507: {"description": "Degraded: the disk is full"},
    },
)
async def health(request: Request) -> Any:
    """``ok`` (200) when the table is loaded and the database answers and can record; else
    ``degraded``, with 503 (507 for a full disk) when the store cannot record, so that a
    probe sees it. The periodic integrity check runs in the store's background thread; here
    only the cheap checks run (a query, the file is still the one opened).

    ``async``: one count on the local database costs less than a thread hop. The count of
    registered vehicles is the database probe as well (an answer is a working database).
    The store and fleet are read off ``app.state`` and the answer is encoded here, not by
    FastAPI's dependency and response machinery (a third of the route's CPU)."""
    store, fleet = request.app.state.store, request.app.state.fleet
    try:
        vehicles, db_ok = store.vehicle_count(), True
    except Exception:  # the database is down: report it, do not fail the probe
        vehicles, db_ok = 0, False
    file_fault = store.file_fault()
    if file_fault is not None and store.fault != file_fault:
        store.fault, store.fault_full = file_fault, False
    fault = store.fault
    table = request.app.state.table
    table_hash = getattr(table, "content_hash", None)
    doc = Health(
        status="ok" if db_ok and fault is None and table is not None else "degraded",
        version=planner.__version__,
        table_hash=table_hash,
        database="ok" if db_ok and fault is None else "error",
        vehicles=vehicles,
        executions_running=fleet.running_count(),
        database_writable=fault is None and db_ok,
        database_detail=fault if fault is not None else (None if db_ok else "no answer"),
    )
    status = 200 if doc.status == "ok" else 507 if store.fault_full else 503
    return Response(doc.model_dump_json(), status_code=status, media_type="application/json")
