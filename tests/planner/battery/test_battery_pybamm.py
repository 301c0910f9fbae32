"""Live cross-check against PyBaMM's Thevenin ECM (the optional ``validate`` extra).

Skipped when PyBaMM is not installed. Same cell functions (reference section 2.2), same start,
no rate-capacity or frequency term (PyBaMM has neither).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from planner.battery import get_pack, simulate_power

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def pybamm() -> Any:
    return pytest.importorskip("pybamm")


def _parameters(pybamm: Any) -> Any:
    exp = pybamm.exp

    def voc(sto: Any) -> Any:
        return -1.031 * exp(-35 * sto) + 3.685 + 0.2156 * sto - 0.1178 * sto**2 + 0.3201 * sto**3

    def r0(_t: Any, _i: Any, soc: Any) -> Any:
        return 0.1562 * exp(-24.37 * soc) + 0.07446

    def r1(_t: Any, _i: Any, soc: Any) -> Any:
        return 0.3208 * exp(-29.14 * soc) + 0.04669

    def c1(_t: Any, _i: Any, soc: Any) -> Any:
        return -752.9 * exp(-13.51 * soc) + 703.6

    def r2(_t: Any, _i: Any, soc: Any) -> Any:
        return 6.603 * exp(-155.2 * soc) + 0.04984

    def c2(_t: Any, _i: Any, soc: Any) -> Any:
        return -6056 * exp(-27.12 * soc) + 4475

    pv = pybamm.ParameterValues("ECM_Example")
    pv.update(
        {
            "Cell capacity [A.h]": 0.85,
            "Nominal cell capacity [A.h]": 0.85,
            "Initial SoC": 0.99,
            "Lower voltage cut-off [V]": 3.0,
            "Upper voltage cut-off [V]": 4.3,
            "Entropic change [V/K]": 0,
            "Open-circuit voltage [V]": voc,
            "R0 [Ohm]": r0,
            "R1 [Ohm]": r1,
            "C1 [F]": c1,
        }
    )
    pv.update(
        {"R2 [Ohm]": r2, "C2 [F]": c2, "Element-2 initial overpotential [V]": 0},
        check_already_exists=False,
    )
    return pv


def _pybamm_run(pybamm: Any, step: Any) -> tuple[float, float]:
    model = pybamm.equivalent_circuit.Thevenin(options={"number of rc elements": 2})
    experiment = pybamm.Experiment([step], period="1 second")
    sim = pybamm.Simulation(model, parameter_values=_parameters(pybamm), experiment=experiment)
    sol = sim.solve()
    return float(sol["SoC"].entries[-1]), float(sol["Voltage [V]"].entries[-1])


def test_constant_power_agrees_with_pybamm(pybamm: Any) -> None:
    soc_ref, v_ref = _pybamm_run(pybamm, "Discharge at 1 W for 1 hour")
    r = simulate_power(
        get_pack("chen2006_cell"),
        [1.0] * 3600,
        1.0,
        0.99,
        rate_capacity=False,
        frequency_loss=False,
    )
    # measured: |ΔSOC| 6e-6, |ΔV| 4e-5 V (DAE solver vs exact-RC steps of 1 s)
    assert r.soc[0, -1] == pytest.approx(soc_ref, abs=5e-5)
    assert r.voltage_v[0, -1] == pytest.approx(v_ref, abs=5e-4)


def test_square_wave_agrees_with_pybamm(pybamm: Any) -> None:
    wave = np.tile(np.r_[np.full(30, 0.5), np.full(30, 1.5)], 20)  # 20 min, 60 s period
    t = np.arange(wave.size + 1, dtype=float)
    drive = np.column_stack([t, np.r_[wave, wave[-1]]])
    soc_ref, _ = _pybamm_run(pybamm, pybamm.step.power(drive))
    r = simulate_power(
        get_pack("chen2006_cell"), wave, 1.0, 0.99, rate_capacity=False, frequency_loss=False
    )
    # measured: |ΔSOC| 4e-5. The tolerance allows for PyBaMM interpolating the drive cycle
    # linearly between samples (its edges are 1 s ramps) and for the DAE solver's tolerance.
    assert r.soc[0, -1] == pytest.approx(soc_ref, abs=2e-4)
