"""Storing a plan under the retention settings: who the client is, the plan's size, the 4xx.

``plans_max_kept``, ``plans_max_age_s`` and ``plans_max_bytes_per_client`` (see
:mod:`api.store_retention` for what is removed first). The client is ``token`` for a request
carrying the service token, else its address; the size is the JSON of the stored request and
plan document. A plan that does not fit is answered **507** (the store's count is full of
executed plans) or **429** (this client's bytes are), the detail naming the setting.
"""

from __future__ import annotations

from typing import Any

import orjson
from fastapi import HTTPException, Request

from api.deps import has_token
from api.store_retention import PlanLimits, PlanQuotaExceeded


def client_of(request: Request) -> str:
    """``token`` for the token holder, else the client's address."""
    if has_token(request):
        return "token"
    return (request.client.host if request.client else "") or "unknown"


def limits_of(settings: Any) -> PlanLimits:
    return PlanLimits(
        max_kept=settings.plans_max_kept,
        max_age_s=settings.plans_max_age_s,
        client_max_bytes=settings.plans_max_bytes_per_client,
    )


def store_plan(
    store: Any,
    plan_id: str,
    request_doc: dict[str, Any],
    document_json: bytes,
    request: Request,
) -> None:
    """Store the plan within the limits, or raise the 507/429 ``HTTPException``.

    ``document_json`` is the encoded answer (the caller has it already): stored as it is,
    beside the request document encoded here, and their lengths are the plan's size."""
    request_json = orjson.dumps(request_doc)
    try:
        store.add_plan_json(
            plan_id,
            request_json.decode(),
            document_json.decode(),
            client=client_of(request),
            size_bytes=len(document_json) + len(request_json),
            limits=limits_of(request.app.state.settings),
        )
    except PlanQuotaExceeded as exc:
        raise HTTPException(status_code=exc.status, detail=str(exc)) from None
