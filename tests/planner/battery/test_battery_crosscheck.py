"""Independent cross-check of the ECM stepper (issue 2, "Must show")."""

from __future__ import annotations

import numpy as np
import pytest

from planner.battery import get_pack, simulate_power


@pytest.mark.parametrize("grid_points", [4001, None])
def test_one_watt_one_hour_matches_pybamm_and_thevenin(grid_points: int | None) -> None:
    # docs/shared reference section 10.3: Chen & Rincón-Mora 850 mAh cell, 1 h at 1 W from
    # SOC 0.99, no rate-capacity/frequency loss: PyBaMM Thevenin, thevenin and a direct loop
    # agree on SOC_end 0.6911 and V_end 3.8389 V (tolerances: rounding of the published figures
    # plus the difference between the solvers, ≈ 1e-4 in SOC).
    pack = get_pack("chen2006_cell")
    r = simulate_power(
        pack,
        [1.0] * 3600,
        1.0,
        0.99,
        rate_capacity=False,
        frequency_loss=False,
        grid_points=grid_points,
    )
    assert r.soc[0, -1] == pytest.approx(0.6911, abs=5e-4)
    assert r.soc_eff[0, -1] == pytest.approx(0.6911, abs=5e-4)
    assert r.voltage_v[0, -1] == pytest.approx(3.8389, abs=2e-3)
    assert not r.hit_cutoff[0]


@pytest.mark.parametrize("first_w", [0.5, 1.5])
def test_square_wave_matches_the_reference_solvers(first_w: float) -> None:
    # Reference section 10.3, time-varying case: 0.5/1.5 W square wave, 60 s period, 1 h, same
    # cell and start: SOC_end 0.6908 (plain loop), 0.6909 (PyBaMM drive cycle), 0.6907
    # (thevenin, 30 s steps). Tolerance 3e-4: the spread of the three solvers (they discretise
    # the power steps differently) plus rounding; the phase of the wave is not stated.
    pack = get_pack("chen2006_cell")
    half = np.full(30, first_w), np.full(30, 2.0 - first_w)
    wave = np.tile(np.concatenate(half), 60)
    r = simulate_power(pack, wave, 1.0, 0.99, rate_capacity=False, frequency_loss=False)
    for published in (0.6907, 0.6908, 0.6909):
        assert r.soc[0, -1] == pytest.approx(published, abs=3e-4)
