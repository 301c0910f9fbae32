"""The in-flight voltage forecast anchored to what the vehicle shows under load
(planner.safety.voltage.load_anchor), against an independent "truth": a direct 1 s
``simulate_power`` of the eq 11 profile on a pack whose resistances differ from the model's.

The anchor must keep the forecast conservative (its minimum voltage at or below the truth's)
whichever way the model is wrong, and must stop the model's too-large drop from being taken
for a coming cut-off (the real ArduCopter SITL's pack drops I × 0.01 Ω, far less than the
default model's pack at 3× power; an RTL on every flight followed).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from planner.battery import simulate_power
from planner.drone.profile import delivery_profile
from planner.safety.voltage import (
    ANCHOR_MIN_C_RATE,
    Piece,
    forecast_voltage,
    load_anchor,
)
from planner.table import DroneModel


@pytest.fixture(scope="module")
def model() -> Any:
    return DroneModel.default()


def _pack(model: Any, r: float) -> Any:
    return dataclasses.replace(model.pack, resistance_growth_frac=r - 1.0)


def _truth_after(model: Any, r_truth: float, m: float, t_sample_s: int) -> tuple[Any, ...]:
    """Fly the truth pack (resistances ×``r_truth``, power ×``m``) 1 s steps from SOC 0.8;
    returns (its sample at ``t_sample_s``: SOC_eff, voltage, current), the remaining pieces
    and the truth's minimum voltage over the rest."""
    prof = delivery_profile(model.airframe, 0.2, 500.0, 8.0, model.mission, 1.0)
    p = np.asarray(prof.power_w) * m
    res = simulate_power(_pack(model, r_truth), p[None, :], 1.0, 0.8, frequency_loss=False)
    k = t_sample_s
    soc_eff = float(res.soc_eff[0, k + 1])
    v, i = float(res.voltage_v[0, k]), float(res.current_a[0, k])
    rest = res.voltage_v[0, k + 1 :][res.current_a[0, k + 1 :] > 0]
    # the rest of the route as pieces (1 s steps of the profile's own power)
    pieces = [Piece("cruise_out", float(w) / m, 1.0) for w in np.asarray(prof.power_w)[k + 1 :]]
    return soc_eff, v, i, pieces, float(rest.min()), bool(res.hit_cutoff[0])


@pytest.mark.parametrize(
    ("r_model", "r_truth", "m"),
    [(5.0, 1.0, 1.0), (3.0, 1.0, 2.0), (1.0, 1.0, 1.0), (1.0, 4.0, 1.0), (1.0, 3.0, 1.5)],
)
def test_anchored_forecast_is_conservative_whichever_way_the_model_is_wrong(
    model: Any, r_model: float, r_truth: float, m: float
) -> None:
    soc, v, i, pieces, truth_min, truth_hit = _truth_after(model, r_truth, m, 40)
    assert i > ANCHOR_MIN_C_RATE * model.pack.capacity_ah  # a sample under load
    pack = _pack(model, r_model)
    anchor = load_anchor(pack, soc, v, i)
    assert anchor is not None
    plain = forecast_voltage(pack, pieces, soc, multiplier=m, loaded=True)
    fc = forecast_voltage(pack, pieces, soc, multiplier=m, loaded=True, anchor=anchor)
    if truth_hit:
        assert fc.hit_cutoff
        return
    if r_model >= r_truth:
        # never above the truth: the anchor credits only what the model certainly overstates
        assert fc.min_voltage_v <= truth_min + 1e-6
    if r_model > r_truth:  # the model overstates the drop: the anchor credits it
        assert anchor.delta_v > 0.0
        assert fc.min_voltage_v > plain.min_voltage_v
    if r_truth > r_model:
        # the pack sags more than its model: the anchor charges the excess it has seen, so the
        # forecast moves toward the truth. It is not a bound there (the RC drops of a sagged
        # pack are still building up at the sample); the estimator's resistance factor
        # (tests/planner/safety/test_voltage.py) is what makes a sagged pack's forecast
        # conservative.
        assert anchor.delta_v < 0.0
        assert fc.min_voltage_v < plain.min_voltage_v
        assert abs(fc.min_voltage_v - truth_min) < abs(plain.min_voltage_v - truth_min)


def test_model_with_five_times_the_resistance_no_longer_sees_a_cut_off(model: Any) -> None:
    """The model's drop at 3× power predicts the cut-off; the truth (the model's pack at ×1/5
    of that resistance) stays clear; anchored, the forecast is clear too and below the truth."""
    soc, v, i, pieces, truth_min, truth_hit = _truth_after(model, 1.0, 2.5, 40)
    assert not truth_hit
    pack = _pack(model, 5.0)
    plain = forecast_voltage(pack, pieces, soc, multiplier=2.5, loaded=True)
    anchored = forecast_voltage(
        pack, pieces, soc, multiplier=2.5, loaded=True, anchor=load_anchor(pack, soc, v, i)
    )
    assert not plain.ok
    assert anchored.ok and anchored.min_voltage_v <= truth_min + 1e-6
    assert "own voltage under load" in anchored.describe()


def test_no_anchor_without_current_or_under_too_little_load(model: Any) -> None:
    pack = model.pack
    assert load_anchor(pack, 0.6, 11.5, None) is None  # PX4 SIH: no current
    assert load_anchor(pack, 0.6, None, 20.0) is None
    assert load_anchor(pack, 0.6, 11.5, 0.4 * ANCHOR_MIN_C_RATE * pack.capacity_ah) is None


def test_a_voltage_within_the_models_range_changes_nothing(model: Any) -> None:
    """Between the model's voltage with no RC drop and with both RC branches at steady state
    the model is not contradicted: zero correction."""
    pack = model.pack
    soc, i = 0.6, 2.0 * pack.capacity_ah
    voc = float(pack.voc_v(soc))
    r_s = float(pack.r_series_ohm(soc))
    a = load_anchor(pack, soc, voc - i * r_s - 1e-3, i)
    assert a is not None and a.delta_v == 0.0
