"""``task_segments`` is ``segment_table`` for one task at many speeds, to the last bit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner.drone import task_segments as ts
from planner.drone.airframe import ARDRONE2
from planner.drone.delivery import DeliveryMission
from planner.drone.profile import segment_table
from planner.errors import ParameterError

# the seed airframe, and one with every option segment_table handles column by column: the
# calibrated climb/descent model (a descent that can recuperate) and the transition overhead
CALIBRATED = dataclasses.replace(
    ARDRONE2, climb_w_per_n_mps=2.1, descent_w_per_n_mps=3.5, transition_overhead_s=1.5
)
MISSIONS = [
    DeliveryMission(),
    DeliveryMission(dwell_s=20.0, dwell_hover=True),
    DeliveryMission(dwell_s=15.0, dwell_power_w=4.0, cruise_height_m=25.0),
]


@pytest.mark.parametrize("af", [ARDRONE2, CALIBRATED], ids=["seed", "calibrated"])
@pytest.mark.parametrize("mission", MISSIONS, ids=["plain", "hover-dwell", "landed-dwell"])
def test_task_segments_are_segment_table(af: object, mission: DeliveryMission) -> None:
    rng = np.random.default_rng(5)
    ts._FIXED.clear()
    for _ in range(40):
        w = float(rng.choice([0.0, 0.1, 0.25, 0.4, rng.uniform(0.0, 1.2)]))  # 1.2: infeasible
        d = float(rng.choice([0.0, rng.uniform(50.0, 1500.0)]))
        n = int(rng.integers(1, 20))
        speeds = rng.uniform(0.5, 16.0, n)  # some above the payload's maximum speed
        for _ in range(2):  # computed, then from the kept columns
            got = ts.task_segments(af, w, d, speeds, mission)  # type: ignore[arg-type]
            ref = segment_table(af, w, d, speeds, mission)  # type: ignore[arg-type]
            np.testing.assert_array_equal(got[0], ref[0])
            np.testing.assert_array_equal(got[1], ref[1])  # NaN where ω > ω_max, as there
            np.testing.assert_array_equal(got[2], ref[3])


def test_fixed_columns_belong_to_their_airframe() -> None:
    ts._FIXED.clear()
    speeds = np.array([4.0, 6.0])
    a = ts.task_segments(ARDRONE2, 0.2, 300.0, speeds, MISSIONS[0])
    b = ts.task_segments(CALIBRATED, 0.2, 300.0, speeds, MISSIONS[0])
    assert not np.array_equal(a[1], b[1])
    np.testing.assert_array_equal(
        b[1], segment_table(CALIBRATED, 0.2, 300.0, speeds, MISSIONS[0])[1]
    )


@pytest.mark.parametrize(
    ("w", "d", "v"), [(-0.1, 100.0, 5.0), (0.1, float("nan"), 5.0), (0.1, 100.0, 0.0)]
)
def test_bad_input_is_segment_tables_error(w: float, d: float, v: float) -> None:
    with pytest.raises(ParameterError):
        ts.task_segments(ARDRONE2, w, d, np.array([v]), MISSIONS[0])
