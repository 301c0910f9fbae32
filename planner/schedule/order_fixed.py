"""Feasibility of subsets done in a fixed relative order (the ``hlf`` and ``given`` sorties).

Split from :mod:`planner.schedule.order` (which re-exports both functions); the monotonicity
condition they rely on is stated there.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np

from planner.errors import OutOfTableError, ParameterError
from planner.schedule.cost import CostModel
from planner.schedule.subset_dp import EXACT_LIMIT
from planner.schedule.subset_dp import step as _step
from planner.schedule.tasks import Task
from planner.types import FloatArray, IntArray

__all__ = ["fixed_order_feasible", "fixed_order_values"]


def fixed_order_values(
    cost: CostModel,
    tasks: Sequence[Task],
    rank: Sequence[int],
    soc0: float,
    *,
    floor_soc: float | None = None,
) -> FloatArray:
    """End SOC of every subset done in the fixed relative order ``rank`` (−inf on failure).

    ``rank`` lists task indices first to last (e.g. :func:`hlf_order`); ``value[S]`` is the SOC
    after the tasks of S in that order. 2ⁿ vectorised evaluations in n calls.

    With ``floor_soc`` only the answer to "is ``value[S] ≥ floor_soc``?" is kept: a subset
    whose SOC before its last task, less that task's lower bound of ΔSOC
    (``cost.delta_lower_bound`` when the model has one, else 0), is already below
    ``floor_soc`` is not evaluated and gets −inf. Since the SOC only falls along a plan, such a
    subset ends below ``floor_soc`` anyway, so ``value >= floor_soc`` is the same array as
    without the floor (``tests/planner/test_schedule_fast.py``); the work shrinks to the
    subsets that can still end above it.
    """
    n = len(tasks)
    if n > EXACT_LIMIT:
        raise ParameterError(f"tasks: subset evaluation is limited to {EXACT_LIMIT}, got {n}")
    bound = getattr(cost, "delta_lower_bound", None) if floor_soc is not None else None
    by_rank = np.full(1, soc0)
    for j in rank:  # by_rank is indexed by masks over rank positions
        start = by_rank
        end = np.full(start.size, -np.inf)
        live = np.isfinite(start)
        if floor_soc is not None:
            task = tasks[j]
            lower = max(0.0, bound(task.payload_kg, task.distance_m)) if bound else 0.0
            live &= start - lower >= floor_soc
        if live.any():
            end[live] = _step(cost, tasks[j], start[live])
        by_rank = np.concatenate([by_rank, end])
    # Translate rank-position masks to task-index masks.
    size = 1 << n
    pos = np.arange(size, dtype=np.int64)
    task_mask = np.zeros(size, dtype=np.int64)
    for r, j in enumerate(rank):
        task_mask |= ((pos >> r) & 1) << j
    value = np.empty(size)
    value[task_mask] = by_rank
    return value


@functools.cache
def _masks(n: int) -> IntArray:
    out = np.arange(1 << n, dtype=np.int64)
    out.flags.writeable = False
    return out


def fixed_order_feasible(
    cost: CostModel,
    tasks: Sequence[Task],
    rank: Sequence[int],
    soc0: float,
    floor_soc: float,
) -> list[bool]:
    """For every subset mask: does the subset, done in the fixed relative order ``rank`` from
    ``soc0``, end at or above ``floor_soc`` without failing? ``result[0]`` is True.

    The same answer as ``fixed_order_values(cost, tasks, rank, soc0, floor_soc=floor_soc) >=
    floor_soc`` (``tests/planner/test_schedule_fast.py`` compares them), found with far fewer
    queries under the monotonicity condition (module docstring): a subset of a feasible subset
    is feasible (dropping a task leaves every later task a start SOC at least as high), so a
    depth-first walk over the subsets in rank order first chains *all* the later tasks from a
    feasible node, and when that chain stays above the floor marks every extension of the node
    feasible without asking the model; only otherwise does it branch. Conversely a superset of an
    infeasible subset is infeasible (every task it shares starts no higher), so a subset that
    contains one found infeasible is skipped without a query. Each step is one scalar
    :meth:`CostModel.best_speed` (a start SOC outside :attr:`CostModel.soc_range` fails, as
    ``best_end_soc`` says), remembered per (task, start SOC). A plan of a few tasks with sortie
    advice thus costs tens of scalar queries instead of 2ⁿ vectorised ones.
    """
    n = len(tasks)
    if n > EXACT_LIMIT:
        raise ParameterError(f"tasks: subset evaluation is limited to {EXACT_LIMIT}, got {n}")
    by_pos = [tasks[j] for j in rank]
    bits = [1 << j for j in rank]
    bound = getattr(cost, "delta_lower_bound", None)
    lower = [max(0.0, bound(t.payload_kg, t.distance_m)) if bound else 0.0 for t in by_pos]
    memo: dict[tuple[int, float], float] = {}
    feasible = [False] * (1 << n)
    feasible[0] = True
    last = n - 1
    # per rank position: the highest start SOC seen failing, the lowest seen ending above the
    # floor (by monotonicity every lower start fails, every higher one succeeds)
    fails_from = [-math.inf] * n
    holds_from = [math.inf] * n

    def end(r: int, s: float) -> float:
        # SOC after the task at rank position r from s; −inf when it fails or ends below the
        # floor (the lower bound of its ΔSOC or a failure from a higher start already says so:
        # no query). For the last position only feasibility is used: +inf when a lower start
        # was seen succeeding.
        if not s - lower[r] >= floor_soc or s <= fails_from[r]:
            return -math.inf
        if r == last and s >= holds_from[r]:
            return math.inf
        key = (r, s)
        hit = memo.get(key)
        if hit is None:
            task = by_pos[r]
            try:
                c = cost.best_speed(task.payload_kg, task.distance_m, s)
            except OutOfTableError:
                hit = -math.inf
            else:
                e = float(c.soc_end)
                hit = e if not c.hits_cutoff and math.isfinite(e) and e >= floor_soc else -math.inf
            memo[key] = hit
            if hit == -math.inf:
                fails_from[r] = max(fails_from[r], s)
            else:
                holds_from[r] = min(holds_from[r], s)
        return hit

    def mark_all(mask: int, r0: int) -> None:
        later = 0
        for r in range(r0, n):
            later |= bits[r]
        sub = later
        while True:
            feasible[mask | sub] = True
            if sub == 0:
                break
            sub = (sub - 1) & later

    # subsets found infeasible and, with each, every superset of it (they are infeasible too):
    # covered[mask] says whether mask holds one found so far (one look-up, where a list of the
    # subsets found was scanned before: the same answer)
    covered = bytearray(1 << n)
    view = np.frombuffer(covered, dtype=np.uint8)
    full = (1 << n) - 1

    def add_bad(mask: int) -> None:
        if n - mask.bit_count() > 6:  # many supersets: one vectorised pass
            view[(_masks(n) & mask) == mask] = 1
            return
        sup = mask
        while sup <= full:  # the supersets of mask, in increasing order
            covered[sup] = 1
            sup = (sup + 1) | mask

    def known_bad(mask: int) -> bool:
        return bool(covered[mask])

    def visit(mask: int, s: float, r0: int) -> None:
        feasible[mask] = True
        t, chained = s, mask
        for r in range(r0, n):
            chained |= bits[r]
            if known_bad(chained):
                break
            t = end(r, t)
            if t == -math.inf:
                add_bad(chained)
                break
        else:
            mark_all(mask, r0)
            return
        for r in range(r0, n):
            child = mask | bits[r]
            if known_bad(child):
                continue
            e = end(r, s)
            if e == -math.inf:
                add_bad(child)
            else:
                visit(child, e, r + 1)

    if math.isfinite(soc0):
        visit(0, float(soc0), 0)
    return feasible
