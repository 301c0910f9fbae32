"""Sorties: the fewest battery swaps that deliver every task, each battery's share planned with
the plan's policy (exact subset cover up to :data:`SORTIE_EXACT_LIMIT` tasks, first-fit beyond).

With a safety rule the subsets are searched on the corrected cost without the k·σ term and each
sortie's rows are then decided with it (a sortie may show a NO-GO row).
"""

from __future__ import annotations

import bisect
import functools
import math
import threading
from collections.abc import Sequence
from typing import Any

import numpy as np

from planner.errors import InfeasibleScheduleError
from planner.schedule.chaining import ChainMemo, chain, chains
from planner.schedule.cost import CostModel
from planner.schedule.order import EXACT_LIMIT, exact_order_of, hlf_order
from planner.schedule.plan import SORTIE_EXACT_LIMIT, PlannedTask, Sortie, _order_for
from planner.schedule.sortie_cover import cover_table
from planner.schedule.subset_memo import shared_dp
from planner.schedule.table_cost import TableCostModel
from planner.schedule.tasks import Task, TaskId
from planner.schedule.trial_dp import trial_judge
from planner.types import IntArray

__all__ = ["sorties_for"]


def _feasible_subsets(
    cost: CostModel,
    tasks: Sequence[Task],
    members: Sequence[int],
    policy: str,
    soc0: float,
    reserve: float,
) -> list[bool]:
    """For every subset mask of the group ``[tasks[j] for j in members]`` (bit b =
    ``members[b]``): is the subset all-GO from ``soc0`` when planned with ``policy``?"""
    from planner.schedule.order import fixed_order_feasible

    if policy in ("optimal", "worst"):
        dp = shared_dp(cost, tasks, soc0, "max" if policy == "optimal" else "min", members)
        value = dp.value[dp.group_masks(members)]
        ok = value >= reserve  # −inf (failure) is never feasible; the SOC falls along a plan
        result: list[bool] = ok.tolist()
        result[0] = True
        return result
    group = [tasks[j] for j in members]
    rank = hlf_order(group) if policy == "hlf" else tuple(range(len(group)))
    walk = [group[j] for j in rank]  # the walk over rank positions (bit r: walk[r])
    if type(cost) is not TableCostModel:  # remembered for the service's shared table model only
        return _from_positions(
            fixed_order_feasible(cost, walk, range(len(walk)), soc0, reserve), rank
        )
    memo, brackets = _walked(cost)
    contents = tuple((float(t.payload_kg), float(t.distance_m)) for t in walk)
    key = (contents, float(soc0), float(reserve))
    by_pos = memo.get(key)
    if by_pos is None:
        # the same answer for any group whose tasks have those payloads and distances in that
        # order; and, under the monotonicity condition, for any start SOC between two whose
        # walks gave the same answer (_bracketed)
        with _WALKED_LOCK:  # a series is read and grown in two lists
            series = brackets.get((contents, float(reserve)))
            if series is None:
                if len(brackets) >= _WALKED_MAX:
                    brackets.clear()
                series = brackets[(contents, float(reserve))] = ([], [])
            by_pos = _bracketed(series, float(soc0))
        if by_pos is None:
            by_pos = fixed_order_feasible(cost, walk, range(len(walk)), soc0, reserve)
            with _WALKED_LOCK:
                _add_walk(series, float(soc0), by_pos)
            # only walks are remembered by their exact SOC: an answer read from the brackets
            # is read again as cheaply, and a re-plan's SOCs drawn anew would fill the memo
            if len(memo) >= _WALKED_MAX:
                memo.clear()
            memo[key] = by_pos
    return _from_positions(by_pos, rank)


#: The fixed-order walks per table model (the last few models), by the tasks' payloads and
#: distances in rank order, the start SOC and the reserve: a pure function of these (the model
#: answers a task by its payload and distance), asked again by every re-plan of the same tasks
#: (the fresh battery's from SOC 1.0 whatever the current SOC). Each model is kept with its
#: walks, so that a reused id cannot match. Beside them, per (payloads and distances, reserve),
#: the start SOCs walked so far in increasing order with their answers (:func:`_bracketed`).
_Walks = dict[tuple[Any, ...], list[bool]]
_Series = tuple[list[float], list[list[bool]]]
_WALKED: dict[int, tuple[CostModel, _Walks, dict[tuple[Any, ...], _Series]]] = {}
_WALKED_MAX = 256  # walks per model (at most 8 kB each, at 10 tasks), and series per model
_WALKED_MODELS = 4
#: Start SOCs walked per series (then it keeps only the ends of its runs, :func:`_prune`).
_SERIES_MAX = 64


_WALKED_LOCK = threading.Lock()


def _walked(cost: CostModel) -> tuple[_Walks, dict[tuple[Any, ...], _Series]]:
    with _WALKED_LOCK:  # the service plans in several threads
        hit = _WALKED.get(id(cost))
        if hit is None or hit[0] is not cost:
            if len(_WALKED) >= _WALKED_MODELS:
                _WALKED.pop(next(iter(_WALKED)))
            hit = _WALKED[id(cost)] = (cost, {}, {})
        return hit[1], hit[2]


def _bracketed(series: _Series, soc0: float) -> list[bool] | None:
    """The walk from ``soc0`` when the nearest start SOCs walked below and above it gave the
    same answer, else None. Under the monotonicity condition the walk itself relies on
    (:mod:`planner.schedule.order`: a task that completes from ``s`` completes from any higher
    ``s`` and ends no lower), a subset feasible from the lower SOC is feasible from ``soc0``,
    and one infeasible from the higher SOC is infeasible from ``soc0``: when both answers are
    the same list, it is the answer from ``soc0`` (a re-plan's start SOC between two earlier
    ones; ``tests/planner/test_sorties_partition.py`` compares it with the walk)."""
    socs, found = series
    i = bisect.bisect_left(socs, soc0)
    if 0 < i < len(socs) and found[i - 1] == found[i]:
        return found[i]
    return None


def _add_walk(series: _Series, soc0: float, by_pos: list[bool]) -> None:
    socs, found = series
    i = bisect.bisect_left(socs, soc0)
    if i < len(socs) and socs[i] == soc0:
        return
    socs.insert(i, soc0)
    found.insert(i, by_pos)
    if len(socs) > _SERIES_MAX:
        _prune(series, soc0)


def _prune(series: _Series, soc0: float) -> None:
    """Keep only the first and last start SOC of every run of equal answers; when even those
    are more than half of :data:`_SERIES_MAX`, the half of them nearest ``soc0`` (the SOC just
    walked: a vehicle's next re-plan starts near its last). A SOC inside a run stays bracketed
    by the run's ends: :func:`_bracketed` needs *some* walked SOC below and above with the same
    answer, not the nearest ones. So a series keeps what it learnt of where the answer changes,
    and a vehicle's re-plans find fewer and fewer SOCs to walk (until session 12 a full series
    was cleared and learnt again from nothing)."""
    socs, found = series
    last = len(socs) - 1
    keep = [
        i
        for i in range(len(socs))
        if i in (0, last) or found[i] != found[i - 1] or found[i] != found[i + 1]
    ]
    half = _SERIES_MAX // 2
    if len(keep) > half:
        at = bisect.bisect_left([socs[i] for i in keep], soc0)
        start = min(max(0, at - half // 2), len(keep) - half)
        keep = keep[start : start + half]
    socs[:] = [socs[i] for i in keep]
    found[:] = [found[i] for i in keep]


def _from_positions(by_pos: list[bool], rank: Sequence[int]) -> list[bool]:
    """``by_pos`` (masks over rank positions) as masks over the group's task indices."""
    if list(rank) == list(range(len(rank))):
        return list(by_pos)
    out = np.zeros(len(by_pos), dtype=bool)
    out[_task_masks(tuple(rank))] = by_pos
    result: list[bool] = out.tolist()
    return result


@functools.lru_cache(maxsize=256)
def _task_masks(rank: tuple[int, ...]) -> IntArray:
    """The task-index mask of every rank-position mask (bit r → bit ``rank[r]``)."""
    pos = np.arange(1 << len(rank), dtype=np.int64)
    out = np.zeros(pos.shape[0], dtype=np.int64)
    for r, j in enumerate(rank):
        out |= ((pos >> r) & 1) << j
    out.flags.writeable = False
    return out


def _exact_partition(
    n: int, feas_fresh: list[bool], feas_current: list[bool]
) -> tuple[int, list[int]] | None:
    """Fewest fresh batteries covering all tasks; returns (swaps, [current-battery mask, fresh
    masks...]) or None when some task fits no battery."""
    full = (1 << n) - 1
    inf = n + 1
    cover, choice = cover_table(n, feas_fresh)
    best_total, best_first = inf, -1
    sub = full
    while True:  # the current battery takes a subset `sub` first (possibly none)
        if feas_current[sub]:
            total = cover[full ^ sub]
            if total < best_total or (
                total == best_total and sub.bit_count() > best_first.bit_count()
            ):
                best_total, best_first = total, sub
        if sub == 0:
            break
        sub = (sub - 1) & full
    if best_total >= inf:
        return None
    masks = [best_first]
    s = full ^ best_first
    while s:
        masks.append(choice[s])
        s ^= choice[s]
    return best_total, masks


def sorties_for(
    cost: CostModel,
    tasks: Sequence[Task],
    policy: str,
    initial: float,
    reserve: float,
    safety: Any = None,
    memo: ChainMemo | None = None,
) -> tuple[tuple[Sortie, ...], str, tuple[TaskId, ...]]:
    # With a safety rule the subsets are searched on the corrected cost without the k·σ term
    # and each sortie's rows are then decided with it (a sortie may show a NO-GO row).
    # ``memo``: the request's chains so far (rows shared by prefix, planner.schedule.chaining).
    memo = ChainMemo() if memo is None else memo
    n = len(tasks)
    # A task that is not GO alone on a full battery cannot be delivered by any sortie.
    singles = [(tasks, (i,), 1.0) for i in range(n)]
    alone = [c[0].go for c in chains(cost, singles, reserve, 0.0, safety, memo)]
    unservable = tuple(tasks[i].id for i in range(n) if not alone[i])
    servable = [i for i in range(n) if alone[i]]
    if not servable:
        return (), "none", unservable
    sub = [tasks[i] for i in servable]
    if n > EXACT_LIMIT:  # the shared DP is over the servable tasks alone (or not used)
        tasks, servable = sub, list(range(len(sub)))
    # the exact policies' orders of the sorties and of the first-fit trials are read from one
    # subset DP per start SOC over all the tasks (shared with the plan's own order)
    known: dict[tuple[tuple[TaskId, ...], float], tuple[int, ...]] = {}
    if len(sub) <= min(SORTIE_EXACT_LIMIT, EXACT_LIMIT):
        fresh = _feasible_subsets(cost, tasks, servable, policy, 1.0, reserve)
        current = (
            fresh
            if initial == 1.0
            else _feasible_subsets(cost, tasks, servable, policy, initial, reserve)
        )
        found = _exact_partition(len(sub), fresh, current)
        if found is None:  # cannot happen: every servable task fits a fresh battery alone
            raise InfeasibleScheduleError("no partition into sorties found")
        groups = [[servable[b] for b in range(len(sub)) if m >> b & 1] for m in found[1]]
        how = "exact"
    else:
        groups = _first_fit(cost, tasks, servable, policy, initial, reserve, known, memo)
        how = "first-fit (heuristic)"
    jobs, batteries = [], []
    for k, members in enumerate(groups):
        if not members:
            continue
        group = [tasks[j] for j in members]
        soc0 = initial if k == 0 else 1.0
        order = known.get((tuple(t.id for t in group), soc0))
        if order is None:
            order = _group_order(cost, tasks, members, policy, soc0)
        jobs.append((group, order, soc0))
        batteries.append("current" if k == 0 else "fresh")
    planned = chains(cost, jobs, reserve, 0.0, safety, memo)  # one validity bound for all sorties
    out = tuple(
        Sortie(j + 1, battery, job[2], rows)
        for j, (battery, job, rows) in enumerate(zip(batteries, jobs, planned, strict=True))
    )
    return out, how, unservable


def _group_order(
    cost: CostModel, tasks: Sequence[Task], members: Sequence[int], policy: str, soc0: float
) -> tuple[int, ...]:
    """The policy's order of the group ``[tasks[j] for j in members]`` from ``soc0`` (indices
    into the group); the exact policies read it from the shared DP over ``tasks``."""
    if len(tasks) <= EXACT_LIMIT and policy in ("optimal", "worst"):
        dp = shared_dp(cost, tasks, soc0, "max" if policy == "optimal" else "min", members)
        return exact_order_of(dp, tasks, members).order
    return _order_for(cost, [tasks[j] for j in members], policy, soc0).order


def _first_fit(
    cost: CostModel,
    tasks: Sequence[Task],
    servable: Sequence[int],
    policy: str,
    initial: float,
    reserve: float,
    known: dict[tuple[tuple[TaskId, ...], float], tuple[int, ...]],
    memo: ChainMemo,
) -> list[list[int]]:
    """First-fit of the tasks ``servable`` (indices into ``tasks``) in the policy's rank order
    (given order for ``given``, HLF otherwise); returns each sortie's task indices.

    Sortie 0 is the current battery (it may stay empty); every later one starts full. A task
    joins the first sortie that stays all-GO when planned with the policy. ``known`` gets the
    order found for each sortie as it grew (optimal / worst), by (task ids, start SOC), when it
    was chained; a trial decided from the DP's end SOCs (:mod:`planner.schedule.trial_dp`) is
    not chained, and its sortie's order is read from the DP at the end.
    """

    def sequence(members: list[int], soc0: float) -> tuple[PlannedTask, ...]:
        group = [tasks[j] for j in members]
        order = _group_order(cost, tasks, members, policy, soc0)
        known[(tuple(t.id for t in group), soc0)] = order
        return chain(cost, group, order, soc0, reserve, memo=memo)

    def chained(members: list[int], soc0: float) -> tuple[bool, float]:
        rows = sequence(members, soc0)
        end = rows[-1].soc_end if rows[-1].soc_end is not None else -math.inf
        return all(row.go for row in rows), end

    sub = [tasks[j] for j in servable]
    rank = range(len(sub)) if policy == "given" else hlf_order(sub)
    groups: list[list[int]] = [[]]
    ends: list[float] = [initial]
    # the exact policies' trials decided from the DP's end SOCs where that is exact
    # (planner.schedule.trial_dp); ``from_dp[g]``: ends[g] is the DP's value, not a chain's
    judge = trial_judge(cost, tasks, servable, policy, initial, reserve)
    from_dp = [False]
    bound = getattr(cost, "delta_lower_bound", None)  # optional: cheap rejects
    for r in rank:
        i = servable[r]
        task = tasks[i]
        floor = bound(task.payload_kg, task.distance_m) if bound is not None else 0.0
        placed = False
        if policy in ("hlf", "given"):
            # The task goes last in the sortie's order: one vectorised query over every open
            # sortie's end SOC, then the first that stays GO.
            start = np.asarray(ends, dtype=np.float64)
            low, high = cost.soc_range
            cand = np.flatnonzero((start - floor >= reserve) & (start >= low - 1e-12))
            if cand.size:
                end, hits = cost.best_end_soc(
                    task.payload_kg, task.distance_m, np.minimum(start[cand], high)
                )
                fits = np.flatnonzero(~hits & (end >= reserve))
                if fits.size:
                    g = int(cand[fits[0]])
                    groups[g].append(i)
                    ends[g] = float(end[fits[0]])
                    placed = True
        else:  # optimal / worst: re-plan the sortie with the task added
            for g, members in enumerate(groups):
                soc0 = initial if g == 0 else 1.0
                if from_dp[g] and judge is not None and judge.near_reserve(ends[g] - floor):
                    ends[g] = chained(members, soc0)[1]  # the chain's own end decides here
                    from_dp[g] = False
                if ends[g] - floor < reserve:
                    continue
                trial = [*members, i]
                found = judge.outcome(trial, soc0) if judge is not None else None
                go, end_soc = chained(trial, soc0) if found is None else found
                if not go:
                    continue
                members.append(i)
                ends[g], from_dp[g] = end_soc, found is not None
                placed = True
                break
        if not placed:
            groups.append([i])
            found = judge.outcome([i], 1.0) if judge is not None else None
            ends.append(chained([i], 1.0)[1] if found is None else found[1])
            from_dp.append(found is not None)
    return groups
