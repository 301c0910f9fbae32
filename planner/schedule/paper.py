"""The seed paper's task sets and reported outcomes (Section VI-D, Tables VIII and IX).

Payloads are printed in grams and distances in metres; here they are in kg and m.
"""

from __future__ import annotations

from planner.schedule.tasks import Task

__all__ = [
    "PAPER_SET_A_BEST_FINAL_SOC",
    "PAPER_TABLE_IX_CLASSIC_FINAL_SOC",
    "SET_A",
    "SET_A_BEST_ORDER",
    "SET_B",
    "TABLE_IX",
    "TABLE_IX_HLF_ORDER",
    "paper_sets",
]


def _tasks(rows: tuple[tuple[int, float, float], ...]) -> tuple[Task, ...]:
    return tuple(Task(i, w_g / 1000.0, d_m) for i, w_g, d_m in rows)


#: Table VIII, set A: (task, W [g], D [m]).
SET_A = _tasks(
    ((1, 100, 100), (2, 200, 100), (3, 100, 200), (4, 100, 300), (5, 200, 500), (6, 400, 900))
)
#: Table VIII, set B.
SET_B = _tasks(
    ((1, 300, 100), (2, 400, 100), (3, 400, 200), (4, 400, 300), (5, 200, 500), (6, 100, 900))
)
#: Table IX.
TABLE_IX = _tasks(
    ((1, 300, 100), (2, 100, 200), (3, 400, 300), (4, 300, 400), (5, 400, 600), (6, 200, 900))
)

#: Section VI-D3: best order of set A (the worst is the mirrored one).
SET_A_BEST_ORDER = (6, 5, 2, 4, 3, 1)
#: Section VI-D4: heaviest-longest-first order of Table IX.
TABLE_IX_HLF_ORDER = (5, 3, 4, 1, 6, 2)
#: Section VI-D3 / Fig. 11: SOC after set A in its best order, battery-aware model.
PAPER_SET_A_BEST_FINAL_SOC = 0.0781
#: Section VI-D4 / Fig. 12: SOC after Table IX under the classic model (battery-aware: depleted
#: during the last task).
PAPER_TABLE_IX_CLASSIC_FINAL_SOC = 0.15


def paper_sets() -> dict[str, tuple[Task, ...]]:
    """The three task sets by name: ``"A"``, ``"B"``, ``"IX"``."""
    return {"A": SET_A, "B": SET_B, "IX": TABLE_IX}
