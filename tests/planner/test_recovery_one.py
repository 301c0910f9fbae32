"""The split at one speed in Python floats is the numpy block's split, to the last bit."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from planner.drone import task_segments as ts
from planner.drone.airframe import ARDRONE2
from planner.drone.delivery import DeliveryMission
from planner.errors import InfeasibleError
from planner.schedule import recovery_one
from planner.schedule.presets import get_model_preset
from planner.schedule.recovery import relaxation_time_s, unavailable_rows
from planner.schedule.recovery_one import _exp_tables, unavailable_row_one
from planner.table import DeltaSocTable, DroneModel

# the seed airframe, and one whose calibrated descent recuperates (a negative segment power:
# the sampled path) with the transition overhead
CALIBRATED = dataclasses.replace(
    ARDRONE2, climb_w_per_n_mps=2.1, descent_w_per_n_mps=3.5, transition_overhead_s=1.5
)


def _models() -> list[tuple[str, DroneModel]]:
    paper, _ = get_model_preset("paper")
    return [
        ("paper", paper),
        ("default", DroneModel.default()),
        ("calibrated", dataclasses.replace(paper, airframe=CALIBRATED)),
        ("dt-0.1", dataclasses.replace(paper, dt_s=0.1)),
        ("dt-3", dataclasses.replace(paper, dt_s=3.0)),
        (
            "hover-dwell",
            dataclasses.replace(paper, mission=DeliveryMission(dwell_s=20.0, dwell_hover=True)),
        ),
        (
            "landed-dwell",
            dataclasses.replace(paper, mission=DeliveryMission(dwell_s=15.0, dwell_power_w=4.0)),
        ),
        ("no-rate-capacity", dataclasses.replace(paper, rate_capacity=False)),
    ]


@pytest.mark.parametrize(("name", "model"), _models(), ids=[n for n, _ in _models()])
def test_one_speed_is_the_block_split(name: str, model: DroneModel) -> None:
    # every field ==, at random payloads (some too heavy), distances (some 0) and speeds (some
    # above the payload's maximum): both paths do the same floating-point operations
    relax = relaxation_time_s(model)
    rng = np.random.default_rng(sum(map(ord, name)))
    rows = none = 0
    ts._FIXED.clear()
    recovery_one._TABLES.clear()
    for _ in range(150):
        w = float(rng.choice([0.0, 0.1, 0.25, 0.4, rng.uniform(0.0, 1.2)]))
        d = float(rng.choice([0.0, rng.uniform(10.0, 3000.0)]))
        speeds = rng.uniform(0.5, 16.0, int(rng.integers(1, 17)))
        block = unavailable_rows(model, w, d, speeds, relax_s=relax)
        for v, ref in zip(speeds.tolist(), block, strict=True):
            assert unavailable_row_one(model, w, d, v, relax_s=relax) == ref, (w, d, v)
            rows += 1
            none += ref is None
    assert 0 < none < rows  # both feasible and infeasible speeds were compared


def test_exp_tables_are_numpy_exp_at_each_argument() -> None:
    # the tables read exp(log r · k) and expm1(log r · k) as numpy computes them on an array
    # of any length (the block's arrays are short and 2-D); grown tables keep their entries
    recovery_one._TABLES.clear()
    for log_r in (math.log(math.exp(-8e-4)), -0.3, -1e-7, -2.5):
        exp, expm1 = _exp_tables(log_r, 10)
        k = np.arange(0.0, 1000.0)
        assert exp[1:1001].tolist() == np.exp(log_r * k).tolist()
        assert exp[0] == float(np.exp(np.array([log_r * -1.0]))[0])
        assert expm1[:1000].tolist() == np.expm1(log_r * k).tolist()
        for n in (1, 7, 13):  # short arrays and 2-D ones, as the block makes them
            ks = np.random.default_rng(n).integers(0, 1000, (n, 8)).astype(np.float64)
            assert np.exp(log_r * ks).ravel().tolist() == [exp[int(i) + 1] for i in ks.ravel()]
            assert np.expm1(log_r * ks).ravel().tolist() == [expm1[int(i)] for i in ks.ravel()]
        big_exp, big_expm1 = _exp_tables(log_r, 5000)
        assert len(big_expm1) > 5000
        assert big_exp[: len(exp)] == exp and big_expm1[: len(expm1)] == expm1


def test_model_split_of_an_infeasible_speed_raises_the_profile_error(
    default_table: DeltaSocTable,
) -> None:
    from planner.schedule.table_cost import TableCostModel

    with pytest.raises(InfeasibleError):
        TableCostModel(default_table).unavailable_split(0.4, 500.0, 60.0)


def test_flight_longer_than_the_tables_takes_the_block_path(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # beyond _STEPS_MAX steps the tables are not grown: the block's numpy path answers, with
    # the same numbers
    model, _ = get_model_preset("paper")
    relax = relaxation_time_s(model)
    monkeypatch.setattr(recovery_one, "_STEPS_MAX", 10)
    recovery_one._TABLES.clear()
    for d in (200.0, 900.0):
        ref = unavailable_rows(model, 0.25, d, np.array([8.0]), relax_s=relax)[0]
        assert unavailable_row_one(model, 0.25, d, 8.0, relax_s=relax) == ref
    assert not recovery_one._TABLES
