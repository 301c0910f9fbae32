"""Executor pieces without a vehicle: the fallback SOC estimator, the planned energy curve."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from api.executor import ExecutionEvent, Executor, RestVoltageEstimator
from planner.battery import get_pack, simulate_current
from planner.drone.profile import delivery_profile
from planner.table import DroneModel


def test_fallback_estimator_recovers_true_soc_after_rest() -> None:
    # Independent reference: the battery engine (planner.battery.simulate_current) with rate
    # capacity off, 15 A for 600 s then 60 s rest, from SOC 0.9; the estimator sees only V, I.
    pack = get_pack("lipo3s5000")
    current = np.r_[np.full(600, 15.0), np.zeros(60)]
    res = simulate_current(
        pack, current, 1.0, initial=0.9, rate_capacity=False, frequency_loss=False
    )
    v = np.asarray(res.voltage_v)[0]
    est = RestVoltageEstimator(pack, float(v[0]), float(current[0]))
    assert est.soc == pytest.approx(0.9, abs=0.02)  # first sample: V + I·R_s, RC still ≈ 0
    for k in range(1, len(current)):
        est.update(1.0, float(v[k]), float(current[k]))
    truth = float(np.asarray(res.soc_eff)[0, -1])
    # 0.5 Ah of 5 Ah = 0.5 of SOC; after the rest the RC-corrected OCV re-anchors within 0.02.
    assert est.soc == pytest.approx(truth, abs=0.02)
    assert truth == pytest.approx(0.9 - 15 * 600 / 3600 / 5.0, abs=0.01)


def test_planned_energy_curve_follows_eq11_profile() -> None:
    model = DroneModel.default()
    table = SimpleNamespace(model=model)
    ex = Executor([SimpleNamespace(id=1)], link=SimpleNamespace(), table=table)
    row = SimpleNamespace(payload_kg=0.3, distance_m=500.0, dwell_s=0.0)
    duration, frac = ex._planned_curve(row, 8.0)
    prof = delivery_profile(model.airframe, 0.3, 500.0, 8.0, model.mission)
    assert duration == pytest.approx(prof.duration_s)
    ts = np.linspace(0.0, duration, 50)
    fr = np.array([frac(t) for t in ts])
    assert fr[0] == 0.0 and fr[-1] == pytest.approx(1.0, abs=0.01)
    assert np.all(np.diff(fr) >= 0)
    # The loaded outbound half uses more than half the energy (heavier on the way out).
    assert frac(duration / 2) > 0.5


def test_event_to_dict_and_bad_plan() -> None:
    ev = ExecutionEvent(1.0, "2026-01-01T00:00:00.000+00:00", "decision", 3, "GO", "ok", {"a": 1})
    assert ev.to_dict()["decision"] == "GO" and ev.to_dict()["data"] == {"a": 1}
    with pytest.raises(ValueError, match="plan"):
        Executor([], link=SimpleNamespace(), table=None)
