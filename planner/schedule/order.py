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

import math
from collections.abc import Sequence
from dataclasses import dataclass

from planner.errors import ParameterError
from planner.schedule.cost import CostModel
from planner.schedule.order_check import brute_force_order, check_monotonicity
from planner.schedule.order_fixed import fixed_order_feasible, fixed_order_values
from planner.schedule.subset_dp import EXACT_LIMIT, SubsetDP, subset_dp
from planner.schedule.subset_dp import step as _step  # noqa: F401 (kept for callers)
from planner.schedule.subset_memo import shared_dp
from planner.schedule.tasks import Task
from planner.types import FloatArray, IntArray

__all__ = [
    "EXACT_LIMIT",
    "LOCAL_SEARCH_LIMIT",
    "OrderResult",
    "brute_force_order",
    "chain_key",
    "check_monotonicity",
    "exact_order_of",
    "fixed_order_feasible",
    "fixed_order_values",
    "hlf_order",
    "optimal_order",
    "subset_values",
    "worst_order",
]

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
    dp = subset_dp(cost, tasks, soc0, mode)
    return dp.value, dp.last


def _append_rest(order: list[int], tasks: Sequence[Task]) -> tuple[int, ...]:
    if len(order) == len(tasks):  # every task on the path (``order`` is a permutation)
        return tuple(order)
    done = set(order)
    return tuple(order + [i for i in hlf_order(tasks) if i not in done])


def exact_order_of(dp: SubsetDP, tasks: Sequence[Task], members: Sequence[int]) -> OrderResult:
    """:func:`optimal_order` (a ``"max"`` ``dp``) or :func:`worst_order` (``"min"``) of the group
    ``[tasks[j] for j in members]`` from ``dp.soc0``, read from ``dp``, a DP over ``tasks``: the
    same answer as the group's own DP (:class:`SubsetDP`). Indices are into the group."""
    group = [tasks[j] for j in members]
    if dp.mode == "max":
        path, key = dp.best_of(members)
    else:
        path, key = dp.worst_of(members)
        if key[0] == len(members):
            return OrderResult(tuple(path), "exact-dp", True, key)
    return OrderResult(_append_rest(path, group), "exact-dp", True, key)


def optimal_order(cost: CostModel, tasks: Sequence[Task], soc0: float) -> OrderResult:
    """The order with the largest key ``(k, s_k)``: all tasks done with the highest final SOC.

    Exact (DP over subsets) up to :data:`EXACT_LIMIT` tasks; beyond that a labelled heuristic:
    heaviest-longest-first improved by adjacent swaps (up to :data:`LOCAL_SEARCH_LIMIT` tasks),
    else plain heaviest-longest-first. If no order completes every task, the tasks of the best
    completable subset come first and the rest follow heaviest-longest-first. The DP is shared
    with the plan's sorties (:func:`planner.schedule.subset_memo.shared_dp`).
    """
    n = len(tasks)
    if n <= EXACT_LIMIT:
        return exact_order_of(shared_dp(cost, tasks, soc0, "max"), tasks, range(n))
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
    return exact_order_of(shared_dp(cost, tasks, soc0, "min"), tasks, range(n))
