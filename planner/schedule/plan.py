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
from planner.schedule.cost import CostModel
from planner.schedule.decision import (
    DEFAULT_RESERVE_SOC,
    Decision,
    check_soc,
    decide,
    go_no_go_cost,
    no_prediction,
)
from planner.schedule.order import (
    OrderResult,
    hlf_order,
    optimal_order,
    worst_order,
)
from planner.schedule.plan_rows import ClassicPrediction, Plan, PlannedTask, Sortie
from planner.schedule.recovery import Carry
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
    "decide",
    "go_no_go_cost",
    "plan_cost",
    "plan_sorties_cost",
]

POLICIES = ("hlf", "optimal", "given", "worst")
#: Largest task count for which the fewest-sorties partition is exact (O(3ⁿ) subset cover).
SORTIE_EXACT_LIMIT = 10


# ---------------------------------------------------------------------------------------------
# chaining


def _classic(
    cost: CostModel, task: Task, cache: dict[tuple[float, float], tuple[float, float]]
) -> tuple[float, float]:
    """(speed, ΔSOC) of the classic model; it does not depend on SOC, so it is asked at the top
    of the model's SOC range."""
    key = (task.payload_kg, task.distance_m)
    if key not in cache:
        choice = cost.best_speed(task.payload_kg, task.distance_m, cost.soc_range[1], classic=True)
        cache[key] = (float(choice.speed_mps), float(choice.delta_soc))
    return cache[key]


def chain(
    cost: CostModel,
    tasks: Sequence[Task],
    order: Sequence[int],
    initial_soc: float,
    reserve_soc: float,
    ground_time_s: float = 0.0,
    safety: Any = None,
) -> tuple[PlannedTask, ...]:
    """Predict ``tasks`` in ``order`` from ``initial_soc`` under both models (no validation).

    When the cost model splits its ΔSOC (``unavailable_split``, the table's), the unavailable
    charge of each task is carried to the next and recovers over the following flights and
    ``ground_time_s`` between tasks (:mod:`planner.schedule.recovery`); otherwise it is written
    off with the task.

    ``safety`` (a bound :class:`planner.safety.SafetyInputs`) applies the uncertain-estimate
    rule to each row's decision.
    """
    return chains(cost, [(tasks, order, initial_soc)], reserve_soc, ground_time_s, safety)[0]


def chains(
    cost: CostModel,
    jobs: Sequence[tuple[Sequence[Task], Sequence[int], float]],
    reserve_soc: float,
    ground_time_s: float = 0.0,
    safety: Any = None,
) -> list[tuple[PlannedTask, ...]]:
    """:func:`chain` of several ``(tasks, order, initial_soc)`` at once: the safety rule's
    validity bound and the profiles of its voltage forecast are one vectorised call each for
    all their rows."""
    preds = [_predict(cost, t, o, s, reserve_soc, ground_time_s) for t, o, s in jobs]
    if safety is not None:
        flat_d = [d for p in preds for d in p[1]]
        flat_t = [t for p in preds for t in p[0]]
        validity = safety.validities(flat_d, flat_t)
        pieces = safety.pieces(flat_d, flat_t)
        k = 0
        for flown, details, cum, _ in preds:
            for j in range(len(details)):
                details[j] = safety.adjust(
                    details[j], flown[j], j, cum[j], validity=validity[k], pieces=pieces[k]
                )
                k += 1
    out = []
    for flown, details, _, classics in preds:
        rows: list[PlannedTask] = []
        for task, detail, classic in zip(flown, details, classics, strict=True):
            if rows and not rows[-1].go and detail.go:  # a NO-GO (cut-off, out of range) stops
                detail = no_prediction(detail.soc_start, "follows a NO-GO task", reserve_soc)
            rows.append(PlannedTask(task, detail, classic))
        out.append(tuple(rows))
    return out


def _predict(
    cost: CostModel,
    tasks: Sequence[Task],
    order: Sequence[int],
    initial_soc: float,
    reserve_soc: float,
    ground_time_s: float,
) -> tuple[list[Task], list[Decision], list[float], list[ClassicPrediction]]:
    """The paper rule's rows of one chain: (tasks flown, decisions, cumulative ΔSOC, classic)."""
    low, high = cost.soc_range
    classic_cache: dict[tuple[float, float], tuple[float, float]] = {}
    details: list[Decision] = []
    cum_deltas: list[float] = []
    classics: list[ClassicPrediction] = []
    soc: float | None = initial_soc
    split = getattr(cost, "unavailable_split", None)
    carried = Carry(initial_soc)
    soc_c = initial_soc
    stop_reason = ""
    cum_delta = 0.0
    for i in order:
        task = tasks[i]
        if soc is None:
            detail = no_prediction(None, stop_reason, reserve_soc)
        elif soc < low - 1e-12:
            detail = no_prediction(
                soc,
                f"start SOC {soc:.3f} is below the lowest SOC the model predicts from ({low:.3f})",
                reserve_soc,
            )
            stop_reason = (
                f"not reachable: the battery-aware prediction ended before task {task.id!r}"
            )
            soc = None
        else:
            if details:
                carried = carried.rest(ground_time_s)
                soc = carried.soc_eff
            choice = cost.best_speed(task.payload_kg, task.distance_m, min(soc, high))
            at_speed = getattr(cost, "at_speed", None)
            if choice.hits_cutoff and at_speed is not None:
                # Every speed reaches cut-off: the "best" one is merely the one that fails
                # soonest. Report the task at the classic (minimum-energy) speed instead, the
                # sensible speed should it be flown anyway (a forced task).
                speed_c, _ = _classic(cost, task, classic_cache)
                choice = at_speed(task.payload_kg, task.distance_m, speed_c, min(soc, high))
            soc_end = float(choice.soc_end)
            if split is not None:
                carried, _ = carried.fly(
                    float(choice.delta_soc),
                    split(task.payload_kg, task.distance_m, float(choice.speed_mps)),
                )
                soc_end = carried.soc_eff
            else:
                carried = Carry(soc_end)
            # ΔSOC net of the recovered charge (the table's own value when nothing came back)
            delta = float(choice.delta_soc) - (soc_end - float(choice.soc_end))
            detail = decide(
                soc,
                soc_end,
                delta,
                float(choice.speed_mps),
                bool(choice.hits_cutoff),
                reserve_soc,
            )
            cum_delta += float(choice.delta_soc)
            if detail.hits_cutoff:
                stop_reason = f"not reachable: the battery reaches cut-off during task {task.id!r}"
                soc = None
            else:
                soc = soc_end
        details.append(detail)
        cum_deltas.append(cum_delta)
        speed_c, delta_c = _classic(cost, task, classic_cache)
        end_c = soc_c - delta_c
        classics.append(ClassicPrediction(speed_c, soc_c, delta_c, end_c, end_c >= reserve_soc))
        soc_c = end_c
    return [tasks[i] for i in order], details, cum_deltas, classics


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
) -> tuple[tuple[PlannedTask, ...], str]:
    result = _order_for(cost, tasks, policy, initial_soc)
    rows = chain(cost, tasks, result.order, initial_soc, reserve_soc, ground_time_s, safety)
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
    rows, method = _sequence(cost, checked, policy, initial, reserve, float(ground_time_s), safety)
    plan0 = Plan(policy, method, initial, reserve, rows, model_hash=cost.content_hash)
    if plan0.all_go:
        single = (Sortie(1, "current", initial, rows),)
        return Plan(policy, method, initial, reserve, rows, single, "single", (), cost.content_hash)
    if not sorties:
        return Plan(
            policy, method, initial, reserve, rows, (), "not computed", (), cost.content_hash
        )
    from planner.schedule.sorties import sorties_for

    found, how, unservable = sorties_for(cost, checked, policy, initial, reserve, safety)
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
