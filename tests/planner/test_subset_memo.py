"""Subset DPs remembered across requests give each request's own DP (issue 17, session 8).

:func:`planner.schedule.subset_memo.shared_dp` remembers the DPs of the table model by their
exact inputs (mode, start SOC, each task's payload and distance in list order). The reference
is :func:`planner.schedule.subset_dp.subset_dp` computed anew for each request (nothing
remembered), itself checked against the task-by-task DP in ``test_subset_dp.py``. Both run
the same code on the same inputs, so values and predecessors must be equal with ``==``.
"""

from __future__ import annotations

import random
import threading
from typing import Any

import numpy as np
import pytest

from planner.schedule import Task
from planner.schedule import subset_memo as sm
from planner.schedule.order import exact_order_of
from planner.schedule.subset_dp import subset_dp
from planner.schedule.table_cost import TableCostModel
from planner.schedule.task_ends import _flat, table_ends
from planner.table import DeltaSocTable

WEIGHTS = [0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4]


def _spec(rng: random.Random, n: int) -> list[tuple[float, float]]:
    return [(rng.choice(WEIGHTS), float(rng.randrange(100, 1001, 25))) for _ in range(n)]


def _request(spec: list[tuple[float, float]], tag: str) -> list[Task]:
    """A request's tasks: new objects with new ids, the given payloads and distances."""
    return [Task(f"{tag}{i}", w, d) for i, (w, d) in enumerate(spec)]


def _check_group(dp: Any, cost: Any, tasks: list[Task], members: list[int]) -> None:
    """The group's subsets and answer in ``dp`` are those of a DP computed anew."""
    alone = subset_dp(cost, tasks, dp.soc0, dp.mode)
    gm = dp.group_masks(members)
    assert dp.done[gm].all() or dp.complete
    np.testing.assert_array_equal(dp.value[gm], alone.value[gm])
    if dp.complete:
        np.testing.assert_array_equal(dp.last, alone.last)
    for _ in range(2):  # the answer computed, then remembered
        assert exact_order_of(dp, tasks, members) == exact_order_of(alone, tasks, members)


@pytest.mark.parametrize("seed", range(3))
def test_remembered_dps_are_each_requests_own(default_table: DeltaSocTable, seed: int) -> None:
    # Per case: a first request (its own order from a SOC, then first-fit-like growing groups
    # from a full battery); a re-plan of the same tasks renamed from a new SOC; the same tasks
    # in reverse order; and a "worst" request. Each answer against a DP computed anew.
    cost = TableCostModel(default_table)
    rng = random.Random(seed)
    for _ in range(3):
        spec = _spec(rng, rng.choice([6, 9, 12]))
        n = len(spec)
        soc_a, soc_b = round(rng.uniform(0.3, 0.9), 4), round(rng.uniform(0.3, 0.9), 4)
        first = _request(spec, "a")
        dp_a = sm.shared_dp(cost, first, soc_a, "max")
        _check_group(dp_a, cost, first, list(range(n)))
        groups: list[int] = []
        for j in rng.sample(range(n), n):
            groups.append(j)
            fresh = sm.shared_dp(cost, first, 1.0, "max", list(groups))
            _check_group(fresh, cost, first, list(groups))
        again = _request(spec, "b")  # the same tasks, renamed: the same remembered DPs
        assert sm.shared_dp(cost, again, 1.0, "max", [0]) is fresh
        assert sm.shared_dp(cost, again, soc_a, "max") is dp_a
        replan = sm.shared_dp(cost, again, soc_b, "max")
        assert (replan is dp_a) == (soc_b == soc_a)
        _check_group(replan, cost, again, list(range(n)))
        backwards = _request(spec[::-1], "c")
        dp_c = sm.shared_dp(cost, backwards, soc_a, "max")
        assert dp_c is not dp_a or spec == spec[::-1]
        _check_group(dp_c, cost, backwards, rng.sample(range(n), n))
        worst = sm.shared_dp(cost, again, soc_a, "min")
        assert worst is not dp_a
        _check_group(worst, cost, again, rng.sample(range(n), max(1, n - 2)))


def test_memo_is_bounded_and_keeps_its_models(
    default_table: DeltaSocTable, monkeypatch: pytest.MonkeyPatch
) -> None:
    cost = TableCostModel(default_table)
    one = sm._nbytes(subset_dp(cost, _request(_spec(random.Random(0), 10), "x"), 1.0, "max"))
    monkeypatch.setattr(sm, "MEMO_BYTES", 3 * one)
    rng = random.Random(4)
    specs = [_spec(rng, 10) for _ in range(6)]
    kept = []
    for spec in specs:
        dp = sm.shared_dp(cost, _request(spec, "r"), 0.8, "max")
        kept.append(dp)
        assert sm.memo_bytes(cost) <= 3 * one
    assert sm.shared_dp(cost, _request(specs[-1], "s"), 0.8, "max") is kept[-1]
    dropped = sm.shared_dp(cost, _request(specs[0], "s"), 0.8, "max")  # evicted: anew
    assert dropped is not kept[0]
    np.testing.assert_array_equal(dropped.value, kept[0].value)
    np.testing.assert_array_equal(dropped.last, kept[0].last)
    # models: at most MEMO_MODELS, the least recently used dropped (``cost``, asked between
    # the others, stays), each entry holding its own model object
    others = [TableCostModel(default_table) for _ in range(sm.MEMO_MODELS + 1)]
    for other in others:
        sm.shared_dp(other, _request(specs[1][:4], "m"), 0.8, "max")
        assert sm.shared_dp(cost, _request(specs[-1], "s"), 0.8, "max") is kept[-1]
        assert len(sm._MEMO) <= sm.MEMO_MODELS
    assert sm.memo_bytes(others[0]) == 0  # the least recently used model went first
    assert all(entry.cost is not None and id(entry.cost) == k for k, entry in sm._MEMO.items())
    assert sm.memo_bytes(others[-1]) > 0


@pytest.mark.parametrize("compiled", [None, False])
def test_table_ends_outlives_a_cleared_registry(
    default_table: DeltaSocTable, compiled: bool | None
) -> None:
    # A TableEnds kept by a remembered DP answers the same after another request cleared the
    # model's registry of gathered rows (its task rows are numbered anew).
    cost = TableCostModel(default_table)
    rng = np.random.default_rng(3)
    tasks = _request(_spec(random.Random(8), 7), "t")
    q = rng.integers(0, len(tasks), 200)
    s = rng.uniform(0.05, 1.0, 200)
    from planner.schedule.task_ends import TableEnds

    ends = TableEnds(cost, tasks, compiled=compiled)
    before = ends.ends(q, s)
    flat = _flat(cost)
    with flat.lock:
        flat.clear()
    other = _request(_spec(random.Random(9), 5), "o")  # rows 0..4 are now other tasks
    TableEnds(cost, other, compiled=compiled).ends(np.arange(5), np.full(5, 0.7))
    np.testing.assert_array_equal(ends.ends(q, s), before)
    fresh = table_ends(cost, tasks)
    assert fresh is not None
    np.testing.assert_array_equal(fresh.ends(q, s), before)


def test_threads_filling_one_remembered_dp(default_table: DeltaSocTable) -> None:
    # Four threads fill groups of the same full-battery DP at once (the service plans in
    # several threads); every group's subsets are the whole DP's.
    cost = TableCostModel(default_table)
    spec = _spec(random.Random(12), 12)
    whole = subset_dp(cost, _request(spec, "w"), 1.0, "max")
    errors: list[BaseException] = []

    def work(seed: int) -> None:
        rng = random.Random(seed)
        try:
            tasks = _request(spec, f"t{seed}-")
            for _ in range(6):
                members = rng.sample(range(12), rng.randint(2, 7))
                dp = sm.shared_dp(cost, tasks, 1.0, "max", members)
                gm = dp.group_masks(members)
                np.testing.assert_array_equal(dp.value[gm], whole.value[gm])
                assert exact_order_of(dp, tasks, members) == exact_order_of(whole, tasks, members)
        except BaseException as exc:  # reported below, in the test's thread
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(seed,)) for seed in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not errors, errors
    assert not any(t.is_alive() for t in threads)
