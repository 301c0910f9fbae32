"""Invariants of the batch simulation over random inputs (Hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from planner.battery import get_pack, simulate_power

PACK = get_pack("lipo3s5000")

profiles = arrays(
    np.float64,
    st.tuples(st.integers(1, 6), st.integers(1, 60)),
    elements=st.floats(-80.0, 400.0, allow_nan=False, allow_infinity=False),
)


@settings(max_examples=40, deadline=None)
@given(power=profiles, soc0=st.floats(0.0, 1.0), dt_s=st.floats(0.1, 30.0))
def test_invariants(power: np.ndarray, soc0: float, dt_s: float) -> None:
    r = simulate_power(PACK, power, dt_s, soc0)
    n, t = power.shape
    assert r.soc.shape == (n, t + 1)
    assert np.all((r.soc >= 0.0) & (r.soc <= 1.0))
    assert np.all(r.soc_eff <= r.soc + 1e-15)  # losses only ever make charge unavailable
    assert np.all(np.isfinite(r.soc_eff)) and np.all(np.isfinite(r.voltage_v))
    assert np.array_equal(np.isnan(r.cutoff_time_s), ~r.hit_cutoff)
    # wherever current flows, the battery delivers exactly P/η (or receives P·η)
    p_batt = np.where(power > 0, power / 0.9, power * 0.9)
    flowing = r.current_a != 0.0
    np.testing.assert_allclose(
        (r.voltage_v * r.current_a)[flowing], p_batt[flowing], rtol=1e-9, atol=1e-9
    )
    # a profile that never charges never gains SOC
    discharging = np.all(power >= 0.0, axis=1)
    assert np.all(np.diff(r.soc[discharging], axis=1) <= 0.0)
    # a stopped profile draws no current from its stop on
    for k in np.flatnonzero(r.hit_cutoff):
        j = round(r.cutoff_time_s[k] / dt_s)
        assert np.all(r.current_a[k, j:] == 0.0)
