"""Delivery profile, seed eq (11) and Fig 8."""

from __future__ import annotations

import numpy as np
import pytest

from planner.drone import ARDRONE2, horizontal_power_w, vertical_power_w
from planner.drone.profile import (
    SEGMENT_NAMES,
    DeliveryMission,
    delivery_profile,
    sample_segments,
    segment_table,
)
from planner.errors import InfeasibleError, ParameterError

AF = ARDRONE2


def _eq11_energy_j(payload_kg: float, distance_m: float, speed_mps: float) -> float:
    # Seed eq (11) written out term by term, h = 40 m, v_v = 3 m/s.
    h, vv = 40.0, 3.0
    return float(
        vertical_power_w(AF, payload_kg, vv) * h / vv
        + horizontal_power_w(AF, payload_kg, speed_mps) * distance_m / speed_mps
        + vertical_power_w(AF, payload_kg, -vv) * h / vv
        + vertical_power_w(AF, 0.0, vv) * h / vv
        + horizontal_power_w(AF, 0.0, speed_mps) * distance_m / speed_mps
        + vertical_power_w(AF, 0.0, -vv) * h / vv
    )


@pytest.mark.parametrize(
    ("payload", "distance", "speed"), [(0.3, 500.0, 8.0), (0.1, 1000.0, 1.0), (0.4, 100.0, 9.0)]
)
def test_energy_equals_eq11_and_sampling_preserves_it(
    payload: float, distance: float, speed: float
) -> None:
    prof = delivery_profile(AF, payload, distance, speed)
    expected = _eq11_energy_j(payload, distance, speed)
    assert prof.energy_j == pytest.approx(expected, rel=1e-12)
    # the dt-sampled waveform carries the same energy (cell averages), to rounding
    assert prof.power_w.sum() * prof.dt_s == pytest.approx(expected, rel=1e-12)
    assert prof.duration_s == pytest.approx(4 * 40 / 3 + 2 * distance / speed, rel=1e-12)
    assert prof.n_steps == int(np.ceil(prof.duration_s))


def test_segments_in_flight_order_with_payload_out_and_empty_back() -> None:
    prof = delivery_profile(AF, 0.2, 300.0, 6.0, DeliveryMission(dwell_s=30.0))
    assert tuple(s.name for s in prof.segments) == SEGMENT_NAMES
    loads = [s.payload_kg for s in prof.segments]
    assert loads == [0.2, 0.2, 0.2, 0.2, 0.0, 0.0, 0.0]
    by = {s.name: s for s in prof.segments}
    assert by["dwell"].duration_s == 30.0 and by["dwell"].power_w == 0.0
    assert by["cruise_out"].power_w > by["cruise_back"].power_w
    assert by["takeoff_loaded"].power_w == by["land_loaded"].power_w  # eq 8 uses v_v²
    assert by["takeoff_loaded"].duration_s == pytest.approx(40 / 3)
    # the dwell step is a zero-power stretch in the waveform (landed, motors off)
    start = int(np.ceil(2 * 40 / 3 + 300 / 6.0))
    assert np.all(prof.power_w[start : start + 28] == 0.0)


def test_hover_dwell_costs_hover_power_with_payload() -> None:
    base = delivery_profile(AF, 0.2, 300.0, 6.0)
    hover = delivery_profile(AF, 0.2, 300.0, 6.0, DeliveryMission(dwell_s=60.0, dwell_hover=True))
    assert hover.energy_j - base.energy_j == pytest.approx(
        60.0 * horizontal_power_w(AF, 0.2, 0.0), rel=1e-12
    )


def test_fractional_steps_are_cell_averages() -> None:
    # Take-off lasts 13.333 s: step 13 covers 1/3 s of take-off and 2/3 s of cruise.
    prof = delivery_profile(AF, 0.1, 100.0, 5.0)
    p_up = prof.segments[0].power_w
    p_cr = prof.segments[1].power_w
    assert prof.power_w[12] == pytest.approx(p_up)
    assert prof.power_w[13] == pytest.approx(p_up / 3 + 2 * p_cr / 3, rel=1e-9)
    # dt = 0.5 s halves the steps and keeps the energy
    fine = delivery_profile(AF, 0.1, 100.0, 5.0, dt_s=0.5)
    assert fine.n_steps == int(np.ceil(prof.duration_s / 0.5))
    assert fine.power_w.sum() * 0.5 == pytest.approx(prof.energy_j, rel=1e-12)


def test_exact_multiple_of_dt_is_not_rounded_up() -> None:
    durations = np.array([[2.0, 3.0]])
    power, n = sample_segments(durations, np.array([[10.0, 20.0]]), 1.0)
    assert n.tolist() == [5]
    np.testing.assert_allclose(power[0], [10, 10, 20, 20, 20])


def test_batch_segments_match_single_profile() -> None:
    payload = np.array([0.1, 0.4])
    dur, pw, _, feasible = segment_table(AF, payload, 500.0, 8.0, DeliveryMission())
    assert feasible.tolist() == [True, True]
    for i, w in enumerate(payload):
        single = delivery_profile(AF, float(w), 500.0, 8.0)
        np.testing.assert_array_equal(pw[i], [s.power_w for s in single.segments])
        np.testing.assert_array_equal(dur[i], [s.duration_s for s in single.segments])


def test_infeasible_leg_is_named() -> None:
    with pytest.raises(InfeasibleError, match=r"cruise_out.*ω_max"):
        delivery_profile(AF, 0.4, 500.0, 10.0)
    # 0.4 kg out at 10 m/s is impossible, but the empty way back alone is fine
    _, pw, _, feasible = segment_table(AF, 0.4, 500.0, 10.0, DeliveryMission())
    assert not feasible[0] and np.isnan(pw[0, 1]) and np.isfinite(pw[0, 5])
    # beyond_limit continues eq 9 past ω_max for interpolation support, still flagged
    _, ext, _, feasible = segment_table(AF, 0.4, 500.0, 10.0, DeliveryMission(), beyond_limit=True)
    assert not feasible[0] and np.all(np.isfinite(ext))
    with pytest.raises(InfeasibleError, match="takeoff_loaded"):
        delivery_profile(AF, 0.5, 500.0, 3.0)


def test_bad_input() -> None:
    with pytest.raises(ParameterError, match="speed_mps"):
        delivery_profile(AF, 0.1, 100.0, 0.0)
    with pytest.raises(ParameterError, match="distance_m"):
        delivery_profile(AF, 0.1, -1.0, 3.0)
    with pytest.raises(ParameterError, match="dt_s"):
        delivery_profile(AF, 0.1, 100.0, 3.0, dt_s=0.0)
    with pytest.raises(ParameterError, match="dwell_s"):
        DeliveryMission(dwell_s=-1.0)
    with pytest.raises(ParameterError, match="unknown"):
        DeliveryMission.from_dict({"height": 3})
    assert DeliveryMission.from_dict(DeliveryMission(dwell_s=5).to_dict()) == DeliveryMission(
        dwell_s=5
    )
