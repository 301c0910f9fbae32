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


@pytest.mark.parametrize("calibrated", [False, True], ids=["seed", "calibrated"])
def test_peak_powers_and_pieces_from_the_split_rows_are_the_tables(calibrated: bool) -> None:
    # A plan's new rows take their highest segment power and voltage pieces from the segment
    # rows their unavailable-charge split asked (planner.drone.task_segments
    # .remembered_segment_row) instead of a segment_table of the rows: the same numbers, with
    # ==, for the seed airframe and one with the calibrated climb/descent model (a descent
    # that recuperates) and the transition overhead; a row beyond the rotor limit sends the
    # batch to the table (its powers beyond the limit).
    import dataclasses

    import numpy as np

    from planner.drone.airframe import ARDRONE2
    from planner.drone.profile import segment_table
    from planner.table import DroneModel

    model = DroneModel.default()
    if calibrated:
        af = dataclasses.replace(
            ARDRONE2, climb_w_per_n_mps=2.1, descent_w_per_n_mps=3.5, transition_overhead_s=1.5
        )
        model = dataclasses.replace(model, airframe=af)
    from planner.drone.task_segments import remembered_segment_row

    rng = random.Random(31 + calibrated)
    memo = RowMemo()
    paths = {"rows": 0, "table": 0}
    original = voltage_pieces.PIECES_MEMO
    voltage_pieces.PIECES_MEMO = memo
    try:
        for trial in range(60):
            n = rng.randint(1, 8)
            keys = [
                (rng.choice([0.0, 0.1, 0.25, 0.4]), rng.uniform(50.0, 1500.0), rng.uniform(2, 16))
                for _ in range(n)
            ]
            w, d, v = (np.array([k[i] for k in keys]) for i in range(3))
            rows = [remembered_segment_row(model.airframe, *k, model.mission) for k in keys]
            paths["rows" if all(r is not None for r in rows) else "table"] += 1
            got = validity_module._peak_rows(model, w, d, v, keys)
            want = validity_module._peak_rows(model, w, d, v)  # the table's rows
            assert got.tolist() == want.tolist(), trial
            durations, powers, omegas, _ = segment_table(
                model.airframe, w, d, v, model.mission, beyond_limit=True
            )
            limit = float(model.airframe.omega_max_rad_s)
            pieces = voltage_pieces.pieces_of_table(durations, powers, omegas, limit)
            remembered = memo.rows(model, keys, lambda rows: None)
            assert remembered == pieces, trial
    finally:
        voltage_pieces.PIECES_MEMO = original
    assert min(paths.values()) >= 10, paths  # both ways taken
