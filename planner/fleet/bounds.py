"""Lower bounds of route times, for rejecting a candidate move before (or while) it is flown.

A task's flight time falls as its cruise speed rises (:func:`planner.fleet.route.
task_flight_time_s`), so its flight time at the highest speed the vehicle's model may choose
for it on a route is a lower bound of its flight time there from any battery state.

Which speeds a route can fly a task at: a task is flown only when it is GO from the SOC it
starts at. A route starts a task from its first battery state, from a fresh battery, or right
after the task before, with no ground time: the carried unavailable charge (if any) is then
credited only in proportion to how far the pack has relaxed, which is nothing back to back when
the pack has an RC relaxation time (:meth:`planner.schedule.recovery.Carry.fly`). So the end SOC
is the start SOC minus the task's ΔSOC, and GO (end ≥ reserve) needs a start SOC of at least
``reserve + ΔSOC ≥ reserve + delta_lower_bound``. The table model bounds its best speeds from
such SOCs (:meth:`planner.schedule.table_cost.TableCostModel.speed_cap_mps`); below that SOC
a margin of 0.01 (assumption, a guard far larger than the table's 1e-6 on its ΔSOC floor) is
included. A pack without a relaxation time takes the whole SOC axis. The analytic model's
speeds end at its last speed; for any other model no limit is known and the bound is the
vertical legs and the dwell alone (speed taken as infinite), still a lower bound. A route's time
is at least the sum of its tasks' floors (swap time ≥ 0).
"""

from __future__ import annotations

import math

from planner.fleet.route import FleetVehicle
from planner.schedule.cost import AnalyticCostModel
from planner.schedule.table_cost import TableCostModel
from planner.schedule.tasks import Task

__all__ = ["SOC_GUARD", "flight_time_floor_s", "speed_cap_mps"]

#: Below the lowest SOC a task can be GO from, the SOC range whose speeds the bound still
#: covers. Assumption: 0.01 (the table's ΔSOC floor is good to 1e-6).
SOC_GUARD = 0.01


def speed_cap_mps(vehicle: FleetVehicle, task: Task) -> float:
    """The highest cruise speed the vehicle's model may fly ``task`` at on a route. [m/s]

    ``inf`` when the model states none.
    """
    cost = vehicle.cost
    if isinstance(cost, TableCostModel):
        if vehicle.credit_free:
            return cost.speed_cap_mps(
                task.payload_kg, task.distance_m, vehicle.reserve_soc, SOC_GUARD
            )
        return cost.speed_cap_mps(task.payload_kg, task.distance_m, 0.0, 1.0)
    if isinstance(cost, AnalyticCostModel):
        return max(float(v) for v in cost.speeds_mps)
    return math.inf


def flight_time_floor_s(vehicle: FleetVehicle, task: Task) -> float:
    """A lower bound of ``task``'s flight time on a route of ``vehicle``. [s]

    Made smaller by a relative 1e-9 so that rounding (the bound and the flown time are summed
    in different orders) can never lift it above a time actually flown.
    """
    m = vehicle.mission
    cap = speed_cap_mps(vehicle, task)
    cruise = 2.0 * task.distance_m / cap if math.isfinite(cap) else 0.0
    return (4.0 * m.vertical_time_s + m.dwell_s + cruise) * (1.0 - 1e-9)
