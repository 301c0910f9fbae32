"""``POST /range`` (served as ``POST /v1/range``): electric-car range along a route.

The request carries the route as JSON — explicit ``segments`` or ``points`` to discretise (the
CSV columns) — and the options of ``socplan range``; the response is the same document that
``socplan range --json`` prints (:meth:`planner.car.DriveResult.to_dict`). The router is plain:
the service includes it under ``/v1`` (``api.app.ROUTER_MODULES``).

Bad input is a 422 naming the field: pydantic checks shapes and bounds here, and the planner's
:class:`~planner.errors.ParameterError` (for example non-increasing point distances) is mapped
to the field it names. The work is CPU-bound (seconds for a long route), so the raw body goes
to the work pool (:class:`api.pooled_route.PooledBodyRoute`): parsing, validation and the estimate
run in a worker process, under its deadline, never on the event loop; and its size is bounded
(``MAX_ITEMS`` route items, ``MAX_STEPS`` steps).
"""

from __future__ import annotations

import math
import re
from typing import Literal

from fastapi import APIRouter
from pydantic import BaseModel, ConfigDict, Field, model_validator

from api.errors import FieldError
from api.pooled_route import PooledBodyRoute
from planner.errors import InfeasibleError, ParameterError

router = APIRouter(tags=["car"], route_class=PooledBodyRoute)

#: Most segments or points one request may carry.
MAX_ITEMS = 100_000
#: Most simulation steps (route duration / dt_s) one request may ask for (a few s of CPU).
MAX_STEPS = 100_000
#: Most consumed-SOC budgets per request.
MAX_BUDGETS = 50


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class SegmentIn(_In):
    """A constant segment (seed section V-B): speed, slope and driving time or length."""

    speed_mps: float = Field(ge=0, le=100, description="Speed at the segment's start [m/s].")
    duration_s: float | None = Field(default=None, gt=0, le=1e5, description="Driving time [s].")
    distance_m: float | None = Field(default=None, gt=0, le=1e7, description="Length [m].")
    slope_rad: float | None = Field(
        default=None, gt=-math.pi / 4, lt=math.pi / 4, description="Road slope, + uphill [rad]."
    )
    slope_frac: float | None = Field(
        default=None, gt=-1, lt=1, description="Road grade rise/run (tan θ), + uphill [-]."
    )
    accel_mps2: float = Field(default=0.0, ge=-10, le=10, description="Acceleration [m/s²].")

    @model_validator(mode="after")
    def _one_of(self) -> SegmentIn:
        if (self.duration_s is None) == (self.distance_m is None):
            raise ValueError("give exactly one of duration_s and distance_m")
        if self.slope_rad is not None and self.slope_frac is not None:
            raise ValueError("give slope_rad or slope_frac, not both")
        return self


class PointIn(_In):
    """A point along the road: the columns of the route CSV."""

    distance_m: float = Field(ge=0, le=1e7, description="Distance along the road [m].")
    speed_limit_mps: float = Field(ge=0, le=100, description="Speed limit from here [m/s].")
    traffic_factor: float = Field(
        default=1.0, ge=0, le=1, description="Share of the limit that traffic allows (0–1)."
    )
    altitude_m: float = Field(ge=-500, le=9000, description="Altitude [m].")


class RouteIn(_In):
    """A route: ``segments`` used as given, or ``points`` discretised as in section V-B."""

    name: str = Field(default="", max_length=200)
    segments: list[SegmentIn] | None = Field(default=None, min_length=1, max_length=MAX_ITEMS)
    points: list[PointIn] | None = Field(default=None, min_length=2, max_length=MAX_ITEMS)

    @model_validator(mode="after")
    def _one_of(self) -> RouteIn:
        if (self.segments is None) == (self.points is None):
            raise ValueError("give exactly one of segments and points")
        return self


class RangeRequest(_In):
    """``POST /v1/range``: the options of ``socplan range``."""

    route: RouteIn
    soc: float = Field(default=0.8, gt=0, le=1, description="Initial SOC (0–1].")
    budgets: list[float] = Field(
        default_factory=list,
        max_length=MAX_BUDGETS,
        description="Consumed-SOC budgets for ranges, each in (0, 1].",
    )
    dt_s: float = Field(default=1.0, ge=0.1, le=60, description="Simulation step [s].")
    accel_mps2: float | None = Field(
        default=None, gt=0, le=5, description="Insert speed ramps at this rate [m/s²] (points)."
    )
    slope_tolerance_frac: float = Field(
        default=0.05, ge=0, lt=1, description="Ignored slope changes, share of altitude range."
    )
    car: Literal["model_s"] = Field(default="model_s", description="Car preset.")
    pack: Literal["model_s"] = Field(default="model_s", description="Battery pack preset.")
    rate_capacity: bool = True
    frequency_loss: bool = True
    conventional: Literal["rint", "linear"] = Field(
        default="rint",
        description="Conventional estimator under `classic`: ADVISOR's Rint model or the "
        "linear energy one.",
    )

    @model_validator(mode="after")
    def _budgets(self) -> RangeRequest:
        for b in self.budgets:
            if not 0 < b <= 1:
                raise ValueError(f"budgets must be in (0, 1], got {b}")
        return self


class RangeOut(BaseModel):
    """The distance reached for one consumed-SOC budget."""

    budget: float = Field(description="Consumed SOC (0–1).")
    distance_m: float | None = Field(description="Distance [m]; null if the route ends first.")
    time_s: float | None = Field(description="Driving time to that point [s].")
    limited_by: Literal["budget", "cutoff", "route_end"]


class EstimateOut(BaseModel):
    """One estimator's result."""

    estimator: str = Field(
        description="Which model: battery-aware ECM, ADVISOR Rint (the conventional default) "
        "or linear energy."
    )
    soc_end: float | None = Field(description="SOC at the end; null where the battery runs out.")
    distance_reached_m: float = Field(description="Route length or run-out distance [m].")
    driving_time_s: float = Field(description="Driving time to the end or to run-out [s].")
    delta_soc: float = Field(description="SOC used (to the end or to run-out).")
    ranges: list[RangeOut]


class RouteSummaryOut(BaseModel):
    name: str
    distance_m: float = Field(description="[m]")
    duration_s: float = Field(description="[s]")


class RangeResponse(EstimateOut):
    """Battery-aware estimate at the top level, the conventional one (ADVISOR's Rint model)
    under ``classic``."""

    classic: EstimateOut
    initial_soc: float
    dt_s: float = Field(description="[s]")
    route: RouteSummaryOut


_INDEX = re.compile(r"^(segments|points)\[(\d+)\]")
_POINT = re.compile(r"^(\w+) .*\(point (\d+)\)")


def _loc(message: str) -> tuple[str | int, ...]:
    m = _INDEX.match(message)
    if m:
        return ("body", "route", m.group(1), int(m.group(2)))
    m = _POINT.match(message)
    if m:  # route_from_points names the point; its arrays are the points' columns
        column = "speed_limit_mps" if m.group(1) == "speed_mps" else m.group(1)
        return ("body", "route", "points", int(m.group(2)), column)
    for field in ("budgets", "dt_s", "soc", "accel_mps2", "slope_tolerance_frac"):
        if message.startswith(field):
            return ("body", field)
    if message.startswith(("distance_m", "speed_mps", "altitude_m", "a route", "route")):
        return ("body", "route")
    return ("body",)


@router.post(
    "/range",
    response_model=RangeResponse,
    summary="Car range along a route (battery-aware and classic)",
)
def post_range(req: RangeRequest) -> RangeResponse:
    """SOC along the route from ``soc`` (Model S, 74p96s NCR18650B), where the battery runs
    out, and the distance reached for each consumed-SOC budget — the battery-aware estimate
    and, under ``classic``, the conventional one: ADVISOR's Rint model (OCV and resistance,
    coulomb counting, no rate-capacity or frequency losses; seed section V-C, Tables IV–VI)."""
    from planner.car import MODEL_S, estimate_drive, route_from_dict

    data = req.route.model_dump(exclude_none=True)
    try:
        route = route_from_dict(
            data, slope_tolerance_frac=req.slope_tolerance_frac, accel_mps2=req.accel_mps2
        )
    except ParameterError as exc:
        raise FieldError(_loc(str(exc)), str(exc)) from None
    steps = route.duration_s / req.dt_s
    if steps > MAX_STEPS:
        raise FieldError(
            ("body", "dt_s"),
            f"the route lasts {route.duration_s:.0f} s: at dt_s = {req.dt_s} that is "
            f"{steps:.0f} steps, more than {MAX_STEPS}; use a larger dt_s",
        )
    try:
        res = estimate_drive(
            route,
            req.soc,
            car=MODEL_S,
            budgets=req.budgets,
            dt_s=req.dt_s,
            rate_capacity=req.rate_capacity,
            frequency_loss=req.frequency_loss,
            conventional=req.conventional,
        )
    except InfeasibleError as exc:
        raise FieldError(("body", "route"), str(exc), type_="infeasible") from None
    except ParameterError as exc:
        raise FieldError(_loc(str(exc)), str(exc)) from None
    return RangeResponse.model_validate(res.to_dict())
