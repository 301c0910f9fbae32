"""Battery anomaly findings and in-flight incidents (issue 13 item 4), on hand-made inputs."""

from __future__ import annotations

from planner.safety import IncidentDetector, battery_anomaly


def test_a_resistance_four_times_nominal_is_reported_in_words() -> None:
    found = battery_anomaly(4.0, 0.2, 5.4, 0.3, 5.485)
    assert [a.kind for a in found] == ["resistance"]
    assert "battery behaves unlike its model: R 4.0× nominal" in found[0].message


def test_within_the_threshold_or_the_noise_is_no_finding() -> None:
    assert battery_anomaly(1.3, 0.05, 5.4, 0.2, 5.485) == []
    assert battery_anomaly(1.8, 0.4, 5.4, 0.2, 5.485) == []  # 0.8 < 3σ = 1.2
    assert battery_anomaly(1.0, 0.05, 4.9, 0.3, 5.485) == []  # 0.89 ≥ 0.85


def test_a_faded_capacity_is_reported() -> None:
    found = battery_anomaly(1.0, 0.05, 2.7, 0.2, 5.485)
    assert [a.kind for a in found] == ["capacity"]
    assert "capacity 0.49× nominal" in found[0].message


def test_cutoff_in_flight_is_an_incident_once() -> None:
    det = IncidentDetector(9.0)
    assert det.sample(0.0, armed=True, voltage_v=10.5, altitude_m=0.0) is None
    inc = det.sample(5.0, armed=True, voltage_v=8.95, altitude_m=10.8)
    assert inc is not None and inc.kind == "cutoff"
    assert "8.95 V ≤ 9.00 V at 10.8 m" in inc.message
    assert det.sample(6.0, armed=True, voltage_v=8.0, altitude_m=5.0) is None


def test_a_fall_near_cutoff_is_a_collapse_but_a_landing_is_not() -> None:
    det = IncidentDetector(9.0)
    det.sample(0.0, armed=True, voltage_v=9.3, altitude_m=40.0)
    inc = det.sample(1.0, armed=True, voltage_v=9.2, altitude_m=30.0)
    assert inc is not None and inc.kind == "collapse"
    det2 = IncidentDetector(9.0)
    det2.sample(0.0, armed=True, voltage_v=11.0, altitude_m=40.0)
    assert det2.sample(1.0, armed=True, voltage_v=11.0, altitude_m=30.0) is None  # not low
    det3 = IncidentDetector(9.0)
    det3.sample(0.0, armed=True, voltage_v=9.2, altitude_m=40.0)
    assert det3.sample(1.0, armed=True, voltage_v=9.2, altitude_m=37.0) is None  # 3 m/s


def test_link_lost_at_low_voltage() -> None:
    det = IncidentDetector(9.0, link_timeout_s=5.0)
    det.sample(0.0, armed=True, voltage_v=9.2, altitude_m=20.0)
    assert det.silence(3.0) is None
    inc = det.silence(6.0)
    assert inc is not None and inc.kind == "link_lost_low"
    ok = IncidentDetector(9.0, link_timeout_s=5.0)
    ok.sample(0.0, armed=True, voltage_v=11.5, altitude_m=20.0)
    assert ok.silence(60.0) is None


def test_latch_names_the_cause_r_before_capacity() -> None:
    from planner.safety import latch_anomaly

    r = battery_anomaly(4.0, 0.2, 5.485, 0.0, 5.485)[0]
    cap = battery_anomaly(1.0, 0.05, 2.7, 0.2, 5.485)[0]
    # both in one check (a sag also lowers the capacity the estimator reads): R is named,
    # the capacity beside it
    doc = latch_anomaly(None, [cap, r])
    assert doc is not None and doc["kind"] == "resistance"
    assert doc["message"].startswith("battery behaves unlike its model: R 4.0× nominal")
    assert "capacity also reads 0.49× nominal" in doc["message"]
    assert doc["also"] == [{"kind": "capacity", "factor": cap.factor, "sigma": cap.sigma}]
    # a capacity latched first, R seen later: the latch names R; the other way round it stays R
    first = latch_anomaly(None, [cap])
    assert first is not None and first["kind"] == "capacity" and first["also"] == []
    up = latch_anomaly(first, [r])
    assert up is not None and up["kind"] == "resistance"
    assert latch_anomaly(up, [cap]) is None
    # a fade alone is named capacity with its ratio
    assert first["message"].startswith("battery behaves unlike its model: capacity 0.49× nominal")
    # acknowledged R: the same R (within 25 %) with a capacity beside it is not new; a capacity
    # alone is, and so is an R moved by more than 25 %
    acked = {**up, "acknowledged": True, "acknowledged_factor": 4.0}
    assert latch_anomaly(acked, [r, cap]) is None
    assert latch_anomaly(acked, [cap])["kind"] == "capacity"  # type: ignore[index]
    r6 = battery_anomaly(6.0, 0.2, 5.485, 0.0, 5.485)
    assert latch_anomaly(acked, r6)["factor"] == 6.0  # type: ignore[index]
    assert latch_anomaly(None, []) is None
