"""Scheduler tests on the closed-form AnalyticCostModel (independent of the battery engine).

Expected values come from closed-form hand computations (re-derived here, not taken from the
module under test), from brute force over all orders / partitions, or from the seed paper
(orders of Section VI-D).
"""

from __future__ import annotations

import json
import math
import random
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.errors import InfeasibleScheduleError, OutOfTableError, ParameterError
from planner.schedule import (
    EXACT_LIMIT,
    AnalyticCostModel,
    Task,
    brute_force_order,
    chain_key,
    check_monotonicity,
    go_no_go,
    hlf_order,
    optimal_order,
    plan,
    plan_sorties,
    tasks_from_obj,
    worst_order,
)
from planner.schedule.cost import TaskCost
from planner.schedule.paper import SET_A, SET_A_BEST_ORDER, SET_B, TABLE_IX, TABLE_IX_HLF_ORDER

MODEL = AnalyticCostModel()


def _ids(tasks: tuple[Task, ...] | list[Task], order: tuple[int, ...]) -> tuple[object, ...]:
    return tuple(tasks[i].id for i in order)


def _random_tasks(n: int, seed: int) -> list[Task]:
    rng = random.Random(seed)
    return [
        Task(f"t{i}", round(rng.uniform(0.0, 0.45), 3), round(rng.uniform(100, 1500), 1))
        for i in range(n)
    ]


# --- tasks and validation -------------------------------------------------------------------


def test_hlf_orders_are_the_papers() -> None:
    # Seed paper VI-D3: best order of set A 6→5→2→4→3→1 is HLF; VI-D4: Table IX 5→3→4→1→6→2.
    assert _ids(SET_A, hlf_order(SET_A)) == SET_A_BEST_ORDER
    assert _ids(TABLE_IX, hlf_order(TABLE_IX)) == TABLE_IX_HLF_ORDER
    assert plan(list(SET_A), MODEL).order == list(SET_A_BEST_ORDER)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"id": 1, "payload_kg": -0.1, "distance_m": 100.0}, ["task 1", "payload_kg"]),
        ({"id": "a", "payload_kg": 0.1, "distance_m": 0.0}, ["task 'a'", "distance_m"]),
        ({"id": "a", "payload_kg": math.nan, "distance_m": 10.0}, ["task 'a'", "payload_kg"]),
        ({"id": "a", "payload_kg": 0.1, "distance_m": 10.0, "dwell_s": -1}, ["dwell_s"]),
        ({"id": "", "payload_kg": 0.1, "distance_m": 10.0}, ["id"]),
        ({"id": True, "payload_kg": 0.1, "distance_m": 10.0}, ["id"]),
        (
            {"id": "a", "payload_kg": 0.1, "distance_m": 10.0, "destination": (95, 0)},
            ["task 'a'", "destination"],
        ),
    ],
)
def test_bad_task_fields_name_task_and_field(kwargs: dict[str, object], words: list[str]) -> None:
    with pytest.raises(ParameterError) as err:
        Task(**kwargs)  # type: ignore[arg-type]
    for word in words:
        assert word in str(err.value)


def test_bad_task_lists_and_arguments() -> None:
    with pytest.raises(ParameterError, match="empty"):
        plan([], MODEL)
    with pytest.raises(ParameterError, match=r"task '1'.*duplicated"):
        plan([Task(1, 0.1, 100.0), Task("1", 0.2, 100.0)], MODEL)
    with pytest.raises(ParameterError, match=r"task 'heavy'.*payload_kg.*cannot be lifted"):
        plan([Task("heavy", 0.9, 100.0)], MODEL)
    with pytest.raises(OutOfTableError, match=r"task 'far'.*distance_m"):
        plan([Task("far", 0.1, 5000.0)], MODEL)
    for soc in (-0.01, 1.01, math.nan):
        with pytest.raises(ParameterError, match="initial_soc"):
            plan([Task(1, 0.1, 100.0)], MODEL, initial_soc=soc)
    with pytest.raises(ParameterError, match="reserve_soc"):
        plan([Task(1, 0.1, 100.0)], MODEL, reserve_soc=1.0)
    with pytest.raises(ParameterError, match="policy"):
        plan([Task(1, 0.1, 100.0)], MODEL, policy="fastest")
    with pytest.raises(ParameterError, match="soc"):
        go_no_go(MODEL, 0.1, 100.0, 1.5)


def test_task_documents() -> None:
    rows = [
        {"id": 1, "payload_kg": 0.1, "distance_m": 100},
        {"id": "b", "payload_kg": 0, "distance_m": 250.5},
    ]
    assert tasks_from_obj(rows) == tasks_from_obj({"tasks": rows})
    assert tasks_from_obj(rows)[1] == Task("b", 0.0, 250.5)
    with pytest.raises(ParameterError, match="missing field distance_m"):
        tasks_from_obj([{"id": 1, "payload_kg": 0.1}])
    with pytest.raises(ParameterError, match="unknown field"):
        tasks_from_obj([{"id": 1, "payload_kg": 0.1, "distance_m": 5, "weight": 3}])
    with pytest.raises(ParameterError, match="empty"):
        tasks_from_obj({"tasks": []})
    with pytest.raises(ParameterError, match="duplicated"):
        tasks_from_obj(rows + rows)


# --- chaining against a hand computation ------------------------------------------------------


def _hand_classic(w: float, d: float, v: float) -> float:
    # AnalyticCostModel docstring, re-derived: P = 60·(1+w)^1.5 + 0.04 v³, E = (P(w,v)+P(0,v))·d/v
    # + 2·(40/3)·(P(w,0)+P(0,0)), ΔSOC = E / (0.9 · 55.5 Wh).
    def p(m: float, s: float) -> float:
        return 60.0 * (1.0 + m) ** 1.5 + 0.04 * s**3

    e = (p(w, v) + p(0, v)) * d / v + 2 * (40 / 3) * (p(w, 0) + p(0, 0))
    return e / (0.9 * 55.5 * 3600)


def _hand_aware(w: float, d: float, v: float, s: float) -> float:
    load = (60.0 * (1.0 + w) ** 1.5 + 60.0 + 2 * 0.04 * v**3) / (2 * 60.0)
    return _hand_classic(w, d, v) * (1.0 + 0.6 * (1.0 - s) ** 2 * load)


def test_plan_chains_best_speed_from_each_start_soc() -> None:
    tasks = [Task("x", 0.3, 800.0), Task("y", 0.1, 400.0)]
    p = plan(tasks, MODEL, policy="given", initial_soc=0.9)
    soc = 0.9
    for row, task in zip(p.tasks, tasks, strict=True):
        v_max = 11.0 - 8.0 * task.payload_kg
        speeds = [float(v) for v in range(1, 12) if v <= v_max]
        deltas = {v: _hand_aware(task.payload_kg, task.distance_m, v, soc) for v in speeds}
        v_best = min(deltas, key=deltas.__getitem__)
        assert row.soc_start == pytest.approx(soc, abs=1e-12)
        assert row.speed_mps == v_best
        assert row.delta_soc == pytest.approx(deltas[v_best], rel=1e-12)
        soc -= deltas[v_best]
        assert row.soc_end == pytest.approx(soc, abs=1e-12)
    assert p.final_soc == pytest.approx(soc, abs=1e-12)
    # classic side: SOC-independent ΔSOC at its own (minimum-energy) speed, chained separately
    c_soc = 0.9
    for row, task in zip(p.tasks, tasks, strict=True):
        v_max = 11.0 - 8.0 * task.payload_kg
        best = min(
            _hand_classic(task.payload_kg, task.distance_m, float(v))
            for v in range(1, 12)
            if v <= v_max
        )
        assert row.classic.soc_start == pytest.approx(c_soc, abs=1e-12)
        assert row.classic.delta_soc == pytest.approx(best, rel=1e-12)
        c_soc -= best
    assert p.classic_final_soc == pytest.approx(c_soc, abs=1e-12)
    assert p.classic_final_soc > p.final_soc  # the battery-aware model is the pessimistic one


def test_vectorised_query_matches_scalar_query() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        w, d = float(rng.uniform(0, 0.5)), float(rng.uniform(50, 2000))
        s = rng.uniform(0.05, 1.0, 7)
        end, hits = MODEL.best_end_soc(w, d, s)
        for k in range(s.size):
            one = MODEL.best_speed(w, d, float(s[k]))
            assert end[k] == pytest.approx(one.soc_end, abs=1e-15)
            assert hits[k] == one.hits_cutoff


# --- optimal and worst against brute force --------------------------------------------------


@pytest.mark.parametrize(
    "tasks",
    [SET_A, SET_B, TABLE_IX, _random_tasks(7, 1), _random_tasks(8, 2), _random_tasks(8, 5)],
    ids=["A", "B", "IX", "rand7", "rand8a", "rand8b"],
)
@pytest.mark.parametrize("soc0", [1.0, 0.75])
def test_optimal_and_worst_equal_brute_force(tasks: tuple[Task, ...], soc0: float) -> None:
    assert check_monotonicity(MODEL, tasks) == []  # the condition the DP relies on
    best = optimal_order(MODEL, tasks, soc0)
    _, brute_key = brute_force_order(MODEL, tasks, soc0, "max")
    assert best.exact and best.key[0] == brute_key[0]
    assert best.key[1] == pytest.approx(brute_key[1], abs=1e-12)
    # the order found really reaches that key when chained with scalar queries
    assert chain_key(MODEL, tasks, best.order, soc0)[1] == pytest.approx(best.key[1], abs=1e-12)
    worst = worst_order(MODEL, tasks, soc0)
    _, brute_worst = brute_force_order(MODEL, tasks, soc0, "min")
    assert worst.key[0] == brute_worst[0]
    assert worst.key[1] == pytest.approx(brute_worst[1], abs=1e-12)
    p = plan(list(tasks), MODEL, policy="optimal", initial_soc=soc0)
    if best.key[0] == len(tasks):
        assert p.final_soc == pytest.approx(best.key[1], abs=1e-12)


def test_optimal_with_failures_matches_brute_force() -> None:
    # Low start SOC: no order completes every task; the key is (tasks done, SOC after them).
    tasks = _random_tasks(7, 11)
    for soc0 in (0.35, 0.2):
        best = optimal_order(MODEL, tasks, soc0)
        _, brute = brute_force_order(MODEL, tasks, soc0, "max")
        assert best.key[0] == brute[0] < len(tasks)
        assert best.key[1] == pytest.approx(brute[1], abs=1e-12)
        worst = worst_order(MODEL, tasks, soc0)
        _, brute_w = brute_force_order(MODEL, tasks, soc0, "min")
        assert worst.key[0] == brute_w[0]
        assert worst.key[1] == pytest.approx(brute_w[1], abs=1e-12)


@dataclass(frozen=True)
class _NonMonotone:
    """A cost model violating the monotonicity condition: from SOC > 0.6 task 'b' costs a lot
    more (end SOC falls when the start SOC rises past 0.6)."""

    base: AnalyticCostModel = MODEL

    @property
    def content_hash(self) -> str:
        return "non-monotone"

    @property
    def soc_range(self) -> tuple[float, float]:
        return self.base.soc_range

    def check_task(self, task: Task) -> None:
        self.base.check_task(task)

    def _extra(self, distance_m: float, soc: np.ndarray) -> np.ndarray:
        return np.where((distance_m == 777.0) & (soc > 0.6), 0.25, 0.0)

    def best_speed(
        self, payload_kg: float, distance_m: float, soc: float, *, classic: bool = False
    ) -> TaskCost:
        c = self.base.best_speed(payload_kg, distance_m, soc, classic=classic)
        extra = 0.0 if classic else float(self._extra(distance_m, np.array([soc]))[0])
        return TaskCost(c.speed_mps, c.delta_soc + extra, c.soc_end - extra, c.hits_cutoff)

    def best_end_soc(
        self, payload_kg: float, distance_m: float, soc: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        end, hits = self.base.best_end_soc(payload_kg, distance_m, soc)
        return end - self._extra(distance_m, np.asarray(soc)), hits


def test_monotonicity_condition_is_checked_and_matters() -> None:
    # Under a violation the subset DP keeps only the highest SOC per subset and can miss the
    # optimum; check_monotonicity reports the violation.
    model = _NonMonotone()
    tasks = [Task("a", 0.2, 700.0), Task("b", 0.1, 777.0), Task("c", 0.3, 300.0)]
    assert any(t.id == "b" for t, _ in check_monotonicity(model, tasks))
    _, brute = brute_force_order(model, tasks, 1.0, "max")
    dp = optimal_order(model, tasks, 1.0)
    assert dp.key[1] <= brute[1] + 1e-12


def test_fallback_beyond_exact_limit_is_labelled() -> None:
    tasks = _random_tasks(EXACT_LIMIT + 1, 9)
    p = plan(tasks, MODEL, policy="optimal", initial_soc=1.0, sorties=False)
    assert "heuristic" in p.order_method
    hlf = plan(tasks, MODEL, policy="hlf", sorties=False)
    key = chain_key(MODEL, tasks, [int(t.id[1:]) for t in p.tasks], 1.0)
    hlf_key = chain_key(MODEL, tasks, [int(t.id[1:]) for t in hlf.tasks], 1.0)
    assert key >= hlf_key  # the local search never makes HLF worse
    assert "heuristic" in plan(tasks, MODEL, policy="worst", sorties=False).order_method


# --- go / no-go ----------------------------------------------------------------------------


def test_classic_go_aware_no_go_on_the_last_task() -> None:
    # A constructed case: a strong low-SOC penalty (alpha = 1.5) makes the battery-aware model
    # pessimistic enough that the last task ends below the reserve while the classic model
    # still has margin.
    model = AnalyticCostModel(alpha=1.5)
    tasks = [Task(i, 0.3, 1200.0) for i in range(1, 5)]
    p = plan(tasks, model, policy="given", reserve_soc=0.10)
    last = p.tasks[-1]
    assert [r.decision for r in p.tasks[:-1]] == ["GO"] * 3
    assert last.classic.decision == "GO" and last.classic.soc_end >= 0.10
    assert last.decision == "NO-GO" and "below reserve" in last.reason
    assert last.decision_detail.margin_soc is not None and last.decision_detail.margin_soc < 0
    assert p.first_no_go == 4 and p.feasible_task_ids == [1, 2, 3]
    assert len(p.sorties) == 2 and all(s.all_go for s in p.sorties)


def test_reserve_boundary_is_inclusive() -> None:
    choice = MODEL.best_speed(0.2, 600.0, 0.8)
    at = go_no_go(MODEL, 0.2, 600.0, 0.8, reserve_soc=choice.soc_end)
    assert at.go and at.margin_soc == pytest.approx(0.0, abs=0.0)
    above = go_no_go(MODEL, 0.2, 600.0, 0.8, reserve_soc=choice.soc_end + 1e-9)
    assert not above.go and above.margin_soc == pytest.approx(-1e-9, abs=1e-15)
    assert above.decision == "NO-GO" and "below reserve" in above.reason


def test_cutoff_is_no_go_and_stops_the_prediction() -> None:
    tasks = [Task(1, 0.4, 1500.0), Task(2, 0.4, 1500.0), Task(3, 0.1, 100.0)]
    p = plan(tasks, MODEL, policy="given", initial_soc=0.6, reserve_soc=0.0)
    assert p.tasks[0].go
    assert p.tasks[1].hits_cutoff and "cut-off" in p.tasks[1].reason
    assert p.depleted_during == 2 and p.first_no_go == 2
    third = p.tasks[2]
    assert third.decision == "NO-GO" and third.soc_start is None and third.speed_mps is None
    assert "cut-off during task 2" in third.reason
    assert third.classic.soc_start == pytest.approx(p.tasks[1].classic.soc_end)
    assert p.feasible_task_ids == [1]


def test_start_below_model_range_is_no_go_without_prediction() -> None:
    d = go_no_go(MODEL, 0.1, 100.0, 0.01, reserve_soc=0.0)
    assert not d.go and d.soc_end is None and "below the lowest SOC" in d.reason


# --- sorties --------------------------------------------------------------------------------


def _set_partitions(items: list[int]) -> list[list[list[int]]]:
    if not items:
        return [[]]
    first, rest = items[0], items[1:]
    out = []
    for part in _set_partitions(rest):
        out.append([[first], *part])
        for k in range(len(part)):
            out.append([*part[:k], [first, *part[k]], *part[k + 1 :]])
    return out


@pytest.mark.parametrize("policy", ["hlf", "optimal", "given"])
def test_sorties_are_the_fewest(policy: str) -> None:
    tasks = [Task(f"s{i}", 0.1 + 0.05 * (i % 6), 600.0 + 150.0 * (i % 5)) for i in range(7)]
    p = plan(tasks, MODEL, policy=policy)
    assert not p.all_go and p.sortie_method == "exact"
    # Reference: every set partition, each block planned alone on a full battery.
    feasible: dict[frozenset[int], bool] = {}

    def ok(block: list[int]) -> bool:
        key = frozenset(block)
        if key not in feasible:
            sub = [tasks[i] for i in sorted(block)]
            feasible[key] = plan(sub, MODEL, policy=policy, sorties=False).all_go
        return feasible[key]

    fewest = min(len(part) for part in _set_partitions(list(range(7))) if all(ok(b) for b in part))
    assert len(p.sorties) == fewest
    assert all(s.all_go for s in p.sorties)
    delivered = sorted(t for s in p.sorties for t in s.order)
    assert delivered == sorted(t.id for t in tasks)
    assert p.battery_swaps == fewest - 1


def test_sorties_with_a_partly_used_battery_and_first_fit() -> None:
    tasks = [Task(i, 0.2, 400.0) for i in range(12)]
    p = plan(tasks[:8], MODEL, initial_soc=0.3)
    assert p.sorties[0].battery == "current" and p.sorties[0].initial_soc == 0.3
    assert all(s.all_go for s in p.sorties)
    assert p.battery_swaps == len(p.sorties) - 1
    # A battery too low for any task: the first sortie already needs a fresh battery.
    low = plan(tasks[:3], MODEL, initial_soc=0.12)
    assert [s.battery for s in low.sorties] == ["fresh"] and low.battery_swaps == 1
    many = [Task(i, 0.05 * (i % 9), 300.0 + 97.0 * (i % 13)) for i in range(40)]
    q = plan(many, MODEL)
    assert q.sortie_method == "first-fit (heuristic)"
    assert all(s.all_go for s in q.sorties)
    assert sorted(t for s in q.sorties for t in s.order) == list(range(40))


def test_unservable_task_is_reported_and_raises_for_sorties() -> None:
    model = AnalyticCostModel(alpha=0.0, pack_energy_j=20.0 * 3600.0)  # a 20 Wh pack
    tasks = [Task("ok", 0.1, 200.0), Task("huge", 0.5, 2000.0)]
    assert not go_no_go(model, 0.5, 2000.0, 1.0).go  # more than a full battery
    p = plan(tasks, model)
    assert p.unservable == ("huge",)
    assert [s.order for s in p.sorties] == [["ok"]]
    with pytest.raises(InfeasibleScheduleError, match="'huge'"):
        plan_sorties(tasks, model)


# --- the plan document ------------------------------------------------------------------------


def test_plan_document_keys_and_json() -> None:
    p = plan(list(TABLE_IX), MODEL, policy="hlf", initial_soc=0.7)
    doc = p.to_dict()
    for key in (
        "order",
        "tasks",
        "final_soc",
        "classic_final_soc",
        "sorties",
        "policy",
        "initial_soc",
        "reserve_soc",
        "first_no_go",
        "feasible_task_ids",
        "table_hash",
    ):
        assert key in doc
    row = doc["tasks"][0]
    for key in (
        "id",
        "payload_kg",
        "distance_m",
        "speed_mps",
        "soc_start",
        "delta_soc",
        "soc_end",
        "decision",
        "reason",
        "classic",
    ):
        assert key in row
    assert set(row["classic"]) == {"speed_mps", "soc_start", "delta_soc", "soc_end", "decision"}
    assert doc["order"] == [5, 3, 4, 1, 6, 2]
    json.dumps(doc, allow_nan=False)


# --- invariants (Hypothesis) -------------------------------------------------------------------

_task_lists = st.lists(
    st.tuples(st.floats(0.0, 0.5), st.floats(50.0, 2000.0)), min_size=1, max_size=7
).map(lambda rows: [Task(i, w, d) for i, (w, d) in enumerate(rows)])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    tasks=_task_lists,
    soc0=st.floats(0.0, 1.0),
    reserve=st.floats(0.0, 0.5),
    policy=st.sampled_from(["hlf", "optimal", "given", "worst"]),
)
def test_plan_invariants(tasks: list[Task], soc0: float, reserve: float, policy: str) -> None:
    p = plan(tasks, MODEL, policy=policy, initial_soc=soc0, reserve_soc=reserve)
    assert sorted(p.order) == sorted(t.id for t in tasks)  # every task once
    soc: float | None = soc0
    c_soc = soc0
    seen_no_go = False
    for row in p.tasks:
        if soc is not None and row.soc_start is not None:
            assert row.soc_start == pytest.approx(soc, abs=1e-12)
        if row.soc_end is not None:
            assert row.delta_soc is not None and row.delta_soc >= 0.0
            assert row.soc_end <= row.soc_start + 1e-12  # type: ignore[operator]
        soc = None if row.hits_cutoff else row.soc_end
        assert row.classic.soc_start == pytest.approx(c_soc, abs=1e-12)
        c_soc = row.classic.soc_end
        seen_no_go |= not row.go
        assert not (seen_no_go and row.go)  # GO…GO NO-GO…NO-GO
        if row.go:
            assert row.soc_end is not None and row.soc_end >= reserve
    assert p.feasible_task_ids == [r.id for r in p.tasks if r.go]
    delivered = [t for s in p.sorties for t in s.order]
    assert sorted(delivered + list(p.unservable)) == sorted(t.id for t in tasks)
    assert all(s.all_go for s in p.sorties)
    json.dumps(p.to_dict(), allow_nan=False)
