"""Incremental route evaluation for the local search: re-fly only what a move changes.

A move changes one or two vehicles' task orders, and each changed order keeps a prefix of the
current one: the tasks before the first changed position. Their legs and the battery state
after them (:data:`planner.fleet.route.Position`) are those of the current route, so the search
keeps every route's state at every position (:class:`Solution`) and flies only the suffix
(:meth:`Solution.fly`), with the same :class:`planner.fleet.route.Stepper` steps as
:func:`planner.fleet.route.evaluate_route`; the result is that function's route for the new
order, the same floats (a test compares them on random moves).

While it flies a suffix, :meth:`Solution.fly` asks a bound after every task whether the route
can still matter: the time flown so far plus the flight-time floors of the tasks left
(:mod:`planner.fleet.bounds`) and the swaps so far are lower bounds of the finished route's
time and swaps; when they already make the move's objective no better than the current one,
the rest is not flown (:mod:`planner.fleet.search` decides that).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from planner.drone.profile import DeliveryMission
from planner.fleet.bounds import flight_time_floor_s
from planner.fleet.route import FleetVehicle, Leg, Position, Route, Stepper
from planner.schedule.tasks import Task

__all__ = ["Bound", "Solution"]

#: ``bound(time_lb_s, swaps_lb)`` is True when a route with at least that time [s] and that
#: many swaps cannot make the move an improvement (the rest of it is then not flown).
Bound = Callable[[float, int], bool]


class Solution:
    """Every vehicle's current order (task indices), route and per-position states.

    ``states[v][p]`` is the state before the ``p``-th task of vehicle ``v`` (the last one: after
    all), ``floors[v][t]`` task ``t``'s flight-time floor on ``v`` [s], ``suffix[v][p]`` the
    sum of the floors of the current order from position ``p`` on [s].
    """

    def __init__(self, vehicles: Sequence[FleetVehicle], tasks: Sequence[Task]) -> None:
        self.vehicles = list(vehicles)
        self.tasks = list(tasks)
        self.steppers = [Stepper(v) for v in vehicles]
        # per vehicle and task; vehicles sharing a model, mission and reserve share the floors
        shared: dict[tuple[int, DeliveryMission, float], list[float]] = {}
        self.floors: list[list[float]] = []
        for v in vehicles:
            k = (id(v.cost), v.mission, v.reserve_soc)
            if k not in shared:
                shared[k] = [flight_time_floor_s(v, t) for t in tasks]
            self.floors.append(shared[k])
        self.orders: list[list[int]] = [[] for _ in vehicles]
        self.routes: list[Route] = [Route(v.id, (), True, 0.0, 0) for v in vehicles]
        self.states: list[list[Position]] = [[s.start()] for s in self.steppers]
        self.suffix: list[list[float]] = [[0.0] for _ in vehicles]
        self._done: dict[tuple[int, tuple[int, ...]], tuple[Route, list[Position]]] = {}

    def set(self, v: int, order: list[int], route: Route, states: list[Position]) -> None:
        """Make ``order`` (flown as ``route`` through ``states``) vehicle ``v``'s current one."""
        floors = self.floors[v]
        suffix = [0.0] * (len(order) + 1)
        for p in range(len(order) - 1, -1, -1):
            suffix[p] = suffix[p + 1] + floors[order[p]]
        self.orders[v], self.routes[v], self.states[v], self.suffix[v] = (
            order,
            route,
            states,
            suffix,
        )

    def fly(
        self, v: int, p: int, rest: Sequence[int], bound: Bound | None = None
    ) -> tuple[Route, list[Position]] | None:
        """Vehicle ``v`` flying its current order's first ``p`` tasks, then ``rest``: the route
        and its states, or None when ``bound`` stopped it (the route cannot improve the move).

        An infeasible route (a task NO-GO even from a fresh battery) is returned as such.
        """
        key = (v, (*self.orders[v][:p], *rest))
        hit = self._done.get(key)
        if hit is not None:
            return hit
        step, floors, tasks = self.steppers[v], self.floors[v], self.tasks
        pos = self.states[v][p]
        new_states: list[Position] = []
        new_legs: list[Leg] = []
        left = 0.0
        for t in rest:
            left += floors[t]
        for t in rest:
            got = step.advance(pos, tasks[t])
            if isinstance(got, int):
                legs = self.routes[v].legs[:p] + tuple(new_legs)
                route = Route(self.vehicles[v].id, legs, False, math.inf, got, tasks[t].id)
                done = (route, self.states[v][: p + 1] + new_states)
                self._done[key] = done
                return done
            pos, leg = got
            new_legs.append(leg)
            new_states.append(pos)
            left -= floors[t]
            if bound is not None and bound(pos[3] + (left if left > 0.0 else 0.0), pos[2]):
                return None
        legs = self.routes[v].legs[:p] + tuple(new_legs)
        done = (
            Route(self.vehicles[v].id, legs, True, pos[3], pos[2]),
            self.states[v][: p + 1] + new_states,
        )
        self._done[key] = done
        return done
