"""Plans: ordered tasks with the battery-aware and the classic prediction side by side.

A plan chains the tasks as the seed paper does (Section VI-C3): task i starts at the effective
SOC its predecessor ended at, flies at the battery-aware best speed for *its own* start SOC, and
ends at ``soc_start − ΔSOC``. The classic (linear, SOC-independent) model is chained the same way
from the same initial SOC with its own best speed (the minimum-energy speed).

Go/no-go (before each task): GO when the predicted end SOC is at or above the reserve and the
battery does not reach cut-off during the task; otherwise NO-GO with the reason and the margin
``soc_end − reserve_soc``. The classic model gets the same test without the cut-off (it has none;
its end SOC below 0 means "runs out").

Once a task is NO-GO the rest of the plan is still predicted *as if flown* (so the operator sees
where the battery would run flat, as in the seed's Figs. 11–12) until a task reaches cut-off or
the SOC leaves the model's range; tasks after that have no prediction. Since the SOC only falls
along a plan, every task after the first NO-GO is NO-GO as well, and the safely feasible tasks
are the ones before it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from planner.errors import InfeasibleScheduleError, ParameterError
from planner.schedule.chaining import ChainMemo, chain, chains
from planner.schedule.cost import CostModel
from planner.schedule.decision import (
    DEFAULT_RESERVE_SOC,
    Decision,
    check_soc,
    decide,
    go_no_go_cost,
)
from planner.schedule.order import (
    OrderResult,
    hlf_order,
    optimal_order,
    worst_order,
)
from planner.schedule.plan_rows import ClassicPrediction, Plan, PlannedTask, Sortie
from planner.schedule.tasks import Task, validate_task_list

__all__ = [
    "DEFAULT_RESERVE_SOC",
    "POLICIES",
    "SORTIE_EXACT_LIMIT",
    "ClassicPrediction",
    "Decision",
    "Plan",
    "PlannedTask",
    "Sortie",
    "chain",
    "chains",
    "decide",
    "go_no_go_cost",
    "plan_cost",
    "plan_sorties_cost",
]

POLICIES = ("hlf", "optimal", "given", "worst")
#: Largest task count for which the fewest-sorties partition is exact (O(3ⁿ) subset cover).
SORTIE_EXACT_LIMIT = 10


def _order_for(cost: CostModel, tasks: Sequence[Task], policy: str, soc0: float) -> OrderResult:
    # The key of a fixed order is not needed for planning; (-1, nan) marks "not computed".
    if policy == "hlf":
        return OrderResult(hlf_order(tasks), "hlf", True, (-1, math.nan))
    if policy == "given":
        return OrderResult(tuple(range(len(tasks))), "given", True, (-1, math.nan))
    if policy == "optimal":
        return optimal_order(cost, tasks, soc0)
    return worst_order(cost, tasks, soc0)


def _validate(
    cost: CostModel, tasks: Sequence[Task], policy: str, initial_soc: float, reserve_soc: float
) -> tuple[list[Task], float, float]:
    if policy not in POLICIES:
        raise ParameterError(f"policy must be one of {', '.join(POLICIES)}, got {policy!r}")
    initial = check_soc("initial_soc", initial_soc)
    reserve = check_soc("reserve_soc", reserve_soc, upper_open=True)
    checked = validate_task_list(tasks)
    for task in checked:
        cost.check_task(task)
    return checked, initial, reserve


def _sequence(
    cost: CostModel,
    tasks: Sequence[Task],
    policy: str,
    initial_soc: float,
    reserve_soc: float,
    ground_time_s: float = 0.0,
    safety: Any = None,
    memo: ChainMemo | None = None,
) -> tuple[tuple[PlannedTask, ...], str]:
    result = _order_for(cost, tasks, policy, initial_soc)
    rows = chain(cost, tasks, result.order, initial_soc, reserve_soc, ground_time_s, safety, memo)
    return rows, result.method


def plan_cost(
    tasks: Sequence[Task],
    cost: CostModel,
    *,
    policy: str = "hlf",
    initial_soc: float = 1.0,
    reserve_soc: float = DEFAULT_RESERVE_SOC,
    sorties: bool = True,
    ground_time_s: float = 0.0,
    safety: Any = None,
) -> Plan:
    """:func:`planner.schedule.plan` on any :class:`CostModel`.

    ``safety``: a :class:`planner.safety.SafetyInputs` (the uncertain-estimate rule, the
    vehicle's consumption multiplier, the validity envelope, a block); None: the paper's rule.
    """
    if safety is not None:
        cost, safety = safety.bind(cost)
    checked, initial, reserve = _validate(cost, tasks, policy, initial_soc, reserve_soc)
    if not (isinstance(ground_time_s, int | float) and math.isfinite(ground_time_s)) or (
        ground_time_s < 0
    ):
        raise ParameterError(f"ground_time_s must be a finite number ≥ 0, got {ground_time_s!r}")
    # one request's chains share their rows by prefix (the plan's order, the sorties' trials)
    memo = ChainMemo()
    ground = float(ground_time_s)
    rows, method = _sequence(cost, checked, policy, initial, reserve, ground, safety, memo)
    plan0 = Plan(policy, method, initial, reserve, rows, model_hash=cost.content_hash)
    if plan0.all_go:
        single = (Sortie(1, "current", initial, rows),)
        return Plan(policy, method, initial, reserve, rows, single, "single", (), cost.content_hash)
    if not sorties:
        return Plan(
            policy, method, initial, reserve, rows, (), "not computed", (), cost.content_hash
        )
    from planner.schedule.sorties import sorties_for

    found, how, unservable = sorties_for(cost, checked, policy, initial, reserve, safety, memo)
    return Plan(policy, method, initial, reserve, rows, found, how, unservable, cost.content_hash)


def plan_sorties_cost(
    tasks: Sequence[Task],
    cost: CostModel,
    *,
    policy: str = "hlf",
    initial_soc: float = 1.0,
    reserve_soc: float = DEFAULT_RESERVE_SOC,
) -> tuple[Sortie, ...]:
    """Sorties that deliver every task (see :func:`planner.schedule.plan_sorties`)."""
    checked, initial, reserve = _validate(cost, tasks, policy, initial_soc, reserve_soc)
    from planner.schedule.sorties import sorties_for

    found, _, unservable = sorties_for(cost, checked, policy, initial, reserve)
    if unservable:
        raise InfeasibleScheduleError(
            "task(s) " + ", ".join(repr(t) for t in unservable) + " cannot be delivered even "
            f"alone on a full battery with reserve {reserve:.2f}"
        )
    return found
