"""Scheduling of delivery tasks: order, speed, go/no-go and sorties (seed paper VI-C3, VI-D).

>>> from planner.schedule import AnalyticCostModel, Task, plan
>>> tasks = [Task(1, 0.1, 100.0), Task(2, 0.4, 900.0), Task(3, 0.2, 500.0)]
>>> p = plan(tasks, AnalyticCostModel(), policy="hlf")
>>> p.order
[2, 3, 1]
>>> p.to_dict()["tasks"][0]["decision"]
'GO'

``plan`` and ``go_no_go`` take the ΔSOC table (:class:`planner.table.SocTable`) or any
:class:`CostModel`. They are pure and cheap (an HLF plan of a few tasks takes well under a
millisecond on a prepared table), so the executor can re-plan from every measured SOC.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

from planner.errors import ParameterError
from planner.schedule.cost import AnalyticCostModel, CostModel, SpeedChoiceLike, TaskCost
from planner.schedule.order import (
    EXACT_LIMIT,
    OrderResult,
    brute_force_order,
    chain_key,
    check_monotonicity,
    hlf_order,
    optimal_order,
    worst_order,
)
from planner.schedule.plan import (
    DEFAULT_RESERVE_SOC,
    POLICIES,
    SORTIE_EXACT_LIMIT,
    ClassicPrediction,
    Decision,
    Plan,
    PlannedTask,
    Sortie,
    decide,
    go_no_go_cost,
    plan_cost,
    plan_sorties_cost,
)
from planner.schedule.tasks import Task, TaskId, task_from_dict, tasks_from_obj

__all__ = [
    "DEFAULT_RESERVE_SOC",
    "EXACT_LIMIT",
    "POLICIES",
    "SORTIE_EXACT_LIMIT",
    "AnalyticCostModel",
    "ClassicPrediction",
    "CostModel",
    "Decision",
    "OrderResult",
    "Plan",
    "PlannedTask",
    "Sortie",
    "SpeedChoiceLike",
    "Task",
    "TaskCost",
    "TaskId",
    "as_cost_model",
    "brute_force_order",
    "chain_key",
    "check_monotonicity",
    "decide",
    "go_no_go",
    "hlf_order",
    "optimal_order",
    "plan",
    "plan_sorties",
    "task_from_dict",
    "tasks_from_obj",
    "worst_order",
]

_ADAPTERS: OrderedDict[int, tuple[Any, CostModel]] = OrderedDict()
_ADAPTER_CACHE_SIZE = 4


def as_cost_model(table: Any) -> CostModel:
    """The :class:`CostModel` for ``table``: a cost model is returned as is, a
    :class:`planner.table.SocTable` is wrapped in a (cached) ``TableCostModel``.

    Raises
    ------
    ParameterError
        When ``table`` is neither.
    """
    key = id(table)
    hit = _ADAPTERS.get(key)
    if hit is not None and hit[0] is table:  # before the (slow) runtime protocol check
        _ADAPTERS.move_to_end(key)
        return hit[1]
    if isinstance(table, CostModel):
        return table
    try:
        from planner.schedule.table_cost import TableCostModel
        from planner.table import SocTable
    except ImportError as exc:  # pragma: no cover - planner.table is part of the package
        raise ParameterError(f"table: planner.table is not available ({exc})") from exc
    if not isinstance(table, SocTable):
        raise ParameterError(
            f"table must be a planner.table.SocTable or a CostModel, got {type(table).__name__}"
        )
    adapter = TableCostModel(table)
    _ADAPTERS[key] = (table, adapter)
    while len(_ADAPTERS) > _ADAPTER_CACHE_SIZE:
        _ADAPTERS.popitem(last=False)
    return adapter


def plan(
    tasks: Sequence[Task],
    table: Any,
    *,
    policy: str = "hlf",
    initial_soc: float = 1.0,
    reserve_soc: float = DEFAULT_RESERVE_SOC,
    sorties: bool = True,
    ground_time_s: float = 0.0,
    safety: Any = None,
) -> Plan:
    """Plan ``tasks`` on the ΔSOC ``table``: order, best speed per task, go/no-go, sorties.

    Parameters
    ----------
    tasks : sequence of Task
        Non-empty, unique ids; each must be liftable and within the table's range.
    table : SocTable or CostModel
        The battery-aware ΔSOC model (its classic counterpart is used side by side).
    policy : {"hlf", "optimal", "given", "worst"}
        ``hlf``: payload descending, then distance descending (seed VI-D4). ``optimal``: the
        order with the highest final SOC (exact DP up to :data:`EXACT_LIMIT` tasks, labelled
        heuristic beyond). ``given``: as listed. ``worst``: lowest final SOC / earliest failure.
    initial_soc : float, default 1.0
        Effective SOC at the start, in [0, 1]. [1]
    reserve_soc : float, default 0.10
        GO only if the predicted end SOC is at least this, in [0, 1). [1]
    sorties : bool, default True
        Compute sorties when not every task is GO (exact up to :data:`SORTIE_EXACT_LIMIT`
        tasks, first-fit beyond).
    ground_time_s : float, default 0.0
        Time on the ground between consecutive tasks (motors off): the unavailable charge the
        table's rate-capacity term left after a task recovers over it and over the following
        flights (:mod:`planner.schedule.recovery`). [s]
    safety : planner.safety.SafetyInputs, optional
        The decision on an uncertain estimate (docs/safety.md): GO only if
        ``soc_end − k·σ ≥ reserve`` and the task is inside its model's envelope, with the
        vehicle's consumption multiplier applied to every ΔSOC. None: the paper's rule.

    Returns
    -------
    Plan
        ``Plan.to_dict()`` is the plan document.

    Raises
    ------
    ParameterError
        Empty task list, duplicate ids, unknown policy, SOC or reserve outside [0, 1], a payload
        the airframe cannot lift (naming the task and field).
    OutOfTableError
        A payload or distance outside the table's grid (naming the task and field).
    """
    return plan_cost(
        tasks,
        as_cost_model(table),
        policy=policy,
        initial_soc=initial_soc,
        reserve_soc=reserve_soc,
        sorties=sorties,
        ground_time_s=ground_time_s,
        safety=safety,
    )


def plan_sorties(
    tasks: Sequence[Task],
    table: Any,
    *,
    policy: str = "hlf",
    initial_soc: float = 1.0,
    reserve_soc: float = DEFAULT_RESERVE_SOC,
) -> tuple[Sortie, ...]:
    """Fewest battery swaps delivering every task, each sortie planned with ``policy``.

    The first sortie uses the current battery (``initial_soc``; it may be empty), later ones a
    fresh battery (SOC 1.0). Exact partition up to :data:`SORTIE_EXACT_LIMIT` tasks.

    Raises
    ------
    InfeasibleScheduleError
        A task is NO-GO even alone on a full battery.
    """
    return plan_sorties_cost(
        tasks,
        as_cost_model(table),
        policy=policy,
        initial_soc=initial_soc,
        reserve_soc=reserve_soc,
    )


def go_no_go(
    table: Any,
    payload_kg: float,
    distance_m: float,
    soc: float,
    reserve_soc: float = DEFAULT_RESERVE_SOC,
    safety: Any = None,
) -> Decision:
    """Go/no-go for one task started at ``soc`` (battery-aware model, best speed).

    GO only if the predicted end SOC is at or above ``reserve_soc`` and the battery does not
    reach cut-off during the task; the :class:`Decision` carries the reason and the margin.

    Parameters
    ----------
    table : SocTable or CostModel
    payload_kg : float
        [kg]
    distance_m : float
        [m]
    soc : float
        Effective SOC before the task, in [0, 1]. [1]
    reserve_soc : float, default 0.10
        [1]
    safety : planner.safety.SafetyInputs, optional
        As in :func:`plan`.
    """
    cost = as_cost_model(table)
    if safety is None:
        return go_no_go_cost(cost, payload_kg, distance_m, soc, reserve_soc)
    corrected, bound = safety.bind(cost)
    detail = go_no_go_cost(corrected, payload_kg, distance_m, soc, reserve_soc)
    task = Task("task", payload_kg, distance_m)
    return bound.adjust(detail, task, 0, float(detail.delta_soc or 0.0))  # type: ignore[no-any-return]
