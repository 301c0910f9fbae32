"""Chaining tasks along a plan, row by row, with the rows of each prefix remembered.

A plan row depends only on the tasks before it (in order), the start SOC, the cost model, the
reserve, the ground time and the safety rule: task i starts at the effective SOC its
predecessor ended at (with the carried unavailable charge, :mod:`planner.schedule.recovery`),
its σ grows with its position and the cumulative ΔSOC before it, and it becomes "follows a
NO-GO task" after a NO-GO row. So two chains that start with the same tasks from the same SOC
share those rows. A request asks for many such chains: the plan's own order, every task alone
on a full battery, each first-fit trial of a sortie (the sortie so far with one task added),
and the final sorties. :class:`ChainMemo` keeps every row computed for one request in a trie
of prefixes (keyed by the identity of each task object, from the root of one
``(cost model, reserve, ground time, start SOC, safety rule)``), so a chain computes only the
rows after its longest prefix seen before. The rows are the very objects a chain computed
alone would hold equal: the same operations on the same inputs, in the same order per row
(``tests/planner/test_chain_memo.py`` compares them with tolerance 0).

The memo lives as long as its owner keeps it, one plan request (:func:`plan_cost` makes one):
the objects it holds keep the identities it is keyed by alive.

**Across requests** (:class:`SharedRows`): on the service's shared table model a row is also
a pure function of the tasks' *contents* along its prefix (each task's id, payload, distance
and other fields: the id enters the reasons of the rows after a cut-off), the start SOC, the
reserve, the ground time and the safety rule's contents (its policy, σ, multiplier,
block, resistance factor and model). Every request re-plans the fresh battery from SOC 1.0
(each task alone, the fresh sorties), and a repeated request asks every row again; so the
roots of one such key are kept between requests, keyed by task contents, in
:data:`SHARED_ROWS` (bounded: the last :attr:`SharedRows.roots` roots asked once and as many
asked again by later requests, each dropped when it holds more than :attr:`SharedRows.nodes`
rows; the cost model and the safety model are kept
with each root, so a reused ``id`` cannot match). A row found there is the row a fresh
computation gives (``tests/planner/test_chain_memo.py`` compares whole plans with tolerance
0); its :class:`PlannedTask` is made anew when the request's task is another (equal) object.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from planner.schedule.cost import CostModel
from planner.schedule.decision import Decision, decide, no_prediction
from planner.schedule.plan_rows import ClassicPrediction, PlannedTask
from planner.schedule.recovery import Carry
from planner.schedule.shared_rows import SharedRows
from planner.schedule.table_cost import TableCostModel
from planner.schedule.tasks import Task

__all__ = ["SHARED_ROWS", "ChainMemo", "SharedRows", "chain", "chains"]

#: The chain's state after a row: (effective SOC or None once unreachable, carried charge,
#: classic SOC, the reason given to unreachable rows, cumulative table ΔSOC).
_State = tuple[float | None, Carry, float, str, float]


class _Node:
    """One row of a prefix: its task, the state after it, its rows (paper rule, ruled, final)."""

    __slots__ = ("children", "classic", "cum", "detail", "pos", "raw", "row", "state", "task")

    def __init__(
        self,
        task: Task,
        pos: int,
        raw: Decision,
        cum: float,
        classic: ClassicPrediction,
        state: _State,
    ) -> None:
        self.task, self.pos, self.raw, self.cum = task, pos, raw, cum
        self.classic, self.state = classic, state
        self.detail: Decision | None = None  # raw with the safety rule applied
        self.row: PlannedTask | None = None  # detail after the "follows a NO-GO" rule
        self.children: dict[Any, _Node] = {}


def _task_key(task: Task) -> tuple[Any, ...]:
    """A task's contents (every field; the rows depend on no other property of it)."""
    if type(task) is Task:
        return (
            task.id, task.payload_kg, task.distance_m, task.bearing_deg, task.destination,
            task.dwell_s, task.cruise_alt_m,
        )  # fmt: skip
    return ("object", id(task))  # another kind of task: by identity (kept by its nodes)


#: The chains' rows kept across requests (module docstring).
SHARED_ROWS = SharedRows()


class ChainMemo:
    """The rows of every chain of one request, by prefix (module docstring)."""

    def __init__(self) -> None:
        self._roots: dict[tuple[int, float, float, float, int], tuple[dict[Any, _Node], Any]] = {}
        self._classic: dict[int, dict[tuple[float, float], tuple[float, float]]] = {}
        self._keep: list[object] = []  # the cost models and rules the roots are keyed by

    def root(
        self, cost: CostModel, reserve_soc: float, ground_time_s: float, soc0: float, safety: Any
    ) -> dict[Any, _Node]:
        return self._root(cost, reserve_soc, ground_time_s, soc0, safety)[0]

    def _root(
        self, cost: CostModel, reserve_soc: float, ground_time_s: float, soc0: float, safety: Any
    ) -> tuple[dict[Any, _Node], Any]:
        """(the root's level, its :class:`SharedRows` entry or None)."""
        key = (id(cost), float(reserve_soc), float(ground_time_s), float(soc0), id(safety))
        found = self._roots.get(key)
        if found is None:
            entry = SHARED_ROWS.root(cost, reserve_soc, ground_time_s, soc0, safety)
            found = self._roots[key] = ({} if entry is None else entry[2], entry)
            self._keep.extend((cost, safety))
        return found

    def classic_cache(self, cost: CostModel) -> dict[tuple[float, float], tuple[float, float]]:
        found = self._classic.get(id(cost))
        if found is None:
            found = self._classic[id(cost)] = {}
            self._keep.append(cost)
        return found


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


#: What a chain asks of its cost model once: (lowest and highest SOC it predicts from, its
#: ``at_speed`` and ``unavailable_split`` or None, whether a GO row gets the paper rule's
#: reason: not when a safety rule decides the row, which gives it its own).
_Model = tuple[float, float, Any, Any, bool]


def _model(cost: CostModel, safety: Any) -> _Model:
    low, high = cost.soc_range
    return (
        low,
        high,
        getattr(cost, "at_speed", None),
        getattr(cost, "unavailable_split", None),
        safety is None,
    )


def _step(
    cost: CostModel,
    task: Task,
    state: _State,
    first: bool,
    reserve_soc: float,
    ground_time_s: float,
    classic_cache: dict[tuple[float, float], tuple[float, float]],
    model: _Model,
) -> tuple[Decision, float, ClassicPrediction, _State]:
    """The paper rule's row of ``task`` after ``state``: (decision, cumulative ΔSOC, classic,
    the state after it). ``model``: what the chain asks of ``cost`` once (:func:`_model`)."""
    soc, carried, soc_c, stop_reason, cum_delta = state
    low, high, at_speed, split, go_reason = model
    if soc is None:
        detail = no_prediction(None, stop_reason, reserve_soc)
    elif soc < low - 1e-12:
        detail = no_prediction(
            soc,
            f"start SOC {soc:.3f} is below the lowest SOC the model predicts from ({low:.3f})",
            reserve_soc,
        )
        stop_reason = f"not reachable: the battery-aware prediction ended before task {task.id!r}"
        soc = None
    else:
        if not first:
            carried = carried.rest(ground_time_s)
            soc = carried.soc_eff
        choice = cost.best_speed(task.payload_kg, task.distance_m, min(soc, high))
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
            soc, soc_end, delta, float(choice.speed_mps), bool(choice.hits_cutoff), reserve_soc,
            go_reason=go_reason,
        )  # fmt: skip
        cum_delta += float(choice.delta_soc)
        if detail.hits_cutoff:
            stop_reason = f"not reachable: the battery reaches cut-off during task {task.id!r}"
            soc = None
        else:
            soc = soc_end
    speed_c, delta_c = _classic(cost, task, classic_cache)
    end_c = soc_c - delta_c
    classic = ClassicPrediction(speed_c, soc_c, delta_c, end_c, end_c >= reserve_soc)
    return detail, cum_delta, classic, (soc, carried, end_c, stop_reason, cum_delta)


def chain(
    cost: CostModel,
    tasks: Sequence[Task],
    order: Sequence[int],
    initial_soc: float,
    reserve_soc: float,
    ground_time_s: float = 0.0,
    safety: Any = None,
    memo: ChainMemo | None = None,
) -> tuple[PlannedTask, ...]:
    """Predict ``tasks`` in ``order`` from ``initial_soc`` under both models (no validation).

    When the cost model splits its ΔSOC (``unavailable_split``, the table's), the unavailable
    charge of each task is carried to the next and recovers over the following flights and
    ``ground_time_s`` between tasks (:mod:`planner.schedule.recovery`); otherwise it is written
    off with the task.

    ``safety`` (a bound :class:`planner.safety.SafetyInputs`) applies the uncertain-estimate
    rule to each row's decision. ``memo``: the rows of the request's earlier chains (module
    docstring); None computes every row.
    """
    return chains(cost, [(tasks, order, initial_soc)], reserve_soc, ground_time_s, safety, memo)[0]


def chains(
    cost: CostModel,
    jobs: Sequence[tuple[Sequence[Task], Sequence[int], float]],
    reserve_soc: float,
    ground_time_s: float = 0.0,
    safety: Any = None,
    memo: ChainMemo | None = None,
) -> list[tuple[PlannedTask, ...]]:
    """:func:`chain` of several ``(tasks, order, initial_soc)`` at once: the safety rule's
    validity bound and the profiles of its voltage forecast are one vectorised call each for
    all the rows not in ``memo`` (or :data:`SHARED_ROWS`) yet."""
    memo = ChainMemo() if memo is None else memo
    with _held(cost):
        return _chains(cost, jobs, reserve_soc, ground_time_s, safety, memo)


@contextmanager
def _held(cost: CostModel) -> Iterator[None]:
    # the shared rows are read and grown by one chain call at a time (the service plans in
    # several threads): a row is published with its decision
    if type(cost) is not TableCostModel:
        yield
        return
    with SHARED_ROWS.lock:
        try:
            yield
        except BaseException:  # rows may be left without their decision: keep none
            SHARED_ROWS.clear()
            raise


def _chains(
    cost: CostModel,
    jobs: Sequence[tuple[Sequence[Task], Sequence[int], float]],
    reserve_soc: float,
    ground_time_s: float,
    safety: Any,
    memo: ChainMemo,
) -> list[tuple[PlannedTask, ...]]:
    classic_cache = memo.classic_cache(cost)
    model = _model(cost, safety)
    paths: list[list[tuple[_Node, Task]]] = []
    fresh: list[_Node] = []
    for tasks, order, soc0 in jobs:
        level, entry = memo._root(cost, reserve_soc, ground_time_s, soc0, safety)
        state: _State = (soc0, Carry(soc0), soc0, "", 0.0)
        path: list[tuple[_Node, Task]] = []
        created = 0
        for i in order:
            task = tasks[i]
            key = _task_key(task)
            node = level.get(key)
            if node is None:
                raw, cum, classic, after = _step(
                    cost, task, state, not path, reserve_soc, ground_time_s, classic_cache, model
                )
                node = level[key] = _Node(task, len(path), raw, cum, classic, after)
                fresh.append(node)
                created += 1
            path.append((node, task))
            state, level = node.state, node.children
        if entry is not None:
            entry[3] += created
        paths.append(path)
    if safety is not None and fresh:
        raws = [n.raw for n in fresh]
        flown = [n.task for n in fresh]
        validity = safety.validities(raws, flown)
        pieces = safety.pieces(raws, flown)
        for n, v, p in zip(fresh, validity, pieces, strict=True):
            n.detail = safety.adjust(n.raw, n.task, n.pos, n.cum, validity=v, pieces=p)
    else:
        for n in fresh:
            n.detail = n.raw
    out = []
    for path in paths:
        rows: list[PlannedTask] = []
        for n, task in path:
            if n.row is None:
                detail = n.detail
                assert detail is not None
                if rows and not rows[-1].go and detail.go:  # a NO-GO (cut-off, out of range) stops
                    detail = no_prediction(detail.soc_start, "follows a NO-GO task", reserve_soc)
                n.row = PlannedTask(n.task, detail, n.classic)
            row = n.row
            if row.task is not task:  # a row of an earlier request: this request's task
                row = PlannedTask(task, row.decision_detail, row.classic)
            rows.append(row)
        out.append(tuple(rows))
    return out
