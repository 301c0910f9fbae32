"""Task orders: heaviest-longest-first, exact optimum and worst case by dynamic programming.

Notation: a task j started at effective SOC s ends at ``e_j(s)`` (best battery-aware speed at
``s``) or *fails* (the battery reaches cut-off, or ``s`` is outside the model's range).

**Monotonicity condition.** For every task, ``e_j`` is non-decreasing in ``s`` and a task that
completes from ``s`` also completes from any higher ``s``. Under it the best (worst) end SOC of
a set S of tasks done in any order satisfies the Bellman recursion over subsets

    f(S) = max_{j ∈ S} e_j(f(S \\ {j}))        (min for the worst case)

because a higher start SOC never hurts the tasks still to come; this makes the ``optimal`` and
``worst`` policies exact with 2ⁿ states and n·2ⁿ⁻¹ transitions, evaluated layer by layer with
vectorised queries (:meth:`CostModel.best_end_soc`). :func:`check_monotonicity` tests the condition
on a model; the tests run it on the ΔSOC tables the project ships.

**Order key.** Orders are compared by ``(k, s_k)``: the number k of tasks done before the first
failure, then the SOC after them (``s_n`` = final SOC when all complete). ``optimal`` maximises
the key, ``worst`` minimises it; :func:`brute_force_order` does the same over all n! orders.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.errors import OutOfTableError, ParameterError
from planner.schedule.cost import CostModel
from planner.schedule.tasks import Task
from planner.types import BoolArray, FloatArray, IntArray

__all__ = [
    "EXACT_LIMIT",
    "LOCAL_SEARCH_LIMIT",
    "OrderResult",
    "brute_force_order",
    "chain_key",
    "check_monotonicity",
    "fixed_order_feasible",
    "fixed_order_values",
    "hlf_order",
    "optimal_order",
    "subset_values",
    "worst_order",
]

#: Largest task count for which ``optimal`` and ``worst`` are exact (2ⁿ DP states).
EXACT_LIMIT = 14
#: Largest task count for the adjacent-swap improvement of the fallback.
LOCAL_SEARCH_LIMIT = 64


@dataclass(frozen=True, slots=True)
class OrderResult:
    """An order of task indices and how it was found.

    Attributes
    ----------
    order : tuple of int
        Indices into the task list, first task first.
    method : str
        ``"hlf"``, ``"given"``, ``"exact-dp"``, ``"hlf+adjacent-swaps (heuristic)"``,
        ``"hlf (heuristic)"`` or ``"lightest-shortest-first (heuristic)"``.
    exact : bool
        True when the order is proven to reach the policy's objective.
    key : tuple of (int, float)
        ``(tasks done before the first failure, SOC after them)`` of the order. [-, 1]
    """

    order: tuple[int, ...]
    method: str
    exact: bool
    key: tuple[int, float]


def hlf_order(tasks: Sequence[Task]) -> tuple[int, ...]:
    """Heaviest-longest-first: payload descending, then distance descending (seed VI-D4).

    Ties keep the given order (stable sort).
    """
    return tuple(
        sorted(range(len(tasks)), key=lambda i: (-tasks[i].payload_kg, -tasks[i].distance_m))
    )


def _step(cost: CostModel, task: Task, soc: FloatArray) -> FloatArray:
    """End SOC per start SOC; −inf where the task fails (cut-off or start outside the model)."""
    end, hits = cost.best_end_soc(task.payload_kg, task.distance_m, soc)
    bad = hits | ~np.isfinite(end)
    return np.where(bad, -np.inf, end)


def chain_key(
    cost: CostModel, tasks: Sequence[Task], order: Sequence[int], soc0: float
) -> tuple[int, float]:
    """Order key ``(k, s_k)`` of one order, chaining scalar :meth:`CostModel.best_speed` calls."""
    soc = soc0
    low, high = cost.soc_range
    for k, i in enumerate(order):
        if not low - 1e-12 <= soc <= high + 1e-12:
            return k, soc
        choice = cost.best_speed(tasks[i].payload_kg, tasks[i].distance_m, soc)
        if choice.hits_cutoff or not math.isfinite(choice.soc_end):
            return k, soc
        soc = float(choice.soc_end)
    return len(order), soc


def _popcount(n: int) -> IntArray:
    idx = np.arange(1 << n, dtype=np.int64)
    pc = np.zeros(1 << n, dtype=np.int64)
    for b in range(n):
        pc += (idx >> b) & 1
    return pc


def subset_values(
    cost: CostModel, tasks: Sequence[Task], soc0: float, mode: str = "max"
) -> tuple[FloatArray, IntArray]:
    """Best (``mode="max"``) or worst (``"min"``) end SOC of every subset, by DP over subsets.

    Returns ``(value, last)`` over the 2ⁿ subset masks (bit i = ``tasks[i]``): ``value[S]`` is
    the highest (lowest) SOC after doing the tasks of S in some order, −inf where S cannot be
    completed (max) or where some order of S fails (min); ``last[S]`` the task done last on that
    path (−1 for the empty set). Exact under the monotonicity condition (module docstring).

    Raises
    ------
    ParameterError
        For an unknown mode or more than :data:`EXACT_LIMIT` tasks.
    """
    if mode not in ("max", "min"):
        raise ParameterError(f"mode must be 'max' or 'min', got {mode!r}")
    n = len(tasks)
    if n > EXACT_LIMIT:
        raise ParameterError(f"tasks: exact subset DP is limited to {EXACT_LIMIT}, got {n}")
    size = 1 << n
    fill = -np.inf if mode == "max" else np.inf
    value = np.full(size, fill)
    value[0] = soc0
    last = np.full(size, -1, dtype=np.int64)
    pc = _popcount(n)
    idx = np.arange(size, dtype=np.int64)
    for k in range(n):
        layer = idx[pc == k]
        if mode == "max":
            layer = layer[np.isfinite(value[layer])]
        if layer.size == 0:
            break
        for j in range(n):
            src = layer[((layer >> j) & 1) == 0]
            if src.size == 0:
                continue
            start = value[src]
            end = np.full(src.size, -np.inf)
            live = np.isfinite(start)
            if live.any():
                end[live] = _step(cost, tasks[j], start[live])
            dst = src | (1 << j)
            better = end > value[dst] if mode == "max" else end < value[dst]
            value[dst[better]] = end[better]
            last[dst[better]] = j
    if mode == "min":
        value[np.isposinf(value)] = -np.inf  # unreachable cannot happen, but keep −inf = fail
    return value, last


def _path(last: IntArray, mask: int) -> list[int]:
    order: list[int] = []
    while mask:
        j = int(last[mask])
        order.append(j)
        mask ^= 1 << j
    order.reverse()
    return order


def _append_rest(order: list[int], tasks: Sequence[Task]) -> tuple[int, ...]:
    done = set(order)
    return tuple(order + [i for i in hlf_order(tasks) if i not in done])


def optimal_order(cost: CostModel, tasks: Sequence[Task], soc0: float) -> OrderResult:
    """The order with the largest key ``(k, s_k)``: all tasks done with the highest final SOC.

    Exact (DP over subsets) up to :data:`EXACT_LIMIT` tasks; beyond that a labelled heuristic:
    heaviest-longest-first improved by adjacent swaps (up to :data:`LOCAL_SEARCH_LIMIT` tasks),
    else plain heaviest-longest-first. If no order completes every task, the tasks of the best
    completable subset come first and the rest follow heaviest-longest-first.
    """
    n = len(tasks)
    if n <= EXACT_LIMIT:
        value, last = subset_values(cost, tasks, soc0, "max")
        pc = _popcount(n)
        reach = np.isfinite(value)
        best_k = int(pc[reach].max())
        cand = np.flatnonzero(reach & (pc == best_k))
        mask = int(cand[np.argmax(value[cand])])
        found = _append_rest(_path(last, mask), tasks)
        return OrderResult(found, "exact-dp", True, (best_k, float(value[mask])))
    order = list(hlf_order(tasks))
    key = chain_key(cost, tasks, order, soc0)
    if n > LOCAL_SEARCH_LIMIT:
        return OrderResult(tuple(order), "hlf (heuristic)", False, key)
    for _ in range(n):  # passes; stops when a pass finds no improvement
        improved = False
        for i in range(n - 1):
            trial = [*order[:i], order[i + 1], order[i], *order[i + 2 :]]
            trial_key = chain_key(cost, tasks, trial, soc0)
            if trial_key > key:
                order, key, improved = trial, trial_key, True
        if not improved:
            break
    return OrderResult(tuple(order), "hlf+adjacent-swaps (heuristic)", False, key)


def worst_order(cost: CostModel, tasks: Sequence[Task], soc0: float) -> OrderResult:
    """The order with the smallest key ``(k, s_k)`` (for analysis): the earliest failure, else
    the lowest final SOC.

    Exact up to :data:`EXACT_LIMIT` tasks (layered min-DP, failures detected layer by layer);
    beyond that lightest-shortest-first (the reverse of HLF), labelled heuristic.
    """
    n = len(tasks)
    if n > EXACT_LIMIT:
        order = tuple(reversed(hlf_order(tasks)))
        return OrderResult(
            order, "lightest-shortest-first (heuristic)", False, chain_key(cost, tasks, order, soc0)
        )
    value, last = subset_values(cost, tasks, soc0, "min")
    pc = _popcount(n)
    idx = np.arange(1 << n, dtype=np.int64)
    for k in range(n):
        layer = idx[(pc == k) & np.isfinite(value)]
        best: tuple[float, int, int] | None = None
        for j in range(n):
            src = layer[((layer >> j) & 1) == 0]
            if src.size == 0:
                continue
            fails = ~np.isfinite(_step(cost, tasks[j], value[src]))
            if fails.any():
                cand = src[fails]
                m = int(cand[np.argmin(value[cand])])
                if best is None or value[m] < best[0]:
                    best = (float(value[m]), m, j)
        if best is not None:
            soc_k, mask, j = best
            prefix = [*_path(last, mask), j]
            return OrderResult(_append_rest(prefix, tasks), "exact-dp", True, (k, soc_k))
    full = (1 << n) - 1
    return OrderResult(tuple(_path(last, full)), "exact-dp", True, (n, float(value[full])))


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

    # subsets found infeasible (their supersets are too); a superset of one already here is
    # not added, so the list holds only subsets no other one in it explains
    bad: list[int] = []

    def known_bad(mask: int) -> bool:
        for b in bad:
            if b & mask == b:
                return True
        return False

    def visit(mask: int, s: float, r0: int) -> None:
        feasible[mask] = True
        t, chained = s, mask
        for r in range(r0, n):
            chained |= bits[r]
            if known_bad(chained):
                break
            t = end(r, t)
            if t == -math.inf:
                bad.append(chained)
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
                bad.append(child)
            else:
                visit(child, e, r + 1)

    if math.isfinite(soc0):
        visit(0, float(soc0), 0)
    return feasible


def brute_force_order(
    cost: CostModel, tasks: Sequence[Task], soc0: float, mode: str = "max"
) -> tuple[tuple[int, ...], tuple[int, float]]:
    """Best (``"max"``) or worst (``"min"``) order by trying all n! orders (a reference).

    All orders are chained at once, position by position, with vectorised
    :meth:`CostModel.best_end_soc` queries; keys are compared as ``(k, s_k)``. Ties go to the
    first order in lexicographic order.
    """
    n = len(tasks)
    if n == 0:
        raise ParameterError("tasks: the task list is empty")
    if n > 9:
        raise ParameterError(f"tasks: brute force is limited to 9 tasks, got {n}")
    perms = np.array(list(itertools.permutations(range(n))), dtype=np.int64)
    soc = np.full(perms.shape[0], float(soc0))
    done = np.zeros(perms.shape[0], dtype=np.int64)
    alive = np.ones(perms.shape[0], dtype=bool)
    for pos in range(n):
        for j in range(n):
            sel = alive & (perms[:, pos] == j)
            if not sel.any():
                continue
            end = _step(cost, tasks[j], soc[sel])
            ok = np.isfinite(end)
            rows = np.flatnonzero(sel)
            soc[rows[ok]] = end[ok]
            done[rows[ok]] += 1
            alive[rows[~ok]] = False
    # Lexicographic (k, s_k): k dominates; s_k ∈ [0, 1] breaks ties.
    score = done.astype(np.float64) * 4.0 + soc
    i = int(np.argmax(score)) if mode == "max" else int(np.argmin(score))
    return tuple(int(x) for x in perms[i]), (int(done[i]), float(soc[i]))


def check_monotonicity(
    cost: CostModel, tasks: Sequence[Task], soc: Sequence[float] | None = None, tol: float = 1e-12
) -> list[tuple[Task, float]]:
    """Where the monotonicity condition fails: ``(task, soc)`` pairs (empty list: it holds).

    On the start SOCs ``soc`` (default: 401 points across the model's range), checks for each
    task that the end SOC does not fall as the start SOC rises (by more than ``tol``), and that
    once the task completes it keeps completing at higher start SOCs.
    """
    low, high = cost.soc_range
    grid: FloatArray = (
        np.linspace(low, high, 401) if soc is None else np.sort(np.asarray(soc, dtype=np.float64))
    )
    out: list[tuple[Task, float]] = []
    for task in tasks:
        end, hits = cost.best_end_soc(task.payload_kg, task.distance_m, grid)
        ok: BoolArray = ~hits & np.isfinite(end)
        for i in range(1, grid.size):
            if ok[i - 1] and not ok[i]:
                out.append((task, float(grid[i])))
            elif ok[i - 1] and ok[i] and end[i] < end[i - 1] - tol:
                out.append((task, float(grid[i])))
    return out
