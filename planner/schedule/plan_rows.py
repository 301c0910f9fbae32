"""The rows of a plan document: each task's battery-aware and classic prediction with its
decision (:class:`PlannedTask`), the sorties' advice (:class:`Sortie`) and the plan itself
(:class:`Plan`); computed by :mod:`planner.schedule.plan`. Pure data and its document form."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from planner.schedule.decision import GO, NO_GO, Decision
from planner.schedule.tasks import Task, TaskId

__all__ = ["ClassicPrediction", "Plan", "PlannedTask", "Sortie"]


@dataclass(frozen=True, slots=True)
class ClassicPrediction:
    """The classic (linear) model's prediction for one task of a plan.

    Attributes
    ----------
    speed_mps : float
        Classic best (minimum-energy) speed. [m/s]
    soc_start, delta_soc, soc_end : float
        Chained along the plan under the classic model; ``soc_end`` may go below 0. [1]
    go : bool
        ``soc_end ≥ reserve_soc``.
    """

    speed_mps: float
    soc_start: float
    delta_soc: float
    soc_end: float
    go: bool

    @property
    def decision(self) -> str:
        return GO if self.go else NO_GO

    def to_dict(self) -> dict[str, Any]:
        return {
            "speed_mps": self.speed_mps,
            "soc_start": self.soc_start,
            "delta_soc": self.delta_soc,
            "soc_end": self.soc_end,
            "decision": self.decision,
        }


@dataclass(frozen=True, slots=True)
class PlannedTask:
    """One row of a plan: the task, its battery-aware prediction and decision, and the classic.

    Fits :class:`planner.mission.PlannedTaskLike` (``distance_m``, ``speed_mps``, ``id``,
    ``bearing_deg``, ``destination``, ``dwell_s``). ``speed_mps`` and the SOC fields are None
    for tasks the model cannot predict (after a cut-off, or from a SOC outside its range).
    """

    task: Task
    decision_detail: Decision
    classic: ClassicPrediction

    @property
    def id(self) -> TaskId:
        return self.task.id

    @property
    def payload_kg(self) -> float:
        return self.task.payload_kg

    @property
    def distance_m(self) -> float:
        return self.task.distance_m

    @property
    def bearing_deg(self) -> float:
        return self.task.bearing_deg

    @property
    def destination(self) -> tuple[float, float] | None:
        return self.task.destination

    @property
    def dwell_s(self) -> float:
        return self.task.dwell_s

    @property
    def cruise_alt_m(self) -> float | None:
        return self.task.cruise_alt_m

    @property
    def speed_mps(self) -> float | None:
        return self.decision_detail.speed_mps

    @property
    def soc_start(self) -> float | None:
        return self.decision_detail.soc_start

    @property
    def delta_soc(self) -> float | None:
        return self.decision_detail.delta_soc

    @property
    def soc_end(self) -> float | None:
        return self.decision_detail.soc_end

    @property
    def hits_cutoff(self) -> bool:
        return self.decision_detail.hits_cutoff

    @property
    def go(self) -> bool:
        return self.decision_detail.go

    @property
    def decision(self) -> str:
        return self.decision_detail.decision

    @property
    def reason(self) -> str:
        return self.decision_detail.reason

    def to_dict(self) -> dict[str, Any]:
        """The task row of the plan document (issue 4, item 6) plus ``margin_soc`` and
        ``hits_cutoff``."""
        d = self.decision_detail
        out: dict[str, Any] = {
            "id": self.task.id,
            "payload_kg": self.task.payload_kg,
            "distance_m": self.task.distance_m,
            "speed_mps": d.speed_mps,
            "soc_start": d.soc_start,
            "delta_soc": d.delta_soc,
            "soc_end": d.soc_end,
            "decision": d.decision,
            "reason": d.reason,
            "margin_soc": d.margin_soc,
            "hits_cutoff": d.hits_cutoff,
            "classic": self.classic.to_dict(),
            "validity": None if d.validity is None else d.validity.to_dict(),
        }
        if d.k_sigma or d.sigma_soc or d.multiplier != 1.0:
            out["uncertainty"] = {
                "k_sigma": d.k_sigma,
                "sigma_soc": d.sigma_soc,
                "consumption_multiplier": d.multiplier,
                "consumption_multiplier_sigma": d.multiplier_sigma,
            }
        if self.task.bearing_deg != 0.0:
            out["bearing_deg"] = self.task.bearing_deg
        if self.task.destination is not None:
            out["destination"] = list(self.task.destination)
        if self.task.dwell_s != 0.0:
            out["dwell_s"] = self.task.dwell_s
        if self.task.cruise_alt_m is not None:
            out["cruise_alt_m"] = self.task.cruise_alt_m
        return out


@dataclass(frozen=True, slots=True)
class Sortie:
    """One battery's worth of tasks, planned with the plan's policy.

    Attributes
    ----------
    index : int
        1-based position in the sortie list.
    battery : str
        ``"current"`` (the battery the plan started with) or ``"fresh"`` (after a swap).
    initial_soc : float
        SOC the sortie starts from (1.0 for a fresh battery). [1]
    tasks : tuple of PlannedTask
        The sortie's rows, in order.
    """

    index: int
    battery: str
    initial_soc: float
    tasks: tuple[PlannedTask, ...]

    @property
    def order(self) -> list[TaskId]:
        return [row.id for row in self.tasks]

    @property
    def final_soc(self) -> float | None:
        return self.tasks[-1].soc_end if self.tasks else self.initial_soc

    @property
    def classic_final_soc(self) -> float:
        return self.tasks[-1].classic.soc_end if self.tasks else self.initial_soc

    @property
    def all_go(self) -> bool:
        return all(row.go for row in self.tasks)

    def to_dict(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "battery": self.battery,
            "initial_soc": self.initial_soc,
            "order": self.order,
            "final_soc": self.final_soc,
            "classic_final_soc": self.classic_final_soc,
            "tasks": [row.to_dict() for row in self.tasks],
        }


@dataclass(frozen=True, slots=True)
class Plan:
    """A planned task sequence (the plan document is :meth:`to_dict`).

    Attributes
    ----------
    policy : str
        ``"hlf"``, ``"optimal"``, ``"given"`` or ``"worst"``.
    order_method : str
        How the order was found (``"exact-dp"``, ``"hlf"``, …, or a labelled heuristic).
    initial_soc, reserve_soc : float
        Start SOC and go/no-go reserve. [1]
    tasks : tuple of PlannedTask
        The rows in flight order.
    sorties : tuple of Sortie
        Fewest battery swaps delivering every servable task (one sortie when all are GO).
    sortie_method : str
        ``"single"``, ``"exact"`` or ``"first-fit (heuristic)"``.
    unservable : tuple of TaskId
        Tasks that are NO-GO even alone on a full battery (no sortie can deliver them).
    model_hash : str
        Content hash of the ΔSOC table (or cost model) the plan was made with.
    """

    policy: str
    order_method: str
    initial_soc: float
    reserve_soc: float
    tasks: tuple[PlannedTask, ...]
    sorties: tuple[Sortie, ...] = ()
    sortie_method: str = "single"
    unservable: tuple[TaskId, ...] = ()
    model_hash: str = ""
    _first: int | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        first = next((i for i, row in enumerate(self.tasks) if not row.go), None)
        object.__setattr__(self, "_first", first)

    @property
    def order(self) -> list[TaskId]:
        """Task ids in flight order."""
        return [row.id for row in self.tasks]

    @property
    def final_soc(self) -> float | None:
        """Battery-aware SOC after the last predicted task (None if none was predicted). [1]"""
        ends = [row.soc_end for row in self.tasks if row.soc_end is not None]
        return ends[-1] if ends else None

    @property
    def classic_final_soc(self) -> float:
        """Classic SOC after the last task. [1]"""
        return self.tasks[-1].classic.soc_end

    @property
    def first_no_go(self) -> TaskId | None:
        """Id of the first NO-GO task, or None if every task is GO."""
        return None if self._first is None else self.tasks[self._first].id

    @property
    def feasible_task_ids(self) -> list[TaskId]:
        """Tasks that can be flown safely in this order: those before the first NO-GO."""
        stop = len(self.tasks) if self._first is None else self._first
        return [row.id for row in self.tasks[:stop]]

    @property
    def all_go(self) -> bool:
        return self._first is None

    @property
    def depleted_during(self) -> TaskId | None:
        """Task during which the battery-aware model reaches cut-off, if any."""
        return next((row.id for row in self.tasks if row.hits_cutoff), None)

    @property
    def battery_swaps(self) -> int:
        """Fresh batteries the sorties use."""
        return sum(1 for s in self.sorties if s.battery == "fresh")

    def to_dict(self) -> dict[str, Any]:
        """The plan document shared by ``socplan plan --json`` and ``POST /v1/plans``.

        Keys of issue 4, item 6 (``order``, ``tasks``, ``final_soc``, ``classic_final_soc``,
        ``sorties``) plus ``policy``, ``order_method``, ``initial_soc``, ``reserve_soc``,
        ``first_no_go``, ``feasible_task_ids``, ``all_go``, ``depleted_during``,
        ``battery_swaps``, ``sortie_method``, ``unservable_task_ids`` and ``table_hash``.
        All values are JSON-safe (numbers, strings, lists, None).
        """
        return {
            "policy": self.policy,
            "order_method": self.order_method,
            "initial_soc": self.initial_soc,
            "reserve_soc": self.reserve_soc,
            "order": self.order,
            "tasks": [row.to_dict() for row in self.tasks],
            "final_soc": self.final_soc,
            "classic_final_soc": self.classic_final_soc,
            "first_no_go": self.first_no_go,
            "feasible_task_ids": self.feasible_task_ids,
            "all_go": self.all_go,
            "depleted_during": self.depleted_during,
            "sorties": [s.to_dict() for s in self.sorties],
            "battery_swaps": self.battery_swaps,
            "sortie_method": self.sortie_method,
            "unservable_task_ids": list(self.unservable),
            "table_hash": self.model_hash,
        }
