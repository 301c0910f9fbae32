"""Where the plan of ``POST /v1/plans`` is computed: on the event loop, or in the work pool.

- ``hlf`` and ``given`` plans of at most :data:`INLINE_MAX_TASKS` tasks: on the event loop
  (about a millisecond of CPU including sorties, less than a round trip to a worker).
- ``optimal`` and ``worst`` plans (at most 12 tasks: ``api.schemas.MAX_EXACT_POLICY_TASKS``):
  on the event loop when every subset DP the plan reads is held complete in the service's own
  process (:func:`planner.schedule.subset_memo.remembered_only`: the plan then costs what
  reading the DPs and chaining the rows cost, a few tenths of a millisecond for 12 tasks); else
  in the work pool. A DP to compute costs tens of milliseconds (a plan of 12 tasks never seen
  64–81 ms, measured in docs/scaling.md), which must never stall the other requests.
- Everything else in the work pool (:mod:`api.workers`).

How the service comes to hold an exact plan's DPs: the DPs live in the memo of the worker that
computed them (:mod:`planner.schedule.subset_memo`). When the service's own attempt found a DP
missing it asks the worker for them (``wanted``); a worker that answered the plan from its memo
alone, computing no part of any DP, hands back every DP the plan read (pickled arrays, about
0.46 MB per DP of 12 tasks), and the service installs them when its table is the worker's (the same
``content_hash``). From then on the same request is answered on the event loop, with the same
numbers: a DP is a pure function of the table, the tasks and the start SOC. A re-plan from a SOC
not planned before needs a DP from that SOC: its worker computes one, hands nothing back, and the
re-plan stays in the pool. A vehicle with a learned consumption multiplier plans on a corrected
cost model whose DPs are not remembered: in the pool, as before.
"""

from __future__ import annotations

from typing import Any

import orjson

from api.json_body_route import BODY_JSON_KEY
from api.schemas import PlanRequest
from api.taskfile import plan_document
from api.workers import compute, worker_table

__all__ = ["INLINE_MAX_TASKS", "plan_encoded", "plan_job"]

#: Plans of at most this many tasks with a cheap policy are computed on the event loop (measured
#: on the default table: 6 tasks ≈ 0.5 ms including sorties, less than a round trip to a worker
#: process); bigger ones and the exact orders in the work pool (api.workers), so that a long
#: plan never stalls the other requests.
INLINE_MAX_TASKS = 6
_EXACT = ("optimal", "worst")


async def plan_encoded(body: PlanRequest, ctx: Any, request: Any) -> bytes:
    """The encoded plan document of a validated request, computed where the module docstring
    says (``ctx``: :func:`api.vehicle_model.decision_context`)."""
    n = len(body.tasks)
    if body.policy in ("hlf", "given") and n <= INLINE_MAX_TASKS:
        return orjson.dumps(plan_document(body, ctx.table, ctx.safety, ctx.soc))
    state = request.app.state
    exact = body.policy in _EXACT
    if exact:
        from planner.schedule.subset_memo import NotRemembered, remembered_only

        try:
            with remembered_only():
                return orjson.dumps(plan_document(body, ctx.table, ctx.safety, ctx.soc))
        except NotRemembered:
            pass  # a DP to compute: in the pool
    # The worker gets the request's bytes when the body was validated from them (its own
    # validation of them is cheaper than a pickle of the model each way) and answers the
    # encoded document (cheaper than a pickle of it and an encoding here).
    sent = request.scope.get(BODY_JSON_KEY, body)
    wanted = exact and getattr(state, "work_pool", None) is not None
    payload = (sent, ctx.safety, ctx.soc, ctx.table_path, wanted)
    encoded, handed = await compute(state, plan_job, payload)
    if handed is not None:
        _install(ctx.table, *handed)
    return bytes(encoded)


def _install(table: Any, content_hash: str, dps: list[Any]) -> None:
    """Remember the DPs a worker handed back, if they were computed on this very table."""
    from planner.schedule import as_cost_model
    from planner.schedule.subset_memo import install

    cost = as_cost_model(table)
    if cost.content_hash == content_hash:
        install(cost, dps)


def plan_job(
    payload: tuple[PlanRequest | bytes, Any, float, str | None, bool],
) -> tuple[bytes, tuple[str, list[Any]] | None]:
    """The encoded plan document of a request (runs in a worker: :func:`worker_table`, or the
    vehicle's own table from its cached file), and, when ``wanted`` and the plan computed no
    part of any subset DP, the DPs it read with its table model's ``content_hash`` (module
    docstring); else None. The request is its validated model, or the JSON bytes it was
    validated from (:data:`~api.json_body_route.BODY_JSON_KEY`)."""
    from api.vehicle_model import table_at

    sent, safety, soc, table_path, wanted = payload
    body = PlanRequest.model_validate_json(sent) if isinstance(sent, bytes) else sent
    table = worker_table() if table_path is None else table_at(table_path)
    if not wanted:
        return orjson.dumps(plan_document(body, table, safety, soc)), None
    from planner.schedule import as_cost_model
    from planner.schedule.subset_memo import recording

    with recording() as reads:
        encoded = orjson.dumps(plan_document(body, table, safety, soc))
    handed = reads.handed()
    return encoded, (as_cost_model(table).content_hash, handed) if handed else None
