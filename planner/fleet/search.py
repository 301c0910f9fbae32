"""Fleet assignment and ordering by construction plus local search (the service's engine).

Objective, compared lexicographically:

* ``"makespan"``: (latest vehicle's route time, total swaps, total route time);
* ``"swaps"``: (total swaps, latest route time, total route time).

Construction: tasks heaviest-longest first (the single-vehicle HLF order), each appended to the
vehicle whose objective after the append is best. Improvement: first-improvement local search
over two neighbourhoods until no move improves or ``max_rounds`` is reached: *relocate* one task
to any position of any vehicle's route (its own included), and *exchange* two tasks of different
vehicles in place. Every candidate is evaluated exactly with the battery-aware route model
(GO with reserve, swaps where needed; :mod:`planner.fleet.incremental` flies only the part of a
route a move changes, with the same floats as :func:`planner.fleet.route.evaluate_route`), so a
result is always feasible. Lower bounds of the changed routes' times and swaps
(:mod:`planner.fleet.bounds`) reject a move before or while it is flown when they prove it no
improvement; the search therefore takes the same moves as one flying every candidate in full.
It is a heuristic: :mod:`planner.fleet.exact` gives the optimum on small instances to measure
the gap.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from typing import Any

from planner.fleet.incremental import Solution
from planner.fleet.route import FleetVehicle, Position, Route
from planner.schedule.tasks import Task

__all__ = ["OBJECTIVES", "objective_key", "search"]

OBJECTIVES = ("makespan", "swaps")

Key = tuple[float, float, float]


def objective_key(routes: Sequence[Route], objective: str) -> Key:
    """The comparison key of a set of routes (lower is better; infeasible: all ``inf``)."""
    if not all(r.feasible for r in routes):
        return (math.inf, math.inf, math.inf)
    span = max((r.time_s for r in routes), default=0.0)
    swaps = float(sum(r.swaps for r in routes))
    total = sum(r.time_s for r in routes)
    return (span, swaps, total) if objective == "makespan" else (swaps, span, total)


def _better(a: Key, b: Key) -> bool:
    # A strict improvement beyond rounding (route times are sums of floats).
    for x, y in zip(a, b, strict=True):
        if x < y - 1e-9 * max(1.0, abs(y)):
            return True
        if x > y + 1e-9 * max(1.0, abs(y)):
            return False
    return False


#: One changed vehicle of a move: (vehicle, length of the current order's prefix it keeps, the
#: tasks after it, lower bound of the new route's time [s], of its swaps).
_Part = tuple[int, int, list[int], float, int]


class _Search:
    """One local search's state: the current solution and its key, the count of distinct
    candidate routes asked for (the work bound ``max_evaluations``), and per round the figures
    the bounds of a move are checked with."""

    def __init__(
        self,
        vehicles: Sequence[FleetVehicle],
        tasks: Sequence[Task],
        objective: str,
        prune: bool,
    ) -> None:
        self.sol = Solution(vehicles, tasks)
        self.objective = objective
        self.prune = prune
        self.seen: set[tuple[int, tuple[int, ...]]] = set()
        self.key: Key = objective_key(self.sol.routes, objective)
        self._fixed()

    def _fixed(self) -> None:
        """Per round: span, swaps and total time of the routes a move on vehicle a (and b)
        leaves as they are."""
        routes = self.sol.routes
        m = len(routes)
        times = [r.time_s for r in routes]
        self.times, self.swaps = times, [r.swaps for r in routes]
        self.total_s, self.total_swaps = sum(times), sum(self.swaps)
        self.span_without = [
            [max((times[i] for i in range(m) if i not in (a, b)), default=0.0) for b in range(m)]
            for a in range(m)
        ]
        tol = [1e-9 * max(1.0, abs(v)) for v in self.key]  # _better's
        self.lo = [v - e for v, e in zip(self.key, tol, strict=True)]
        self.hi = [v + e for v, e in zip(self.key, tol, strict=True)]

    def hopeless(self, a: int, b: int, lbs: Sequence[tuple[float, int]]) -> bool:
        """The lower bounds ``lbs`` (time [s], swaps) of the new routes of a move on vehicles
        ``a`` and ``b`` (``a`` twice for a move within one route) already prove it no
        improvement: every key at least the bounds' key, component by component, is no better
        than the current one.

        :func:`_better` is monotone (a key component-wise at least a key that is no better is
        no better either), so the move can be rejected. The time bounds are lowered by a
        relative 1e-10 first: they are summed in another order than :func:`objective_key` sums
        the routes, and rounding must never lift them above the key.
        """
        span = self.span_without[a][b]
        swaps = self.total_swaps - self.swaps[a] - (self.swaps[b] if b != a else 0)
        total = self.total_s - self.times[a] - (self.times[b] if b != a else 0.0)
        for time_lb, swaps_lb in lbs:
            if time_lb > span:
                span = time_lb
            swaps += swaps_lb
            total += time_lb
        span -= 1e-10 * max(1.0, span)
        total -= 1e-10 * max(1.0, total)
        lo, hi = self.lo, self.hi
        first, second = (span, swaps) if self.objective == "makespan" else (swaps, span)
        if first < lo[0]:
            return False
        if first > hi[0]:
            return True
        if second < lo[1]:
            return False
        if second > hi[1]:
            return True
        return not total < lo[2]

    def thresholds(
        self, a: int, b: int, lbs: Sequence[tuple[float, int]], q: int
    ) -> tuple[float, float]:
        """Times [s] around the point where part ``q``'s route (with ``lbs[q]``'s swaps, the
        other parts' bounds as in ``lbs``) makes :meth:`hopeless` true: below the first it
        cannot, above the second it does; in between only :meth:`hopeless` knows. The same
        comparisons solved for that route's time (:meth:`hopeless` is monotone in it), widened
        by a relative 1e-9 against its rounding and slack. The route's time bound is compared
        with them instead of calling :meth:`hopeless` for every candidate and every task."""
        span = self.span_without[a][b]
        swaps = self.total_swaps - self.swaps[a] - (self.swaps[b] if b != a else 0)
        total = self.total_s - self.times[a] - (self.times[b] if b != a else 0.0)
        for k, (time_lb, swaps_lb) in enumerate(lbs):
            swaps += swaps_lb
            if k != q:
                span = max(span, time_lb)
                total += time_lb
        span -= 1e-10 * max(1.0, span)
        lo, hi = self.lo, self.hi
        if self.objective == "makespan":  # (span, swaps, total)
            if span > hi[0]:
                return -math.inf, -math.inf
            if swaps < lo[1]:
                limit = hi[0]
            elif swaps > hi[1]:
                limit = -math.inf
            else:
                limit = min(hi[0], lo[2] - total)
            at = max(lo[0], limit) if span < lo[0] else limit
        else:  # (swaps, span, total)
            if swaps < lo[0]:
                return math.inf, math.inf
            if swaps > hi[0] or span > hi[1]:
                return -math.inf, -math.inf
            limit = min(hi[1], lo[2] - total)
            at = max(lo[1], limit) if span < lo[1] else limit
        if not math.isfinite(at):
            return at, at
        margin = 1e-9 * max(1.0, abs(at), abs(total))
        return at - margin, at + margin

    def hopeless_at(
        self, a: int, b: int, lbs: list[tuple[float, int]], q: int, cut: tuple[float, float]
    ) -> bool:
        """:meth:`hopeless` with part ``q``'s time compared with ``cut`` (:meth:`thresholds`
        for its swaps) first."""
        t = lbs[q][0]
        if t < cut[0]:
            return False
        if t > cut[1]:
            return True
        return self.hopeless(a, b, lbs)

    def try_move(self, parts: list[_Part]) -> bool:
        """Fly the move's changed routes and make it current when it improves the objective.
        With ``prune`` the bounds reject it before or while its routes are flown when they
        prove it no improvement."""
        sol = self.sol
        a, b = parts[0][0], parts[-1][0]
        lbs = [(part[3], part[4]) for part in parts]  # the moves come pre-checked with these
        got: dict[int, tuple[Route, list[Position]]] = {}
        # the route that grows most first: it is the likelier to prove the move hopeless
        first = (
            1
            if len(parts) == 2 and parts[1][3] - self.times[b] > parts[0][3] - self.times[a]
            else 0
        )
        for q in (first, 1 - first) if len(parts) == 2 else (0,):
            v, p, rest, _, _ = parts[q]
            cur: list[Any] = [-1, None]  # the swaps the thresholds were solved for, and them

            def bound(time_lb: float, swaps_lb: int, q: int = q, cur: list[Any] = cur) -> bool:
                lbs[q] = (time_lb, swaps_lb)
                if swaps_lb != cur[0]:
                    cur[:] = [swaps_lb, self.thresholds(a, b, lbs, q)]
                return self.hopeless_at(a, b, lbs, q, cur[1])

            res = sol.fly(v, p, rest, bound if self.prune else None)
            if res is None or not res[0].feasible:
                return False
            got[v] = res
            lbs[q] = (res[0].time_s, res[0].swaps)
        if self.prune and self.hopeless(a, b, lbs):  # the routes' own figures: a quick reject
            return False
        trial = list(sol.routes)
        for v, (route, _) in got.items():
            trial[v] = route
        k = objective_key(trial, self.objective)
        if not _better(k, self.key):
            return False
        for v, p, rest, _, _ in parts:
            route, states = got[v]
            sol.set(v, [*sol.orders[v][:p], *rest], route, states)
        self.key = k
        return True

    def round(self) -> bool:
        """Try the moves in the neighbourhood's order (:func:`_relocations`, then
        :func:`_exchanges`) and take the first that improves; False at a local optimum."""
        self._fixed()
        return any(self.try_move(parts) for parts in _moves(self))


def _construct(state: _Search) -> None:
    """Heaviest-longest first, each task appended where the objective is best."""
    sol, objective = state.sol, state.objective
    m = len(sol.vehicles)
    for v in range(m):
        state.seen.add((v, ()))
    ranked = sorted(
        range(len(sol.tasks)), key=lambda t: (-sol.tasks[t].payload_kg, -sol.tasks[t].distance_m)
    )
    for t in ranked:
        best: tuple[Key, int, tuple[Route, list[Position]]] | None = None
        for v in range(m):
            n = len(sol.orders[v])
            state.seen.add((v, (*sol.orders[v], t)))
            res = sol.fly(v, n, [t])
            assert res is not None
            trial = [*sol.routes[:v], res[0], *sol.routes[v + 1 :]]
            key = objective_key(trial, objective)
            if best is None or _better(key, best[0]):
                best = (key, v, res)
        assert best is not None
        _, v, (route, states) = best
        sol.set(v, [*sol.orders[v], t], route, states)
    state.key = objective_key(sol.routes, objective)


def _relocations(state: _Search) -> Iterator[list[_Part]]:
    """Every *relocate* move: one task to any position of any vehicle's route (its own
    included, its current position excepted). With ``prune``, a move whose first bounds
    already prove it hopeless is counted but not yielded."""
    sol, seen, prune = state.sol, state.seen, state.prune
    cuts: dict[tuple[int, int, float, int, int], tuple[float, float]] = {}

    def cut(a: int, b: int, lbs: list[tuple[float, int]], q: int) -> tuple[float, float]:
        # the thresholds depend on the other part's bound and on this part's swaps only
        key = (a, b, lbs[0][0] if q else 0.0, lbs[0][1] if q else 0, lbs[q][1])
        got = cuts.get(key)
        if got is None:
            got = cuts[key] = state.thresholds(a, b, lbs, q)
        return got

    for a in range(len(sol.orders)):
        order_a = sol.orders[a]
        for pos in range(len(order_a)):
            t = order_a[pos]
            rest_a = [*order_a[:pos], *order_a[pos + 1 :]]
            key_a = (a, tuple(rest_a))
            st_a, suf_a = sol.states[a], sol.suffix[a]
            for b in range(len(sol.orders)):
                if b == a:
                    for ins in range(len(rest_a) + 1):
                        if ins == pos:
                            continue
                        new = [*rest_a[:ins], t, *rest_a[ins:]]
                        seen.add((a, tuple(new)))
                        p = min(pos, ins)
                        lbs = [(st_a[p][3] + suf_a[p], st_a[p][2])]
                        if not (prune and state.hopeless_at(a, a, lbs, 0, cut(a, a, lbs, 0))):
                            yield [(a, p, new[p:], *lbs[0])]
                    continue
                order_b, st_b, suf_b = sol.orders[b], sol.states[b], sol.suffix[b]
                floor_t = sol.floors[b][t]
                lb_a = (st_a[pos][3] + suf_a[pos + 1], st_a[pos][2])
                part_a = (a, pos, order_a[pos + 1 :], *lb_a)
                seen.add(key_a)
                for ins in range(len(order_b) + 1):
                    seen.add((b, (*order_b[:ins], t, *order_b[ins:])))
                    lbs = [lb_a, (st_b[ins][3] + floor_t + suf_b[ins], st_b[ins][2])]
                    if not (prune and state.hopeless_at(a, b, lbs, 1, cut(a, b, lbs, 1))):
                        yield [part_a, (b, ins, [t, *order_b[ins:]], *lbs[1])]


def _exchanges(state: _Search) -> Iterator[list[_Part]]:
    """Every *exchange* move: two tasks of different vehicles swap places (the hopeless ones
    counted, not yielded, as in :func:`_relocations`)."""
    sol, seen, prune, hopeless = state.sol, state.seen, state.prune, state.hopeless
    m = len(sol.orders)
    for a in range(m):
        for b in range(a + 1, m):
            order_a, order_b = sol.orders[a], sol.orders[b]
            st_a, st_b, suf_a, suf_b = sol.states[a], sol.states[b], sol.suffix[a], sol.suffix[b]
            fl_a, fl_b = sol.floors[a], sol.floors[b]
            for i in range(len(order_a)):
                for j in range(len(order_b)):
                    ta, tb = order_a[i], order_b[j]
                    seen.add((a, (*order_a[:i], tb, *order_a[i + 1 :])))
                    seen.add((b, (*order_b[:j], ta, *order_b[j + 1 :])))
                    lb_a = (st_a[i][3] + fl_a[tb] + suf_a[i + 1], st_a[i][2])
                    lb_b = (st_b[j][3] + fl_b[ta] + suf_b[j + 1], st_b[j][2])
                    if not (prune and hopeless(a, b, (lb_a, lb_b))):
                        yield [
                            (a, i, [tb, *order_a[i + 1 :]], *lb_a),
                            (b, j, [ta, *order_b[j + 1 :]], *lb_b),
                        ]


def _moves(state: _Search) -> Iterator[list[_Part]]:
    """The neighbourhood in the order the search tries it: relocations, then exchanges."""
    yield from _relocations(state)
    yield from _exchanges(state)


def search(
    vehicles: Sequence[FleetVehicle],
    tasks: Sequence[Task],
    objective: str = "makespan",
    *,
    max_rounds: int = 50,
    max_evaluations: int = 20_000,
    prune: bool = True,
) -> tuple[list[Route], int]:
    """Assign ``tasks`` (every one servable by some vehicle) and order each vehicle's share.

    Each round takes the first move of the neighbourhood that improves the objective; the
    search stops when no move improves, after ``max_rounds`` improving moves, or once
    ``max_evaluations`` distinct candidate routes have been asked for (a bound on the work of a
    request, independent of the machine, so a result is reproducible); the routes are then the
    best found so far.

    ``prune`` (default) rejects a move without flying all of it when lower bounds of its
    routes' times and swaps (:mod:`planner.fleet.bounds`) prove it no improvement; such a move
    would have been rejected anyway, so the search takes the same moves and returns the same
    routes as with ``prune=False``, which flies every candidate in full (the reference the
    tests compare with).

    Returns the routes (one per vehicle, in ``vehicles`` order) and the number of improving
    moves made.
    """
    state = _Search(vehicles, tasks, objective, prune)
    _construct(state)
    moves = 0
    for _ in range(max_rounds):
        if len(state.seen) >= max_evaluations:
            break
        if not state.round():
            break  # a local optimum: no move improves
        moves += 1
    return list(state.sol.routes), moves
