"""The scheduler on the real ΔSOC table (``default_table`` fixture, default drone model;
``lipo_table`` where a test is about the lipo3s5000 pack).

References: the table's own best-speed query (the adapter must agree with it), brute force over
all orders, and the battery engine run continuously over a whole plan.
"""

from __future__ import annotations

import random

import numpy as np
import pytest

from planner.battery import simulate_power
from planner.drone.profile import delivery_profile
from planner.errors import InfeasibleError, OutOfTableError, ParameterError
from planner.schedule import (
    Task,
    as_cost_model,
    brute_force_order,
    check_monotonicity,
    go_no_go,
    optimal_order,
    plan,
    worst_order,
)
from planner.schedule.continuous import continuous_check
from planner.schedule.paper import SET_A, SET_A_BEST_ORDER, SET_B, TABLE_IX, TABLE_IX_HLF_ORDER
from planner.table import DeltaSocTable, DroneModel


def test_adapter_matches_the_tables_best_speed(default_table: DeltaSocTable) -> None:
    # Same interpolant, evaluated per SOC node then blended: equal to rounding (1e-12).
    cost = as_cost_model(default_table)
    rng = np.random.default_rng(7)
    for _ in range(120):
        w = float(rng.choice([0.1, 0.2, 0.3, 0.4])) if rng.random() < 0.3 else rng.uniform(0.1, 0.4)
        d = float(rng.uniform(100, 1000))
        s = float(rng.choice(default_table.axes.soc)) if rng.random() < 0.3 else rng.uniform(0.1, 1)
        ref = default_table.best_speed(w, d, s)
        got = cost.best_speed(w, d, s)
        assert got.delta_soc == pytest.approx(ref.delta_soc, abs=1e-12)
        assert got.speed_mps == pytest.approx(ref.speed_mps, abs=1e-9)
        assert got.hits_cutoff == ref.hits_cutoff
        end, hits = cost.best_end_soc(w, d, np.array([s, 0.05]))
        assert end[0] == pytest.approx(ref.soc_end, abs=1e-12) and hits[0] == ref.hits_cutoff
        assert np.isnan(end[1]) and hits[1]  # below the table's SOC axis: no prediction
        # classic: SOC-independent, asked at the top of the SOC axis
        classic = default_table.best_speed(w, d, 1.0, classic=True)
        assert cost.best_speed(w, d, s, classic=True).delta_soc == pytest.approx(
            classic.delta_soc, abs=1e-12
        )


def test_hlf_orders_on_the_table(default_table: DeltaSocTable) -> None:
    # Seed VI-D3 and VI-D4: the HLF orders of set A and Table IX.
    assert tuple(plan(list(SET_A), default_table).order) == SET_A_BEST_ORDER
    assert tuple(plan(list(TABLE_IX), default_table).order) == TABLE_IX_HLF_ORDER


def _random_tasks(n: int, seed: int) -> list[Task]:
    rng = random.Random(seed)
    return [
        Task(i, rng.choice([0.1, 0.2, 0.3, 0.4]), rng.choice(range(100, 1001, 100)))
        for i in range(n)
    ]


@pytest.mark.parametrize(
    ("tasks", "soc0"),
    [(SET_A, 1.0), (SET_B, 1.0), (TABLE_IX, 1.0), (TABLE_IX, 0.62), (_random_tasks(7, 4), 0.8)],
    ids=["A", "B", "IX", "IX-0.62", "rand7"],
)
def test_optimal_equals_brute_force_on_the_table(
    default_table: DeltaSocTable, tasks: tuple[Task, ...], soc0: float
) -> None:
    cost = as_cost_model(default_table)
    assert check_monotonicity(cost, tasks) == []  # the condition the DP relies on, on this table
    best = optimal_order(cost, tasks, soc0)
    _, brute = brute_force_order(cost, tasks, soc0, "max")
    assert best.key[0] == brute[0]
    assert best.key[1] == pytest.approx(brute[1], abs=1e-12)
    worst = worst_order(cost, tasks, soc0)
    _, brute_w = brute_force_order(cost, tasks, soc0, "min")
    assert worst.key[0] == brute_w[0]
    assert worst.key[1] == pytest.approx(brute_w[1], abs=1e-12)
    p = plan(list(tasks), default_table, policy="optimal", initial_soc=soc0, sorties=False)
    if best.key[0] == len(tasks):  # the plan, chained with the table's own queries, agrees
        assert p.final_soc == pytest.approx(best.key[1], abs=1e-12)


def test_monotonicity_holds_on_the_whole_default_table(default_table: DeltaSocTable) -> None:
    cost = as_cost_model(default_table)
    grid = [Task(f"{w}-{d}", w, float(d)) for w in (0.1, 0.25, 0.4) for d in (100, 450, 1000)]
    assert check_monotonicity(cost, grid) == []


def test_bad_input_against_the_table(default_table: DeltaSocTable) -> None:
    with pytest.raises(OutOfTableError, match=r"task 'far'.*distance_m"):
        plan([Task("far", 0.2, 1500.0)], default_table)
    with pytest.raises(OutOfTableError, match=r"task 'light'.*payload_kg"):
        plan([Task("light", 0.0, 500.0)], default_table)
    with pytest.raises(OutOfTableError, match=r"task 'heavy'.*payload_kg"):
        plan([Task("heavy", 0.9, 500.0)], default_table)
    with pytest.raises(ParameterError, match=r"task 'x'.*dwell_s"):
        plan([Task("x", 0.2, 500.0, dwell_s=30.0)], default_table)
    with pytest.raises(ParameterError, match="initial_soc"):
        plan(list(SET_A), default_table, initial_soc=1.2)


def test_unliftable_payload_names_task_and_field() -> None:
    # An airframe that cannot take off with 0.4 kg (mass 0.6 kg): the table still spans it.
    import dataclasses

    from planner.drone.airframe import get_airframe
    from planner.table import TableAxes, build_table

    af = dataclasses.replace(get_airframe("ardrone2"), name="heavy", empty_mass_kg=0.6)
    axes = TableAxes((0.1, 0.4), (100.0, 500.0), (4.0, 8.0), (0.5, 1.0))
    table = build_table(DroneModel(af, DroneModel.default().pack), axes)
    with pytest.raises(InfeasibleError, match=r"task 't'.*payload_kg 0.4 kg cannot be lifted"):
        plan([Task("t", 0.4, 300.0)], table)


def test_go_no_go_on_the_table(default_table: DeltaSocTable) -> None:
    ref = default_table.best_speed(0.3, 700.0, 0.45)
    at = go_no_go(default_table, 0.3, 700.0, 0.45, reserve_soc=ref.soc_end)
    assert at.go and at.speed_mps == pytest.approx(ref.speed_mps)
    assert not go_no_go(default_table, 0.3, 700.0, 0.45, reserve_soc=ref.soc_end + 1e-6).go
    low = go_no_go(default_table, 0.4, 1000.0, 0.1, reserve_soc=0.0)
    assert not low.go and (low.hits_cutoff or low.margin_soc is not None)


def test_continuous_simulation_against_the_chain(
    lipo_table: DeltaSocTable, lipo_model: DroneModel
) -> None:
    # On the lipo3s5000 pack (slow rate-capacity recovery, ≈ 20 min; the default before
    # issue 9, docs/planning.md section 7 lists its values) the chain and the continuous run
    # agree to well under 1 % SOC.
    for tasks in (SET_A, SET_B, TABLE_IX):
        p = plan(list(tasks), lipo_table)
        c = continuous_check(p, lipo_model)
        # First task: the same rested start and profile; only the table's interpolation in
        # speed differs (Hermite between 1 m/s nodes), well below 1e-3 in SOC.
        assert c.continuous_soc_end[0] == pytest.approx(p.tasks[0].soc_end, abs=1e-3)
        # Carrying RC and unavailable charge over changes the final SOC by well under 1 % here
        # (docs/planning.md lists the values per set).
        assert c.final_difference is not None and abs(c.final_difference) < 0.01
        assert c.continuous_cutoff_task is None
        assert c.time_s.shape[0] == c.soc_eff.shape[0] == c.current_a.shape[0] + 1


def test_continuous_simulation_against_the_chain_default_pack(
    default_table: DeltaSocTable, default_model: DroneModel
) -> None:
    # On the default pack (ecker3s1p) the unavailable charge recovers in ≈ 30 s (k' = 0.027
    # 1/s), within the next task. The chain starts each task rested and writes off what was
    # unavailable at the end of the previous one, so the continuous run ends higher by about
    # the sum of those write-offs, less the RC polarisation the chain forgets. Independent
    # check: each task of the plan simulated alone from its chained start SOC gives the
    # written-off charge. Measured (HLF, reserve 0): continuous − chain 1.51 / 1.64 / 1.61 %
    # SOC for A / B / IX against write-offs of 1.75 / 1.83 / 1.88 %; the RC share is ≤ 0.3 %,
    # bound 0.6 % (twice that).
    model = default_model
    for tasks in (SET_A, SET_B, TABLE_IX):
        p = plan(list(tasks), default_table)
        c = continuous_check(p, model)
        assert c.continuous_soc_end[0] == pytest.approx(p.tasks[0].soc_end, abs=1e-3)
        written_off = 0.0
        for row in p.tasks[:-1]:
            assert row.speed_mps is not None and row.soc_start is not None
            prof = delivery_profile(
                model.airframe,
                row.payload_kg,
                row.distance_m,
                row.speed_mps,
                model.mission,
                dt_s=model.dt_s,
            )
            end = simulate_power(model.pack, prof.power_w, model.dt_s, row.soc_start).final_state
            written_off += float(end.c_unavail_as[0] / model.pack.capacity_as)
        assert written_off > 0.01
        assert c.final_difference is not None
        assert written_off - 0.006 <= c.final_difference <= written_off
        assert c.continuous_cutoff_task is None
