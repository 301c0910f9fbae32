"""The seed paper's scheduling experiments (Section VI-D, Tables VIII–IX, Figs. 11–12).

:func:`reproduce` plans the paper's task sets on a ΔSOC table and returns plain data: orders,
final SOCs under both models, the mirrored (worst) order of set A, and the continuous-simulation
check of every plan. ``socplan reproduce`` prints it beside the paper's numbers and plots it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.battery import classic_delta_soc
from planner.schedule import plan
from planner.schedule.continuous import ContinuousComparison, continuous_check, sequence_profile
from planner.schedule.order import brute_force_order
from planner.schedule.paper import (
    PAPER_SET_A_BEST_FINAL_SOC,
    PAPER_TABLE_IX_CLASSIC_FINAL_SOC,
    SET_A,
    SET_A_BEST_ORDER,
    SET_B,
    TABLE_IX,
    TABLE_IX_HLF_ORDER,
)
from planner.schedule.plan import Plan
from planner.schedule.table_cost import TableCostModel
from planner.schedule.tasks import Task
from planner.table import SocTable
from planner.types import FloatArray

__all__ = ["Experiment", "classic_soc_trace", "reproduce"]


@dataclass(frozen=True, slots=True)
class Experiment:
    """One planned order of a paper task set, with its continuous-simulation check."""

    name: str
    plan: Plan
    continuous: ContinuousComparison

    def summary(self) -> dict[str, Any]:
        p, c = self.plan, self.continuous
        return {
            "name": self.name,
            "order": p.order,
            "final_soc": p.final_soc,
            "classic_final_soc": p.classic_final_soc,
            "depleted_during": p.depleted_during,
            "first_no_go": p.first_no_go,
            "speeds_mps": [row.speed_mps for row in p.tasks],
            "continuous_soc_end": list(c.continuous_soc_end),
            "continuous_cutoff_task": c.continuous_cutoff_task,
            "continuous_minus_chained_final": c.final_difference,
            "continuous_minus_chained_max_abs": c.max_abs_difference,
        }


def _ordered(tasks: tuple[Task, ...], ids: tuple[int, ...]) -> list[Task]:
    by_id = {t.id: t for t in tasks}
    return [by_id[i] for i in ids]


def reproduce(table: SocTable, reserve_soc: float = 0.0) -> dict[str, Any]:
    """Plan Tables VIII and IX on ``table`` (reserve 0 by default: pure predictions).

    Returns a dictionary with ``experiments`` (name → :class:`Experiment`): set A in HLF, optimal
    and mirrored order, set B in HLF, optimal and worst order, Table IX in HLF order; plus
    ``best_orders`` (brute force over all 720 orders of each set), the paper's values under
    ``paper``, and ``table_hash``.
    """
    cost = TableCostModel(table)
    model = table.model
    exps: dict[str, Experiment] = {}

    def add(name: str, tasks: list[Task], policy: str) -> None:
        p = plan(tasks, table, policy=policy, reserve_soc=reserve_soc, sorties=False)
        exps[name] = Experiment(name, p, continuous_check(p, model))

    add("A hlf", list(SET_A), "hlf")
    add("A optimal", list(SET_A), "optimal")
    add("A mirrored", _ordered(SET_A, tuple(reversed(SET_A_BEST_ORDER))), "given")
    add("B hlf", list(SET_B), "hlf")
    add("B optimal", list(SET_B), "optimal")
    add("B worst", list(SET_B), "worst")
    add("IX hlf", list(TABLE_IX), "hlf")
    best = {}
    for name, tasks in (("A", SET_A), ("B", SET_B), ("IX", TABLE_IX)):
        order, key = brute_force_order(cost, tasks, 1.0, "max")
        best[name] = {
            "order": [tasks[i].id for i in order],
            "tasks_done": key[0],
            "final_soc": key[1],
        }
    return {
        "experiments": exps,
        "best_orders": best,
        "paper": {
            "A_best_order": list(SET_A_BEST_ORDER),
            "A_best_final_soc": PAPER_SET_A_BEST_FINAL_SOC,
            "A_mirrored": "fails (battery exhausted)",
            "B": "similar to set A; the best order starts with the heaviest-longest task",
            "IX_order": list(TABLE_IX_HLF_ORDER),
            "IX_classic_final_soc": PAPER_TABLE_IX_CLASSIC_FINAL_SOC,
            "IX_aware": "fully discharged during the last task",
        },
        "table_hash": table.content_hash,
    }


def classic_soc_trace(table: SocTable, p: Plan) -> tuple[FloatArray, FloatArray]:
    """(time_s, soc) of the classic model along ``p``'s tasks at its own speeds (Fig. 12). [s], [1]

    The classic SOC falls linearly with the motor energy: ``SOC(t) = SOC₀ − ∫P dt/(η·E_nom)``.
    """
    model = table.model
    power, _ = sequence_profile(model, p.tasks, classic=True)
    total = float(np.asarray(classic_delta_soc(model.pack, power, model.dt_s)).ravel()[0])
    energy = np.concatenate([[0.0], np.cumsum(power)])
    soc = p.initial_soc - total * energy / energy[-1]
    time_s = np.arange(power.shape[0] + 1, dtype=np.float64) * model.dt_s
    return time_s, np.asarray(soc, dtype=np.float64)
