"""A request's chains share their rows by prefix and give the rows of each chain computed alone
(issue 17; :mod:`planner.schedule.chaining`).

Reference: the same plan with nothing shared (every chain of the request computes all its rows:
the memo's roots made anew for every chain, as before the memo). Whole plan documents must be
identical with tolerance 0: orders, decisions, reasons, sorties and every number, since each
row is the same operations on the same inputs.
"""

from __future__ import annotations

import random
from typing import Any

import pytest

from planner.safety import ConsumptionCorrection, SafetyInputs
from planner.schedule import Task, plan
from planner.schedule import chaining as chaining_module
from planner.schedule.chaining import ChainMemo, chains
from planner.schedule.table_cost import TableCostModel
from planner.table import DeltaSocTable


def _random_set(rng: random.Random, n: int) -> list[Task]:
    weights = [0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4]
    return [
        Task(str(i), rng.choice(weights), float(rng.randrange(100, 1001, 25))) for i in range(n)
    ]


def _unshared(self: ChainMemo, *args: Any) -> tuple[dict[Any, Any], None]:
    return {}, None  # a new root for every chain: no row is shared, in or across requests


def _safety(rng: random.Random) -> SafetyInputs:
    mult = rng.choice([1.0, 1.0, 1.12])
    return SafetyInputs(
        sigma_soc=rng.choice([0.0, 0.019]),
        correction=ConsumptionCorrection(mult, 0.05 if mult != 1.0 else 0.1, int(mult != 1)),
        resistance_factor=rng.choice([1.0, 1.0, 4.0]),
    )


@pytest.mark.parametrize("seed", range(1, 5))
def test_plans_with_shared_rows_equal_plans_without(
    default_table: DeltaSocTable, seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The service's rule (k·σ, the validity envelope, a consumption multiplier, a sagging
    # pack for the voltage rule) on random plans with NO-GO tasks and sorties: hlf and given
    # (exact partitions), optimal and worst up to 12 tasks (first-fit trials above 10).
    cost = TableCostModel(default_table)
    rng = random.Random(600 + seed)
    checked_first_fit = 0
    for case in range(6):
        policy = rng.choice(["hlf", "given", "optimal", "worst"])
        n = rng.choice([11, 12]) if case < 2 else rng.randint(2, 9)
        tasks = _random_set(rng, n)
        kw: dict[str, Any] = {
            "policy": policy,
            "initial_soc": rng.choice([0.47, 0.6, round(rng.uniform(0.3, 1.0), 3)]),
            "reserve_soc": rng.choice([0.1, 0.15]),
            "ground_time_s": rng.choice([0.0, 0.0, 120.0]),
            "safety": _safety(rng) if rng.random() < 0.8 else None,
        }
        a = plan(tasks, cost, **kw).to_dict()
        with monkeypatch.context() as m:
            m.setattr(chaining_module.ChainMemo, "_root", _unshared)
            b = plan(tasks, cost, **kw).to_dict()
        assert a == b, f"case {case} ({n} tasks, {policy})"
        checked_first_fit += a["sortie_method"] == "first-fit (heuristic)"
    assert checked_first_fit >= 1  # the trials of first-fit were exercised


def test_chains_share_prefixes_within_and_across_calls(
    default_table: DeltaSocTable, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Random chains with common prefixes, some in one call, some in later calls on the same
    # memo: each equals that chain computed alone, and its shared rows are the very objects.
    monkeypatch.setattr(chaining_module.SHARED_ROWS, "enabled", False)
    cost = TableCostModel(default_table)
    rng = random.Random(77)
    tasks = _random_set(rng, 8)
    safety = SafetyInputs(sigma_soc=0.019).bind(cost)[1]
    memo = ChainMemo()
    for _ in range(6):
        jobs = []
        for _ in range(3):
            order = rng.sample(range(8), rng.randint(1, 8))
            jobs.append((tasks, tuple(order), rng.choice([1.0, 0.6])))
        jobs.append((tasks, jobs[0][1][: max(1, len(jobs[0][1]) - 1)], jobs[0][2]))
        got = chains(cost, jobs, 0.1, 0.0, safety, memo)
        for job, rows in zip(jobs, got, strict=True):
            alone = chains(cost, [job], 0.1, 0.0, safety)[0]
            assert [r.to_dict() for r in rows] == [r.to_dict() for r in alone]
        prefix, full = got[3], got[0]
        assert all(x is y for x, y in zip(prefix, full, strict=False))


@pytest.mark.parametrize("seed", range(1, 4))
def test_rows_kept_across_requests_are_the_rows_of_a_fresh_plan(
    default_table: DeltaSocTable, seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Requests as the service sees them: new task objects every time, the same tasks re-planned
    # from new start SOCs and sent again, tasks with the same ids but another payload or
    # distance, other reserves, ground times and rules. Each plan with the rows kept across
    # requests (a small store: roots and rows dropped often) must equal, with tolerance 0, the
    # same plan with nothing kept (a fresh request: SHARED_ROWS off).
    shared = chaining_module.SharedRows(roots=4, nodes=60)
    monkeypatch.setattr(chaining_module, "SHARED_ROWS", shared)
    cost = TableCostModel(default_table)
    rng = random.Random(950 + seed)
    base = _random_set(rng, rng.randint(3, 9))
    rules = [
        None,
        SafetyInputs(sigma_soc=0.019),
        SafetyInputs(sigma_soc=0.0),
        SafetyInputs(sigma_soc=0.0, resistance_factor=4.0),
        _safety(rng),
    ]
    hits = 0
    kw: dict[str, Any] = {}
    for case in range(16):
        if case % 4 == 3:  # the request before again, one task changed (the same ids)
            j = rng.randrange(len(base))
            t = base[j]
            base[j] = Task(t.id, t.payload_kg, t.distance_m + 25.0)
        elif case % 4 == 2:  # the request before again, under another rule
            kw["safety"] = rules[(rules.index(kw["safety"]) + 1) % len(rules)]
        elif case % 4 == 1:  # the request before again
            pass
        else:
            kw = {
                "policy": rng.choice(["hlf", "given", "optimal", "worst"]),
                "initial_soc": rng.choice([1.0, 0.47, round(rng.uniform(0.3, 1.0), 4)]),
                "reserve_soc": rng.choice([0.1, 0.15]),
                "ground_time_s": rng.choice([0.0, 120.0]),
                "safety": rng.choice(rules),
            }
        tasks = [Task(t.id, t.payload_kg, t.distance_m) for t in base]  # new objects
        before = _rows_kept(shared)
        a = plan(tasks, cost, **kw)
        hits += _rows_kept(shared) <= before + len(tasks)
        shared.enabled = False
        b = plan(tasks, cost, **kw)
        shared.enabled = True
        assert a.to_dict() == b.to_dict(), f"case {case}"
        # every row holds this request's own task object (an equal one kept is not used)
        by_id = {t.id: t for t in tasks}
        rows = [*a.tasks, *(r for s in a.sorties for r in s.tasks)]
        assert all(r.task is by_id[r.id] for r in rows)
        assert len(shared._by_key) <= shared.roots and len(shared._kept) <= shared.roots
    assert hits >= 3  # rows were found kept, not only computed


def _rows_kept(shared: chaining_module.SharedRows) -> int:
    return sum(e[3] for e in [*shared._by_key.values(), *shared._kept.values()])


def test_one_off_start_socs_do_not_push_out_the_roots_asked_again(
    default_table: DeltaSocTable, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Two vehicles re-plan their tasks from start SOCs drawn anew each time: each re-plan's own
    # root is asked once, while a vehicle's full-battery rows from SOC 1.0 (each task alone,
    # the fresh sorties) are asked by every one of its re-plans. Between two re-plans of the
    # first vehicle come more one-off roots than the store holds; once asked again, the first
    # vehicle's SOC-1.0 root must stay the same kept object (its rows are not computed again),
    # every plan must equal the plan with nothing kept, and both parts of the store stay
    # bounded.
    shared = chaining_module.SharedRows(roots=3, nodes=400)
    monkeypatch.setattr(chaining_module, "SHARED_ROWS", shared)
    cost = TableCostModel(default_table)
    rng = random.Random(77)
    first, other = _random_set(rng, 6), _random_set(rng, 5)
    rule = SafetyInputs(sigma_soc=0.019)
    roots = []
    for case in range(24):
        base = first if case % 5 == 0 or case == 1 else other
        soc0 = round(rng.uniform(0.45, 0.6), 6)
        tasks = [Task(t.id, t.payload_kg, t.distance_m) for t in base]
        reserve = 0.1 if base is first else 0.15  # the other vehicle's roots are its own
        a = plan(tasks, cost, initial_soc=soc0, reserve_soc=reserve, safety=rule)
        assert a.sorties and not a.all_go
        if base is first:
            roots += [
                e for k, e in [*shared._by_key.items(), *shared._kept.items()]
                if k[1] == 0.1 and k[3] == 1.0
            ]  # fmt: skip
        shared.enabled = False
        b = plan(tasks, cost, initial_soc=soc0, reserve_soc=reserve, safety=rule)
        shared.enabled = True
        assert a.to_dict() == b.to_dict(), f"case {case}"
        assert len(shared._by_key) <= shared.roots and len(shared._kept) <= shared.roots
    assert len(roots) == 6 and all(r is roots[0] for r in roots) and roots[0][3] > 0
