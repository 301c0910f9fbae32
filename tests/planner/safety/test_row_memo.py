"""The safety rule's per-delivery figures remembered by their exact inputs give the plans
computed without them (issue 17; :mod:`planner.safety.row_memo`).

The profile pieces of the voltage forecast and the highest segment power of the validity
bound depend only on the model and the delivery's payload, distance and speed. With both
memos in use, plans of the same tasks from new start SOCs (re-plans: the rows are
remembered, the SOCs are not) must equal, with tolerance 0 (``==`` on whole plan documents:
orders, decisions, reasons, sorties and every number), the same plans with nothing
remembered: both memos off and the forecasts and validities remembered by SOC emptied
before each plan, so that every figure is computed in that plan's own batches.
"""

from __future__ import annotations

import random
from typing import Any

import pytest

from planner.safety import ConsumptionCorrection, SafetyInputs, voltage_pieces
from planner.safety import validity as validity_module
from planner.safety import voltage as voltage_module
from planner.safety.row_memo import RowMemo
from planner.schedule import Task, chaining, plan
from planner.schedule.table_cost import TableCostModel
from planner.table import DeltaSocTable


def _random_set(rng: random.Random, n: int) -> list[Task]:
    weights = [0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4]
    return [
        Task(str(i), rng.choice(weights), float(rng.randrange(100, 1001, 25))) for i in range(n)
    ]


def _forget() -> None:
    voltage_module._REMEMBERED.clear()
    validity_module._MEMO.clear()


@pytest.mark.parametrize("seed", range(1, 4))
def test_replans_with_remembered_rows_equal_replans_computed_afresh(
    default_table: DeltaSocTable, seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    cost = TableCostModel(default_table)
    rng = random.Random(900 + seed)
    pieces_memo, peak_memo = RowMemo(), RowMemo()
    monkeypatch.setattr(voltage_pieces, "PIECES_MEMO", pieces_memo)
    monkeypatch.setattr(validity_module, "PEAK_POWER_MEMO", peak_memo)
    monkeypatch.setattr(chaining.SHARED_ROWS, "enabled", False)  # every row computed
    for case in range(3):
        policy = rng.choice(["hlf", "given", "optimal", "worst"])
        n = rng.choice([11, 12]) if case == 0 else rng.randint(2, 9)
        tasks = _random_set(rng, n)
        mult = rng.choice([1.0, 1.12])
        safety = SafetyInputs(
            sigma_soc=rng.choice([0.0, 0.019]),
            correction=ConsumptionCorrection(mult, 0.05 if mult != 1.0 else 0.1, int(mult != 1)),
            resistance_factor=rng.choice([1.0, 4.0]),
        )
        for _ in range(3):  # the same tasks from new start SOCs
            kw: dict[str, Any] = {
                "policy": policy,
                "initial_soc": round(rng.uniform(0.3, 1.0), 4),
                "reserve_soc": rng.choice([0.1, 0.15]),
                "ground_time_s": rng.choice([0.0, 120.0]),
                "safety": safety,
            }
            _forget()
            a = plan(tasks, cost, **kw).to_dict()
            pieces_memo.enabled = peak_memo.enabled = False
            _forget()
            b = plan(tasks, cost, **kw).to_dict()
            pieces_memo.enabled = peak_memo.enabled = True
            assert a == b, f"case {case} ({n} tasks, {policy})"
    # the memos were in use
    assert sum(len(m) for _, m in pieces_memo._by_model.values()) > 0
    assert sum(len(m) for _, m in peak_memo._by_model.values()) > 0


def test_row_memo_computes_only_the_rows_not_seen_and_stays_bounded() -> None:
    memo = RowMemo(size=5, models=2)
    asked: list[list[int]] = []

    def compute_for(keys: list[int]) -> Any:
        def compute(rows: list[int]) -> list[int]:
            asked.append([keys[i] for i in rows])
            return [10 * keys[i] for i in rows]

        return compute

    model_a, model_b, model_c = object(), object(), object()
    keys = [1, 2, 3]
    assert memo.rows(model_a, keys, compute_for(keys)) == [10, 20, 30]
    keys = [3, 4, 1]
    assert memo.rows(model_a, keys, compute_for(keys)) == [30, 40, 10]
    assert asked == [[1, 2, 3], [4]]
    keys = [5, 6]  # 4 + 2 > 5: the model's rows are dropped, then these kept
    assert memo.rows(model_a, keys, compute_for(keys)) == [50, 60]
    assert len(memo._by_model[id(model_a)][1]) == 2
    assert memo.rows(model_b, [1], compute_for([1])) == [10]  # another model: its own rows
    assert memo.rows(model_c, [1], compute_for([1])) == [10]  # a third: the oldest dropped
    assert id(model_a) not in memo._by_model and len(memo._by_model) == 2
    assert memo.rows(model_a, [2], lambda rows: None) is None  # could not compute: nothing kept
    assert 2 not in memo._by_model[id(model_a)][1]
