"""The executor's safety hooks without a vehicle (issue 13): a battery anomaly latches a NO-GO
until acknowledged; learning after a flight updates the stored multiplier; an incident fails the
execution with its reason; a sample without current gets one from the planned power."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import pytest

from api.executor.safety import IncidentError, SafetyMemory, SafetyMixin
from planner.battery import get_pack
from planner.battery.estimator import SocEstimate
from planner.table import DroneModel


class Harness(SafetyMixin):
    def __init__(self) -> None:
        self.pack = get_pack("ecker3s1p")
        self.table = SimpleNamespace(model=DroneModel.default())
        self.reserve_soc = 0.1
        self.safety_memory = SafetyMemory()
        self.events: list[tuple[str, str, dict[str, Any]]] = []
        self.link = SimpleNamespace(now_s=lambda: 0.0, snapshot=lambda: SimpleNamespace(armed=True))
        self._estimator = SimpleNamespace(estimate=self._est(1.0))

    def _est(self, r: float) -> SocEstimate:
        return SocEstimate(0.5, 0.01, 0.5, self.pack.capacity_ah, 0.0, r, 0.1, 0.2)

    def _emit(self, kind: str, reason: str, **data: Any) -> None:
        self.events.append((kind, reason, data))


@pytest.fixture
def h() -> Harness:
    """A fresh executor safety state (function-scoped: tests change it)."""
    return Harness()


@pytest.fixture
def row() -> SimpleNamespace:
    """A planned task row: 0.2 kg over 500 m, planned ΔSOC 0.10, multiplier 1."""
    return SimpleNamespace(
        id="1", payload_kg=0.2, distance_m=500.0, delta_soc=0.10,
        decision_detail=SimpleNamespace(multiplier=1.0),
    )  # fmt: skip


def _ack(h: Harness) -> None:  # what POST /v1/vehicles/{id}/battery-ack does
    doc = h.safety_memory.load()
    doc["anomaly"] = {**doc["anomaly"], "acknowledged": True,
                      "acknowledged_factor": doc["anomaly"]["factor"]}  # fmt: skip
    h.safety_memory.save(doc)


def test_anomaly_latches_until_acknowledged_and_rearms_on_a_further_change(h: Harness) -> None:
    assert h._safety_inputs(0.01, "t1").blocked_reason is None
    h._estimator.estimate = h._est(4.0)
    why = h._safety_inputs(0.01, "t1").blocked_reason
    assert why is not None and "R 4.0× nominal" in why and "not acknowledged" in why
    assert [e[0] for e in h.events] == ["battery_anomaly"]
    _ack(h)
    assert h._safety_inputs(0.01, "t2").blocked_reason is None
    h._estimator.estimate = h._est(4.5)  # within 25 % of the acknowledged 4.0
    assert h._safety_inputs(0.01, "t3").blocked_reason is None
    h._estimator.estimate = h._est(6.0)
    assert h._safety_inputs(0.01, "t4").blocked_reason is not None


def test_learning_after_a_flight_three_times_the_plan(h: Harness, row: SimpleNamespace) -> None:
    h._flight_started(row, 0.9, 0.01, 6.0)
    h._flight.charge_as = 0.30 * h.pack.capacity_as  # the flight drew 0.30 of the charge
    h._flight_landed()
    h._learn_from_flight(0.60, 0.01)
    corr = h._correction()
    assert corr.multiplier == pytest.approx(3.0, rel=0.02)
    learn = [e for e in h.events if e[0] == "learn"]
    assert learn and learn[0][2]["observed_ratio"] == pytest.approx(3.0, rel=1e-9)
    assert h._safety_inputs(0.01, "2").correction.multiplier == corr.multiplier


def test_cutoff_in_flight_fails_with_the_incident(h: Harness, row: SimpleNamespace) -> None:
    h._flight_started(row, 0.3, 0.01, 6.0)
    snap = SimpleNamespace(armed=True, battery_voltage_v=11.0, rel_alt_m=10.0, landed_state=2)
    h._watch_incident(1.0, snap, "outbound")
    snap.battery_voltage_v = 8.9
    with pytest.raises(IncidentError, match=r"cut-off in flight: 8\.90 V"):
        h._watch_incident(2.0, snap, "outbound")
    assert h.events[-1][0] == "incident"


def test_no_current_reported_falls_back_to_the_planned_power(
    h: Harness, row: SimpleNamespace
) -> None:
    h._flight_started(row, 0.9, 0.01, 6.0)
    sample = SimpleNamespace(time_s=20.0, voltage_v=11.5, current_a=None)
    i = h._fallback_current(sample)
    p = h._flight.power_at(20.0)
    assert i == pytest.approx(p / (0.9 * 11.5))
    assert any("no battery current" in e[1] for e in h.events)
    assert h._fallback_current(SimpleNamespace(time_s=1.0, voltage_v=11.5, current_a=3.0)) == 3.0


def test_without_current_a_rested_drop_below_the_plan_does_not_lower_the_multiplier(
    h: Harness, row: SimpleNamespace
) -> None:
    # PX4 SIH (no current, voltage drains by time): seen on the real PX4, 0.008 rested drop
    # for a flight planned at 0.046 took the multiplier to its floor in three flights
    h._flight_started(row, 0.9, 0.01, 6.0)
    h._flight.no_current = 40  # every sample came without a current
    h._flight_landed()
    h._learn_from_flight(0.88, 0.01)  # rested drop 0.02 against 0.10 planned
    assert h._correction().multiplier == 1.0
    learn = [e for e in h.events if e[0] == "learn"]
    assert learn and learn[-1][2]["used"] is False and "never lower" in learn[-1][1]


def test_without_current_a_rested_drop_above_the_plan_raises_the_multiplier(
    h: Harness, row: SimpleNamespace
) -> None:
    h._flight_started(row, 0.9, 0.01, 6.0)
    h._flight.no_current = 40
    h._flight_landed()
    h._learn_from_flight(0.70, 0.01)  # rested drop 0.20 against 0.10 planned: ×2
    corr = h._correction()
    assert corr.multiplier > 1.5  # the prior (×1 ± 0.10) pulls it below the observed ×2
    learn = [e for e in h.events if e[0] == "learn"]
    assert learn[-1][2]["used"] is True and learn[-1][2]["current_reported"] is False


def test_interval_current_takes_the_autopilot_count_over_a_gap_only() -> None:
    from api.executor.battery import GAP_S, flight_charge, interval_current

    # 90 s gap, 0.250 A·h counted: 10 A mean, whatever the sample's own 0.2 A (on the ground)
    assert interval_current(90.0, 0.2, 1.250, 1.000) == (pytest.approx(10.0), True)
    # a normal 1 s step: the sample's current (the count's 1 mAh is 3.6 A at 1 s)
    assert interval_current(1.0, 7.0, 1.001, 1.000) == (7.0, False)
    # no count (NaN) or a count that went backwards (a battery reset): the sample's current
    assert interval_current(90.0, 0.2, math.nan, 1.0) == (0.2, False)
    assert interval_current(90.0, 0.2, 0.1, 1.0) == (0.2, False)
    assert GAP_S < 90.0
    # the flight part of an interval: all before the landing, none after, the gap across it
    # less its ground part at the sample's current (10 A for 90 s, 20 s of it at 0.2 A)
    assert flight_charge(0.0, 1.0, 5.0, 7.0, 7.0) == pytest.approx(7.0)
    assert flight_charge(6.0, 7.0, 5.0, 7.0, 7.0) == 0.0
    assert flight_charge(10.0, 100.0, 80.0, 10.0, 0.2) == pytest.approx(900.0 - 4.0)


def test_a_counted_gap_across_the_landing_counts_the_flight_part(
    h: Harness, row: SimpleNamespace
) -> None:
    h._flight_started(row, 0.9, 0.01, 6.0)
    sample = SimpleNamespace(time_s=10.0, voltage_v=11.5, current_a=12.0)
    h._on_battery_sample(sample, 1.0, 12.0)
    h.link.now_s = lambda: 70.0
    h._flight_landed()
    # the first sample after a gap of 90 s (10 → 100 s), landed at 70 s, 0.3 A on the ground,
    # mean 9 A by the autopilot's count: 9·90 − 0.3·30 = 801 A·s of flight
    late = SimpleNamespace(time_s=100.0, voltage_v=12.0, current_a=0.3)
    h._on_battery_sample(late, 90.0, 0.3, 9.0)
    assert h._flight.charge_as == pytest.approx(12.0 + 801.0)
    h._on_battery_sample(SimpleNamespace(time_s=101.0, voltage_v=12.0, current_a=0.3), 1.0, 0.3)
    assert h._flight.charge_as == pytest.approx(12.0 + 801.0)  # after that: ground, not counted


def test_feed_steps_a_gap_with_the_autopilot_count_and_says_so(
    h: Harness, row: SimpleNamespace
) -> None:
    from api.executor.battery import BatteryMixin
    from api.link.telemetry import BatterySample

    class Fed(BatteryMixin, Harness):
        pass

    fed = Fed()
    fed.estimator_factory = None
    fed._estimator, fed._est_t = None, None
    samples = [BatterySample(float(t), 11.4, 12.0, 12.0 * t / 3600.0, None) for t in range(0, 11)]
    # 90 s without battery telemetry; the autopilot counted 12 A throughout; the first sample
    # after the gap reads 2 A
    samples.append(BatterySample(100.0, 11.6, 2.0, 12.0 * 100.0 / 3600.0, None))
    fed.link = SimpleNamespace(
        now_s=lambda: 0.0,
        snapshot=lambda: SimpleNamespace(armed=True),
        battery_samples=lambda after: [s for s in samples[: seen[0]] if s.time_s > after],
    )
    seen = [1]
    fed._feed_estimator()  # the first sample starts the estimator
    seen[0] = len(samples)
    fed._flight_started(row, 0.9, 0.01, 6.0)
    calls: list[dict[str, Any]] = []
    real = fed._estimator.update
    fed._estimator.update = lambda dt, v, i, **kw: (
        calls.append({"dt": dt, **kw}) or real(dt, v, i, **kw)
    )
    fed._feed_estimator()
    gap = [e for e in fed.events if e[0] == "telemetry_gap"]
    assert len(gap) == 1 and "counted 300 mAh" in gap[0][1], gap
    assert calls[-1]["dt"] == 90.0 and calls[-1]["mean_current_a"] == pytest.approx(12.0)
    assert all("mean_current_a" not in c for c in calls[:-1])  # 1 s steps: the sample's own
    # the flight's charge: 10 s + 90 s at the counted 12 A (not 90 s at the sample's 2 A)
    assert fed._flight.charge_as == pytest.approx(12.0 * 100.0)


def _fed_on(samples: list[Any]) -> tuple[Any, list[int]]:
    """A :class:`~api.executor.battery.BatteryMixin` host whose link hands out the first
    ``seen[0]`` of ``samples`` (1 at first: the one that starts the estimator)."""
    from api.executor.battery import BatteryMixin

    class Fed(BatteryMixin, Harness):
        pass

    fed = Fed()
    fed.estimator_factory = None
    fed._estimator, fed._est_t = None, None
    seen = [1]
    fed.link = SimpleNamespace(
        now_s=lambda: 0.0,
        snapshot=lambda: SimpleNamespace(armed=True),
        battery_samples=lambda after: [s for s in samples[: seen[0]] if s.time_s > after],
    )
    return fed, seen


def _count_ah(amp: float, t_vehicle_s: float) -> float:
    """The autopilot's charge count [A·h] after ``t_vehicle_s`` at ``amp`` [A] (it integrates
    in vehicle time)."""
    return amp * t_vehicle_s / 3600.0


def test_flight_charge_is_the_autopilot_count_when_sample_times_are_not_the_vehicles(
    h: Harness, row: SimpleNamespace
) -> None:
    """An accelerated mock on a loaded machine: the link clock ran ahead through a stall of
    the simulator (a 30 s "gap" over 10 s of flight) and then held still while the vehicle
    caught up (20 samples 1 s apart on the vehicle, stamped ~0 s apart). ∫I dt over those
    stamps misses the 20 s; the autopilot's count does not (closed form: 12 A for 30 s)."""
    from api.link.telemetry import BatterySample

    amp = 12.0
    samples = [BatterySample(0.0, 11.4, amp, _count_ah(amp, 0.0), None)]
    samples.append(BatterySample(30.0, 11.4, amp, _count_ah(amp, 10.0), None))  # vehicle 10 s
    samples += [  # vehicle 11 … 30, stamped 30.001 … 30.020
        BatterySample(30.0 + 0.001 * k, 11.4, amp, _count_ah(amp, 10.0 + k), None)
        for k in range(1, 21)
    ]
    fed, seen = _fed_on(samples)
    fed._feed_estimator()
    fed._flight_started(row, 0.9, 0.01, 6.0)
    seen[0] = len(samples)
    fed._feed_estimator()
    # the count over the flight: 12 A × 30 vehicle-s (over the stamps: the gap's count, 12 A ×
    # 10 s, then 20 intervals of 1 ms at 12 A: 120.24 A·s, which read as a 67 % fade)
    assert fed._flight.charge_as == pytest.approx(amp * 30.0, rel=1e-9)


def test_samples_stamped_at_one_link_time_keep_their_charge(
    h: Harness, row: SimpleNamespace
) -> None:
    """A link clock that ran ahead and then held still (a stall of this process, on CI) stamps
    the samples that come while the vehicle catches up with one and the same time. They carry
    no interval of their own: their charge belongs to the next sample's interval, and the
    flight's charge is still the autopilot's count (closed form: 12 A for 31 vehicle s). The
    old feed moved its count past them and lost 20 s of it (12 A × 11 s: a 65 % fade)."""
    from api.link.telemetry import BatterySample

    amp = 12.0
    samples = [BatterySample(0.0, 11.4, amp, _count_ah(amp, 0.0), None)]
    samples.append(BatterySample(10.0, 11.4, amp, _count_ah(amp, 10.0), None))
    samples += [
        BatterySample(10.0, 11.4, amp, _count_ah(amp, 10.0 + k), None) for k in range(1, 21)
    ]
    samples.append(BatterySample(11.0, 11.4, amp, _count_ah(amp, 31.0), None))
    fed, seen = _fed_on(samples)
    fed._feed_estimator()
    fed._flight_started(row, 0.9, 0.01, 6.0)
    steps: list[float] = []
    real = fed._estimator.update
    fed._estimator.update = lambda dt, v, i, **kw: steps.append(dt) or real(dt, v, i, **kw)
    seen[0] = len(samples)
    fed._feed_estimator()
    assert steps == [10.0, 1.0]  # the estimator steps over time, not over stamps
    assert fed._flight.charge_as == pytest.approx(amp * 31.0, rel=1e-9)


def test_a_landing_step_on_a_sagged_pack_names_r_with_its_ratio(
    h: Harness, row: SimpleNamespace
) -> None:
    # closed form: a 12 A → 0 A step held for 1 s raises the voltage by 12 A·g·R_step, with
    # R_step = R0 + Σ r_k(1 − e^(−1/τ_k)) of the pack at the SOC; here g = 3
    from planner.safety.anomaly import resistance_from_step

    pack = h.pack
    r_ts, c_ts, r_tl, c_tl = (float(x) for x in pack.rc(0.5))
    r_step = float(pack.r_series_ohm(0.5)) + r_ts * (1 - math.exp(-1 / (r_ts * c_ts)))
    r_step += r_tl * (1 - math.exp(-1 / (r_tl * c_tl)))
    g, sg = resistance_from_step(12.0 * 3.0 * r_step, -12.0, 1.0, float(pack.r_series_ohm(0.5)),
                                 pack.rc(0.5), 0.03)  # fmt: skip
    assert g == pytest.approx(3.0, rel=1e-12)
    assert sg == pytest.approx(math.hypot(math.sqrt(2) * 0.03 / 12.0, 0.5 * (r_step - float(
        pack.r_series_ohm(0.5)))) / r_step, rel=1e-12)  # fmt: skip
    # through the executor's hooks: the flight's samples, the landing step, the rest
    h._flight_started(row, 0.9, 0.01, 6.0)
    v_air = 11.0
    for t in range(1, 6):
        h._on_battery_sample(SimpleNamespace(time_s=float(t), voltage_v=v_air, current_a=12.0),
                             1.0, 12.0)  # fmt: skip
    h._flight_landed()
    v_ground = v_air + 12.0 * 3.0 * r_step
    h._on_battery_sample(SimpleNamespace(time_s=6.0, voltage_v=v_ground, current_a=0.0), 1.0, 0.0)
    assert h._flight.step_r is not None and h._flight.step_r[0] == pytest.approx(3.0, rel=0.01)
    h._flight.charge_as = 0.10 * h.pack.capacity_as
    h._learn_from_flight(0.80, 0.01)  # rested drop 0.10: the charge, no fade
    anomaly = [e for e in h.events if e[0] == "battery_anomaly"]
    assert anomaly and anomaly[-1][2]["anomaly_kind"] == "resistance"
    assert anomaly[-1][1].startswith("battery behaves unlike its model: R 3.0× nominal")
