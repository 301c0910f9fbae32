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


@pytest.mark.parametrize("af", [ARDRONE2, CALIBRATED], ids=["seed", "calibrated"])
@pytest.mark.parametrize("mission", MISSIONS, ids=["plain", "hover-dwell", "landed-dwell"])
@pytest.mark.parametrize("beyond_limit", [False, True])
def test_few_rows_from_kept_columns_are_the_full_computation(
    af: object, mission: DeliveryMission, beyond_limit: bool
) -> None:
    # segment_table's few-row path (payload-only columns kept per payload) against the full
    # computation of every column, to the last bit (durations, powers with their NaNs, rotor
    # speeds, feasibility); rows of repeated and new payloads, zero distances, speeds above
    # the payload's maximum
    from planner.drone import segments

    rng = np.random.default_rng(9)
    segments._FIXED_COLUMNS.clear()
    for _ in range(40):
        n = int(rng.integers(1, 12))
        w = rng.choice([0.0, 0.1, 0.25, 0.4, float(rng.uniform(0.0, 1.2))], n)
        d = np.where(rng.random(n) < 0.2, 0.0, rng.uniform(50.0, 1500.0, n))
        v = rng.uniform(0.5, 16.0, n)
        got = segments._segments_fixed(af, w, d, v, mission, beyond_limit)  # type: ignore[arg-type]
        ref = segments._segments(af, w, d, v, mission, beyond_limit)  # type: ignore[arg-type]
        for a, b in zip(got, ref, strict=True):
            assert a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()
    # segment_table takes that path for a plan's few rows, the full one for a grid
    few = segment_table(af, [0.25, 0.1], [300.0, 0.0], [8.0, 9.0], mission)  # type: ignore[arg-type]
    grid = segment_table(af, np.full(65, 0.25), np.full(65, 300.0), np.full(65, 8.0), mission)  # type: ignore[arg-type]
    assert few[1][0].tobytes() == grid[1][0].tobytes()


def test_segment_table_checks_and_shapes_on_every_path() -> None:
    # the few-row path's quick check lets only valid rows through: everything else gets the
    # full check's error; no rows give empty tables
    empty = segment_table(ARDRONE2, np.zeros(0), np.zeros(0), np.zeros(0), MISSIONS[0])
    assert [a.shape for a in empty] == [(0, 7), (0, 7), (0, 7), (0,)]
    ok = np.array([0.2, 0.3])
    for field, bad in (
        ("payload_kg", (np.array([0.2, -0.1]), ok * 1e3, ok * 40)),
        ("distance_m", (ok, np.array([300.0, np.nan]), ok * 40)),
        ("speed_mps", (ok, ok * 1e3, np.array([8.0, 0.0]))),
        ("speed_mps", (ok, ok * 1e3, np.array([8.0, np.inf]))),
    ):
        with pytest.raises(ParameterError, match=field):
            segment_table(ARDRONE2, *bad, MISSIONS[0])
    # a strided or integer input takes the full path, with the same numbers
    speeds = np.array([8.0, 0.0, 9.0, 0.0])[::2]
    a = segment_table(ARDRONE2, ok, ok * 1e3, speeds, MISSIONS[0])
    b = segment_table(ARDRONE2, ok, ok * 1e3, np.ascontiguousarray(speeds), MISSIONS[0])
    c = segment_table(ARDRONE2, 0.2, np.array([200, 300]), 8.0, MISSIONS[0])
    d = segment_table(
        ARDRONE2, np.full(2, 0.2), np.array([200.0, 300.0]), np.full(2, 8.0), MISSIONS[0]
    )
    for x, y in (*zip(a, b, strict=True), *zip(c, d, strict=True)):
        assert x.tobytes() == y.tobytes()
