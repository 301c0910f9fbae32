"""``GET /v1/health``: is the service up, with its table and database?"""

from __future__ import annotations

from fastapi import APIRouter, Request

import planner
from api.deps import FleetDep, GuardedRoute, StoreDep
from api.schemas import Health

router = APIRouter(tags=["health"], route_class=GuardedRoute)


@router.get("/health", response_model=Health, summary="Service status")
async def health(request: Request, store: StoreDep, fleet: FleetDep) -> Health:
    """``ok`` when the table is loaded and the database answers, else ``degraded``.

    ``async``: two trivial queries on the local database cost less than a thread hop."""
    try:
        db_ok = store.ping()
    except Exception:  # the database is down: report it, do not fail the probe
        db_ok = False
    table = request.app.state.table
    table_hash = getattr(table, "content_hash", None)
    return Health(
        status="ok" if db_ok and table is not None else "degraded",
        version=planner.__version__,
        table_hash=table_hash,
        database="ok" if db_ok else "error",
        vehicles=len(fleet.vehicle_ids()),
        executions_running=fleet.running_count(),
    )
