"""The chain carries the unavailable charge and its Kim & Qiao recovery (issue 13, item 6).

Checked against the battery engine itself: the split of a task's ΔSOC against the simulated end
state, and the chained prediction against one continuous simulation of the whole task set with
the same ground time between tasks.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.battery import simulate_power
from planner.drone.profile import delivery_profile
from planner.errors import ParameterError
from planner.schedule import plan
from planner.schedule.continuous import continuous_check
from planner.schedule.paper import SET_B, TABLE_IX
from planner.schedule.recovery import (
    Carry,
    TaskSplit,
    relaxation_time_s,
    unavailable_fraction,
    unavailable_fractions,
)
from planner.table import DeltaSocTable


@pytest.mark.parametrize(
    ("payload_kg", "distance_m", "speed_mps", "soc"),
    [(0.4, 900.0, 9.0, 1.0), (0.1, 100.0, 8.0, 0.5), (0.3, 500.0, 8.5, 0.3)],
)
def test_split_matches_the_simulated_unavailable_charge(
    paper_table: DeltaSocTable, payload_kg: float, distance_m: float, speed_mps: float, soc: float
) -> None:
    model = paper_table.model
    split = unavailable_fraction(model, payload_kg, distance_m, speed_mps)
    prof = delivery_profile(
        model.airframe, payload_kg, distance_m, speed_mps, model.mission, dt_s=model.dt_s
    )
    res = simulate_power(model.pack, prof.power_w, model.dt_s, soc)
    u_sim = float(res.final_state.c_unavail_as[0]) / model.pack.capacity_as
    # current taken proportional to power: the terminal voltage varies by a few % in a task
    assert split.unavailable_share * float(res.delta_soc[0]) == pytest.approx(u_sim, rel=0.02)
    assert split.duration_s == prof.n_steps * model.dt_s


def test_rest_is_the_kim_qiao_exponential() -> None:
    c = Carry(0.5, 0.02, 0.0008, 0.0, 200.0).rest(600.0)
    assert c.unavailable == pytest.approx(0.02 * math.exp(-0.48))
    assert c.soc_eff == pytest.approx(0.5 + 0.02 * (1 - math.exp(-0.48)))
    assert c.relaxed == pytest.approx(1 - math.exp(-3.0))
    with pytest.raises(ParameterError, match="ground_time_s"):
        Carry(0.5).rest(-1.0)


def test_flight_credit_needs_relaxed_rc() -> None:
    split = TaskSplit(0.1, 200.0, 0.0008, 200.0)
    back_to_back, credit0 = Carry(0.5, 0.02, 0.0008, 0.0, 200.0).fly(0.1, split)
    rested, credit1 = Carry(0.5, 0.02, 0.0008, 1.0, 200.0).fly(0.1, split)
    assert credit0 == 0.0 and credit1 == pytest.approx(0.02 * -math.expm1(-0.16))
    for c in (back_to_back, rested):  # the charge itself recovers either way
        assert c.unavailable == pytest.approx(0.02 * math.exp(-0.16) + 0.01)


@pytest.mark.parametrize(("ground_s", "tol"), [(0.0, 0.005), (300.0, 0.002), (1200.0, 5e-4)])
def test_chain_follows_one_continuous_simulation(
    paper_hover_table: DeltaSocTable, ground_s: float, tol: float
) -> None:
    # Tolerances: back to back the RC over-potentials (not carried by the chain) cost about
    # what the carried charge gives back in flight (measured 0.33 % worst, set B); after 300 s
    # they have mostly relaxed (0.23 %); after 20 min the chain is the simulation (0.01 %).
    for tasks in (SET_B, TABLE_IX):
        p = plan(
            list(tasks),
            paper_hover_table,
            policy="hlf",
            reserve_soc=0.0,
            sorties=False,
            ground_time_s=ground_s,
        )
        c = continuous_check(p, paper_hover_table.model, ground_s)
        diffs = [d for d in c.differences if d is not None]
        assert len(diffs) == len(tasks) and max(abs(d) for d in diffs) <= tol


def test_recovery_changes_the_prediction(paper_hover_table: DeltaSocTable) -> None:
    # The charge a write-off chain loses comes back over the ground time: Table IX with 20 min
    # between tasks ends ≈ 5 % higher than back to back, as the continuous simulation says.
    ends = []
    for g in (0.0, 1200.0):
        p = plan(
            list(TABLE_IX),
            paper_hover_table,
            policy="hlf",
            reserve_soc=0.0,
            sorties=False,
            ground_time_s=g,
        )
        assert p.final_soc is not None
        ends.append(p.final_soc)
    assert 0.03 < ends[1] - ends[0] < 0.08
    with pytest.raises(ParameterError, match="ground_time_s"):
        plan(list(TABLE_IX), paper_hover_table, ground_time_s=float("nan"))
    assert np.isfinite(ends).all()


def test_splits_at_many_speeds_equal_the_scalar_split(default_table: DeltaSocTable) -> None:
    # The batched split (one vectorised profile for a refinement window's speeds) must give the
    # scalar function's numbers exactly: the fleet search and the plans use either.
    model = default_table.model
    relax = relaxation_time_s(model)
    rng = np.random.default_rng(11)
    for _ in range(6):
        w, d = float(rng.choice([0.1, 0.25, 0.4])), float(rng.uniform(100.0, 1000.0))
        v_max = default_table.max_speed_mps(w)
        speeds = np.sort(rng.uniform(float(default_table.axes.speed_mps[0]), v_max, 40))
        batch = unavailable_fractions(model, w, d, speeds, relax_s=relax)
        for v, got in zip(speeds, batch, strict=True):
            assert got == unavailable_fraction(model, w, d, float(v)), (w, d, v)
    # an infeasible speed gives None in the batch (the scalar function raises there)
    assert unavailable_fractions(model, 0.4, 500.0, np.array([500.0]), relax_s=relax) == [None]


def _sampled_split(model, w: float, d: float, v: float) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """The split as it was computed before the closed form: the delivery profile sampled on the
    dt grid, clamped at 0, weighted step by step with the Kim & Qiao decay (independent path)."""
    prof = delivery_profile(model.airframe, w, d, v, model.mission, dt_s=model.dt_s)
    power = np.maximum(np.asarray(prof.power_w, dtype=np.float64), 0.0)
    decay, gain = model.pack.cell.rate_capacity.step_coefficients(model.dt_s)
    weights = float(decay) ** np.arange(power.shape[0] - 1, -1, -1, dtype=np.float64)
    ratio = float(gain) / model.dt_s * float(power @ weights) / float(power.sum())
    return ratio / (1.0 + ratio), float(power.shape[0] * model.dt_s)


def test_closed_form_split_equals_the_sampled_profile(default_table: DeltaSocTable) -> None:
    # The split sums the decay-weighted profile from its piecewise-constant segments in closed
    # form; the sampled profile (cell averages on the dt grid, the same cut at n steps) is the
    # reference. 1e-12 relative: both are the same sum, rounded in a different order.
    model = default_table.model
    relax = relaxation_time_s(model)
    rng = np.random.default_rng(23)
    for _ in range(8):
        w, d = float(rng.choice([0.1, 0.25, 0.4])), float(rng.uniform(0.0, 1500.0))
        v_max = default_table.max_speed_mps(w)
        speeds = rng.uniform(float(default_table.axes.speed_mps[0]), v_max, 12)
        for v, got in zip(
            speeds, unavailable_fractions(model, w, d, speeds, relax_s=relax), strict=True
        ):
            assert got is not None
            share, duration = _sampled_split(model, w, d, float(v))
            assert got.unavailable_share == pytest.approx(share, rel=1e-12, abs=0.0), (w, d, v)
            assert got.duration_s == duration


def test_closed_form_sums_on_synthetic_profiles() -> None:
    # Segment edges on and off the step grid, zero-length segments, a flight cut at n steps:
    # the closed form equals the step-by-step sum of the sampled cell averages.
    from planner.drone.profile import sample_segments, step_counts
    from planner.schedule.recovery import _decay_weighted_sums

    rng = np.random.default_rng(5)
    for dt, decay in ((1.0, math.exp(-8e-4)), (0.5, math.exp(-0.3)), (0.1, 0.999999)):
        dur = rng.uniform(0.0, 40.0, (30, 7))
        dur[:5] = np.round(dur[:5] / dt) * dt  # edges on the grid
        dur[5:10, 3] = 0.0
        pw = rng.uniform(0.0, 900.0, (30, 7))
        n = step_counts(dur, dt)
        sampled, n_ref = sample_segments(dur, pw, dt)
        assert np.array_equal(n, n_ref)
        weighted, total = _decay_weighted_sums(dur, pw, n, dt, decay)
        for i in range(dur.shape[0]):
            p = sampled[i, : n[i]]
            ref_w = float(p @ decay ** np.arange(n[i] - 1, -1, -1, dtype=np.float64))
            assert weighted[i] == pytest.approx(ref_w, rel=1e-12)
            assert total[i] == pytest.approx(float(p.sum()), rel=1e-12)


def test_negative_segment_power_is_clamped_step_by_step(
    default_table: DeltaSocTable, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A segment below 0 W (a calibrated descent can recuperate) is clamped cell by cell in the
    # sampled profile, which the closed form cannot do: such a row is sampled, as before.
    import planner.schedule.recovery as rec
    from planner.drone.profile import sample_segments, segment_table

    model = default_table.model

    def with_negative(*args, **kwargs):  # type: ignore[no-untyped-def]
        dur, pw, om, ok = segment_table(*args, **kwargs)
        pw = pw.copy()
        pw[:, 2] = -150.0  # landing loaded recuperates
        return dur, pw, om, ok

    def task_rows(af, w, d, v, mission):  # type: ignore[no-untyped-def]
        dur, pw, _, ok = with_negative(af, w, d, v, mission)
        return dur, pw, ok

    monkeypatch.setattr(rec, "task_segments", task_rows)
    speeds = np.array([8.0, 9.5])
    got = rec.unavailable_fractions(model, 0.25, 700.0, speeds, relax_s=100.0)
    dur, pw, _, _ = with_negative(model.airframe, 0.25, 700.0, speeds, model.mission)
    sampled, n = sample_segments(dur, pw, model.dt_s)
    decay, gain = model.pack.cell.rate_capacity.step_coefficients(model.dt_s)
    for i, split in enumerate(got):
        p = np.maximum(sampled[i, : n[i]], 0.0)
        ratio = (
            float(gain)
            / model.dt_s
            * float(p @ float(decay) ** np.arange(n[i] - 1, -1, -1))
            / p.sum()
        )
        assert split is not None
        assert split.unavailable_share == pytest.approx(ratio / (1 + ratio), rel=1e-12)


def test_model_splits_equal_the_scalar_split_first_ask_and_after(
    default_table: DeltaSocTable,
) -> None:
    # The model's split at a best speed (computed in Python floats by recovery_one, then
    # remembered) must be the numpy function's numbers, asked first and again.
    from planner.schedule.table_cost import TableCostModel

    model = default_table.model
    rng = np.random.default_rng(41)
    cost = TableCostModel(default_table)
    asked = []
    for _ in range(5):
        w, d = float(rng.choice([0.1, 0.25, 0.4])), float(rng.uniform(100.0, 1000.0))
        for soc in rng.uniform(0.3, 1.0, 12):
            v = cost.best_speed(w, d, float(soc)).speed_mps
            asked.append((w, d, v))
    for w, d, v in asked + asked[::-1]:
        got = cost.unavailable_split(w, d, v)
        assert got == unavailable_fraction(model, w, d, v), (w, d, v)
    assert len(cost._splits) == len(set(asked))
