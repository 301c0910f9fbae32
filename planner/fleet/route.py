"""One vehicle's route: its tasks in order, split into sorties where the battery needs a swap.

A vehicle flies its tasks in the given order from its own start SOC. Before each task it asks the
battery-aware model for the task's best speed and end SOC from the current SOC (the same go/no-go
rule as a single-vehicle plan, :func:`planner.schedule.decide`: GO when the battery does not reach
cut-off and the end SOC is at or above the reserve). When the task is NO-GO from the current SOC
the vehicle swaps to a fresh battery (SOC 1.0, ``swap_time_s`` on the ground) and asks again; a
task that is NO-GO even from a fresh battery makes the route infeasible. The route's time is the
sum of its tasks' flight times plus the swaps' ground time.

A task's flight time at cruise speed v: four vertical legs (take-off and landing at both ends,
``h / v_v`` each), two cruise legs ``d / v`` and the dwell at the destination (the delivery profile
of :func:`planner.drone.profile.delivery_profile`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from planner.drone.profile import DeliveryMission
from planner.errors import ParameterError
from planner.schedule.cost import CostModel
from planner.schedule.recovery import Carry, relaxation_time_s
from planner.schedule.table_cost import TableCostModel
from planner.schedule.tasks import Task, TaskId

__all__ = [
    "DEFAULT_SWAP_TIME_S",
    "FleetVehicle",
    "Leg",
    "Position",
    "Route",
    "Stepper",
    "evaluate_route",
    "task_flight_time_s",
]

#: Ground time of one battery swap (land, swap, checks). Assumption: 120 s; a request may set it.
DEFAULT_SWAP_TIME_S = 120.0


def task_flight_time_s(mission: DeliveryMission, distance_m: float, speed_mps: float) -> float:
    """Flight time of one delivery at cruise ``speed_mps`` (see the module docstring). [s]"""
    return 4.0 * mission.vertical_time_s + 2.0 * distance_m / speed_mps + mission.dwell_s


def _credit_free(cost: CostModel) -> bool:
    """True when no task of a route can be credited carried unavailable charge.

    A route flies its tasks back to back (no ground time) from its first battery state or a
    fresh battery. The first task of either starts with no charge carried; every later one
    starts right after a landing, when :meth:`Carry.fly` credits the carried charge's recovery
    only in proportion to how far the pack has relaxed (``Carry.rest(0)``): nothing when the
    pack has an RC relaxation time. So with a table model whose pack has one (or a model that
    does not split its ΔSOC at all) the carried charge never changes a number of the route:
    each task ends at its start SOC minus its ΔSOC.
    """
    if getattr(cost, "unavailable_split", None) is None:
        return True
    return isinstance(cost, TableCostModel) and relaxation_time_s(cost.table.model) > 0.0


@dataclass(frozen=True)
class FleetVehicle:
    """A vehicle of the fleet with its own battery-aware model and state.

    Attributes
    ----------
    id : str
    cost : CostModel
        The vehicle's ΔSOC model (its airframe and pack's table).
    mission : DeliveryMission
        Height, vertical speed and dwell its flight times are computed with.
    initial_soc : float
        Its current (estimated) SOC. [1]
    reserve_soc : float
        GO only with at least this SOC left after a task. [1]
    swap_time_s : float
        Ground time of one battery swap. [s]
    credit_free : bool
        Derived: the carried unavailable charge can change no number of a route of this
        vehicle (:func:`_credit_free`), so the route model does not compute it.
    """

    id: str
    cost: CostModel
    mission: DeliveryMission
    initial_soc: float
    reserve_soc: float = 0.1
    swap_time_s: float = DEFAULT_SWAP_TIME_S
    credit_free: bool = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "credit_free", _credit_free(self.cost))
        for name in ("initial_soc", "reserve_soc"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and 0.0 <= v <= 1.0):
                raise ParameterError(f"vehicle {self.id!r}: {name} must be in [0, 1], got {v!r}")
        if not (math.isfinite(self.swap_time_s) and self.swap_time_s >= 0):
            raise ParameterError(
                f"vehicle {self.id!r}: swap_time_s must be ≥ 0, got {self.swap_time_s!r}"
            )


@dataclass(frozen=True, slots=True)
class Leg:
    """One task of a route as flown.

    Attributes
    ----------
    task : Task
    sortie : int
        1-based battery index along the route (1: the battery it starts with).
    speed_mps, soc_start, soc_end, margin_soc, flight_time_s : float
        Battery-aware best speed, SOC before and after, end SOC − reserve, flight time.
        [m/s, 1, 1, 1, s]
    """

    task: Task
    sortie: int
    speed_mps: float
    soc_start: float
    soc_end: float
    margin_soc: float
    flight_time_s: float


@dataclass(frozen=True, slots=True)
class Route:
    """A vehicle's evaluated route.

    Attributes
    ----------
    vehicle_id : str
    legs : tuple of Leg
    feasible : bool
        False when some task is NO-GO even from a fresh battery (``blocked`` names it).
    time_s : float
        Flight time plus swap time (``inf`` when infeasible). [s]
    swaps : int
        Fresh batteries used.
    blocked : TaskId or None
    """

    vehicle_id: str
    legs: tuple[Leg, ...]
    feasible: bool
    time_s: float
    swaps: int
    blocked: TaskId | None = None

    @property
    def order(self) -> list[TaskId]:
        return [leg.task.id for leg in self.legs]


_Step = tuple[bool, float, float, float, Carry] | None  # GO, margin, speed, end SOC, after


def _go(vehicle: FleetVehicle, task: Task, carried: Carry, full: bool = False) -> _Step:
    """(GO, margin, speed, end SOC, carry after) of ``task`` from ``carried``; None without a
    prediction. The same step as :func:`planner.schedule.plan.chain`: the unavailable charge of
    the tasks before is carried and recovers (when the model splits its ΔSOC). On a
    :attr:`FleetVehicle.credit_free` vehicle the carried charge is left out (unless ``full``):
    it could change none of the numbers (a test compares both)."""
    cost = vehicle.cost
    low, high = cost.soc_range
    soc = carried.soc_eff
    if soc < low - 1e-12:
        return None
    c = cost.best_speed(task.payload_kg, task.distance_m, min(soc, high))
    split = None if vehicle.credit_free and not full else getattr(cost, "unavailable_split", None)
    if split is not None:
        after, _ = carried.fly(
            float(c.delta_soc), split(task.payload_kg, task.distance_m, float(c.speed_mps))
        )
    else:
        after = Carry(float(c.soc_end))
    end = after.soc_eff
    return (*go_rule(end, bool(c.hits_cutoff), vehicle.reserve_soc), float(c.speed_mps), end, after)


def go_rule(soc_end: float, hits_cutoff: bool, reserve_soc: float) -> tuple[bool, float]:
    """(GO, margin) of one prediction: :func:`planner.schedule.decide`'s rule (NO-GO at
    cut-off or with the end SOC below the reserve) without its reason text, which a route
    never shows (a test compares both). [-, 1]"""
    margin = soc_end - reserve_soc
    return (not hits_cutoff and not margin < 0.0), float(margin or 0.0)


#: A route's state between two tasks: (the battery state the next task starts from, sortie,
#: swaps so far, time so far [s], battery fresh and unused). :meth:`Stepper.advance` maps one
#: to the next.
Position = tuple[Carry, int, int, float, bool]

# One step's outcome from a (task, battery state, fresh, sortie): None when the task is NO-GO
# even from a fresh battery, else (swapped first, next task's battery state, the leg).
_Outcome = tuple[bool, Carry, Leg] | None


class Stepper:
    """One vehicle's task steps, remembered per (task, battery state): the searches evaluate
    many orders sharing a prefix, and the answer of a step depends on nothing else."""

    __slots__ = ("free", "full", "memo", "vehicle")

    def __init__(
        self, vehicle: FleetVehicle, memo: dict[Any, Any] | None = None, *, full: bool = False
    ) -> None:
        self.vehicle = vehicle
        self.memo: dict[Any, Any] = {} if memo is None else memo
        self.full = full  # compute the carried charge even when it cannot matter (tests)
        # without the carried charge a battery state is its effective SOC alone
        self.free = vehicle.credit_free and not full

    def start(self) -> Position:
        """The state before the first task."""
        v = self.vehicle
        return (Carry(v.initial_soc), 1, 0, 0.0, v.initial_soc >= 1.0)

    def _outcome(self, task: Task, state: Carry, fresh: bool, sortie: int) -> _Outcome:
        vehicle = self.vehicle
        swapped = False
        got = _go(vehicle, task, state, self.full)
        if got is None or not got[0]:
            if fresh:
                return None
            state, swapped, sortie = Carry(1.0), True, sortie + 1
            key = (task.id, "fresh")  # the same answer for every route: remembered apart
            if key not in self.memo:
                self.memo[key] = _go(vehicle, task, state, self.full)
            got = self.memo[key]
            if got is None or not got[0]:
                return None
        _, margin, speed, end, after = got
        flight = task_flight_time_s(vehicle.mission, task.distance_m, speed)
        leg = Leg(task, sortie, speed, state.soc_eff, end, margin, flight)
        # the next task starts right after the landing (no ground time; without the carried
        # charge the state is its SOC alone, which no rest changes)
        return swapped, after if self.free else after.rest(0.0), leg

    def advance(self, pos: Position, task: Task) -> tuple[Position, Leg] | int:
        """Fly ``task`` from ``pos``: the next state and the leg, or (the task is NO-GO even
        from a fresh battery) the swaps counted when it failed."""
        state, sortie, swaps, time_s, fresh = pos
        key = (task.id, state.soc_eff if self.free else state, fresh, sortie)
        memo = self.memo
        if key in memo:
            got = memo[key]
        else:
            got = memo[key] = self._outcome(task, state, fresh, sortie)
        if got is None:
            return swaps if fresh else swaps + 1
        swapped, after, leg = got
        if swapped:
            sortie, swaps = sortie + 1, swaps + 1
            time_s += self.vehicle.swap_time_s
        return (after, sortie, swaps, time_s + leg.flight_time_s, False), leg


def evaluate_route(
    vehicle: FleetVehicle, tasks: Sequence[Task], memo: dict[Any, Any] | None = None
) -> Route:
    """Fly ``tasks`` in order on ``vehicle``, swapping batteries where needed.

    Within a sortie the tasks are chained as a single-vehicle plan with policy ``given`` from
    the sortie's start SOC (:func:`planner.schedule.plan`, ground time 0 between tasks), so a
    sortie's figures are that plan's. ``memo`` (one dict per vehicle, kept by the caller)
    remembers each (task, battery state) answer: the searches evaluate many orders sharing a
    prefix.
    """
    step = Stepper(vehicle, memo)
    pos = step.start()
    legs: list[Leg] = []
    for task in tasks:
        got = step.advance(pos, task)
        if isinstance(got, int):
            return Route(vehicle.id, tuple(legs), False, math.inf, got, task.id)
        pos, leg = got
        legs.append(leg)
    return Route(vehicle.id, tuple(legs), True, pos[3], pos[2])
