"""The fault matrix's telemetry into the estimator, sample by sample, as the executor feeds it
(``api.executor.battery.BatteryMixin._feed_estimator`` and the safety hooks'
``_on_battery_sample``): the charge over each interval (over a gap the autopilot's count,
:func:`api.executor.battery.interval_current`; the flight part of an interval across the
landing, :func:`api.executor.battery.flight_charge`), the peak current, and the resistance
factor the last current step shows (:func:`planner.safety.anomaly.resistance_from_step`).

One difference: the executor adds the autopilot's count over every interval where one is
reported (:func:`api.executor.battery.counted_charge`), because a live link's sample times are
not always the vehicle's (stalls). The matrix's sample times are exact, so it keeps the sample
currents between gaps; the two differ by the sample-and-hold error of 1 Hz samples at the
profile's power steps."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from api.executor.battery import flight_charge, interval_current
from api.executor.safety import _Flight
from benchmarks.faults.ekf_batch import BatchEstimate, BatchExecutorEkf
from benchmarks.faults.inflight import Trace
from benchmarks.faults.scenario import GROUND_S, REST_S, Fault
from planner.battery.estimator import VOLTAGE_SIGMA_PER_CELL_V
from planner.safety.anomaly import STEP_MAX_DT_S, STEP_MIN_C_RATE, resistance_from_step

if TYPE_CHECKING:
    from benchmarks.faults.loop import ExecutorSafety, Sensor

__all__ = ["feed_flight", "feed_second"]


def feed_flight(
    ekf: BatchExecutorEkf, sensor: Sensor, fl: Any, flown: np.ndarray, fault: Fault,
    v_rest: np.ndarray, ns: int, rng: np.random.Generator, ex: list[ExecutorSafety | None],
    est: BatchEstimate, delta: np.ndarray, flights: tuple[np.ndarray, ...],
    trace: Trace | None = None,
) -> None:  # fmt: skip
    """A GO's flight and ground time, sample by sample; a NO-GO's ``REST_S`` at rest. The safe
    rule's executor records the flight (``_Flight``: ΔSOC planned, SOC before, charge)."""
    n, t_max = fl.v.shape
    cols = np.arange(t_max)[None, :]
    total = fl.lengths + GROUND_S
    sampled = ((cols + 1) % sensor.sample_s == 0) & (cols < np.minimum(fl.stop, total)[:, None])
    if fault.blackout_s > 0:
        start = np.round(fault.at_frac * fl.lengths)[:, None]
        sampled &= ~((cols >= start) & (cols < start + fault.blackout_s))
    v_meas, i_meas = sensor.read(fl.v, fl.i, ns, rng)
    width = max(t_max, REST_S)
    v_all, i_all = np.zeros((n, width)), np.zeros((n, width))
    c_all = np.zeros((n, width))
    act = np.zeros((n, width), dtype=bool)
    v_all[:, :t_max], i_all[:, :t_max] = v_meas, i_meas
    c_all[:, :t_max] = sensor.count(fl.i)
    c_all[:, t_max:] = c_all[:, t_max - 1 : t_max]
    act[:, :t_max] = sampled & flown[:, None]
    v_r, i_r = sensor.read(np.repeat(v_rest[:, None], REST_S, 1), np.zeros((n, REST_S)), ns, rng)
    idle = ~flown
    v_all[idle, :REST_S], i_all[idle, :REST_S] = v_r[idle], i_r[idle]
    c_all[idle] = 0.0
    act[idle, :REST_S] = True
    # charge of the flight only (the executor counts until it sees the landing, and the flight
    # part of an interval across it)
    in_flight = act & (np.arange(width)[None, :] < fl.lengths[:, None]) & flown[:, None]
    t_land = np.where(flown, fl.lengths.astype(float), -1.0)
    ekf_f, n_samples, peak, step = _advance_split(
        ekf, v_all, i_all, act, in_flight, trace, c_all, t_land
    )
    before, sigma_before = est.soc_eff, est.sigma
    if ekf.x.shape[1] == 6:  # what-if: ΔSOC from the clone, with the σ of the difference
        now = ekf.estimate
        d, sd = ekf.delta_since_clone()
        before = now.soc_eff + d
        sigma_before = np.sqrt(np.maximum(sd**2 - now.sigma**2, 1e-12))
    w, d, v = flights
    for k in np.flatnonzero(flown & ~fl.cut):
        e = ex[k]
        if e is None:
            continue
        # _flight_started: the charge count starts from the estimator's charge state
        if getattr(e, "_count_soc", None) is None:
            e._count_soc = float(est.soc[k])
        extra = {"payload_kg": float(w[k]), "distance_m": float(d[k]),
                 "speed_mps": float(v[k]), "outcome": "done"}  # fmt: skip
        e._flight = _Flight("task", float(delta[k]), float(before[k]), float(sigma_before[k]),
                            None, 0.0, charge_as=float(ekf_f[k]), samples=int(n_samples[k]),
                            peak_current_a=float(peak[k]), landed=True, extra=extra)  # fmt: skip
        if np.isfinite(step[0][k]):
            e._flight.step_r = (float(step[0][k]), float(step[1][k]))


def _advance_split(
    ekf: BatchExecutorEkf, v: np.ndarray, i: np.ndarray, act: np.ndarray, in_flight: np.ndarray,
    trace: Trace | None = None, consumed: np.ndarray | None = None,
    t_land: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:  # fmt: skip
    """Feed the samples (column c is at c + 1 s); return, of the in-flight samples, the charge
    ∫I dt [A·s], their number and the peak current [A] (``SafetyMixin._on_battery_sample``).
    ``trace`` gets the estimate after each in-flight sample. ``consumed``: the autopilot's
    charge count per column [A·h] (0 at take-off); over a gap the mean current is the count's,
    as the executor takes it (:func:`api.executor.battery.interval_current`). ``t_land``: the
    landing [s]; the charge is the in-flight part of each interval
    (:func:`api.executor.battery.flight_charge`, as ``SafetyMixin._on_battery_sample``).
    Also the resistance factor and σ the last current step showed (NaN: none;
    ``SafetyMixin._step_resistance``)."""
    last = np.zeros(v.shape[0])
    prev_count = np.zeros(v.shape[0])
    charge = np.zeros(v.shape[0])
    count = np.zeros(v.shape[0], dtype=int)
    peak = np.zeros(v.shape[0])
    pack = ekf.pack
    step_g, step_sg = np.full(v.shape[0], np.nan), np.full(v.shape[0], np.nan)
    prev_v, prev_i = np.full(v.shape[0], np.nan), np.full(v.shape[0], np.nan)
    min_step_a = STEP_MIN_C_RATE * pack.capacity_ah
    v_sigma = VOLTAGE_SIGMA_PER_CELL_V * pack.n_series
    for c in range(v.shape[1]):
        a = act[:, c]
        if not a.any():
            continue
        dt = (c + 1.0) - last
        mean, gap = i[:, c], None
        if consumed is not None:
            mean, counted = interval_current(dt, i[:, c], consumed[:, c], prev_count)
            prev_count = np.where(a, consumed[:, c], prev_count)
            gap = np.where(counted, mean, np.nan)  # the executor passes it only over a gap
        tail = None
        if gap is not None and t_land is not None:  # a gap that ends after the landing
            across = counted & (last < t_land) & (c + 1.0 > t_land)
            tail = np.where(across, c + 1.0 - t_land, np.nan)
        ekf.update(dt, v[:, c], i[:, c], a, mean_current_a=gap, tail_s=tail)
        step_g, step_sg = _step(ekf, v[:, c], i[:, c], prev_v, prev_i, dt, a, (step_g, step_sg),
                                min_step_a, v_sigma)  # fmt: skip
        prev_v, prev_i = np.where(a, v[:, c], prev_v), np.where(a, i[:, c], prev_i)
        fly_c = in_flight[:, c]
        if t_land is None:
            charge += np.where(fly_c, mean * dt, 0.0)
        else:
            part = flight_charge(last, c + 1.0, t_land, mean, i[:, c])
            charge += np.where(a, part, 0.0)
        count += fly_c
        peak = np.where(fly_c, np.maximum(peak, i[:, c]), peak)
        last = np.where(a, c + 1.0, last)
        if trace is not None and fly_c.any():
            trace.record(c, ekf.estimate, charge, fly_c, (v[:, c], i[:, c]))
    return charge, count, peak, (step_g, step_sg)


def _step(
    ekf: BatchExecutorEkf, v: np.ndarray, i: np.ndarray, prev_v: np.ndarray, prev_i: np.ndarray,
    dt: np.ndarray, a: np.ndarray, last: tuple[np.ndarray, np.ndarray], min_step_a: float,
    v_sigma: float,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """``SafetyMixin._step_resistance`` over the filters: the step's resistance factor and σ
    where this sample is a current step from the previous one, else the last ones."""
    di = i - prev_i
    is_step = a & np.isfinite(di) & (dt <= STEP_MAX_DT_S)
    is_step &= np.abs(np.nan_to_num(di)) >= min_step_a
    if not is_step.any():
        return last
    pack = ekf.pack
    soc = np.clip(ekf.x[:, 0], 0.05, 1.0)
    r0 = np.asarray(pack.r_series_ohm(soc))
    g, sg = resistance_from_step(v - prev_v, np.where(is_step, di, 1.0), dt, r0, pack.rc(soc),
                                 v_sigma)  # fmt: skip
    return np.where(is_step, g, last[0]), np.where(is_step, sg, last[1])


def feed_second(
    ekf: BatchExecutorEkf, sensor: Sensor, second: list[np.ndarray], lengths: np.ndarray,
    stop: np.ndarray, flown: np.ndarray, ns: int, rng: np.random.Generator,
) -> Trace:  # fmt: skip
    """The second flight's telemetry into the estimator (nothing after it uses it), traced."""
    v, i = second
    cols = np.arange(v.shape[1])[None, :]
    act = ((cols + 1) % sensor.sample_s == 0) & (cols < np.minimum(stop, lengths)[:, None])
    act &= flown[:, None]
    v_meas, i_meas = sensor.read(v, i, ns, rng)
    trace = Trace.empty(v.shape[0], v.shape[1])
    _advance_split(ekf, v_meas, i_meas, act, act, trace)  # its steps are not used
    return trace
