"""``POST /v1/go-no-go``: may one delivery start at this SOC?"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from api.deps import GuardedRoute, TableDep
from api.routes.plans import check_in_table
from api.schemas import GoNoGoOut, GoNoGoRequest

router = APIRouter(tags=["go-no-go"], route_class=GuardedRoute)


@router.post(
    "/go-no-go",
    response_model=GoNoGoOut,
    summary="Decide whether one delivery may start",
    openapi_extra={
        "requestBody": {
            "content": {
                "application/json": {
                    "example": {
                        "payload_kg": 0.2,
                        "distance_m": 900,
                        "soc": 0.3,
                        "reserve_soc": 0.1,
                    }
                }
            }
        }
    },
)
def go_no_go(body: GoNoGoRequest, table: TableDep) -> Any:
    """GO when the battery-aware model predicts the task ends at or above ``reserve_soc``
    without reaching cut-off; the answer gives the predicted end SOC, the margin over the
    reserve, the best speed, and what the classic (ideal-battery) model would have said."""
    from planner.schedule import go_no_go as decide

    check_in_table(table, ("body",), body.payload_kg, body.distance_m)
    d = decide(table, body.payload_kg, body.distance_m, body.soc, reserve_soc=body.reserve_soc)
    return {
        "decision": d.decision,
        "go": d.go,
        "reason": d.reason,
        "soc": body.soc,
        "soc_end": d.soc_end,
        "delta_soc": d.delta_soc,
        "margin_soc": d.margin_soc,
        "speed_mps": d.speed_mps,
        "hits_cutoff": d.hits_cutoff,
        "reserve_soc": d.reserve_soc,
        "classic": classic_answer(table, body),
    }


def classic_answer(table: Any, body: GoNoGoRequest) -> dict[str, Any]:
    """What the classic (linear, ideal-battery) model says for the same task.

    Its ΔSOC is ∫P dt / (η E_nominal), which does not depend on the start SOC, so the table is
    queried at the start SOC clamped into its SOC axis and the drop is taken from ``soc``.
    """
    socs = [float(x) for x in table.axes.soc]
    soc_q = min(max(body.soc, min(socs)), max(socs))
    choice = table.best_speed(body.payload_kg, body.distance_m, soc_q, classic=True)
    delta = float(choice.delta_soc)
    soc_end = body.soc - delta
    margin = soc_end - body.reserve_soc
    return {
        "decision": "GO" if margin >= 0.0 else "NO-GO",
        "speed_mps": float(choice.speed_mps),
        "delta_soc": delta,
        "soc_end": soc_end,
        "margin_soc": margin,
    }
