"""Learning the vehicle from each flight (issue 13, item 3), as the executor flies it.

* :meth:`LearningMixin._flight_started` records the planned task (its table ΔSOC without the
  multiplier, the planned power over time) and the estimate at take-off; every battery sample
  in flight adds its charge and energy (:meth:`_on_battery_sample`): the charge the autopilot
  counted over the sample's interval where it reports one (:func:`api.executor.battery
  .counted_charge`: the flight's charge is then the count's difference, whatever the samples'
  times), else the interval's mean current (:func:`api.executor.battery.interval_current`).
* After the rest that follows the landing (or at the end of the run),
  :meth:`_learn_from_flight` compares the measured ΔSOC with the table's ΔSOC of the flown task
  and updates the multiplier (:func:`planner.safety.update_correction`). The measured ΔSOC is
  the larger of the flight's charge ∫I dt over the pack's nominal capacity and the rested
  estimate before − after ("a battery does not gain capacity": the rested drop is larger only
  when the pack holds less than its nominal charge, a fade; it is smaller when the pack's
  voltage curve is not the model's, as on the real ArduCopter SITL, where it read 0.154 for a
  flight that drew 0.208 of the charge). Without a current (PX4 SIH) it is the rested drop,
  and it may only raise the multiplier: a rested drop below the prediction is not learned from
  (PX4 SIH's voltage drains by time, not by load). The charge and the energy ∫V·I dt are in
  the event beside it. The capacity the flight showed (charge / rested drop) goes to the
  anomaly check, unless a gap without a charge count left the charge short.
* **The vehicle's own range**: once a flight has taught the multiplier, the per-cell C-rate
  that flight covers (the larger of its measured peak current and the envelope bound of the
  flown task with the learned multiplier at the reserve SOC) extends the cell model's validity
  envelope for this vehicle: a task no more demanding than one it has flown is predicted from
  its own measured flights, not extrapolated from the cell model's fit.
* **The charge count** (:meth:`_charge_offset`) caps an estimate that reads above what the
  flights drew from the take-off estimate.
* **No current** (PX4 SIH reports −1): :meth:`_fallback_current` gives the estimator 0 A on the
  ground and, in flight, the current of the planned power at the measured voltage
  (``m·P_plan(t)/(η·V)``), and says so once in an event.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from api.executor.anomaly import AnomalyMixin
from api.executor.battery import flight_charge
from planner.battery.estimator import VOLTAGE_SIGMA_PER_CELL_V
from planner.safety import (
    IncidentDetector,
    battery_anomaly,
    capacity_from_flight,
    peak_cell_c_rate_bound,
    update_correction,
)
from planner.safety.anomaly import STEP_MAX_DT_S, STEP_MIN_C_RATE, resistance_from_step
from planner.safety.learning import FLOWN_C_RATE_KEY

__all__ = ["CHARGE_SIGMA_FRAC", "LearningMixin"]

#: Relative σ of a flight's charge ∫I dt from the autopilot's current sensor [1]; assumption:
#: a calibrated hall/shunt sensor (SITL's current is exact).
CHARGE_SIGMA_FRAC = 0.02


@dataclass
class _Flight:
    task_id: Any
    table_delta_soc: float
    soc_before: float
    sigma_before: float
    power_at: Callable[[float], float] | None
    t0: float
    charge_as: float = 0.0
    energy_j: float = 0.0
    samples: int = 0
    no_current: int = 0
    peak_current_a: float = 0.0
    landed: bool = False
    #: telemetry gaps in flight with no charge count over them [s] (the charge is short)
    uncounted_gap_s: float = 0.0
    #: when the landing was seen [s], until the interval across it has been counted
    t_land_s: float | None = None
    #: the last measured sample (voltage [V], current [A]) and the resistance factor, σ the
    #: last current step showed (:meth:`LearningMixin._step_resistance`)
    prev_sample: tuple[float, float] | None = None
    step_r: tuple[float, float] | None = None
    extra: dict[str, Any] = field(default_factory=dict)


class LearningMixin(AnomalyMixin):
    """Mixed into :class:`api.executor.safety.SafetyMixin` (it reports the capacity a flight
    showed to the anomaly check)."""

    link: Any
    table: Any
    reserve_soc: float

    def _planned_power(self, row: Any, speed_mps: float) -> Callable[[float], float] | None:
        """Motor power of the planned delivery at time ``t`` after take-off [W] (eq 11)."""
        model = getattr(getattr(self, "table", None), "model", None)
        if model is None:
            return None
        try:
            from planner.drone.profile import delivery_profile

            prof = delivery_profile(
                model.airframe, float(row.payload_kg), float(row.distance_m), speed_mps,
                model.mission,
            )  # fmt: skip
        except (AttributeError, TypeError, ValueError):
            return None
        power = [float(p) for p in prof.power_w]
        dt = float(prof.dt_s)

        def at(t: float) -> float:
            i = int(t / dt) if t > 0 else 0
            return power[min(i, len(power) - 1)] if power else 0.0

        return at

    def _flight_started(self, row: Any, soc0: float, sigma0: float, speed_mps: float) -> None:
        power_at = self._planned_power(row, speed_mps)
        detail = row.decision_detail
        mult = float(getattr(detail, "multiplier", 1.0) or 1.0)
        table_delta = float(row.delta_soc) / mult if row.delta_soc is not None else math.nan
        self._flight = _Flight(row.id, table_delta, soc0, sigma0, power_at, self.link.now_s())
        est = getattr(self._estimator, "estimate", None)
        self._flight.extra = {
            "payload_kg": float(row.payload_kg),
            "distance_m": float(row.distance_m),
            "speed_mps": float(speed_mps),
        }
        if getattr(self, "_count_soc", None) is None and est is not None:
            self._count_soc = float(est.soc)
        self._incident = (
            IncidentDetector(float(self.pack.v_cutoff_v)) if self.pack is not None else None
        )

    def _flown_range(self, f: _Flight, peak_c: float, multiplier: float) -> float:
        """Per-cell C-rate a learned flight covers: the larger of its measured peak and the
        envelope bound of the flown task with the learned multiplier at the reserve SOC.

        The bound is the figure the envelope check computes for a task (the corrected peak
        power through the pack at the task's end SOC), and it rises as the SOC falls (lower
        voltage, more current for the same power: +10 % from SOC 0.86 to 0.56 on the default
        pack). Taken at the reserve, the lowest end SOC a GO plans for, it covers the flown
        task's power at every SOC a GO can reach: a task no more demanding than one the
        vehicle has flown is in range; one 10-20 % more demanding may be at high SOC.
        """
        model = getattr(getattr(self, "table", None), "model", None)
        bound = 0.0
        x = f.extra
        if model is not None and x:
            try:
                bound, _ok = peak_cell_c_rate_bound(
                    model, x["payload_kg"], x["distance_m"], x["speed_mps"],
                    float(self.reserve_soc), multiplier,
                )  # fmt: skip
            except (AttributeError, TypeError, ValueError):
                bound = 0.0
        return max(peak_c, bound)

    def _charge_offset(self) -> float:
        """How far the estimate is above the charge count, as a correction (≤ 0) [1].

        The count starts from the estimator's charge state when the first flight of the
        execution takes off and subtracts every flight's charge ∫I dt over the nominal
        capacity (and, in flight, the charge so far): a pack holds no more than that (it
        gains no capacity). An estimate above the count by more than 2σ is a voltage curve
        unlike the model's (the real ArduCopter SITL: 0.735 rested against 0.664 counted
        after the first delivery); decisions (the re-plan's start SOC, the in-flight
        projection) then take the count. An estimate below it is left alone (a fade, or a
        voltage curve that reads low: conservative). 0 without a count (no current)."""
        counted = self._counted_soc()
        est = getattr(self._estimator, "estimate", None)
        if counted is None or est is None:
            return 0.0
        excess = float(est.soc) - counted
        sigma = float(getattr(est, "sigma", 0.0))
        return -excess if excess > 2.0 * sigma else 0.0

    def _counted_soc(self) -> float | None:
        """The charge count of :meth:`_charge_offset` now (None: not counting)."""
        c0 = getattr(self, "_count_soc", None)
        if c0 is None or self.pack is None:
            return None
        f: _Flight | None = getattr(self, "_flight", None)
        drawn = 0.0 if f is None else f.charge_as
        return float(c0) - drawn / 3600.0 / float(self.pack.capacity_ah)

    def _flight_landed(self) -> None:
        f = getattr(self, "_flight", None)
        if f is not None:
            f.landed = True
            f.t_land_s = float(self.link.now_s())

    def _flight_outcome(self, outcome: str) -> None:
        """How the flight ended ("done", "rtl", "stayed", "stranded")."""
        f = getattr(self, "_flight", None)
        if f is not None:
            f.extra["outcome"] = outcome

    def _learn_from_flight(self, soc_now: float, soc_std: float) -> None:
        """After the rest that follows a landing: update the vehicle's multiplier."""
        f: _Flight | None = getattr(self, "_flight", None)
        if f is None or not f.landed:
            return
        self._flight = None
        c0 = getattr(self, "_count_soc", None)
        if f.no_current == 0 and c0 is not None and self.pack is not None:
            self._count_soc = float(c0) - f.charge_as / 3600.0 / float(self.pack.capacity_ah)
        else:
            self._count_soc = None  # no current reported: no count
        if not math.isfinite(f.table_delta_soc):
            return
        outcome = f.extra.get("outcome", "done")
        if outcome != "done":
            # an RTL or a stay flew part of the task: its cost is not the task's ΔSOC
            self._emit(
                "learn",
                f"not learned from: the flight ended {outcome!r}, not the whole delivery",
                task_id=f.task_id,
                used=False,
                outcome=outcome,
                charge_ah=f.charge_as / 3600.0,
                energy_wh=f.energy_j / 3600.0,
            )
            return
        rested = f.soc_before - soc_now
        rested_sigma = math.hypot(f.sigma_before, soc_std) if math.isfinite(soc_std) else 0.05
        measured, sigma, source = rested, rested_sigma, "rested estimate before − after"
        counted = f.no_current == 0 and f.samples > 0 and self.pack is not None
        if counted:
            by_charge = f.charge_as / 3600.0 / float(self.pack.capacity_ah)
            if by_charge >= rested:
                measured, sigma = by_charge, CHARGE_SIGMA_FRAC * by_charge
                source = f"charge {f.charge_as / 3600.0:.3f} A·h over the nominal capacity"
            else:
                source += " (larger than the charge over the nominal capacity: a fade)"
        prior = self._correction()
        if not counted and measured < prior.multiplier * f.table_delta_soc:
            # a voltage-only measurement never lowers the multiplier: on PX4 SIH the rested
            # voltage drains by time, not by load (0.008 for a flight planned at 0.046 took
            # the multiplier to its floor of 0.2 in three flights), and a rested voltage that
            # reads high (a pack recovering) says nothing about the next flight's cost
            self._emit(
                "learn",
                f"not learned from: no current reported, and the rested drop {rested:.3f} is "
                f"below the predicted {prior.multiplier * f.table_delta_soc:.3f}; a voltage-"
                "only measurement may raise the consumption multiplier, never lower it",
                task_id=f.task_id,
                used=False,
                predicted_delta_soc=f.table_delta_soc,
                rested_delta_soc=rested,
                rested_sigma=rested_sigma,
                consumption_multiplier=prior.multiplier,
                consumption_multiplier_sigma=prior.sigma,
                current_reported=False,
            )
            return
        up = update_correction(prior, f.table_delta_soc, measured, max(sigma, 1e-3))
        state = self._safety_state()
        if up.used:
            state["correction"] = up.correction.to_dict()
        peak_c = covered_c = None
        if counted and self.pack is not None:
            peak_c = f.peak_current_a / (
                float(self.pack.n_parallel) * float(self.pack.cell.capacity_ah)
            )
            if up.used:
                covered_c = self._flown_range(f, peak_c, up.correction.multiplier)
                state[FLOWN_C_RATE_KEY] = max(float(state.get(FLOWN_C_RATE_KEY) or 0.0), covered_c)
        self.safety_memory.save(state)
        if self.pack is not None:
            self._check_flight_battery(f, counted, rested, rested_sigma)
            if counted and f.uncounted_gap_s > 0.0:
                source += (
                    f"; its capacity is not checked: {f.uncounted_gap_s:.0f} s of telemetry "
                    "gap without a charge count"
                )
        self._emit(
            "learn",
            f"{up.reason}; measured: {source}",
            task_id=f.task_id,
            predicted_delta_soc=f.table_delta_soc,
            measured_delta_soc=measured,
            measured_sigma=sigma,
            measured_from=source,
            rested_delta_soc=rested,
            rested_sigma=rested_sigma,
            peak_cell_c_rate=peak_c,
            flown_c_rate_max=state.get(FLOWN_C_RATE_KEY),
            observed_ratio=up.observed_ratio,
            consumption_multiplier=up.correction.multiplier,
            consumption_multiplier_sigma=up.correction.sigma,
            flights=up.correction.flights,
            charge_ah=f.charge_as / 3600.0,
            energy_wh=f.energy_j / 3600.0,
            current_reported=f.no_current == 0,
            used=up.used,
        )

    # -------------------------------------------------------------- telemetry hooks

    def _fallback_current(self, sample: Any) -> float | None:
        """Current for a sample without one (PX4 SIH: −1), or None to skip the sample."""
        if sample.voltage_v is None:
            return None
        if sample.current_a is not None:
            return float(sample.current_a)
        if not getattr(self, "_said_no_current", False):
            self._said_no_current = True
            self._emit(
                "estimate",
                "the autopilot reports no battery current (−1): the SOC comes from the voltage "
                "at rest and, in flight, from the planned energy (current = planned power at "
                "the measured voltage); its σ is larger",
                fallback="voltage+energy",
            )
        f: _Flight | None = getattr(self, "_flight", None)
        snap = self.link.snapshot()
        if f is None or f.landed or not snap.armed or f.power_at is None or self.pack is None:
            return 0.0
        p_w = f.power_at(float(sample.time_s) - f.t0) * self._correction().multiplier
        return p_w / (self.pack.converter_efficiency * max(float(sample.voltage_v), 1e-3))

    def _on_battery_sample(
        self,
        sample: Any,
        dt_s: float,
        current_a: float,
        mean_current_a: float | None = None,
        counted_as: float | None = None,
    ) -> None:
        """Count one sample into the flight: the charge and energy over its interval from the
        charge the autopilot counted over it when it reports one (``counted_as`` [A·s],
        :func:`api.executor.battery.counted_charge`), else from the interval's mean current
        (:func:`api.executor.battery.interval_current`); the peak from the sample's own."""
        f: _Flight | None = getattr(self, "_flight", None)
        if f is None or dt_s <= 0:
            return
        mean = current_a if mean_current_a is None else float(mean_current_a)
        if counted_as is not None:
            mean = counted_as / dt_s
        self._step_resistance(f, sample, dt_s, current_a)
        if f.landed:
            t1 = float(sample.time_s)
            # the first interval that ends after the landing began in flight (a telemetry gap
            # across the landing): its flight part counts
            if f.t_land_s is not None and t1 - dt_s < f.t_land_s < t1:
                part = flight_charge(t1 - dt_s, t1, f.t_land_s, mean, current_a)
                f.charge_as += part
                f.energy_j += part * float(sample.voltage_v)
                f.t_land_s = None
            return
        f.samples += 1
        if sample.current_a is None:
            f.no_current += 1
        f.charge_as += mean * dt_s
        f.peak_current_a = max(f.peak_current_a, current_a)
        f.energy_j += mean * float(sample.voltage_v) * dt_s

    def _step_resistance(self, f: _Flight, sample: Any, dt_s: float, current_a: float) -> None:
        """The resistance factor the last current step of the flight showed (the landing, as
        a rule: after a sag in the air), :func:`planner.safety.anomaly.resistance_from_step`;
        measured currents only."""
        prev, f.prev_sample = f.prev_sample, None
        if sample.current_a is None or sample.voltage_v is None or self.pack is None:
            return
        v, i = float(sample.voltage_v), float(current_a)
        f.prev_sample = (v, i)
        if prev is None or dt_s > STEP_MAX_DT_S:
            return
        di = i - prev[1]
        if abs(di) < STEP_MIN_C_RATE * float(self.pack.capacity_ah):
            return
        est = getattr(self._estimator, "estimate", None)
        soc = min(max(float(getattr(est, "soc", 0.5)), 0.05), 1.0)
        g, sg = resistance_from_step(
            v - prev[0], di, dt_s, float(self.pack.r_series_ohm(soc)),
            tuple(float(x) for x in self.pack.rc(soc)),
            VOLTAGE_SIGMA_PER_CELL_V * float(self.pack.n_series),
        )  # fmt: skip
        if math.isfinite(g):
            f.step_r = (g, sg)

    def _check_flight_battery(
        self, f: _Flight, counted: bool, rested: float, rested_sigma: float
    ) -> None:
        """What the flight itself showed of the battery, to the anomaly check: the capacity
        (charge over rested ΔSOC: a fade the coulomb count cannot see; not after a gap without
        a charge count, whose charge is short) and the resistance factor its last current
        step showed (a sag, read off the voltage apart from the estimator's states)."""
        q0 = float(self.pack.capacity_ah)
        q, q_sigma = q0, 0.0
        if counted and rested > 0.02 and f.uncounted_gap_s <= 0.0:
            q, q_sigma = capacity_from_flight(f.charge_as / 3600.0, rested, rested_sigma)
        g, g_sigma = (1.0, 1.0) if f.step_r is None else f.step_r
        seen = battery_anomaly(g, g_sigma, q, q_sigma, q0)
        if seen:
            self._check_anomaly(f.task_id, seen)
