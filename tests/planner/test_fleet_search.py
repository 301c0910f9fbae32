"""The fleet search's fast path (issue 17 item 4): incremental evaluation, bounds, pruning.

References: :func:`planner.fleet.evaluate_route` (the route model flown from the start), the
full carried-charge chain, the table model's own best speeds, and a plain re-implementation of
the local search (every candidate flown in full by ``evaluate_route``, first improving move).
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence

import pytest

from planner.fleet import FleetVehicle, Route, evaluate_route, objective_key, task_flight_time_s
from planner.fleet.bounds import flight_time_floor_s, speed_cap_mps
from planner.fleet.incremental import Solution
from planner.fleet.route import Leg, Stepper
from planner.fleet.search import _better, search
from planner.schedule import Task, as_cost_model
from planner.table import DeltaSocTable


def _tasks(rng: random.Random, n: int) -> list[Task]:
    return [
        Task(f"t{i}", rng.choice([0.1, 0.2, 0.3, 0.4]), float(rng.randrange(100, 1001, 50)))
        for i in range(n)
    ]


def _fleet(table: DeltaSocTable, rng: random.Random, m: int) -> list[FleetVehicle]:
    cost = as_cost_model(table)
    return [
        FleetVehicle(f"v{i}", cost, table.model.mission, round(rng.uniform(0.3, 1.0), 3), 0.1)
        for i in range(m)
    ]


def test_incremental_route_equals_the_full_evaluation(default_table: DeltaSocTable) -> None:
    """A suffix flown from the kept state at any position gives evaluate_route's route for the
    new order: the same legs and totals (the same floats; 1e-12 asked, 0 found)."""
    rng = random.Random(3)
    tasks = _tasks(rng, 12)
    vehicles = _fleet(default_table, rng, 3)
    sol = Solution(vehicles, tasks)
    for v in range(3):
        order = rng.sample(range(12), 6)
        got = sol.fly(v, 0, order)
        assert got is not None
        sol.set(v, order, *got)
    for _ in range(60):
        v = rng.randrange(3)
        cur = sol.orders[v]
        p = rng.randrange(len(cur) + 1)
        rest = rng.sample(range(12), rng.randrange(0, 7))
        got = sol.fly(v, p, rest)
        assert got is not None
        full = evaluate_route(vehicles[v], [tasks[t] for t in [*cur[:p], *rest]])
        route = got[0]
        assert route.feasible == full.feasible and route.swaps == full.swaps
        assert route.order == full.order
        if full.feasible:
            assert route.time_s == pytest.approx(full.time_s, rel=1e-12, abs=0)
        for a, b in zip(route.legs, full.legs, strict=True):
            for x, y in zip(_leg_numbers(a), _leg_numbers(b), strict=True):
                assert x == pytest.approx(y, rel=1e-12, abs=0)
        if rng.random() < 0.3 and full.feasible:
            sol.set(v, [*cur[:p], *rest], *got)


def _leg_numbers(leg: Leg) -> tuple[float, ...]:
    return (leg.sortie, leg.speed_mps, leg.soc_start, leg.soc_end, leg.margin_soc,
            leg.flight_time_s)  # fmt: skip


def _chain(step: Stepper, tasks: Sequence[Task]) -> list[Leg] | int:
    pos, legs = step.start(), []
    for t in tasks:
        got = step.advance(pos, t)
        if isinstance(got, int):
            return got
        pos, leg = got
        legs.append(leg)
    return legs


def test_route_without_the_carried_charge_equals_the_full_chain(
    default_table: DeltaSocTable,
) -> None:
    """On the default table (its pack relaxes) the carried unavailable charge changes no
    number of a route: the route model leaves it out, the full chain computes it."""
    rng = random.Random(5)
    tasks = _tasks(rng, 10)
    (v,) = _fleet(default_table, rng, 1)
    assert v.credit_free
    cost = v.cost
    assert getattr(cost, "unavailable_split", None) is not None  # the charge exists
    for _ in range(12):
        order = rng.sample(tasks, 8)
        fast = _chain(Stepper(v), order)
        full = _chain(Stepper(v, full=True), order)
        assert not isinstance(fast, int) and not isinstance(full, int)
        assert [_leg_numbers(a) for a in fast] == [_leg_numbers(b) for b in full]


def test_speed_cap_and_flight_floor_bound_every_go(default_table: DeltaSocTable) -> None:
    """The table's best speed from every SOC a task is GO from is at most the cap, and the cap
    is well below the payload's maximum speed (the bound has teeth)."""
    rng = random.Random(9)
    cost = as_cost_model(default_table)
    (v,) = _fleet(default_table, rng, 1)
    below = 0
    for task in _tasks(rng, 40):
        cap = speed_cap_mps(v, task)
        vmax = default_table.max_speed_mps(task.payload_kg)
        below += cap < vmax - 0.5
        floor = flight_time_floor_s(v, task)
        for soc in [rng.uniform(0.1, 1.0) for _ in range(60)] + [0.2, 0.5, 1.0]:
            c = cost.best_speed(task.payload_kg, task.distance_m, soc)
            if c.hits_cutoff or c.soc_end < v.reserve_soc:
                continue  # NO-GO: never flown from there
            assert c.speed_mps <= cap
            assert floor <= task_flight_time_s(v.mission, task.distance_m, c.speed_mps)
    assert below >= 30


def _reference_search(
    vehicles: list[FleetVehicle],
    tasks: list[Task],
    objective: str,
    max_rounds: int = 50,
    max_evaluations: int = 20_000,
) -> tuple[list[Route], int]:
    """The local search as specified, without bounds or incremental evaluation: every
    candidate order flown from the start by evaluate_route."""
    memo: dict[tuple[int, tuple[str, ...]], Route] = {}

    def route(i: int, order: Sequence[Task]) -> Route:
        key = (i, tuple(t.id for t in order))
        if key not in memo:
            memo[key] = evaluate_route(vehicles[i], order)
        return memo[key]

    m = len(vehicles)
    orders: list[list[Task]] = [[] for _ in range(m)]
    routes = [route(i, []) for i in range(m)]
    for task in sorted(tasks, key=lambda t: (-t.payload_kg, -t.distance_m)):
        best = None
        for i in range(m):
            cand = route(i, [*orders[i], task])
            k = objective_key([*routes[:i], cand, *routes[i + 1 :]], objective)
            if best is None or _better(k, best[0]):
                best = (k, i, cand)
        assert best is not None
        orders[best[1]].append(task)
        routes[best[1]] = best[2]

    def moves() -> list[dict[int, list[Task]]]:
        out: list[dict[int, list[Task]]] = []
        for a in range(m):
            for pos, task in enumerate(orders[a]):
                rest_a = [*orders[a][:pos], *orders[a][pos + 1 :]]
                for b in range(m):
                    base = rest_a if b == a else orders[b]
                    for ins in range(len(base) + 1):
                        if not (b == a and ins == pos):
                            new_b = [*base[:ins], task, *base[ins:]]
                            out.append({b: new_b} if b == a else {a: rest_a, b: new_b})
        for a in range(m):
            for b in range(a + 1, m):
                for i in range(len(orders[a])):
                    for j in range(len(orders[b])):
                        na, nb = list(orders[a]), list(orders[b])
                        na[i], nb[j] = orders[b][j], orders[a][i]
                        out.append({a: na, b: nb})
        return out

    key, made = objective_key(routes, objective), 0
    for _ in range(max_rounds):
        if len(memo) >= max_evaluations:
            break
        for change in moves():
            trial = list(routes)
            for i, o in change.items():
                trial[i] = route(i, o)
            k = objective_key(trial, objective)
            if _better(k, key):
                for i, o in change.items():
                    orders[i] = o
                routes, key, made = trial, k, made + 1
                break
        else:
            break
    return routes, made


@pytest.mark.parametrize("objective", ["makespan", "swaps"])
def test_search_takes_the_moves_of_the_plain_search(
    default_table: DeltaSocTable, objective: str
) -> None:
    """Pruned, incremental search = the plain search, move for move (the bounds only reject
    moves that are no improvement), also when the work bound stops it."""
    rng = random.Random(13 if objective == "makespan" else 14)
    tasks = _tasks(rng, 9)
    vehicles = _fleet(default_table, rng, 3)
    made = []
    for budget in (20_000, 150):
        ref, ref_moves = _reference_search(vehicles, tasks, objective, max_evaluations=budget)
        made.append(ref_moves)
        for prune in (True, False):
            got, got_moves = search(vehicles, tasks, objective, max_evaluations=budget, prune=prune)
            assert got_moves == ref_moves
            assert [r.order for r in got] == [r.order for r in ref]
            assert objective_key(got, objective) == objective_key(ref, objective)
    assert made[1] < made[0]  # the small budget stopped it early


def test_floors_never_exceed_a_flown_route(default_table: DeltaSocTable) -> None:
    rng = random.Random(17)
    tasks = _tasks(rng, 10)
    vehicles = _fleet(default_table, rng, 2)
    for v in vehicles:
        for _ in range(10):
            r = evaluate_route(v, rng.sample(tasks, 7))
            if r.feasible:
                assert sum(flight_time_floor_s(v, leg.task) for leg in r.legs) <= r.time_s
                assert math.isfinite(r.time_s)


def test_go_rule_is_the_decision_rule() -> None:
    """The route model's GO and margin are decide()'s, on random and boundary predictions."""
    from planner.fleet.route import go_rule
    from planner.schedule.decision import decide

    rng = random.Random(23)
    cases = [(0.1, False, 0.1), (0.1, True, 0.1), (0.0999999, False, 0.1), (0.5, False, 0.0)]
    cases += [(rng.uniform(-0.1, 1.0), rng.random() < 0.2, rng.uniform(0, 0.5)) for _ in range(300)]
    for end, hits, reserve in cases:
        d = decide(0.9, end, 0.9 - end, 8.0, hits, reserve)
        assert go_rule(end, hits, reserve) == (d.go, float(d.margin_soc or 0.0))


@pytest.mark.parametrize("objective", ["makespan", "swaps"])
def test_thresholds_agree_with_the_full_check(default_table: DeltaSocTable, objective: str) -> None:
    """Below the first threshold the move is never hopeless, above the second always: the
    search compares a route's time bound with them instead of running the full check."""
    from planner.fleet.search import _construct, _moves, _Search

    rng = random.Random(29)
    state = _Search(_fleet(default_table, rng, 3), _tasks(rng, 10), objective, False)
    _construct(state)
    state._fixed()
    below = above = 0
    for parts in _moves(state):
        lbs = [(p[3], p[4]) for p in parts]
        a, b = parts[0][0], parts[-1][0]
        for q in range(len(parts)):
            for _ in range(4):
                s = lbs[q][1] + rng.choice([0, 0, 1])
                trial = list(lbs)
                trial[q] = (0.0, s)
                lo, hi = state.thresholds(a, b, trial, q)
                ts = [lo - 1e-6, lo * (1 - 1e-7), hi + 1e-6, hi * (1 + 1e-7)]
                for t in [*ts, rng.uniform(0, 2 * lbs[q][0] + 1)]:
                    if not math.isfinite(t):
                        continue
                    trial[q] = (t, s)
                    if t < lo:
                        assert not state.hopeless(a, b, trial)
                        below += 1
                    elif t > hi:
                        assert state.hopeless(a, b, trial)
                        above += 1
    assert below > 300 and above > 300
