"""ECM equations against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from planner.battery.ecm import (
    battery_power_w,
    current_from_power,
    effective_soc,
    kim_qiao_step,
    rc_step,
    terminal_voltage,
)


def test_rc_step_matches_closed_form_step_response() -> None:
    # v(t) = I·R·(1 − e^(−t/RC)); 300 steps of 1 s equal one 300 s step (exact update).
    r_ohm, c_f, current_a = 0.6e-3, 30 / 0.6e-3, 100.0
    v = 0.0
    for _ in range(300):
        v = float(rc_step(v, current_a, r_ohm, c_f, 1.0))
    assert v == pytest.approx(current_a * r_ohm * (1 - math.exp(-10)), rel=1e-12)
    assert float(rc_step(0.0, current_a, r_ohm, c_f, 300.0)) == pytest.approx(v, rel=1e-12)


@given(
    p=st.floats(-50.0, 50.0),
    e=st.floats(3.0, 13.0),
    r=st.floats(1e-3, 0.5),
)
def test_current_from_power_solves_v_times_i(p: float, e: float, r: float) -> None:
    i, ok = current_from_power(p, e, r)
    if p <= e * e / (4 * r):
        assert bool(ok)
        v = float(terminal_voltage(e, i, r, 0.0, 0.0))
        assert v * float(i) == pytest.approx(p, abs=1e-9 * max(1.0, abs(p)))
        assert v >= e / 2 - 1e-9  # the physical (high-voltage) root
    else:
        assert not bool(ok)


def test_current_from_power_limits() -> None:
    i, ok = current_from_power(np.array([0.0, 40.0, 41.0]), 4.0, 0.1)  # E²/4R = 40 W
    assert list(ok) == [True, True, False]
    assert i[0] == 0.0 and i[1] == pytest.approx(20.0) and i[2] == pytest.approx(20.0)


def test_battery_power_converter_both_ways() -> None:
    np.testing.assert_allclose(battery_power_w([90.0, -90.0, 0.0], 0.9), [100.0, -81.0, 0.0])


def test_kim_qiao_step_rest_and_charge_only_decay() -> None:
    assert float(kim_qiao_step(10.0, 0.0, 100.0, 0.9, 1e-3)) == pytest.approx(10 * math.exp(-0.1))
    assert float(kim_qiao_step(10.0, -2.0, 100.0, 0.9, 1e-3)) == pytest.approx(10 * math.exp(-0.1))
    # discharging: closed form of eq. 17 from zero
    assert float(kim_qiao_step(0.0, 2.0, 100.0, 0.9, 1e-3)) == pytest.approx(
        (0.1 / 0.9) * 2.0 * (1 - math.exp(-0.1)) / 1e-3
    )


def test_effective_soc() -> None:
    assert float(effective_soc(0.8, 360.0, 3600.0, 0.01)) == pytest.approx(0.69)
