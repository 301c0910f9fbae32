"""Request and response models of the REST API (pydantic). Units are in the field names.

SOC is a fraction 0–1 everywhere. Positions are WGS-84 degrees (``lat_deg``/``lon_deg``; the
shorter ``lat``/``lon`` are accepted on input). Constraints live in ``Field(...)`` so that a bad
value is a 422 naming the field before anything runs; checks that need the loaded table
(distance or payload outside its grid) are made by the routes and reported the same way.

This module holds the requests, the health and the error answers; the responses of the
planning endpoints are in :mod:`api.schemas_plans`, those of vehicles and executions in
:mod:`api.schemas_live`, their shared bases and limits in :mod:`api.schemas_base`. All are
importable from here.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import AliasChoices, Field, SecretStr, field_validator, model_validator

from api.schemas_base import (
    _ID_PATTERN,
    MAX_EXACT_POLICY_TASKS,
    MAX_TASKS,
    POLICIES,
    ExecutionState,
    MissionFormat,
    Policy,
    _In,
    _Out,
)
from api.schemas_live import (
    EventOut,
    ExecutionCreated,
    ExecutionList,
    ExecutionOut,
    ExecutionSummary,
    LeaseOut,
    SocEstimateOut,
    TelemetryOut,
    TruthEventOut,
    TruthOut,
    VehicleList,
    VehicleOut,
)
from api.schemas_plans import (
    ClassicGoNoGoOut,
    ClassicOut,
    GeometryBase,
    GeometryPoint,
    GoNoGoOut,
    PaperRuleOut,
    PlanGeometry,
    PlanList,
    PlannedTaskOut,
    PlannedWithOut,
    PlanOut,
    SocSourceOut,
    SortieOut,
    TableAxesOut,
    TableOut,
)


class LatLon(_In):
    """A WGS-84 position."""

    lat_deg: float = Field(
        ge=-90, le=90, validation_alias=AliasChoices("lat_deg", "lat"), description="[deg]"
    )
    lon_deg: float = Field(
        ge=-180, le=180, validation_alias=AliasChoices("lon_deg", "lon"), description="[deg]"
    )

    def as_tuple(self) -> tuple[float, float]:
        return (self.lat_deg, self.lon_deg)


class TaskIn(_In):
    """One delivery: a payload to a distance (along ``bearing_deg``) or to a destination."""

    id: str = Field(
        pattern=_ID_PATTERN,
        examples=["t1"],
        description="Unique within the plan; a JSON integer is taken as its decimal string.",
    )
    payload_kg: float = Field(ge=0, le=1000, description="Payload mass [kg].", examples=[0.3])
    distance_m: float | None = Field(
        default=None, gt=0, le=1.0e6, description="One-way distance [m].", examples=[400]
    )
    destination: LatLon | None = Field(
        default=None, description="Delivery point; needs the plan's `base`."
    )
    bearing_deg: float | None = Field(
        default=None, ge=0, lt=360, description="Direction of a distance-only task [deg]; 0 north."
    )
    dwell_s: float = Field(default=0.0, ge=0, le=3600, description="Time at the destination [s].")
    cruise_alt_m: float | None = Field(
        default=None,
        gt=0,
        le=1000,
        description="Cruise height above the base for this task [m]; default the table's "
        "mission height. Another height is planned by exact simulation of the task's profile.",
    )

    @field_validator("id", mode="before")
    @classmethod
    def _integer_id(cls, value: Any) -> Any:
        if isinstance(value, int) and not isinstance(value, bool):
            return str(value)
        return value

    @model_validator(mode="after")
    def _distance_or_destination(self) -> TaskIn:
        if self.distance_m is None and self.destination is None:
            raise ValueError("give distance_m or destination")
        return self


class PlanRequest(_In):
    """``POST /v1/plans``."""

    tasks: list[TaskIn] = Field(min_length=1, max_length=MAX_TASKS)
    initial_soc: float = Field(default=1.0, ge=0, le=1, description="SOC at the start (0–1).")
    policy: Policy = Field(default="hlf", description="Task ordering policy.")
    reserve_soc: float = Field(default=0.1, ge=0, lt=1, description="SOC never to go below.")
    base: LatLon | None = Field(
        default=None,
        description="Base position; needed for destination tasks, else the vehicle's home.",
    )
    vehicle_id: str | None = Field(
        default=None,
        pattern=_ID_PATTERN,
        description="Plan for this registered vehicle: its airframe and pack, its learned "
        "consumption multiplier and σ, its latched battery anomaly, and (without "
        "`initial_soc`) its live SOC estimate and σ (docs/safety.md).",
    )

    # Duplicate ids and a missing base are checked by the route, which can name the field.

    @model_validator(mode="before")
    @classmethod
    def _list_is_tasks(cls, data: Any) -> Any:
        # The one task-file format (api.taskfile): a bare list is the ``tasks`` of an object.
        if isinstance(data, list):
            return {"tasks": data}
        return data


class GoNoGoRequest(_In):
    """``POST /v1/go-no-go``: may one delivery start at this SOC?"""

    payload_kg: float = Field(ge=0, le=1000, description="[kg]", examples=[0.3])
    distance_m: float = Field(gt=0, le=1.0e6, description="One-way distance [m].", examples=[400])
    soc: float | None = Field(
        default=None,
        ge=0,
        le=1,
        description="SOC now (0–1), taken as exact (σ 0). Required without `vehicle_id`; "
        "with it, default the vehicle's live estimate and its σ.",
        examples=[0.45],
    )
    reserve_soc: float = Field(default=0.1, ge=0, lt=1, description="SOC never to go below.")
    vehicle_id: str | None = Field(
        default=None,
        pattern=_ID_PATTERN,
        description="Decide for this registered vehicle (its airframe, pack, learned "
        "multiplier, latched anomaly, live SOC; docs/safety.md).",
    )


class VehicleIn(_In):
    """``POST /v1/vehicles``."""

    vehicle_id: str = Field(pattern=_ID_PATTERN, examples=["drone-1"])
    connection: str = Field(
        min_length=1,
        max_length=512,
        description="tcp:HOST:PORT, tcpin:IP:PORT, udpin:IP:PORT, udpout:HOST:PORT or a serial "
        "device /dev/NAME (with `baud`); nothing else is accepted (docs/security.md).",
        examples=["tcp:127.0.0.1:5760"],
    )
    clock_scale: float = Field(
        default=1.0,
        gt=0,
        le=1000,
        description="Vehicle seconds per wall second: 1 for a real vehicle, the speed-up of an "
        "accelerated simulator.",
    )
    baud: int | None = Field(
        default=None,
        description="Serial baud rate [bit/s] (serial devices only; default 57600).",
        examples=[57600],
    )
    system_id: int | None = Field(
        default=None,
        ge=1,
        le=255,
        description="The vehicle's MAVLink system id; default: the first autopilot heard.",
    )
    signing_key: SecretStr | None = Field(
        default=None,
        min_length=8,
        max_length=128,
        description="MAVLink 2 signing secret: 64 hex digits, or a passphrase (its SHA-256, as "
        "MAVProxy and Mission Planner derive it). Never returned by the API.",
    )
    udp_peer: str | None = Field(
        default=None,
        max_length=64,
        description="udpin only: the IP:PORT the vehicle sends from; others are ignored. "
        "Default: the first peer heard (without signing).",
    )


class ExecuteRequest(_In):
    """``POST /v1/plans/{plan_id}/execute``."""

    vehicle_id: str = Field(pattern=_ID_PATTERN, examples=["sim-1"])


# -- responses ---------------------------------------------------------------------------------


class Health(_Out):
    status: Literal["ok", "degraded"]
    version: str
    table_hash: str | None
    database: Literal["ok", "error"]
    vehicles: int
    executions_running: int
    database_writable: bool = True
    database_detail: str | None = Field(
        default=None, description="Why the store is degraded (disk full, file deleted, ...)."
    )


class ValidationItem(_Out):
    loc: list[str | int] = Field(description='Where, FastAPI style: ["body", "tasks", 0].')
    field: str = Field(description="The field, e.g. `tasks[0].payload_kg`.")
    type: str
    msg: str
    reason: str = Field(description="What was expected and what arrived.")


class ValidationErrorOut(_Out):
    """422: every item names the field and the reason."""

    detail: list[ValidationItem]


class Message(_Out):
    detail: str


#: Error answers every /v1 route may give (added to each route's own 401/404/409).
COMMON_ERRORS: dict[int | str, dict[str, Any]] = {
    413: {"model": Message, "description": "Request body too large"},
    422: {"model": ValidationErrorOut, "description": "Bad input: field and reason per item"},
}

__all__ = (
    "COMMON_ERRORS",
    "MAX_EXACT_POLICY_TASKS",
    "MAX_TASKS",
    "POLICIES",
    "ClassicGoNoGoOut",
    "ClassicOut",
    "EventOut",
    "ExecuteRequest",
    "ExecutionCreated",
    "ExecutionList",
    "ExecutionOut",
    "ExecutionState",
    "ExecutionSummary",
    "GeometryBase",
    "GeometryPoint",
    "GoNoGoOut",
    "GoNoGoRequest",
    "Health",
    "LatLon",
    "LeaseOut",
    "Message",
    "MissionFormat",
    "PaperRuleOut",
    "PlanGeometry",
    "PlanList",
    "PlanOut",
    "PlanRequest",
    "PlannedTaskOut",
    "PlannedWithOut",
    "Policy",
    "SocEstimateOut",
    "SocSourceOut",
    "SortieOut",
    "TableAxesOut",
    "TableOut",
    "TaskIn",
    "TelemetryOut",
    "TruthEventOut",
    "TruthOut",
    "ValidationErrorOut",
    "ValidationItem",
    "VehicleIn",
    "VehicleList",
    "VehicleOut",
)
