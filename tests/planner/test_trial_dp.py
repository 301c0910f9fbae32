"""First-fit trials decided from the subset DP give the chained first-fit (issue 17, session 9).

:mod:`planner.schedule.trial_dp` answers an exact policy's first-fit trial from the DP's value
instead of chaining its rows. The reference is the same plan with every trial chained (the
judge switched off), on its own copy of the table model: whole plan documents must be equal
with ``==``. What the shortcut relies on in :mod:`planner.schedule.recovery` (no charge
credited back at ground time 0) is pinned here too, so that a change there fails this file.
"""

from __future__ import annotations

import collections
import math
import random
from typing import Any

import pytest

from planner.schedule import Task, plan, trial_dp
from planner.schedule import sorties as sorties_module
from planner.schedule.chaining import SHARED_ROWS, chain
from planner.schedule.order import hlf_order
from planner.schedule.recovery import Carry, TaskSplit, relaxation_time_s
from planner.schedule.table_cost import TableCostModel
from planner.table import DeltaSocTable

WEIGHTS = [0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4]


def _tasks(rng: random.Random, n: int, tag: str = "t") -> list[Task]:
    return [
        Task(f"{tag}{i}", rng.choice(WEIGHTS), float(rng.randrange(100, 1001, 25)))
        for i in range(n)
    ]


def test_rows_at_ground_time_zero_end_at_start_minus_the_tables_delta(
    default_table: DeltaSocTable,
) -> None:
    # What item 1 of trial_dp relies on: the default pack relaxes (τ > 0), and a chain at
    # ground time 0 credits no recovered charge, so every row ends exactly where the table
    # says from its start; with a ground time some rows do get charge back (the check can
    # tell the two apart).
    cost = TableCostModel(default_table)
    assert relaxation_time_s(default_table.model) > 0
    assert trial_dp.credit_free_back_to_back(cost)
    rng = random.Random(5)
    credited = 0
    for case in range(12):
        tasks = _tasks(rng, 6, f"r{case}")
        order = hlf_order(tasks)
        soc0 = rng.choice([1.0, round(rng.uniform(0.4, 1.0), 3)])
        for ground, rows in ((0.0, chain(cost, tasks, order, soc0, 0.1)),
                             (600.0, chain(cost, tasks, order, soc0, 0.1, 600.0))):  # fmt: skip
            for row in rows:
                d = row.decision_detail
                if d.soc_end is None or d.hits_cutoff:  # a cut-off row is shown at another speed
                    continue
                table = cost.best_speed(row.task.payload_kg, row.task.distance_m, d.soc_start)
                if ground == 0.0:
                    assert d.soc_end == float(table.soc_end), (case, row.task.id)
                else:
                    credited += d.soc_end > float(table.soc_end)
    assert credited > 0


def test_back_to_back_a_carry_credits_nothing() -> None:
    # Carry.fly credits the recovered charge times how far the pack relaxed since the last
    # landing: nothing after rest(0.0) with τ > 0, all of it with τ = 0 (the judge is off then).
    split = TaskSplit(0.3, 200.0, 1e-3, 40.0)
    after, credit = Carry(0.9).fly(0.2, split)
    assert credit == 0.0 and after.soc_eff == 0.9 - 0.2
    for _ in range(3):
        after, credit = after.rest(0.0).fly(0.1, split)
        assert credit == 0.0
    _, credit = (
        Carry(0.5, 0.05, 1e-3, 0.0, 0.0).rest(0.0).fly(0.1, TaskSplit(0.3, 200.0, 1e-3, 0.0))
    )
    assert credit > 0.0


def test_no_judge_when_the_pack_does_not_relax_or_the_inputs_do_not_allow(
    default_table: DeltaSocTable, monkeypatch: pytest.MonkeyPatch
) -> None:
    cost = TableCostModel(default_table)
    tasks = _tasks(random.Random(1), 12)
    every = range(12)
    assert trial_dp.trial_judge(cost, tasks, every, "optimal", 0.6, 0.1) is not None
    assert trial_dp.trial_judge(cost, tasks, every, "worst", 0.6, 0.1) is not None
    assert trial_dp.trial_judge(cost, tasks, every, "hlf", 0.6, 0.1) is None
    low = cost.soc_range[0]
    assert trial_dp.trial_judge(cost, tasks, every, "optimal", 0.6, low / 2) is None
    assert trial_dp.trial_judge(cost, tasks * 2, range(24), "optimal", 0.6, 0.1) is None

    class Other(TableCostModel):
        pass

    assert trial_dp.trial_judge(Other(default_table), tasks, every, "optimal", 0.6, 0.1) is None
    relaxing = TableCostModel(default_table)
    monkeypatch.setattr(trial_dp, "relaxation_time_s", lambda model: 0.0)
    assert not trial_dp.credit_free_back_to_back(relaxing)
    assert trial_dp.trial_judge(relaxing, tasks, every, "optimal", 0.6, 0.1) is None


def _plans(
    table: DeltaSocTable, cases: list[dict[str, Any]], judged: bool, monkeypatch: Any
) -> tuple[list[dict[str, Any]], collections.Counter[str]]:
    """The plan documents of ``cases`` on a fresh table model, with or without the judge;
    and what the judge answered."""
    cost = TableCostModel(table)
    seen: collections.Counter[str] = collections.Counter()
    outcome = trial_dp.TrialJudge.outcome

    def counted(self: Any, members: Any, soc0: float) -> Any:
        got = outcome(self, members, soc0)
        if got is None:
            seen["chained (band)"] += 1
        elif got[0]:
            seen["go"] += 1
        else:
            seen["no-go, -inf" if got[1] == -math.inf else "no-go"] += 1
        return got

    with monkeypatch.context() as m:
        m.setattr(trial_dp.TrialJudge, "outcome", counted)
        if not judged:
            m.setattr(sorties_module, "trial_judge", lambda *a: None)
        SHARED_ROWS.clear()
        docs = [plan(c["tasks"], cost, **c["kw"]).to_dict() for c in cases]
    SHARED_ROWS.clear()
    return docs, seen


def _cases(seed: int, count: int) -> list[dict[str, Any]]:
    from planner.safety import ConsumptionCorrection, SafetyInputs

    rng = random.Random(900 + seed)
    out = []
    for case in range(count):
        n = rng.choice([11, 12, 13])
        tasks = _tasks(rng, n, f"c{case}-")
        kw: dict[str, Any] = {
            "policy": rng.choice(["optimal", "optimal", "worst"]),
            "initial_soc": rng.choice([0.6, 1.0, round(rng.uniform(0.25, 0.95), 3)]),
            "reserve_soc": rng.choice([0.1, 0.15, 0.2, 0.3]),
        }
        if rng.random() < 0.6:  # the executor's rule (k·σ), sometimes with a multiplier
            mult = rng.choice([1.0, 1.0, 1.12])
            kw["safety"] = SafetyInputs(
                sigma_soc=rng.choice([0.0, 0.019]),
                correction=ConsumptionCorrection(mult, 0.05 if mult != 1 else 0.1, int(mult != 1)),
            )
        out.append({"tasks": tasks, "kw": kw})
        if rng.random() < 0.5:  # a re-plan of the same tasks from another SOC
            again = {**kw, "initial_soc": round(rng.uniform(0.3, 0.9), 3)}
            renamed = [Task(f"re-{t.id}", t.payload_kg, t.distance_m) for t in tasks]
            out.append({"tasks": renamed, "kw": again})
    return out


@pytest.mark.parametrize("band", [trial_dp.BAND_SOC, 0.03])
@pytest.mark.parametrize("seed", range(2))
def test_first_fit_from_the_dp_is_the_chained_first_fit(
    default_table: DeltaSocTable, seed: int, band: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    # 11–13 tasks (first-fit sorties), optimal and worst, from random SOCs and reserves, with
    # and without the executor's rule, re-plans included: the same documents with `==`. With a
    # band of 0.03 many trials and sortie ends fall near the reserve and take the chains'
    # path inside the judged plan.
    monkeypatch.setattr(trial_dp, "BAND_SOC", band)
    cases = _cases(seed, 5)
    want, _ = _plans(default_table, cases, judged=False, monkeypatch=monkeypatch)
    got, seen = _plans(default_table, cases, judged=True, monkeypatch=monkeypatch)
    for k, (a, b) in enumerate(zip(got, want, strict=True)):
        assert a == b, f"case {k}: {cases[k]['kw']}"
    assert seen["go"] and seen["no-go"] + seen["no-go, -inf"], seen
    if band > trial_dp.BAND_SOC:
        assert seen["chained (band)"], seen


def test_a_trial_at_the_reserve_is_chained(default_table: DeltaSocTable) -> None:
    # A reserve equal to a trial group's own DP value: the judge leaves it to the chain.
    cost = TableCostModel(default_table)
    tasks = _tasks(random.Random(3), 12)
    judge = trial_dp.trial_judge(cost, tasks, range(12), "optimal", 0.6, 0.1)
    assert judge is not None
    v = judge.value([0, 1], 1.0)
    at = trial_dp.trial_judge(cost, tasks, range(12), "optimal", 0.6, v)
    assert at is not None and at.outcome([0, 1], 1.0) is None
    assert judge.outcome([0, 1], 1.0) == (True, v)
