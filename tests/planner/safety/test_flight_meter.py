"""The in-flight forecast's inputs from the flight so far (planner.safety.flight_meter).

Closed-form checks: a flight drawing a constant battery power, with its progress linear in
time, has a measured/planned energy ratio equal to that power over the planned one; a sag
(lower voltage, higher current, the same power) does not move it; the sample's resistance
multiple is the multiple a voltage built from the model's own resistances was made with.
"""

from __future__ import annotations

import math

import pytest

from planner.safety.flight_meter import (
    SETTLING_S,
    FlightMeter,
    faded_pack,
    sample_resistance_multiple,
)
from planner.safety.voltage_anchor import rc_resistances
from planner.table import DroneModel

#: The plan's battery energy of the test flight: 200 W for 100 s [J].
PLANNED_J = 200.0 * 100.0


def _flown(
    meter: FlightMeter, power_w: float, volts: float, rf: float = 1.0, upto: int = 60
) -> None:
    """``upto`` seconds of a 100 s flight at a constant battery power (frac linear in t)."""
    for t in range(upto + 1):
        meter.add(float(t), volts, power_w / volts, t / 100.0, rf)


def test_the_power_ratio_is_the_measured_power_over_the_planned() -> None:
    # 300 W drawn where 200 W were planned, over 60 s: the whole flight's ratio is 1.5 (the
    # first sample starts the count, so 60 s of energy over 0.60 of the plan).
    meter = FlightMeter(PLANNED_J, window_s=60.0)
    _flown(meter, 300.0, 11.0)
    assert meter.power_ratio() == pytest.approx(1.5, rel=1e-12)
    pack = DroneModel.default().pack
    fi = meter.inputs(pack, 1.0, 1.6, 1.0, 0.6, None, None)
    assert fi.source == "power" and fi.power_factor == pytest.approx(1.5, rel=1e-12)
    # the SOC fell 1.6/1.5 times faster than the power explains: a pack faded that much
    kept = fi.pack.capacity_ah / pack.capacity_ah
    assert kept == pytest.approx(1.5 / 1.6, rel=1e-12)
    # a vehicle already known to draw ×1.5 (its learned multiplier): the factor is that
    fi = meter.inputs(pack, 1.5, 1.0, 1.0, 0.6, None, None)
    assert fi.power_factor == pytest.approx(1.5, rel=1e-12) and fi.pack is pack


def test_a_sag_does_not_raise_the_power_factor() -> None:
    # The same 200 W at 9.0 V instead of 11.0 V (more current through a sagged pack) and an
    # SOC ratio of 4.59 (the estimator reading the sag as lost charge): the power factor stays
    # 1.0; the SOC ratio becomes a faded pack, not more power; the settled resistance factor
    # (3.0, not rising) is kept.
    meter = FlightMeter(PLANNED_J, window_s=60.0)
    _flown(meter, 200.0, 9.0, rf=3.0)
    assert not meter.settling()
    pack = DroneModel.default().pack
    fi = meter.inputs(pack, 1.0, 4.59, 3.0, 0.6, None, None)
    assert fi.source == "power" and fi.power_factor == 1.0
    assert fi.resistance_factor == 3.0
    assert fi.pack.capacity_ah == pytest.approx(pack.capacity_ah / 4.59, rel=1e-12)


def test_while_a_sag_is_being_learnt_the_soc_ratio_stays_the_power_factor() -> None:
    # The estimator's resistance factor rising from 1.0 to 1.5 within SETTLING_S: the forecast
    # keeps the pessimistic SOC ratio (×2.0 here) on the vehicle's own pack; once it has been
    # flat for SETTLING_S, the measured power (×1.0) again.
    meter = FlightMeter(PLANNED_J, window_s=60.0)
    pack = DroneModel.default().pack
    for t in range(41):
        rf = 1.0 if t < 30 else 1.0 + 0.05 * (t - 30)
        meter.add(float(t), 11.0, 200.0 / 11.0, t / 100.0, rf)
    assert meter.settling()
    fi = meter.inputs(pack, 1.0, 2.0, 1.5, 0.6, None, None)
    assert fi.source == "consumption" and fi.power_factor == 2.0 and fi.pack is pack
    for t in range(41, 41 + int(SETTLING_S) + 1):
        meter.add(float(t), 11.0, 200.0 / 11.0, t / 100.0, 1.5)
    assert not meter.settling()
    fi = meter.inputs(pack, 1.0, 2.0, 1.5, 0.6, None, None)
    assert fi.source == "power" and fi.power_factor == pytest.approx(1.0, abs=1e-12)


def test_without_a_current_the_forecast_is_the_soc_ratio() -> None:
    # PX4 SIH reports no current: no power ratio, the SOC ratio as up to session 11
    meter = FlightMeter(PLANNED_J, window_s=60.0)
    for t in range(61):
        meter.add(float(t), 11.0, None, t / 100.0, 1.0)
    assert meter.power_ratio() is None
    pack = DroneModel.default().pack
    fi = meter.inputs(pack, 1.2, 1.3, 1.0, 0.6, 11.0, None)
    assert fi.source == "consumption" and fi.power_factor == pytest.approx(1.2 * 1.3)
    assert fi.pack is pack and fi.resistance_factor == 1.0


def test_the_sample_resistance_multiple_is_the_one_the_voltage_was_made_with() -> None:
    pack = DroneModel.default().pack
    for s in (0.9, 0.5, 0.2):
        r_ts, r_tl = rc_resistances(pack, s)
        r = float(pack.r_series_ohm(s)) + r_ts + r_tl
        for g in (0.8, 1.0, 2.5, 4.0):
            i = 20.0
            v = float(pack.voc_v(s)) - i * g * r
            assert sample_resistance_multiple(pack, s, v, i) == pytest.approx(g, rel=1e-9)
    # below the anchor's smallest C-rate (0.5 C of 5.49 Ah), or without a sample: none
    assert sample_resistance_multiple(pack, 0.5, 11.0, 2.0) is None
    assert sample_resistance_multiple(pack, 0.5, None, 20.0) is None
    assert sample_resistance_multiple(pack, 0.5, math.nan, 20.0) is None
    assert sample_resistance_multiple(pack, 0.5, 0.0, 20.0) is None  # as the anchor: no voltage
    # a sample showing R ×3 raises a resistance factor of 1.2 to 3
    s, i = 0.5, 20.0
    r_ts, r_tl = rc_resistances(pack, s)
    v = float(pack.voc_v(s)) - i * 3.0 * (float(pack.r_series_ohm(s)) + r_ts + r_tl)
    meter = FlightMeter(PLANNED_J, window_s=60.0)
    _flown(meter, 200.0, 11.0)
    assert meter.inputs(pack, 1.0, 1.0, 1.2, s, v, i).resistance_factor == pytest.approx(3.0)


def test_a_faded_pack_holds_its_share() -> None:
    pack = DroneModel.default().pack
    assert faded_pack(pack, 1.0) is pack
    assert faded_pack(pack, 2.0).capacity_ah == pytest.approx(pack.capacity_ah / 2.0, rel=1e-12)
    assert faded_pack(pack, 1000.0).capacity_ah == pytest.approx(0.05 * pack.capacity_ah)
