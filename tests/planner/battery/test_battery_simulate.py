"""Batch and single-step simulation: physics, stop conditions, inputs (issue 2 "Must show")."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from planner.battery import (
    BatteryState,
    FrequencyLossTable,
    KimQiaoRateCapacity,
    PackParams,
    UsableCapacityTable,
    classic_delta_soc,
    get_cell,
    get_pack,
    simulate_current,
    simulate_power,
    step_current,
    step_power,
)
from planner.errors import ParameterError


def reference_loop(
    power_w: list[float], dt_s: float, soc0: float, *, kim_qiao: bool
) -> tuple[float, float, float]:
    """A direct, independent scalar solution for the chen2006 cell (η = 1).

    Written from the reference equations (section 2.2 fits, section 4.3 Kim & Qiao, section 6
    quadratic), not from the library: returns (SOC, SOC_eff, last voltage).
    """
    q_as = 0.85 * 3600
    c, k = 0.9248, 0.0008
    soc, cu, v1, v2, v = soc0, 0.0, 0.0, 0.0, float("nan")
    for p in power_w:
        s = soc - cu / q_as
        s = min(max(s, 0.0), 1.0)
        src = max(s, 0.02)
        voc = -1.031 * math.exp(-35 * s) + 3.685 + 0.2156 * s - 0.1178 * s**2 + 0.3201 * s**3
        r0 = 0.1562 * math.exp(-24.37 * s) + 0.07446
        r1 = 0.3208 * math.exp(-29.14 * src) + 0.04669
        c1 = -752.9 * math.exp(-13.51 * src) + 703.6
        r2 = 6.603 * math.exp(-155.2 * src) + 0.04984
        c2 = -6056 * math.exp(-27.12 * src) + 4475
        e = voc - v1 - v2
        i = (e - math.sqrt(e * e - 4 * r0 * p)) / (2 * r0)
        v = e - i * r0
        soc -= i * dt_s / q_as
        v1 = i * r1 + (v1 - i * r1) * math.exp(-dt_s / (r1 * c1))
        v2 = i * r2 + (v2 - i * r2) * math.exp(-dt_s / (r2 * c2))
        if kim_qiao:
            cu = cu * math.exp(-k * dt_s) + (1 - c) / c * i * (1 - math.exp(-k * dt_s)) / k
    return soc, soc - cu / q_as, v


def _square(low: float, high: float, period_s: int, duration_s: int) -> np.ndarray:
    half = period_s // 2
    return np.tile(np.r_[np.full(half, low), np.full(half, high)], duration_s // period_s)


CELL = get_pack("chen2006_cell")


@pytest.mark.parametrize("kim_qiao", [False, True])
@pytest.mark.parametrize("grid_points", [4001, None])
def test_matches_an_independent_scalar_loop(kim_qiao: bool, grid_points: int | None) -> None:
    # A varied load: square wave 0.5/2.5 W, period 60 s, 40 min, then a 1 W tail.
    power = np.r_[_square(0.5, 2.5, 60, 2400), np.full(600, 1.0)]
    soc, soc_eff, v = reference_loop(list(power), 1.0, 0.9, kim_qiao=kim_qiao)
    r = simulate_power(
        CELL,
        power,
        1.0,
        0.9,
        rate_capacity=kim_qiao,
        frequency_loss=False,
        grid_points=grid_points,
    )
    # exact evaluation: same arithmetic, round-off only; lookup table: interpolation ≤ 1e-7
    tol = 1e-10 if grid_points is None else 1e-6
    assert r.soc[0, -1] == pytest.approx(soc, abs=tol)
    assert r.soc_eff[0, -1] == pytest.approx(soc_eff, abs=tol)
    assert r.voltage_v[0, -1] == pytest.approx(v, abs=1e3 * tol)


def test_shapes_and_time_axis() -> None:
    r = simulate_power(get_pack("lipo3s5000"), np.full((3, 50), 60.0), 2.0, [0.9, 0.6, 0.3])
    assert r.time_s.shape == (51,) and r.time_s[-1] == 100.0
    assert r.soc.shape == r.soc_eff.shape == (3, 51)
    assert r.voltage_v.shape == r.current_a.shape == (3, 50)
    assert r.final_state.n == 3
    np.testing.assert_allclose(r.delta_soc, r.soc_eff[:, 0] - r.soc_eff[:, -1])
    # constant power: V·I = P/η at every step
    np.testing.assert_allclose(r.voltage_v * r.current_a, 60.0 / 0.9, rtol=1e-12)


def test_rate_capacity_delivered_capacity_falls_with_c_rate() -> None:
    # Issue 2: capacity delivered to cut-off falls as the C-rate rises (Kim & Qiao default).
    rates = np.array([0.5, 1.0, 2.0, 4.0])
    current = np.outer(rates * 0.85, np.ones(2000))
    with_rc = simulate_current(CELL, current, 4.0, 1.0)  # 4 s steps: ≤ 0.5 % time resolution
    assert with_rc.hit_cutoff.all()
    delivered_ah = rates * 0.85 * with_rc.cutoff_time_s / 3600
    assert np.all(np.diff(delivered_ah) < 0)
    # and the Kim & Qiao term is what makes it fall by more than the ohmic drop alone does
    without = simulate_current(CELL, current, 4.0, 1.0, rate_capacity=False)
    delivered_without = rates * 0.85 * without.cutoff_time_s / 3600
    assert np.all(delivered_ah < delivered_without)
    loss_extra = 1 - delivered_ah / delivered_without
    assert np.all(np.diff(loss_extra) > 0)


def test_rate_capacity_rest_gives_charge_back() -> None:
    # 10 min at 3C, then 20 min rest: SOC_eff rises during the rest, SOC (coulombs) does not.
    current = np.r_[np.full(600, 3 * 0.85), np.zeros(1200)]
    r = simulate_current(CELL, current, 1.0, 1.0)
    se, soc = r.soc_eff[0], r.soc[0]
    assert se[1800] > se[600] + 0.015
    assert soc[1800] == soc[600]
    # closed form: the rest decays C_unavail by e^(−k'·1200 s)
    cu_600 = (soc[600] - se[600]) * 0.85 * 3600
    cu_1800 = (soc[1800] - se[1800]) * 0.85 * 3600
    assert cu_1800 == pytest.approx(cu_600 * math.exp(-0.0008 * 1200), rel=1e-9)


def test_kim_qiao_unavailable_charge_closed_form() -> None:
    # Constant current I from a rested start: C_unavail(t) = ((1−c)/c)·I·(1 − e^(−k'·t))/k'
    # (Kim & Qiao eq. 17), approaching ((1−c)/c)·I/k' for t ≫ 1/k'.
    # The update is exact for piecewise-constant current, so 10 s steps give the closed form.
    i, t = 0.1, 20000
    r = simulate_current(CELL, np.full(t // 10, i), 10.0, 1.0, grid_points=None)
    cu = (r.soc[0, -1] - r.soc_eff[0, -1]) * 0.85 * 3600
    expected = (1 - 0.9248) / 0.9248 * i / 0.0008 * (1 - math.exp(-0.0008 * t))
    assert cu == pytest.approx(expected, rel=1e-9)


def test_usable_capacity_table_is_the_pluggable_alternative() -> None:
    table = UsableCapacityTable(c_rate=(0.2, 1.0, 2.0, 4.0), usable_frac=(1.0, 0.97, 0.93, 0.85))
    cell = dataclasses.replace(get_cell("chen2006"), rate_capacity=table)
    pack = PackParams(cell, 1, 1.0, converter_efficiency=1.0)
    rates = np.array([1.0, 2.0, 4.0])
    r = simulate_current(pack, np.outer(rates * 0.85, np.ones(8000)), 1.0, 1.0)
    assert r.hit_cutoff.all()
    delivered = rates * 0.85 * r.cutoff_time_s / 3600
    assert np.all(np.diff(delivered) < 0)
    # while discharging at rate r, SOC_eff = SOC − (1 − usable(r)); at rest the loss is 0
    k = 100
    np.testing.assert_allclose(r.soc[:, k] - r.soc_eff[:, k], [0.03, 0.07, 0.15], atol=1e-12)
    rest = simulate_current(pack, np.r_[np.full(100, 0.85), np.zeros(5)], 1.0, 1.0)
    assert rest.soc[0, -1] == rest.soc_eff[0, -1]


def test_frequency_faster_square_wave_costs_more() -> None:
    # Issue 2: with a characterisation table, two square waves with the same mean and swing
    # but different frequency end at different SOC, the faster one lower.
    table = FrequencyLossTable(  # illustrative (the seed's table is not public)
        frequency_hz=(0.0, 0.005, 0.05, 0.5), loss_frac=(0.0, 0.0, 0.02, 0.04), window_s=600.0
    )
    cell = dataclasses.replace(get_cell("chen2006"), frequency_loss=table)
    pack = PackParams(cell, 1, 1.0, converter_efficiency=1.0)
    fast = _square(0.5, 2.5, 20, 3600)
    slow = _square(0.5, 2.5, 600, 3600)
    assert fast.mean() == slow.mean() and fast.max() == slow.max()
    r = simulate_power(pack, np.stack([fast, slow]), 1.0, 0.95)
    assert r.soc_eff[0, -1] < r.soc_eff[1, -1] - 0.01
    # the loss is what differs: the frequency estimate reads 1/period once the window is full
    assert r.load_frequency_hz is not None
    assert r.load_frequency_hz[0, -1] == pytest.approx(1 / 20, rel=0.02)
    assert r.load_frequency_hz[1, -1] == pytest.approx(1 / 600, rel=0.02)
    # without the table (presets' honest default) the frequency term is absent
    off = simulate_power(pack, np.stack([fast, slow]), 1.0, 0.95, frequency_loss=False)
    assert abs(off.soc_eff[0, -1] - off.soc_eff[1, -1]) < abs(r.soc_eff[0, -1] - r.soc_eff[1, -1])


def test_state_dependence_classic_misses_it() -> None:
    # Issue 2: the same profile costs more ΔSOC from a lower start SOC; the classic model
    # gives the same ΔSOC from any start.
    pack = get_pack("lipo3s5000")
    profile = np.r_[np.full(13, 95.0), np.full(300, 70.0), np.full(13, 95.0)]
    soc0 = np.array([1.0, 0.7, 0.4, 0.2])
    r = simulate_power(pack, np.tile(profile, (4, 1)), 1.0, soc0)
    assert not r.hit_cutoff.any()
    assert np.all(np.diff(r.delta_soc) > 0)
    assert r.delta_soc[-1] > 1.03 * r.delta_soc[0]
    classic = classic_delta_soc(pack, np.tile(profile, (4, 1)), 1.0)
    np.testing.assert_allclose(classic, classic[0], rtol=0, atol=0)
    # ΔSOC_classic = Σ P dt / (η · E_nominal)
    assert classic[0] == pytest.approx(profile.sum() / (0.9 * 55.5 * 3600), rel=1e-12)


def test_cutoff_stops_and_freezes() -> None:
    pack = get_pack("lipo3s5000")
    r = simulate_power(pack, np.full((2, 1500), 100.0), 1.0, [0.3, 1.0])
    assert r.hit_cutoff[0] and not r.hit_cutoff[1]
    k = int(r.cutoff_time_s[0])
    assert r.voltage_v[0, k] < pack.v_cutoff_v <= r.voltage_v[0, k - 1]
    assert np.all(r.current_a[0, k:] == 0.0)
    assert np.all(r.soc_eff[0, k:] == r.soc_eff[0, k])
    assert np.all(r.soc[0, k:] == r.soc[0, k])
    assert r.final_state.soc[0] == r.soc[0, k]
    assert math.isnan(r.cutoff_time_s[1])
    assert not r.undeliverable.any()


def test_undeliverable_power_is_detected() -> None:
    # Maximum power of the chen2006 cell at SOC 0.5 is E²/4R ≈ 3.80²/(4·0.0745) ≈ 48.5 W.
    r = simulate_power(CELL, [[60.0] * 5, [40.0] * 5], 1.0, 0.5)
    assert r.hit_cutoff[0] and r.undeliverable[0] and r.cutoff_time_s[0] == 0.0
    assert r.soc[0, -1] == 0.5
    assert not r.undeliverable[1]


def test_regeneration_charges_and_clips_at_full() -> None:
    pack = get_pack("lipo3s5000")
    r = simulate_power(pack, np.full(600, -50.0), 1.0, 0.5)
    assert r.soc[0, -1] > 0.5 and np.all(r.current_a < 0)
    # battery receives P·η: |V·I| = 50·0.9
    np.testing.assert_allclose(r.voltage_v * r.current_a, -45.0, rtol=1e-12)
    full = simulate_power(pack, np.full(600, -50.0), 1.0, 0.999)
    assert full.soc.max() == 1.0


def test_lengths_give_each_profile_its_own_end() -> None:
    pack = get_pack("lipo3s5000")
    a = np.r_[np.full(13, 95.0), np.full(200, 70.0), np.full(13, 95.0)]
    b = np.r_[np.full(13, 95.0), np.full(400, 60.0), np.full(13, 95.0)]
    padded = np.zeros((2, 500))
    padded[0, : a.size] = a
    padded[1, : b.size] = b
    lengths = np.array([a.size, b.size])
    r = simulate_power(pack, padded, 1.0, [0.8, 0.5], lengths=lengths)
    ra = simulate_power(pack, a, 1.0, 0.8)
    rb = simulate_power(pack, b, 1.0, 0.5)
    assert r.delta_soc[0] == pytest.approx(ra.delta_soc[0], abs=1e-15)
    assert r.delta_soc[1] == pytest.approx(rb.delta_soc[0], abs=1e-15)
    assert r.soc_eff[0, r.end_index[0]] == pytest.approx(ra.soc_eff[0, -1], abs=1e-15)
    assert r.final_state.soc[1] == pytest.approx(rb.final_state.soc[0], abs=1e-15)
    # without lengths the zero padding is simulated as rest, and the rest recovers charge
    rest = simulate_power(pack, padded, 1.0, [0.8, 0.5])
    assert rest.soc_eff[0, -1] > r.soc_eff[0, -1]
    assert rest.soc[0, -1] == pytest.approx(r.soc[0, -1], abs=1e-15)


def test_traces_false_gives_the_same_end() -> None:
    pack = get_pack("lipo3s5000")
    power = np.random.default_rng(1).uniform(40.0, 120.0, (20, 300))
    full = simulate_power(pack, power, 1.0, np.linspace(0.1, 1.0, 20))
    lean = simulate_power(pack, power, 1.0, np.linspace(0.1, 1.0, 20), traces=False)
    np.testing.assert_array_equal(full.delta_soc, lean.delta_soc)
    np.testing.assert_array_equal(full.hit_cutoff, lean.hit_cutoff)
    np.testing.assert_array_equal(full.final_state.soc, lean.final_state.soc)
    assert lean.soc_eff.shape == (20, 2)
    np.testing.assert_array_equal(lean.soc_eff[:, 1], full.soc_eff[:, -1])


def test_step_power_reproduces_the_batch() -> None:
    pack = get_pack("lipo3s5000").with_changes(capacity_fade_frac=0.15, resistance_growth_frac=0.2)
    power = np.r_[np.full(13, 95.0), np.full(300, 70.0), np.full(13, 95.0), np.zeros(60)]
    batch = simulate_power(pack, power, 1.0, 0.8, grid_points=None)
    state = BatteryState.rested(0.8)
    for k, p in enumerate(power):
        out = step_power(pack, state, p, 1.0)
        assert out.voltage_v[0] == pytest.approx(batch.voltage_v[0, k], abs=1e-12)
        state = out.state
    assert state.soc[0] == pytest.approx(batch.soc[0, -1], abs=1e-12)
    assert out.soc_eff[0] == pytest.approx(batch.soc_eff[0, -1], abs=1e-12)


def test_step_power_variable_dt_converges() -> None:
    # Halving dt halves the difference (first order: the RC voltages are held over a step in
    # the power→current solution), so the answers converge as dt shrinks.
    pack = get_pack("lipo3s5000")
    soc = {}
    for dt in (2.0, 1.0, 0.5):
        state = BatteryState.rested(0.9)
        for _ in range(round(300 / dt)):
            state = step_power(pack, state, 80.0, dt).state
        soc[dt] = float(state.soc[0])
    d1 = abs(soc[2.0] - soc[1.0])
    d2 = abs(soc[1.0] - soc[0.5])
    assert d2 < 2e-5
    assert d1 / d2 == pytest.approx(2.0, rel=0.1)


def test_step_at_cutoff_holds_the_state() -> None:
    pack = get_pack("lipo3s5000")
    state = BatteryState.rested(0.005)
    out = step_power(pack, state, 100.0, 1.0)
    assert out.cutoff[0] and out.current_a[0] == 0.0 and out.state.soc[0] == 0.005
    out = step_current(pack, BatteryState.rested(0.5), 2.0, 1.0)
    assert not out.cutoff[0] and out.state.soc[0] < 0.5


def test_fade_costs_more_soc() -> None:
    pack = get_pack("lipo3s5000")
    aged = pack.with_changes(capacity_fade_frac=0.15)
    power = np.full(600, 70.0)
    d_new = simulate_power(pack, power, 1.0, 0.9).delta_soc[0]
    d_aged = simulate_power(aged, power, 1.0, 0.9).delta_soc[0]
    assert d_aged == pytest.approx(d_new / 0.85, rel=0.01)


def test_initial_state_is_accepted() -> None:
    pack = get_pack("lipo3s5000")
    first = simulate_power(pack, np.full(100, 80.0), 1.0, 0.9)
    second = simulate_power(pack, np.full(100, 80.0), 1.0, first.final_state)
    both = simulate_power(pack, np.full(200, 80.0), 1.0, 0.9)
    assert second.soc_eff[0, -1] == pytest.approx(both.soc_eff[0, -1], abs=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"power_w": [1.0, float("nan")]}, "power_w"),
        ({"power_w": [1.0, float("inf")]}, "power_w"),
        ({"power_w": np.ones((2, 2, 2))}, "power_w"),
        ({"power_w": "abc"}, "power_w"),
        ({"initial": 1.2}, "initial"),
        ({"initial": -0.1}, "initial"),
        ({"initial": [0.5, 0.5, 0.5]}, "initial"),
        ({"dt_s": 0.0}, "dt_s"),
        ({"dt_s": float("nan")}, "dt_s"),
        ({"lengths": [1, 2, 3]}, "lengths"),
        ({"lengths": [1, 99]}, "lengths"),
        ({"pack": "lipo3s5000"}, "pack"),
    ],
)
def test_bad_input_raises_naming_the_argument(kwargs: dict[str, object], argument: str) -> None:
    args: dict[str, object] = {
        "pack": get_pack("lipo3s5000"),
        "power_w": np.ones((2, 10)),
        "dt_s": 1.0,
        "initial": 0.5,
    }
    args.update(kwargs)
    with pytest.raises(ParameterError, match=argument):
        simulate_power(**args)  # type: ignore[arg-type]


def test_bad_step_input_raises() -> None:
    pack = get_pack("lipo3s5000")
    with pytest.raises(ParameterError, match="power_w"):
        step_power(pack, BatteryState.rested(0.5), float("nan"), 1.0)
    with pytest.raises(ParameterError, match="dt_s"):
        step_power(pack, BatteryState.rested(0.5), 10.0, -1.0)
    with pytest.raises(ParameterError, match="power_w"):
        step_power(pack, BatteryState.rested(0.5, n=2), [1.0, 2.0, 3.0], 1.0)
    with pytest.raises(ParameterError, match="soc"):
        BatteryState.rested(1.5)
    with pytest.raises(ParameterError, match="v_ts_v"):
        BatteryState(soc=[0.5, 0.5], c_unavail_as=[0, 0], v_ts_v=[0.0], v_tl_v=[0, 0])


def test_classic_bad_input() -> None:
    with pytest.raises(ParameterError, match="power_w"):
        classic_delta_soc(get_pack("lipo3s5000"), [1.0, float("nan")], 1.0)
    with pytest.raises(ParameterError, match="dt_s"):
        classic_delta_soc(get_pack("lipo3s5000"), [1.0], -1.0)


def test_custom_rate_capacity_parameters_change_the_result() -> None:
    strong = dataclasses.replace(
        get_cell("chen2006"), rate_capacity=KimQiaoRateCapacity(c=0.8, k_per_s=0.0008)
    )
    pack = PackParams(strong, 1, 1.0, converter_efficiency=1.0)
    a = simulate_current(pack, np.full(600, 1.7), 1.0, 1.0).delta_soc[0]
    b = simulate_current(CELL, np.full(600, 1.7), 1.0, 1.0).delta_soc[0]
    assert a > b


@pytest.mark.parametrize("with_lengths", [False, True])
def test_batch_equals_one_profile_at_a_time(with_lengths: bool) -> None:
    # Many profiles stopping (cut-off, own length) at different steps exercise the freezing and
    # the working-set compaction; each must equal its own single-profile run, trace by trace.
    pack = get_pack("lipo3s5000")
    rng = np.random.default_rng(7)
    n, t = 40, 200
    power = rng.uniform(60.0, 200.0, (n, 1)) * (1.0 + 0.3 * np.sin(np.arange(t) / 17.0))
    power[::9] *= -0.3  # some regenerate
    soc0 = rng.uniform(0.01, 0.2, n)
    lengths = rng.integers(0, t + 1, n) if with_lengths else None
    batch = simulate_power(pack, power, 1.0, soc0, lengths=lengths)
    assert 5 < int(batch.hit_cutoff.sum()) < n - 5
    assert len(set(batch.cutoff_time_s[batch.hit_cutoff])) > 5  # at many different steps
    for k in range(n):
        own = power[k] if lengths is None else power[k, : lengths[k]]
        if own.size == 0:
            assert batch.delta_soc[k] == 0.0 and not batch.hit_cutoff[k]
            continue
        one = simulate_power(pack, own, 1.0, soc0[k])
        m = own.size
        np.testing.assert_allclose(batch.soc_eff[k, : m + 1], one.soc_eff[0], atol=1e-15)
        np.testing.assert_allclose(batch.voltage_v[k, :m], one.voltage_v[0], atol=1e-12)
        np.testing.assert_allclose(batch.current_a[k, :m], one.current_a[0], atol=1e-12)
        assert batch.delta_soc[k] == pytest.approx(one.delta_soc[0], abs=1e-15)
        assert batch.hit_cutoff[k] == one.hit_cutoff[0]
        np.testing.assert_array_equal(batch.cutoff_time_s[k], one.cutoff_time_s[0])
        assert batch.final_state.v_tl_v[k] == pytest.approx(one.final_state.v_tl_v[0], abs=1e-15)
        # after its own end the trace is frozen
        assert np.all(batch.soc_eff[k, m:] == batch.soc_eff[k, m])
        assert np.all(batch.current_a[k, m:] == 0.0)


def test_running_empty_without_rate_capacity_stops_at_zero_not_below() -> None:
    # Regression: the step that empties the pack used to leave SOC at about -4e-6 and the final
    # BatteryState refused it. 20 kW from SOC 0.1 on the 251.6 Ah, 345.6 V pack: the charge
    # (0.1 × 251.6 Ah ≈ 90.6 kA·s at ≈ 70 A) lasts ≈ 1300 s, so it empties inside 20 000 s.
    pack = get_pack("model_s")
    res = simulate_power(
        pack, np.full(20_000, 20e3), 1.0, 0.1, rate_capacity=False, frequency_loss=False
    )
    assert res.hit_cutoff[0]
    assert 1000.0 < res.cutoff_time_s[0] < 1500.0
    assert res.soc.min() >= 0.0 and res.final_state.soc[0] >= 0.0
