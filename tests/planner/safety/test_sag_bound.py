"""The sag bound (planner.safety.sag_bound) against the pack's own ECM.

The truth is an independent computation: :func:`planner.battery.simulate.simulate_power` flies
a power profile on the default pack, and from a chosen second on the same pack with every
resistance × m (``resistance_growth_frac``, the capacitances ÷ m, as the fault matrix's
sags). The bound sees only the simulated voltage, current and SOC_eff, one sample a second.

Tolerances: the simulator integrates each second at constant power (its current moves within
the step) and with the rate-capacity term, the bound holds the sample's current over the
second and reads the OCV at the charge count; 1 % below m covers that (the worst seen was
0.25 % below), and 7 % above it is the pessimism the count brings on a healthy pack (6.3 %
seen, from the rate-capacity term: SOC_eff falls faster than the charge count).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from planner.battery.parameters import PackParams
from planner.battery.simulate import simulate_power
from planner.safety.flight_meter import FlightMeter
from planner.safety.sag_bound import SagBound
from planner.safety.voltage import forecast_voltage
from planner.safety.voltage_pieces import Piece
from planner.table import DroneModel

PACK = DroneModel.default().pack
#: Climb, cruise, descent, climb, cruise [W]: the current steps up and down (12–32 A).
PROFILE = np.concatenate(
    [np.full(30, 260.0), np.full(200, 180.0), np.full(30, 120.0), np.full(30, 260.0),
     np.full(200, 180.0)]
)  # fmt: skip
BELOW, ABOVE = 0.01, 0.07


def _sagged(m: float) -> PackParams:
    growth = (1.0 + PACK.resistance_growth_frac) * m - 1.0
    return dataclasses.replace(PACK, resistance_growth_frac=growth)


def _flown(m: float, at: int, soc0: float = 0.9) -> tuple[np.ndarray, ...]:
    """(V, I, SOC_eff) per second: the default pack up to second ``at``, then R × m."""
    parts = [simulate_power(PACK, PROFILE[:at], 1.0, soc0)]
    if at < PROFILE.size:
        parts.append(simulate_power(_sagged(m), PROFILE[at:], 1.0, parts[0].final_state))
    v = np.concatenate([np.ravel(p.voltage_v) for p in parts])
    i = np.concatenate([np.ravel(p.current_a) for p in parts])
    s = np.concatenate([np.ravel(p.soc_eff)[1:] for p in parts])
    keep = np.isfinite(v) & (i > 0.0)  # up to a cut-off
    n = int(np.argmin(keep)) if not keep.all() else v.size
    return v[:n], i[:n], s[:n]


def _bounds(bound: SagBound, v: np.ndarray, i: np.ndarray, s: np.ndarray) -> np.ndarray:
    out = []
    for k in range(v.size):
        bound.add(float(k + 1), float(v[k]), float(i[k]), float(s[k]))
        m = bound.multiple(float(s[k]))
        out.append(np.nan if m is None else m)
    return np.array(out)


def test_a_healthy_pack_is_bounded_near_one_through_current_steps() -> None:
    # The steady-state multiple reads 1.13 after a climb (the branches still hold the climb's
    # current); the branches run on the measured current do not: no onset, a bound in [1, 1.07].
    v, i, s = _flown(1.0, PROFILE.size)
    bound = SagBound(PACK)
    m = _bounds(bound, v, i, s)
    assert bound.onset_t is None
    assert np.nanmin(m) >= 1.0 - BELOW and np.nanmax(m) <= 1.0 + ABOVE


@pytest.mark.parametrize(("m", "at"), [(1.2, 100), (2.0, 100), (3.0, 275), (4.0, 45), (4.0, 240)])
def test_a_sag_is_bounded_from_its_first_sample(m: float, at: int) -> None:
    # From the sample after the step on, the bound is m (the true multiple, not the
    # steady-state one, which is about 1 + (m − 1)·0.6 at once and reaches m only after
    # minutes); before it, the healthy pack's bound.
    v, i, s = _flown(m, at)
    bound = SagBound(PACK)
    got = _bounds(bound, v, i, s)
    assert bound.onset_t == at + 1
    after = got[at:]
    assert after.size >= 5
    assert np.nanmin(after) >= m * (1.0 - BELOW)
    assert np.nanmax(after) <= m * (1.0 + ABOVE)
    assert np.nanmax(got[:at]) <= 1.0 + ABOVE


def test_an_onset_marked_late_gives_a_larger_bound() -> None:
    # The bound holds for any onset no earlier than the step: marked 30 s late it is larger
    # (the 30 s of build-up at R × m are counted as the model's own), never smaller.
    m, at = 3.0, 100
    v, i, s = _flown(m, at)
    on_time, late = SagBound(PACK), SagBound(PACK)
    a = _bounds(on_time, v, i, s)
    b = []
    for k in range(v.size):
        late.add(float(k + 1), float(v[k]), float(i[k]), float(s[k]))
        if k + 1 < at + 30:
            late.onset_t = None  # not yet seen
        elif late.onset_t is None:
            late.onset_t = float(k + 1)
        b.append(late.multiple(float(s[k])))
    late_b = np.array([np.nan if x is None else x for x in b])
    assert np.all(late_b[at + 30 :] >= a[at + 30 :] - 1e-12)
    assert np.nanmin(late_b[at + 30 :]) >= m * (1.0 - BELOW)


def test_without_a_loaded_sample_there_is_no_bound() -> None:
    bound = SagBound(PACK)
    assert bound.multiple(0.8) is None
    bound.add(1.0, 12.0, None, 0.8)
    bound.add(2.0, 12.0, 0.5, 0.8)  # below 0.5 C
    assert bound.multiple(0.8) is None


def test_while_a_sag_is_learnt_the_forecast_takes_the_bound_and_the_measured_power() -> None:
    # A 3× sag at second 100 of a flight planned at the energy it draws: while the
    # estimator's factor still rises, the forecast's resistance factor is the bound (about 3,
    # where the steady-state sample multiple says about 2.3) and its power factor the measured
    # one (1.0), not the SOC ratio (×2.5 here).
    m, at = 3.0, 100
    v, i, s = _flown(m, at)
    n = at + 15
    planned_j = float(np.sum(v[:n] * i[:n]))
    meter = FlightMeter(planned_j, window_s=60.0, sag=SagBound(PACK))
    for k in range(n):
        rf = 1.0 if k < at else 1.0 + 0.1 * (k - at)
        meter.add(float(k + 1), float(v[k]), float(i[k]), (k + 1) / n, rf, float(s[k]))
    assert meter.settling()
    fi = meter.inputs(PACK, 1.0, 2.5, 1.5, float(s[n - 1]), float(v[n - 1]), float(i[n - 1]))
    assert fi.source == "sag bound"
    assert fi.power_factor == pytest.approx(1.0, abs=0.02)
    assert m * (1.0 - BELOW) <= fi.resistance_factor <= m * (1.0 + ABOVE)
    # without the bound (no pack given to the meter) the SOC ratio, as in session 12
    plain = FlightMeter(planned_j, window_s=60.0)
    for k in range(n):
        rf = 1.0 if k < at else 1.0 + 0.1 * (k - at)
        plain.add(float(k + 1), float(v[k]), float(i[k]), (k + 1) / n, rf, float(s[k]))
    fi = plain.inputs(PACK, 1.0, 2.5, 1.5, float(s[n - 1]), float(v[n - 1]), float(i[n - 1]))
    assert fi.source == "consumption" and fi.power_factor == 2.5


def test_the_branches_now_are_the_packs_and_start_the_forecast() -> None:
    # 40 s after a 3× sag struck at second 100: the branches' voltages at the bound's multiple
    # are the simulated pack's own RC states (within 3 %: the bound's m is up to 4 % above the
    # true one, and B is scaled by it), and a forecast of the next minute at 180 W started
    # from the pack's true state is the direct simulation's minimum voltage (within 0.02 V:
    # 10 s steps against 1 s), above the one started from the branches' steady state.
    m, at, n = 3.0, 100, 140
    v, i, s = _flown(m, at)
    bound = SagBound(PACK)
    _bounds(bound, v[:n], i[:n], s[:n])
    got = bound.branch_voltages(bound.multiple(float(s[n - 1])) or math.nan)
    assert got is not None
    first = simulate_power(PACK, PROFILE[:at], 1.0, 0.9)
    flown = simulate_power(_sagged(m), PROFILE[at:n], 1.0, first.final_state)
    truth = flown.final_state
    true_ts, true_tl = float(truth.v_ts_v[0]), float(truth.v_tl_v[0])
    assert got[0] == pytest.approx(true_ts, rel=0.03)
    assert got[1] == pytest.approx(true_tl, rel=0.03)
    ahead = simulate_power(_sagged(m), np.full(60, 180.0), 1.0, truth)
    direct = float(np.nanmin(ahead.voltage_v))
    soc_eff = float(np.ravel(flown.soc_eff)[-1])
    unavail = float(truth.soc[0]) - soc_eff
    piece = [Piece("cruise", 180.0, 60.0)]

    def forecast(branches: tuple[float, float] | None) -> float:
        return forecast_voltage(
            PACK, piece, soc_eff, resistance_factor=m, unavailable_soc=unavail, loaded=True,
            margin_v=0.0, branches_v=branches,
        ).min_voltage_v  # fmt: skip

    from_state, steady = forecast((true_ts, true_tl)), forecast(None)
    assert from_state == pytest.approx(direct, abs=0.02)
    assert steady < from_state - 0.1
