"""Response models of the planning endpoints (pydantic): the table, go/no-go decisions, plans
and their sorties, and a plan's geometry. Units are in the field names; SOC is a fraction 0–1."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from api.schemas_base import Policy, _Out


class TableAxesOut(_Out):
    payload_kg: list[float]
    distance_m: list[float]
    speed_mps: list[float]
    soc: list[float]


class TableOut(_Out):
    axes: TableAxesOut
    model: dict[str, Any] = Field(description="The drone model configuration the table is for.")
    config_hash: str
    content_hash: str
    path: str | None


class PlannedWithOut(_Out):
    """What a decision was computed with (the vehicle's own model, or the service's)."""

    airframe: str = Field(description="Airframe name.")
    pack: str = Field(description="Pack preset (or name).")
    table_config_hash: str = Field(description="Configuration hash of the ΔSOC table.")
    table_hash: str = Field(description="Content hash of the ΔSOC table.")


class SocSourceOut(_Out):
    """Where the start SOC of a decision came from."""

    source: str | None = Field(
        default=None,
        description="`request` (operator-given, σ 0), `execution` (the executor's EKF) or "
        "`rest_voltage` (from the battery at rest).",
    )
    soc_std: float | None = Field(default=None, description="σ of the start SOC used (0–1).")
    soc_estimated: float | None = Field(
        default=None, description="The estimate before clamping into 0–1."
    )
    time_s: float | None = Field(default=None, description="Vehicle time of the estimate [s].")


class PaperRuleOut(_Out):
    """The paper's plain rule on the same prediction (end SOC ≥ reserve, no cut-off)."""

    decision: Literal["GO", "NO-GO"]
    margin_soc: float | None = Field(default=None, description="soc_end − reserve_soc.")


class GoNoGoOut(_Out):
    """The decision for one task on the executor's rule (docs/safety.md), with the paper's
    plain rule and the classic model's answer beside it."""

    decision: Literal["GO", "NO-GO"]
    go: bool | None = None
    reason: str | None = Field(default=None, description="Why, in words, with the numbers.")
    soc: float | None = Field(default=None, description="The start SOC decided from (0–1).")
    soc_end: float | None = Field(default=None, description="Predicted end SOC (0–1).")
    delta_soc: float | None = None
    margin_soc: float | None = Field(
        default=None, description="soc_end − k·σ − reserve_soc (negative: NO-GO)."
    )
    speed_mps: float | None = Field(default=None, description="Energy-best speed [m/s].")
    hits_cutoff: bool | None = None
    reserve_soc: float | None = None
    k_sigma: float | None = Field(default=None, description="k of the rule [σ].")
    sigma_soc: float | None = Field(
        default=None, description="σ of the predicted end SOC (estimate and model error) (0–1)."
    )
    consumption_multiplier: float | None = Field(
        default=None, description="The vehicle's learned multiplier on the table's ΔSOC."
    )
    consumption_multiplier_sigma: float | None = None
    validity: dict[str, Any] | None = Field(
        default=None,
        description="The task against the models' validity envelope (in_range, "
        "peak_cell_c_rate, fitted_c_rate_max, reason); null when not checked.",
    )
    vehicle_id: str | None = None
    soc_source: SocSourceOut | None = None
    planned_with: PlannedWithOut | None = None
    paper_rule: PaperRuleOut | None = None
    classic: ClassicGoNoGoOut | None = None


class ClassicGoNoGoOut(_Out):
    """The classic model's answer to the same go/no-go question."""

    decision: Literal["GO", "NO-GO"]
    speed_mps: float | None = Field(default=None, description="[m/s]")
    delta_soc: float | None = None
    soc_end: float | None = None
    margin_soc: float | None = None


class ClassicOut(_Out):
    """The classic (linear energy count, ideal battery) model's answer for the same task."""

    speed_mps: float | None = Field(default=None, description="Its energy-best speed [m/s].")
    soc_start: float | None = Field(default=None, description="SOC at the task's start (0–1).")
    delta_soc: float | None = Field(default=None, description="SOC the task costs (0–1).")
    soc_end: float | None = Field(default=None, description="SOC at the task's end; may be < 0.")
    decision: Literal["GO", "NO-GO"] | None = None


class PlannedTaskOut(_Out):
    """One task of a plan, in flight order, with its decision."""

    id: str | int = Field(description="The task's id as given.")
    payload_kg: float = Field(description="[kg]")
    distance_m: float = Field(description="One-way distance [m].")
    speed_mps: float | None = Field(
        default=None, description="Planned cruise speed [m/s]; null when not reachable."
    )
    soc_start: float | None = Field(default=None, description="Predicted SOC at the start.")
    delta_soc: float | None = Field(default=None, description="Predicted SOC cost of the task.")
    soc_end: float | None = Field(default=None, description="Predicted SOC at the landing.")
    decision: Literal["GO", "NO-GO"] = Field(description="GO only with the reserve kept.")
    reason: str = Field(description="Why, in words (end SOC against the reserve, cut-off …).")
    margin_soc: float | None = Field(
        default=None,
        description="soc_end − reserve_soc; with the uncertain-estimate rule "
        "soc_end − k·σ − reserve_soc.",
    )
    hits_cutoff: bool = Field(default=False, description="The battery reaches cut-off in it.")
    classic: ClassicOut = Field(description="The classic model's answer beside.")
    validity: dict[str, Any] | None = Field(
        default=None,
        description="The task against the models' validity envelope (peak per-cell C-rate, "
        "airframe limits); null when not checked.",
    )
    uncertainty: dict[str, Any] | None = Field(
        default=None,
        description="With the uncertain-estimate rule (docs/safety.md): k_sigma, sigma_soc, "
        "consumption_multiplier and its sigma; margin_soc is then soc_end − k·σ − reserve.",
    )


class SortieOut(_Out):
    """One battery's share of the plan (fewest battery swaps)."""

    index: int
    battery: Literal["current", "fresh"] | str
    initial_soc: float
    order: list[str | int]
    final_soc: float | None = None
    classic_final_soc: float | None = None
    tasks: list[PlannedTaskOut] = Field(default_factory=list)


class PlanOut(_Out):
    """The plan document (``planner.schedule.Plan.to_dict()``) with its ``plan_id``.

    The same document ``socplan plan --json`` prints. SOC fractions 0–1."""

    plan_id: str
    policy: Policy | str
    order_method: str | None = Field(default=None, description="How the order was found.")
    initial_soc: float
    reserve_soc: float
    order: list[str | int] = Field(description="Task ids in flight order.")
    tasks: list[PlannedTaskOut]
    final_soc: float | None = Field(default=None, description="Predicted SOC after the GO tasks.")
    classic_final_soc: float | None = None
    first_no_go: str | int | None = Field(default=None, description="First NO-GO task's id.")
    feasible_task_ids: list[str | int] = Field(default_factory=list)
    all_go: bool = False
    depleted_during: str | int | None = Field(
        default=None, description="The task during which the battery would run flat, if any."
    )
    sorties: list[SortieOut] = Field(default_factory=list)
    battery_swaps: int = 0
    sortie_method: str | None = None
    unservable_task_ids: list[str | int] = Field(
        default_factory=list, description="Tasks no full battery can fly with the reserve."
    )
    table_hash: str | None = Field(default=None, description="The ΔSOC table planned on.")
    vehicle_id: str | None = Field(default=None, description="The vehicle planned for.")
    soc_source: SocSourceOut | None = None
    planned_with: PlannedWithOut | None = None


class PlanList(_Out):
    data: list[PlanOut]
    count: int


class GeometryPoint(_Out):
    """Where one task delivers (null when the plan has no base and the task no destination)."""

    id: str
    lat_deg: float | None = Field(description="[deg]")
    lon_deg: float | None = Field(description="[deg]")


class GeometryBase(_Out):
    lat_deg: float = Field(description="[deg]")
    lon_deg: float = Field(description="[deg]")


class PlanGeometry(_Out):
    """``GET /v1/plans/{plan_id}/geometry``: the base and the delivery points of a plan."""

    plan_id: str
    base: GeometryBase | None
    base_source: Literal["plan", "query"] | None = Field(
        description="`plan`: the plan's own base; `query`: the one given in the request."
    )
    tasks: list[GeometryPoint]
