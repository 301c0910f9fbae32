"""The one task-file format, read by ``socplan plan`` and ``POST /v1/plans`` alike.

A task file (or request body) is either

- a JSON **list** of tasks: ``[{"id": "1", "payload_kg": 0.3, "distance_m": 100}, ...]``, or
- a JSON **object** :class:`api.schemas.PlanRequest`: ``{"tasks": [...], "initial_soc": 0.47,
  "reserve_soc": 0.1, "policy": "hlf", "base": {"lat_deg": 45.0, "lon_deg": 7.6}}``.

A task gives ``distance_m`` or a ``destination`` (then the object needs ``base``), optionally
``bearing_deg``, ``dwell_s`` and ``cruise_alt_m`` (a height other than the table's is planned
by exact simulation of that task's profile: :mod:`planner.schedule.mission_cost`).
Unknown keys, at the top or in a task, are rejected by both the
command line (exit 2, one line naming the key) and the service (422 naming the field): a
misspelled ``initial_soc`` must never plan silently from a full battery.

:func:`planner_tasks` turns the validated request into :class:`planner.schedule.Task` objects,
checked against the ΔSOC table's grid (a payload or distance outside it is a
:class:`~api.errors.FieldError`, never an extrapolation).
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from api.errors import FieldError, field_name, validation_items
from api.schemas import MAX_EXACT_POLICY_TASKS, PlanRequest, TaskIn
from planner.mission import geodesic_distance_m

__all__ = [
    "TaskFileError",
    "check_in_table",
    "plan_document",
    "plan_request_from_obj",
    "planner_tasks",
    "planner_tasks_from_request",
    "read_task_file",
]


class TaskFileError(ValueError):
    """A task file that is not valid: one line naming the field and the reason."""


def plan_request_from_obj(obj: Any) -> PlanRequest:
    """A parsed JSON document (list or object) → the validated :class:`PlanRequest`.

    Raises
    ------
    pydantic.ValidationError
        Not a list or object, an unknown key, a value out of range (the service turns this
        into a 422; :func:`read_task_file` into a one-line :class:`TaskFileError`).
    """
    return PlanRequest.model_validate(obj)


def _one_line(exc: ValidationError) -> str:
    items = validation_items(exc.errors())
    first = items[0] if items else {"field": "body", "reason": str(exc)}
    more = f" (and {len(items) - 1} more)" if len(items) > 1 else ""
    field = first["field"] if first["field"] != "body" else "file"
    return f"{field}: {first['reason']}{more}"


def read_task_file(path: Path) -> PlanRequest:
    """Read and validate a task file.

    Raises
    ------
    TaskFileError
        Not UTF-8, not JSON, or not a valid task document (the message names the field).
    FileNotFoundError
        No such file.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise TaskFileError(f"{path}: not a UTF-8 text file") from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise TaskFileError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    try:
        return plan_request_from_obj(obj)
    except ValidationError as exc:
        raise TaskFileError(f"{path}: {_one_line(exc)}") from None


def _axis_range(values: Any) -> tuple[float, float]:
    seq = [float(v) for v in values]
    return min(seq), max(seq)


#: The payload and distance ranges of the tables seen, by the identity of their axes (a
#: table's axes are immutable): (axes, payload range, distance range). Bounded: cleared past 64.
_RANGES: dict[int, tuple[Any, tuple[float, float], tuple[float, float]]] = {}


def _table_ranges(table: Any) -> tuple[tuple[float, float], tuple[float, float]]:
    axes = table.axes
    got = _RANGES.get(id(axes))
    if got is None or got[0] is not axes:
        if len(_RANGES) >= 64:
            _RANGES.clear()
        got = _RANGES[id(axes)] = (axes, _axis_range(axes.payload_kg), _axis_range(axes.distance_m))
    return got[1], got[2]


def check_in_table(
    table: Any,
    prefix: tuple[str | int, ...],
    payload_kg: float,
    distance_m: float,
    distance_field: str = "distance_m",
) -> None:
    """Raise :class:`FieldError` when a task's payload or distance is outside the table grid."""
    (p_lo, p_hi), (d_lo, d_hi) = _table_ranges(table)
    if not p_lo <= payload_kg <= p_hi:
        raise FieldError(
            (*prefix, "payload_kg"),
            f"{payload_kg:g} kg is outside the table ({p_lo:g}–{p_hi:g} kg)"
            + _calibrated_payload(table, payload_kg),
            type_="out_of_table",
        )
    if not d_lo <= distance_m <= d_hi:
        raise FieldError(
            (*prefix, distance_field),
            f"{distance_m:.1f} m is outside the table ({d_lo:g}–{d_hi:g} m)",
            type_="out_of_table",
        )


def _calibrated_payload(table: Any, payload_kg: float) -> str:
    """Why a calibrated airframe's table stops where it does (its grid ends at the payloads
    the calibration flew: no GO beyond them)."""
    model = getattr(table, "model", None)
    af = getattr(model, "airframe", None)
    validity = getattr(af, "validity", None)
    if validity is None:
        return ""
    why = validity.task_violation(af.empty_mass_kg, payload_kg, validity.speed_mps[1])
    return "" if why is None else f": {why}"


def planner_tasks(body: PlanRequest, table: Any) -> list[Any]:
    """Request tasks → :class:`planner.schedule.Task`, checked against the table.

    Raises
    ------
    FieldError
        Duplicate id, a destination without ``base``, payload or distance outside the table,
        too many tasks for an exact policy.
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


#: Planner tasks already made and checked against a table, by the identity of its axes and
#: the request task's fields (a distance-only task is a pure function of them: the same frozen
#: :class:`planner.schedule.Task`, the same range check passed). Floats are keyed by their
#: bits, so that ``-0.0`` is not ``0.0``. Bounded: a table's entries are cleared past
#: ``_KNOWN_MAX``; at most 8 tables (assumption: a service plans with its own table and a few
#: vehicles' ones).
_KNOWN: dict[int, tuple[Any, dict[tuple[Any, str, bytes], Any]]] = {}
_KNOWN_MAX = 4096
_KNOWN_TABLES = 8
_FIELDS = struct.Struct("<5d").pack
_NONE = float("nan")  # a field not given (never a valid value: pydantic refuses NaN here)


def _known(table: Any) -> dict[tuple[Any, str, bytes], Any]:
    axes = table.axes
    got = _KNOWN.get(id(axes))
    if got is None or got[0] is not axes:
        if len(_KNOWN) >= _KNOWN_TABLES:
            _KNOWN.clear()
        got = _KNOWN[id(axes)] = (axes, {})
    return got[1]


def _planner_task(body: PlanRequest, table: Any, i: int, task: TaskIn, task_cls: Any) -> Any:
    if task.destination is not None:
        return _new_planner_task(body, table, i, task, task_cls)
    known = _known(table)
    bearing, alt = task.bearing_deg, task.cruise_alt_m
    key = (
        task_cls,
        task.id,
        _FIELDS(
            task.payload_kg,
            task.distance_m,
            _NONE if bearing is None else bearing,
            task.dwell_s,
            _NONE if alt is None else alt,
        ),
    )
    made = known.get(key)
    if made is None:
        made = _new_planner_task(body, table, i, task, task_cls)
        if len(known) >= _KNOWN_MAX:
            known.clear()
        known[key] = made
    return made


def _new_planner_task(body: PlanRequest, table: Any, i: int, task: TaskIn, task_cls: Any) -> Any:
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
        cruise_alt_m=task.cruise_alt_m,
    )


def plan_document(
    body: PlanRequest, table: Any, safety: Any = None, initial_soc: float | None = None
) -> dict[str, Any]:
    """Plan a validated request: the plan document (:meth:`planner.schedule.Plan.to_dict`)
    without its ``plan_id``. The command line and ``POST /v1/plans`` both call this; the
    service passes ``safety`` (:class:`planner.safety.SafetyInputs`, the executor's rule) and
    the start SOC it decided from (default ``body.initial_soc``)."""
    from planner.schedule import plan
    from planner.schedule.mission_cost import cost_model_for

    tasks = planner_tasks(body, table)
    result = plan(
        tasks,
        cost_model_for(table, tasks),
        policy=body.policy,
        initial_soc=body.initial_soc if initial_soc is None else initial_soc,
        reserve_soc=body.reserve_soc,
        safety=safety,
    )
    doc: dict[str, Any] = result.to_dict()
    return doc


def field_error_line(exc: FieldError) -> str:
    """A :class:`FieldError` as the command line prints it."""
    return f"{field_name(exc.loc)}: {exc.reason}"
