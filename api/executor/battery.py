"""Battery side of the executor: SOC estimator feed, telemetry freshness, fallback estimator."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from api.link import LinkTimeout

#: A battery current below this is "not measured" [A]: PX4 SIH reports −1 A (−100 cA, not the
#: −1 cA of "unknown"), and a multicopter never charges its battery in flight.
NOT_MEASURED_BELOW_A = -0.5

#: A battery sample more than this after the previous one closes a telemetry gap [s]
#: (assumption: four lost samples at ArduPilot's 1 Hz BATTERY_STATUS; the count's 1 mAh
#: resolution is then at most 0.7 A of mean current). Over a gap the sample's own current says
#: nothing about the interval: a 90 s blackout that ends on the ground reads ~0 A for 90 s of
#: flight, and the charge and the estimator's predict step would miss them.
GAP_S = 5.0


def interval_current(
    dt_s: Any, current_a: Any, consumed_ah: Any, prev_consumed_ah: Any, gap_s: float = GAP_S
) -> tuple[Any, Any]:
    """The mean current over a sample interval [A], and whether it is the autopilot's count.

    Over a gap (``dt_s > gap_s``) with both counts reported (finite, not NaN) and not
    decreasing, it is the charge the autopilot counted over the gap
    (``BATTERY_STATUS.current_consumed``, which the autopilot integrates at its own rate
    through a telemetry blackout) over ``dt_s``: ``(consumed − prev)·3600 / dt_s``. Otherwise
    it is the sample's own current (held over the interval). Works on floats and, element-wise,
    on numpy arrays (the fault matrix, ``benchmarks/faults/loop.py``, calls it so).

    Parameters
    ----------
    dt_s : interval since the previous sample [s]
    current_a : the sample's current [A]
    consumed_ah, prev_consumed_ah : the autopilot's count at this and the previous sample
        [A·h]; NaN when not reported
    gap_s : the gap threshold [s]
    """
    dt = np.asarray(dt_s, dtype=float)
    c, c0 = np.asarray(consumed_ah, dtype=float), np.asarray(prev_consumed_ah, dtype=float)
    with np.errstate(invalid="ignore"):
        counted = (dt > gap_s) & np.isfinite(c) & np.isfinite(c0) & (c >= c0)
    mean = np.where(counted, (np.nan_to_num(c) - np.nan_to_num(c0)) * 3600.0 / np.maximum(dt, 1e-9),
                    np.asarray(current_a, dtype=float))  # fmt: skip
    if mean.ndim == 0:
        return float(mean), bool(counted)
    return mean, counted


def counted_charge(consumed_ah: float, prev_consumed_ah: float) -> float | None:
    """The charge the autopilot counted between two samples [A·s] (``BATTERY_STATUS
    .current_consumed``, integrated at the autopilot's own rate), or None when either count is
    missing (NaN) or the count went down (a reboot).

    Summed over a flight the differences telescope: the flight's charge is then the count at
    landing minus the count at take-off, within the count's 1 mAh resolution, whatever the
    samples' own times say. The times matter when they are not the vehicle's: a ground station
    that stalls stamps a burst of samples at once, and an accelerated simulator's clock,
    extrapolated through a stall of the simulator, runs ahead and then holds still while the
    vehicle catches up, so that those samples' intervals read ~0 s (seen on a loaded machine:
    a flight's charge ∫I dt came out 0.62× the count, which read as a 38 % fade)."""
    if not (math.isfinite(consumed_ah) and math.isfinite(prev_consumed_ah)):
        return None
    if consumed_ah < prev_consumed_ah:
        return None
    return (consumed_ah - prev_consumed_ah) * 3600.0


def flight_charge(t0_s: Any, t1_s: Any, t_land_s: Any, mean_current_a: Any, current_a: Any) -> Any:
    """The part of a sample interval's charge drawn in flight [A·s].

    The interval ``(t0_s, t1_s]`` ends at a sample with current ``current_a`` [A]; its mean
    current is ``mean_current_a`` [A] (:func:`interval_current`); the vehicle landed at
    ``t_land_s`` [s] (``inf``: still flying). All of it before the landing, nothing after it;
    an interval across the landing (a telemetry gap that ends on the ground) gives its charge
    less the ground part at the sample's current, ``mean·(t1 − t0) − I·(t1 − t_land)``, ≥ 0.
    Floats or numpy arrays (the fault matrix calls it so)."""
    t0, t1, tl = (np.asarray(x, dtype=float) for x in (t0_s, t1_s, t_land_s))
    mean, i = np.asarray(mean_current_a, dtype=float), np.asarray(current_a, dtype=float)
    whole = mean * (t1 - t0)
    across = np.maximum(whole - i * np.maximum(t1 - tl, 0.0), 0.0)
    out = np.where(t1 <= tl, whole, np.where(t0 >= tl, 0.0, across))
    return float(out) if out.ndim == 0 else out


class RestVoltageEstimator:
    """Fallback SOC estimator: RC-corrected open-circuit voltage at rest, coulomb counting
    under load.

    Used only when :mod:`planner.battery.estimator` (the EKF) offers no ``for_executor``.
    The two RC branches of the pack's ECM are propagated from the measured current (exact
    step, zero-order hold); at rest (|I| below ``rest_current_a`` for ``rest_window_s``) the
    SOC is re-anchored by inverting Voc(SOC) = V + I·R_s + v_TS + v_TL, so a battery that holds
    less charge than its nominal capacity shows up after each flight. Under load it integrates
    the current over the pack's capacity. Uncertainty (assumption): 0.02 at an anchor, growing
    by 0.01 per 10 % of capacity counted since.

    Parameters
    ----------
    pack : PackParams
        ``voc_v(soc)``, ``r_series_ohm(soc)``, ``rc(soc)``, ``capacity_ah``.
    voltage_v, current_a : float
        First sample [V], [A] (discharge positive), taken at rest.
    """

    name = "RC-corrected rest voltage + coulomb counting (fallback)"

    def __init__(
        self,
        pack: Any,
        voltage_v: float,
        current_a: float,
        *,
        rest_current_a: float = 0.5,
        rest_window_s: float = 3.0,
    ) -> None:
        self.pack = pack
        self.rest_current_a = rest_current_a
        self.rest_window_s = rest_window_s
        self._rest_s = 0.0
        self._counted_frac = 0.0
        self.v_ts_v = 0.0
        self.v_tl_v = 0.0
        self.soc = self._from_voltage(voltage_v, current_a)

    def _from_voltage(self, voltage_v: float, current_a: float) -> float:
        lo, hi = 0.0, 1.0
        for _ in range(40):  # bisection: Voc rises with SOC
            mid = 0.5 * (lo + hi)
            emf = (
                voltage_v
                + current_a * float(self.pack.r_series_ohm(mid))
                + self.v_ts_v
                + self.v_tl_v
            )
            if float(self.pack.voc_v(mid)) < emf:
                lo = mid
            else:
                hi = mid
        self._counted_frac = 0.0
        return 0.5 * (lo + hi)

    @property
    def soc_std(self) -> float:
        return 0.02 + 0.1 * self._counted_frac

    def update(self, dt_s: float, voltage_v: float, current_a: float) -> None:
        """Advance by one sample interval [s] with the sample's voltage [V] and current [A]."""
        # RC values near empty come from fits that degrade there: look up no lower than 5 %.
        r_ts, c_ts, r_tl, c_tl = (float(x) for x in self.pack.rc(max(self.soc, 0.05)))
        for attr, r, c in (("v_ts_v", r_ts, c_ts), ("v_tl_v", r_tl, c_tl)):
            v = getattr(self, attr)
            decay = math.exp(-dt_s / (r * c)) if r > 0 and c > 0 else 0.0
            r = max(r, 0.0)
            setattr(self, attr, current_a * r + (v - current_a * r) * decay)
        dq = current_a * dt_s / (float(self.pack.capacity_ah) * 3600.0)
        self.soc = min(max(self.soc - dq, 0.0), 1.0)
        self._counted_frac += abs(dq)
        if abs(current_a) < self.rest_current_a:
            self._rest_s += dt_s
            if self._rest_s >= self.rest_window_s:
                self.soc = self._from_voltage(voltage_v, current_a)
        else:
            self._rest_s = 0.0


class BatteryMixin:
    """Feeds the link's battery samples to the SOC estimator and checks their freshness."""

    link: Any
    pack: Any
    estimator_factory: Any
    stale_after_s: float
    hold_timeout_s: float
    poll_s: float
    _estimator: Any
    _est_t: float | None

    def _make_estimator(self, voltage_v: float, current_a: float) -> Any:
        if self.estimator_factory is not None:
            return self.estimator_factory(self.pack, voltage_v, current_a)
        if self.pack is None:
            raise ValueError("pack: the SOC estimator needs the battery pack (table.model.pack)")
        try:
            from planner.battery import estimator as est  # the EKF (issue 6, item 3)
        except ImportError:
            est = None
        factory = getattr(est, "for_executor", None) if est is not None else None
        if factory is not None:
            return factory(self.pack, voltage_v, current_a)
        return RestVoltageEstimator(self.pack, voltage_v, current_a)

    def _feed_estimator(self) -> None:
        """Feed every battery sample since the last one to the estimator."""
        after = -1.0 if self._est_t is None else self._est_t
        for s in self.link.battery_samples(after):
            if s.current_a is not None and s.current_a < NOT_MEASURED_BELOW_A:
                s = dataclasses.replace(s, current_a=None)  # PX4 SIH sends −1 A: not measured
            # no current reported (PX4 SIH: −1): the safety hook infers one, or skips it
            current = self._fallback_current(s)  # type: ignore[attr-defined]
            if current is None or s.voltage_v is None:
                continue
            extra: dict[str, float] = {}
            if s.current_a is None and getattr(self._estimator, "supports_current_sigma", False):
                # an inferred current: 30 % of it plus 0.5 A (assumption: planned vs real power)
                extra["current_sigma_a"] = 0.3 * abs(current) + 0.5
            consumed = math.nan if s.consumed_ah is None else float(s.consumed_ah)
            if self._estimator is None:
                self._estimator = self._make_estimator(s.voltage_v, current)
            else:
                dt = s.time_s - (self._est_t if self._est_t is not None else s.time_s)
                if dt <= 0.0:  # no time of its own (one link time for several samples):
                    continue  # the next sample's interval carries its charge
                mean, counted = self._gap_current(s, dt, current, consumed)
                if counted and getattr(self._estimator, "supports_mean_current", False):
                    extra["mean_current_a"] = mean
                    f = getattr(self, "_flight", None)
                    t_land = None if f is None else f.t_land_s
                    if t_land is not None and s.time_s - dt < t_land < s.time_s:
                        # the gap ends on the ground: its last part at the sample's current
                        extra["tail_s"] = s.time_s - t_land
                self._estimator.update(dt, s.voltage_v, current, **extra)
                counted_as = counted_charge(consumed, getattr(self, "_est_consumed_ah", math.nan))
                self._on_battery_sample(s, dt, current, mean, counted_as)  # type: ignore[attr-defined]
            self._est_t = s.time_s
            self._est_consumed_ah = consumed

    def _gap_current(
        self, s: Any, dt_s: float, current_a: float, consumed_ah: float
    ) -> tuple[float, bool]:
        """The mean current over the interval before ``s`` (:func:`interval_current`); a gap
        is said in a ``telemetry_gap`` event, with what stood in for the missing samples."""
        prev = getattr(self, "_est_consumed_ah", math.nan)
        if s.current_a is None:  # no current reported: no count either (PX4 SIH)
            return current_a, False
        mean, counted = interval_current(dt_s, current_a, consumed_ah, prev)
        if dt_s > GAP_S:
            f = getattr(self, "_flight", None)
            if counted:
                how = (
                    f"the autopilot counted {(consumed_ah - prev) * 1000.0:.0f} mAh over it: "
                    f"the estimator steps over the gap with its mean {mean:.1f} A"
                )
            else:
                how = (
                    "no charge count over it (BATTERY_STATUS current_consumed not reported): "
                    f"the sample's {current_a:.1f} A stands for the gap; the capacity this "
                    "flight shows is not checked"
                )
                t_land = None if f is None else f.t_land_s
                if f is not None and (
                    not f.landed or (t_land is not None and s.time_s - dt_s < t_land)
                ):
                    f.uncounted_gap_s += dt_s  # the gap was (partly) in flight
            self._emit(
                "telemetry_gap",
                f"battery telemetry gap of {dt_s:.1f} s; {how}",
                gap_s=dt_s,
                gap_counted=counted,
                gap_mean_current_a=mean,
                fallback=None if counted else "sample current over the gap",
            )
        return mean, counted

    def _soc(self) -> tuple[float, float]:
        est = self._estimator
        return float(est.soc), float(getattr(est, "soc_std", float("nan")))

    def _fresh(self) -> tuple[bool, float | None]:
        age = self.link.snapshot().battery_age_s
        limit = max(self.stale_after_s, getattr(self.link, "jitter_floor_s", 0.0))
        return (age is not None and age <= limit), age

    def _wait_fresh(self, task_id: Any) -> None:
        """HOLD until a battery message is fresh; fail after ``hold_timeout_s``."""
        ok, age = self._fresh()
        if ok:
            return
        self._emit(
            "hold",
            f"no battery telemetry within {self.stale_after_s:.1f} s "
            f"(last {'never' if age is None else f'{age:.1f} s ago'}): holding, not GO",
            task_id=task_id,
            decision="HOLD",
            battery_age_s=age,
            stale_after_s=self.stale_after_s,
        )
        end = self.link.now_s() + self.hold_timeout_s
        while self.link.now_s() < end:
            self._sleep(self.poll_s)
            ok, age = self._fresh()
            if ok:
                self._emit(
                    "hold",
                    "battery telemetry fresh again; hold released",
                    task_id=task_id,
                    battery_age_s=age,
                )
                return
        raise LinkTimeout(
            f"battery telemetry stale for {self.hold_timeout_s:.0f} s before task {task_id!r}"
        )
