"""SOC from telemetry (EKF) against a simulated truth battery and the autopilot's figure."""

from __future__ import annotations

import numpy as np
import pytest

from planner.battery import get_pack, simulate_power
from planner.battery.estimator import SocEstimator, soc_from_rest_voltage
from planner.errors import ParameterError

NOMINAL = get_pack("lipo3s5000")
FADED = NOMINAL.with_changes(capacity_fade_frac=0.15)  # the truth the plan does not know


def _flights() -> np.ndarray:
    """Three out-and-back deliveries with dwell and rests, ≈ 34 min, 1 s steps [W]."""
    segs: list[np.ndarray] = []
    for k in range(3):
        cruise = 80.0 + 10.0 * k
        segs += [
            np.full(13, 110.0),
            np.full(240, cruise),
            np.full(13, 70.0),
            np.zeros(30),
            np.full(13, 110.0),
            np.full(240, cruise - 15.0),
            np.full(13, 70.0),
            np.zeros(120),
        ]
    return np.concatenate(segs)


@pytest.fixture(scope="module")
def telemetry() -> dict[str, np.ndarray]:
    power = _flights()
    truth = simulate_power(FADED, power, 1.0, 1.0)
    assert not truth.hit_cutoff[0]
    rng = np.random.default_rng(3)
    n = power.size
    return {
        "soc": truth.soc[0, 1:],
        # 20 mV of voltage noise on the pack, 1 % current noise (sensor-level, assumption)
        "voltage_v": truth.voltage_v[0] + rng.normal(0.0, 0.02, n),
        "current_a": truth.current_a[0] * (1.0 + rng.normal(0.0, 0.01, n)),
        "current_true_a": truth.current_a[0],
    }


def _run(ekf: SocEstimator, tel: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    est, sig = [], []
    for v, i in zip(tel["voltage_v"], tel["current_a"], strict=True):
        e = ekf.update(float(v), float(i), 1.0)
        est.append(e.soc)
        sig.append(e.sigma)
    return np.array(est), np.array(sig)


def test_rest_voltage_inverts_the_ocv() -> None:
    for soc in (0.05, 0.3, 0.5, 0.8, 0.99):
        v = float(NOMINAL.voc_v(soc))
        assert soc_from_rest_voltage(NOMINAL, v) == pytest.approx(soc, abs=1e-7)
    assert soc_from_rest_voltage(NOMINAL, 13.5) == 1.0
    assert soc_from_rest_voltage(NOMINAL, 5.0) == 0.0
    ekf = SocEstimator.from_rest_voltage(NOMINAL, float(NOMINAL.voc_v(0.6)))
    # σ = voltage noise / dVoc/dSOC (30 mV / ≈ 1 V per unit SOC at 0.6) ≥ the 0.02 floor
    assert ekf.estimate.soc == pytest.approx(0.6, abs=1e-7)
    assert 0.02 <= ekf.estimate.sigma < 0.05


def test_ekf_tracks_a_faded_battery_that_coulomb_counting_misses(
    telemetry: dict[str, np.ndarray],
) -> None:
    # The truth has 15 % capacity fade; the EKF gets the nominal pack. The autopilot's
    # battery_remaining is a coulomb count against the nominal capacity (ArduPilot
    # AP_BattMonitor: 100·(capacity − consumed)/capacity, reference mavlink.md §5.4).
    ekf = SocEstimator.from_rest_voltage(NOMINAL, float(FADED.voc_v(1.0)))
    est, sig = _run(ekf, telemetry)
    truth = telemetry["soc"]
    remaining = 1.0 - np.cumsum(telemetry["current_a"]) / NOMINAL.capacity_as
    err_ekf = np.abs(est - truth)
    err_cc = np.abs(remaining - truth)
    rms_ekf = float(np.sqrt(np.mean(err_ekf**2)))
    rms_cc = float(np.sqrt(np.mean(err_cc**2)))
    # measured: EKF rms 0.003, max 0.010; coulomb counting rms 0.078, off by +0.134 at the end
    # (it reports 24 % where 11 % is left). Bounds leave ≈ 2× margin for the noise draw.
    assert rms_ekf < 0.007 and err_ekf.max() < 0.02
    assert err_cc[-1] > 0.12 and remaining[-1] - truth[-1] > 0.12  # the autopilot over-reports
    assert rms_cc > 10 * rms_ekf
    # its uncertainty is honest: the truth lies within 2σ most of the time
    assert np.mean(err_ekf < 2 * sig) > 0.8


def test_capacity_estimate_finds_the_fade(telemetry: dict[str, np.ndarray]) -> None:
    ekf = SocEstimator.from_rest_voltage(NOMINAL, float(FADED.voc_v(1.0)), estimate_capacity=True)
    est, _ = _run(ekf, telemetry)
    # measured: 4.242 Ah against the truth's 4.25 Ah; SOC rms 0.0019
    assert ekf.estimate.capacity_ah == pytest.approx(FADED.capacity_ah, rel=0.02)
    assert float(np.sqrt(np.mean((est - telemetry["soc"]) ** 2))) < 0.004


def test_known_capacity_parameter(telemetry: dict[str, np.ndarray]) -> None:
    ekf = SocEstimator.from_rest_voltage(NOMINAL, float(FADED.voc_v(1.0)), capacity_ah=4.25)
    est, _ = _run(ekf, telemetry)
    assert ekf.estimate.capacity_ah == 4.25
    assert float(np.sqrt(np.mean((est - telemetry["soc"]) ** 2))) < 0.004


def test_wrong_start_converges_in_flight(telemetry: dict[str, np.ndarray]) -> None:
    ekf = SocEstimator(NOMINAL, initial_soc=0.6, initial_sigma=0.3)  # truth starts at 1.0
    est, sig = _run(ekf, telemetry)
    assert sig[0] < 0.3
    assert np.abs(est[120:] - telemetry["soc"][120:]).max() < 0.02


def test_gaps_in_telemetry(telemetry: dict[str, np.ndarray]) -> None:
    # 0.5 Hz with gaps of 10 s (reference mavlink.md §5.3: plan for 0.5–1 Hz with gaps):
    # the current of a gap is its mean (the autopilot's consumed-mAh difference / dt).
    ekf = SocEstimator.from_rest_voltage(NOMINAL, float(FADED.voc_v(1.0)))
    k, errs = 0, []
    n = telemetry["soc"].size
    while k < n:
        dt = 10 if (k // 100) % 2 else 2
        j = min(k + dt, n)
        i_mean = float(np.mean(telemetry["current_a"][k:j]))
        e = ekf.update(float(telemetry["voltage_v"][j - 1]), i_mean, float(j - k))
        errs.append(abs(e.soc - telemetry["soc"][j - 1]))
        k = j
    assert max(errs) < 0.03


def test_soc_eff_is_below_soc_under_load() -> None:
    ekf = SocEstimator(NOMINAL, initial_soc=0.9, initial_sigma=0.05)
    for _ in range(60):
        e = ekf.update(11.3, 10.0, 1.0)
    assert e.soc_eff < e.soc
    assert np.isfinite(e.voltage_residual_v)


@pytest.mark.parametrize(
    ("call", "argument"),
    [
        (lambda e: e.update(float("nan"), 1.0, 1.0), "voltage_v"),
        (lambda e: e.update(-1.0, 1.0, 1.0), "voltage_v"),
        (lambda e: e.update(11.0, float("inf"), 1.0), "current_a"),
        (lambda e: e.update(11.0, 1.0, 0.0), "dt_s"),
    ],
)
def test_bad_samples_raise_naming_the_argument(call: object, argument: str) -> None:
    ekf = SocEstimator(NOMINAL, initial_soc=0.5)
    with pytest.raises(ParameterError, match=argument):
        call(ekf)  # type: ignore[operator]
    assert ekf.estimate.soc == 0.5  # nothing changed


def test_bad_construction_raises() -> None:
    with pytest.raises(ParameterError, match="initial_soc"):
        SocEstimator(NOMINAL, initial_soc=1.5)
    with pytest.raises(ParameterError, match="initial_sigma"):
        SocEstimator(NOMINAL, initial_sigma=0.0)
    with pytest.raises(ParameterError, match="capacity_ah"):
        SocEstimator(NOMINAL, capacity_ah=-1.0)
    with pytest.raises(ParameterError, match="voltage_v"):
        SocEstimator.from_rest_voltage(NOMINAL, float("nan"))
    with pytest.raises(ParameterError, match="pack"):
        SocEstimator("lipo3s5000")  # type: ignore[arg-type]


def _aged_telemetry(fade: float, growth: float) -> dict[str, np.ndarray]:
    truth_pack = NOMINAL.with_changes(capacity_fade_frac=fade, resistance_growth_frac=growth)
    power = _flights() * 0.85
    truth = simulate_power(truth_pack, power, 1.0, 1.0)
    assert not truth.hit_cutoff[0]
    rng = np.random.default_rng(5)
    n = power.size
    return {
        "soc": truth.soc[0, 1:],
        "soc_eff": truth.soc_eff[0, 1:],
        "voltage_v": truth.voltage_v[0] + rng.normal(0.0, 0.02, n),
        "current_a": truth.current_a[0] * (1.0 + rng.normal(0.0, 0.01, n)),
        "rest_v": np.array([float(truth_pack.voc_v(1.0))]),
    }


def test_resistance_growth_needs_the_resistance_state() -> None:
    # 15 % fade and 30 % resistance growth: the nominal 3-state EKF reads the extra sag as a
    # lower SOC (measured rms 0.127); with the capacity and resistance states it finds both
    # (measured Q 4.19 Ah against 4.25, g 1.29 against 1.30; SOC rms 0.0056, max 0.014).
    tel = _aged_telemetry(0.15, 0.3)
    plain = SocEstimator.from_rest_voltage(NOMINAL, float(tel["rest_v"][0]))
    full = SocEstimator.from_rest_voltage(
        NOMINAL, float(tel["rest_v"][0]), estimate_capacity=True, estimate_resistance=True
    )
    est_plain, _ = _run(plain, tel)
    est_full, sig = _run(full, tel)
    rms_plain = float(np.sqrt(np.mean((est_plain - tel["soc"]) ** 2)))
    rms_full = float(np.sqrt(np.mean((est_full - tel["soc"]) ** 2)))
    assert rms_plain > 0.05
    assert rms_full < 0.01
    assert full.estimate.resistance_factor == pytest.approx(1.3, abs=0.05)
    assert full.estimate.capacity_ah == pytest.approx(4.25, rel=0.03)
    assert np.mean(np.abs(est_full - tel["soc"]) < 2 * sig) > 0.8


def test_executor_adapter() -> None:
    from planner.battery.estimator import for_executor

    tel = _aged_telemetry(0.15, 0.0)
    est = for_executor(NOMINAL, float(tel["rest_v"][0]), 0.0)
    assert est.soc == pytest.approx(1.0, abs=0.02)
    for v, i in zip(tel["voltage_v"], tel["current_a"], strict=True):
        est.update(1.0, float(v), float(i))  # the executor's argument order: dt first
    # soc is the effective SOC (the table's quantity)
    assert est.soc == pytest.approx(float(tel["soc_eff"][-1]), abs=0.01)
    assert 0.0 < est.soc_std < 0.05
    assert est.capacity_ah == pytest.approx(4.25, rel=0.03)
    # a first sample under load starts from V + I·R (RC unknown) and still converges
    k = 100
    loaded = for_executor(NOMINAL, float(tel["voltage_v"][k]), float(tel["current_a"][k]))
    assert abs(loaded.soc - float(tel["soc_eff"][k])) < 0.1
    for v, i in zip(tel["voltage_v"][k + 1 :], tel["current_a"][k + 1 :], strict=True):
        loaded.update(1.0, float(v), float(i))
    assert loaded.soc == pytest.approx(float(tel["soc_eff"][-1]), abs=0.015)
