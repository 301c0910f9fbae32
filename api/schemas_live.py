"""Response models of the live side (pydantic): a vehicle's telemetry, SOC estimate and lease,
executions and their events, and an embedded simulator's ground truth. Units are in the field
names; SOC is a fraction 0–1."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import Field

from api.schemas_base import ExecutionState, _Out


class TelemetryOut(_Out):
    """A vehicle's link and telemetry snapshot. Ages are wall seconds since the last message."""

    link_state: Literal["connecting", "alive", "stale", "lost", "closed", "remote"] | str
    time_s: float | None = Field(default=None, description="Vehicle clock of the snapshot [s].")
    system_id: int | None = None
    autopilot: Literal["ardupilot", "px4"] | str | None = None
    armed: bool | None = None
    mode: str | None = Field(default=None, description="Flight mode name (AUTO, RTL, …).")
    battery_voltage_v: float | None = Field(default=None, description="[V]")
    battery_current_a: float | None = Field(default=None, description="[A], > 0 discharging.")
    battery_consumed_ah: float | None = Field(default=None, description="[Ah]")
    battery_remaining_frac: float | None = Field(
        default=None, description="The autopilot's own remaining estimate (0–1)."
    )
    battery_time_remaining_s: float | None = Field(default=None, description="[s]")
    battery_charge_state: int | None = Field(default=None, description="MAV_BATTERY_CHARGE_STATE")
    lat_deg: float | None = Field(default=None, description="[deg]")
    lon_deg: float | None = Field(default=None, description="[deg]")
    rel_alt_m: float | None = Field(default=None, description="Height above home [m].")
    ground_speed_mps: float | None = Field(default=None, description="[m/s]")
    home_lat_deg: float | None = Field(default=None, description="[deg]")
    home_lon_deg: float | None = Field(default=None, description="[deg]")
    mission_seq: int | None = None
    mission_total: int | None = None
    mission_state: int | None = None
    last_reached_seq: int | None = None
    landed_state: int | None = Field(default=None, description="MAV_LANDED_STATE")
    heartbeat_age_s: float | None = Field(default=None, description="[s]")
    battery_age_s: float | None = Field(default=None, description="[s]")
    position_age_s: float | None = Field(default=None, description="[s]")
    message_ages_s: dict[str, float] = Field(default_factory=dict, description="[s] per type")
    statustext: list[str] = Field(default_factory=list, description="Latest STATUSTEXTs.")


class SocEstimateOut(_Out):
    """The service's SOC estimate of a vehicle's battery."""

    soc: float = Field(description="SOC (0–1).")
    soc_std: float | None = Field(default=None, description="Its standard deviation.")
    time_s: float | None = Field(default=None, description="Vehicle clock [s].")
    source: Literal["execution", "rest_voltage"] | str = Field(
        description="`execution`: the running executor's EKF; `rest_voltage`: from the voltage "
        "at rest through the pack's open-circuit curve."
    )
    execution_id: str | None = None


class LeaseOut(_Out):
    """Which service instance commands the vehicle (docs/scaling.md)."""

    holder: str = Field(description="The instance id holding the vehicle's lease.")
    this_instance: bool = Field(description="True when the answering instance holds it.")
    acquired_at: datetime
    expires_at: datetime = Field(description="Another instance may take it over after this.")
    expired: bool
    previous_holder: str | None = Field(
        default=None, description="The instance it was taken over from, if any."
    )
    previous_expires_at: datetime | None = Field(
        default=None, description="When the previous holder's lease expired."
    )
    status: dict[str, Any] = Field(
        default_factory=dict, description="The holder's last view of the vehicle (SI units)."
    )


class VehicleOut(_Out):
    """A registered vehicle with its live link snapshot (SI units); ``link.link_state`` is
    ``remote`` when another instance commands it (the snapshot is then that instance's, from
    its last lease renewal)."""

    vehicle_id: str
    connection: str
    executing: str | None = Field(description="The running execution_id, if any.")
    link: TelemetryOut = Field(description="Link state and telemetry snapshot (SI units).")
    soc_estimate: SocEstimateOut | None = Field(
        default=None, description="The service's SOC estimate, when it has one."
    )
    lease: LeaseOut | None = Field(
        default=None, description="The vehicle's lease (None: no instance holds it)."
    )


class VehicleList(_Out):
    data: list[VehicleOut]
    count: int


class EventOut(_Out):
    """One event of an execution, committed as it happened."""

    seq: int = Field(description="0, 1, 2 … within the execution.")
    time: datetime = Field(description="Wall-clock time it was recorded (UTC).")
    kind: str = Field(
        description="accepted, start, params, estimate, replan, decision, payload_loaded, "
        "mission, verify, takeoff, prediction, task_done, rtl, stay, land, continue, "
        "stranded, link_lost, link_restored, "
        "abort_requested, abort, done, failed, interrupted, …"
    )
    task_id: str | None = None
    decision: Literal["GO", "NO-GO", "RTL", "STAY"] | str | None = Field(
        default=None, description="Set on decisions: GO, NO-GO, RTL, LAND …"
    )
    reason: str | None = Field(default=None, description="Why, in words.")
    time_s: float | None = Field(default=None, description="Vehicle clock [s].")
    iso_time: str | None = Field(default=None, description="The executor's own timestamp.")
    data: dict[str, Any] | None = Field(
        default=None, description="The kind's figures (SI units, SOC 0–1)."
    )


class ExecutionCreated(_Out):
    execution_id: str
    state: ExecutionState
    parameters: dict[str, float] = Field(
        default_factory=dict,
        description="Autopilot parameters the executor sets before the first task (wire units;"
        " MIS_OPTIONS: the bit OR-ed into the vehicle's value); each is read first and restored"
        " when the execution ends (events 'params' and 'params_restored').",
    )


class ExecutionSummary(_Out):
    execution_id: str
    plan_id: str
    vehicle_id: str
    state: ExecutionState
    created_at: datetime
    updated_at: datetime


class ExecutionOut(ExecutionSummary):
    """An execution with its events."""

    events: list[EventOut]


class ExecutionList(_Out):
    data: list[ExecutionSummary]
    count: int


class TruthEventOut(_Out):
    time_s: float = Field(description="Simulated time [s].")
    kind: str
    detail: str


class TruthOut(_Out):
    """An embedded simulator's ground truth, summarised (simulated time, SI units)."""

    sim_time_s: float = Field(description="[s]")
    hit_cutoff: bool
    cutoff_time_s: float | None = Field(default=None, description="[s]")
    energy_j: float = Field(description="Energy at the motors [J].")
    battery_energy_j: float = Field(description="Energy out of the battery [J].")
    samples: int
    events: list[TruthEventOut]
    soc: float | None = Field(default=None, description="True SOC now (0–1).")
    soc_eff: float | None = Field(default=None, description="True effective SOC now (0–1).")
    voltage_v: float | None = Field(default=None, description="[V]")
    min_soc_eff: float | None = Field(default=None, description="Lowest effective SOC.")
    min_voltage_v: float | None = Field(default=None, description="[V]")
