"""The end-state loop (planner.battery.simulate.grid) against the general loop.

Both carry the same floating-point operations in the same order, so the comparison is exact
(tolerance 0: ``np.array_equal`` on every result array), on inputs that reach every branch:
regeneration, cut-off, empty battery, undeliverable power, zero-length profiles, a non-rested
start, SOC-dependent and constant RC elements, both rate-capacity models, the exact curves.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner.battery import BatteryState, simulate_current, simulate_power
from planner.battery.parameters import PackParams, UsableCapacityTable
from planner.battery.presets import get_cell, get_pack
from planner.battery.simulate import SimResult

FIELDS = (
    "time_s",
    "soc",
    "soc_eff",
    "voltage_v",
    "current_a",
    "hit_cutoff",
    "cutoff_time_s",
    "undeliverable",
    "delta_soc",
    "end_index",
)


def _usable_pack() -> PackParams:
    table = UsableCapacityTable(c_rate=(0.2, 1.0, 2.0, 4.0), usable_frac=(1.0, 0.97, 0.93, 0.85))
    cell = dataclasses.replace(get_cell("chen2006"), rate_capacity=table)
    return PackParams(cell, 1, 1.0, converter_efficiency=0.9)


def _assert_same(a: SimResult, b: SimResult) -> None:
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name in ("soc", "c_unavail_as", "v_ts_v", "v_tl_v"):
        np.testing.assert_array_equal(
            getattr(a.final_state, name), getattr(b.final_state, name), err_msg=name
        )
    assert a.load_frequency_hz is None and b.load_frequency_hz is None


def _inputs(pack: PackParams, seed: int) -> tuple[np.ndarray, np.ndarray, BatteryState]:
    """Power profiles from −5 % to ~2× the pack's maximum power at full charge (regeneration,
    cut-off and undeliverable power), random lengths (some 0), a non-rested start."""
    rng = np.random.default_rng(seed)
    n, t = 240, 600
    p_max = float(pack.voc_v(1.0)) ** 2 / (4.0 * float(pack.r_series_ohm(1.0)))
    scale = rng.uniform(0.01, 0.4, (n, 1)) * p_max
    power = scale * rng.uniform(-0.05, 1.0, (n, t))
    power[3:11] = 1.5 * p_max  # undeliverable at once
    lengths = rng.integers(0, t + 1, n)
    lengths[:3] = 0
    s0 = rng.uniform(0.02, 1.0, n)
    state = BatteryState(
        soc=s0,
        c_unavail_as=rng.uniform(0.0, 0.01, n) * pack.capacity_as * s0,
        v_ts_v=rng.uniform(-0.01, 0.05, n),
        v_tl_v=rng.uniform(-0.01, 0.05, n),
    )
    return power, lengths, state


PACKS = {
    "lipo3s5000 (SOC-dependent RC)": lambda: get_pack("lipo3s5000"),
    "ecker3s1p (constant RC)": lambda: get_pack("ecker3s1p"),
    "usable-capacity table": _usable_pack,
}


@pytest.mark.parametrize("pack_name", list(PACKS))
@pytest.mark.parametrize(
    "options",
    [{}, {"rate_capacity": False}, {"grid_points": None}, {"grid_points": 101}],
    ids=["default", "no-rate-capacity", "exact-curves", "coarse-table"],
)
def test_power_runs_equal_the_general_loop(pack_name: str, options: dict[str, object]) -> None:
    pack = PACKS[pack_name]()
    power, lengths, state = _inputs(pack, 1)
    fast = simulate_power(pack, power, 1.0, state, lengths=lengths, traces=False, **options)
    ref = simulate_power(
        pack, power, 1.0, state, lengths=lengths, traces=False, engine="general", **options
    )
    _assert_same(fast, ref)
    # the inputs reach the branches they are meant to
    assert fast.hit_cutoff.sum() > 20 and fast.undeliverable.sum() >= 8
    assert (~fast.hit_cutoff & (lengths > 0)).sum() > 20


@pytest.mark.parametrize("pack_name", list(PACKS))
def test_current_runs_equal_the_general_loop(pack_name: str) -> None:
    pack = PACKS[pack_name]()
    rng = np.random.default_rng(2)
    n, t = 200, 500
    current = rng.uniform(-0.1, 1.0, (n, t)) * rng.uniform(0.1, 6.0, (n, 1)) * pack.capacity_ah
    lengths = rng.integers(0, t + 1, n)
    s0 = rng.uniform(0.02, 1.0, n)
    fast = simulate_current(pack, current, 2.0, s0, lengths=lengths, traces=False)
    ref = simulate_current(pack, current, 2.0, s0, lengths=lengths, traces=False, engine="general")
    _assert_same(fast, ref)
    assert fast.hit_cutoff.sum() > 20


def test_end_state_loop_agrees_with_the_traces() -> None:
    # traces=True always runs the general loop; its end columns are the end-state loop's
    pack = get_pack("lipo3s5000")
    power, lengths, state = _inputs(pack, 3)
    ends = simulate_power(pack, power, 1.0, state, lengths=lengths, traces=False)
    full = simulate_power(pack, power, 1.0, state, lengths=lengths, traces=True)
    rows = np.arange(power.shape[0])
    np.testing.assert_array_equal(ends.soc_eff[:, 1], full.soc_eff[rows, lengths])
    np.testing.assert_array_equal(ends.delta_soc, full.delta_soc)
    np.testing.assert_array_equal(ends.hit_cutoff, full.hit_cutoff)


def test_unknown_engine_is_refused() -> None:
    from planner.errors import ParameterError

    with pytest.raises(ParameterError, match="engine"):
        simulate_power(get_pack("lipo3s5000"), [1.0], 1.0, engine="fast")  # type: ignore[arg-type]
