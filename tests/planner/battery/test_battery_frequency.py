"""Load-frequency estimate (level-change rate over a sliding window)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner.battery import (
    FrequencyLossTable,
    LoadFrequencyEstimator,
    PackParams,
    get_cell,
    load_frequency_hz,
    simulate_current,
)
from planner.errors import ParameterError


def _square(low: float, high: float, period_s: int, duration_s: int) -> np.ndarray:
    half = period_s // 2
    return np.tile(np.r_[np.full(half, low), np.full(half, high)], duration_s // period_s)


@pytest.mark.parametrize("period_s", [10, 60, 300])
def test_square_wave_reads_its_frequency(period_s: int) -> None:
    # Two level changes per period over a window that holds a whole number of periods: exactly
    # f = 1/period once the window is full.
    i = _square(1.0, 3.0, period_s, 3600)
    f = load_frequency_hz(i, 1.0, window_s=600.0, threshold_a=0.5)
    assert f[-1] == pytest.approx(1.0 / period_s, rel=1e-12)


def test_constant_load_and_small_drift_read_zero() -> None:
    i = 2.0 + 1e-4 * np.arange(1000)  # drift of 0.1 mA/s stays below the threshold
    f = load_frequency_hz(i, 1.0, window_s=600.0, threshold_a=0.05)
    # only the first step (0 → 2 A from rest) is a level change
    assert f[0] == pytest.approx(1 / 1200) and f[-1] == 0.0


def test_batch_shape_and_window() -> None:
    i = np.stack([_square(0, 1, 20, 200), np.zeros(200)])
    f = load_frequency_hz(i, 1.0, window_s=100.0, threshold_a=0.5)
    assert f.shape == (2, 200)
    assert np.all(f[1] == 0.0)
    assert f[0, -1] == pytest.approx(1 / 20)


def test_live_estimator_matches_the_offline_definition() -> None:
    i = np.r_[_square(0.5, 2.0, 30, 900), np.full(300, 1.0), _square(0.5, 2.0, 8, 800)]
    offline = load_frequency_hz(i, 1.0, window_s=120.0, threshold_a=0.2)
    live = LoadFrequencyEstimator(window_s=120.0, threshold_a=0.2)
    online = np.array([live.update(x, 1.0) for x in i])
    np.testing.assert_allclose(online, offline, atol=1e-12)


def test_live_estimator_accepts_variable_dt() -> None:
    # Level held 1.5 s (three 0.5 s samples), then 2.5 s (one sample): period 4 s, 0.25 Hz.
    # A change counts when its sample starts in [t − window, t): at t = 200 s that is
    # [140, 200), holding 15 rising (4j) and 15 falling (4j + 1.5) changes: 30 / 120 s.
    live = LoadFrequencyEstimator(window_s=60.0, threshold_a=0.1)
    for _ in range(50):
        for _ in range(3):
            live.update(2.0, 0.5)
        live.update(0.0, 2.5)
    assert live.frequency_hz == pytest.approx(30 / 120, rel=1e-12)


def test_simulation_uses_the_same_estimate_online() -> None:
    table = FrequencyLossTable((0.0, 0.1), (0.0, 0.05), window_s=120.0, threshold_c_rate=0.1)
    cell = dataclasses.replace(get_cell("chen2006"), frequency_loss=table)
    pack = PackParams(cell, 1, 1.0, converter_efficiency=1.0)
    current = np.r_[_square(0.2, 1.5, 20, 1200), np.full(400, 0.8)]
    r = simulate_current(pack, current, 1.0, 0.9)
    assert r.load_frequency_hz is not None
    offline = load_frequency_hz(current, 1.0, window_s=120.0, threshold_a=0.1 * 0.85)
    # step k uses the changes up to step k−1 (causal)
    np.testing.assert_allclose(r.load_frequency_hz[0, 1:], offline[:-1], atol=1e-12)
    assert r.load_frequency_hz[0, 0] == 0.0
    # the loss applied is the table's at that frequency
    k = 1000
    loss = float(table.loss(r.load_frequency_hz[0, k]))
    no_f = simulate_current(pack, current, 1.0, 0.9, frequency_loss=False)
    assert no_f.soc_eff[0, k] - r.soc_eff[0, k] == pytest.approx(loss, abs=1e-3)


def test_bad_frequency_input() -> None:
    with pytest.raises(ParameterError, match="threshold_a"):
        load_frequency_hz([1.0, 2.0], 1.0, threshold_a=0.0)
    with pytest.raises(ParameterError, match="current_a"):
        load_frequency_hz([1.0, float("nan")], 1.0, threshold_a=0.1)
    with pytest.raises(ParameterError, match="dt_s"):
        LoadFrequencyEstimator(threshold_a=0.1).update(1.0, 0.0)
