"""Subset DPs handed from one process's memo to another's (issue 17, session 11).

:mod:`planner.schedule.subset_memo`: inside ``recording`` a plan notes the DPs it reads and
whether it computed any part of one; ``install`` remembers pickled copies for another table
model; inside ``remembered_only`` a plan reads held DPs only, else raises ``NotRemembered``
without leaving anything behind. The reference for every plan is the same plan computed anew on a
model of its own (a DP is a pure function of the table, the tasks and the start SOC), compared
with ``==`` (the same code on the same numbers).
"""

from __future__ import annotations

import pickle
import random

import numpy as np
import pytest

from planner.schedule import Task, plan_cost
from planner.schedule import subset_memo as sm
from planner.schedule.table_cost import TableCostModel
from planner.table import DeltaSocTable
from tests.planner.test_subset_memo import _check_group, _spec


def _tasks(n: int, seed: int) -> list[Task]:
    spec = _spec(random.Random(seed), n)
    return [Task(str(i), w, d) for i, (w, d) in enumerate(spec)]


def _plan(cost: TableCostModel, tasks: list[Task], policy: str, soc: float) -> dict[str, object]:
    return plan_cost(tasks, cost, policy=policy, initial_soc=soc, reserve_soc=0.1).to_dict()


@pytest.mark.parametrize(("policy", "soc"), [("optimal", 0.55), ("worst", 0.7)])
def test_a_plan_from_handed_dps_is_the_plan_made_anew(
    default_table: DeltaSocTable, policy: str, soc: float
) -> None:
    sm.clear_memo()
    tasks = _tasks(10, seed=3)
    worker = TableCostModel(default_table)
    with sm.recording() as first:
        made = _plan(worker, tasks, policy, soc)
    assert first.computed and first.dps and first.handed() == []  # it computed: nothing handed
    with sm.recording() as second:
        assert _plan(worker, tasks, policy, soc) == made
    assert not second.computed
    handed = pickle.loads(pickle.dumps(second.handed(), protocol=pickle.HIGHEST_PROTOCOL))
    assert [k for k, _ in handed] == list(first.dps)

    service = TableCostModel(default_table)
    with pytest.raises(sm.NotRemembered), sm.remembered_only():
        _plan(service, tasks, policy, soc)
    assert sm.memo_bytes(service) == 0  # the refused plan left no DP behind
    assert sm.install(service, handed) == len(handed)
    assert sm.install(service, handed) == 0  # a key held keeps its own DP
    with sm.remembered_only():
        assert _plan(service, tasks, policy, soc) == made
    for (_, theirs), (_, ours) in zip(second.handed(), handed, strict=True):
        np.testing.assert_array_equal(ours.value, theirs.value)
        np.testing.assert_array_equal(ours.last, theirs.last)
    # a re-plan from another SOC needs a DP from that SOC
    with pytest.raises(sm.NotRemembered), sm.remembered_only():
        _plan(service, tasks, policy, soc - 0.05)
    # the plan made anew on a third model, nothing remembered for it
    assert _plan(TableCostModel(default_table), tasks, policy, soc) == made


def test_a_handed_dp_filled_further_is_the_dp_made_anew(default_table: DeltaSocTable) -> None:
    # A full battery's DP is filled group by group; a copy handed with some groups is filled
    # further in its new process (its transition function made again from that table).
    sm.clear_memo()
    tasks = _tasks(9, seed=5)
    worker = TableCostModel(default_table)
    sm.shared_dp(worker, tasks, 1.0, "max", [0, 1, 2])
    with sm.recording() as reads:
        sm.shared_dp(worker, tasks, 1.0, "max", [0, 1, 2])
    handed = pickle.loads(pickle.dumps(reads.handed()))
    service = TableCostModel(default_table)
    assert sm.install(service, handed) == 1
    with sm.remembered_only():
        assert sm.shared_dp(service, tasks, 1.0, "max", [2, 0, 1]) is handed[0][1]
        with pytest.raises(sm.NotRemembered):
            sm.shared_dp(service, tasks, 1.0, "max", [3, 4])
    dp = sm.shared_dp(service, tasks, 1.0, "max", [3, 4, 5, 6])
    assert dp is handed[0][1]
    _check_group(dp, service, tasks, [3, 4, 5, 6])
    assert sm.shared_dp(service, tasks, 1.0, "max") is dp  # all of it, from the copy
    _check_group(dp, service, tasks, list(range(9)))


def test_install_takes_only_a_dp_that_matches_its_key(default_table: DeltaSocTable) -> None:
    sm.clear_memo()
    tasks = _tasks(6, seed=7)
    worker = TableCostModel(default_table)
    sm.shared_dp(worker, tasks, 0.8, "max")
    with sm.recording() as reads:
        sm.shared_dp(worker, tasks, 0.8, "max")
    ((key, dp),) = reads.handed()
    service = TableCostModel(default_table)
    wrong = [
        ((key[0], 0.7, key[2]), dp),
        ((key[0], key[1], key[2][:5]), dp),
        (("min", *key[1:]), dp),
    ]
    assert sm.install(service, wrong) == 0
    assert sm.install(object(), [(key, dp)]) == 0  # type: ignore[arg-type]  # not a table model
    assert sm.memo_bytes(service) == 0
