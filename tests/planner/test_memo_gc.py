"""The planner's per-delivery memos hold what the garbage collector does not walk (issue 17,
session 15).

A service planning tasks it has not seen fills these memos with thousands of entries, and every
full collection walks each tracked object in them while every request in flight waits: after
1300 plans of new tasks a full collection took 40 ms at the start of session 15 (63 000
tracked objects), 5 ms after this change (23 000). CPython stops tracking an exact tuple whose
items are all untracked (strings, floats, other such tuples) when a collection meets it, but
never an instance of a class (a dataclass or a named tuple alike). So the split cache, the
voltage pieces, the remembered segment rows and the keys of the remembered voltage forecasts
are plain tuples of floats and strings: after a plan and a collection none of their entries is
tracked.
"""

from __future__ import annotations

import gc
import random

from planner.drone import task_segments
from planner.safety import SafetyInputs, voltage, voltage_pieces
from planner.schedule import Task, plan
from planner.schedule.table_cost import TableCostModel
from planner.table import DeltaSocTable


def test_memo_entries_are_not_tracked_by_the_collector(default_table: DeltaSocTable) -> None:
    cost = TableCostModel(default_table)
    rng = random.Random(5)
    axes = default_table.axes
    for _ in range(4):
        tasks = [
            Task(
                str(i),
                rng.uniform(axes.payload_kg[0], axes.payload_kg[-1]),
                rng.uniform(axes.distance_m[0], axes.distance_m[-1]),
            )
            for i in range(5)
        ]
        plan(tasks, cost, initial_soc=rng.uniform(0.3, 0.9), safety=SafetyInputs())
    gc.collect()
    gc.collect()  # a tuple of tuples is untracked by the collection after its items are

    splits = list(cost._splits.values())
    pieces = [
        row
        for _, rows in voltage_pieces.PIECES_MEMO._by_model.values()
        for row in rows.values()
        if row is not None
    ]
    segment_rows = [
        row for *_, rows in task_segments._ROWS.values() for row in rows.values() if row
    ]
    forecast_keys = [key for _, memo in voltage._REMEMBERED.values() for key in memo]
    for name, entries in [
        ("splits", splits),
        ("voltage pieces", pieces),
        ("segment rows", segment_rows),
        ("forecast keys", forecast_keys),
    ]:
        assert len(entries) >= 10, name  # the plans filled them
        tracked = sum(gc.is_tracked(e) for e in entries)
        assert tracked == 0, f"{name}: {tracked} of {len(entries)} tracked"
