"""What the flight so far says of its power, its pack's capacity and its resistance, for the
in-flight voltage forecast (issue 13; session 12).

Up to session 11 the forecast multiplied the planned power by the flight's measured/planned
*SOC* consumption ratio (:func:`api.executor.projection.consumption_scale`). After a sag that
ratio is inflated twice over: the estimator reads part of the voltage drop as lost charge, and
the anchor (:func:`planner.safety.voltage.load_anchor`) charges the same drop again; the power
the vehicle draws does not change with its pack's resistance at all. The fault matrix showed
the cost: 2089 flights landed in the field, 1949 of which would have been safe flown as planned
(``docs/safety.md``, "Fault matrix"). :class:`FlightMeter` separates the three things the SOC
ratio mixed:

* **power**: the battery energy the telemetry shows (``∫ V·I dt``) against the plan's battery
  energy for the same progress (the profile's motor energy / the converter efficiency, × the
  learned multiplier), over the whole flight and a recent window (the larger; ≥ 1) — it does
  not move with a sag or a fade;
* **capacity**: what the SOC ratio has beyond the power ratio, as a faded pack
  (:func:`faded_pack`): a fade makes the SOC fall faster for the same power;
* **resistance**: the multiple of the model's resistances the sample itself shows
  (:func:`sample_resistance_multiple`, RC branches at their steady state), taken when it is
  larger than the estimator's.

While the estimator's resistance factor is still rising (by more than :data:`SETTLING_RISE`
over :data:`SETTLING_S`: a sag is being learnt, :meth:`FlightMeter.settling`), neither its
factor nor the sample's has caught up with the pack. The forecast then takes the largest
multiple the sag can have (:class:`planner.safety.sag_bound.SagBound`, session 13) as its
resistance factor, with the measured power; a meter without that bound (no pack given), or
before the bound has a loaded sample, keeps the pessimistic SOC ratio as the power factor, as
session 12 did. Without a current measurement (PX4 SIH reports none) there is no power ratio
and the forecast is the one of session 11. Pure computation.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass, field

from planner.battery.parameters import PackParams
from planner.safety.sag_bound import SagBound
from planner.safety.voltage_anchor import loaded_sample, rc_resistances

__all__ = [
    "MIN_ENERGY_FRAC",
    "SETTLING_RISE",
    "SETTLING_S",
    "FlightMeter",
    "ForecastInputs",
    "faded_pack",
    "sample_resistance_multiple",
]

#: Planned energy fraction flown before the whole-flight power ratio counts [1] (assumption:
#: as the SOC ratio's 2 %, :data:`api.executor.projection.MIN_PLANNED_FRAC_FOR_SCALE`).
MIN_ENERGY_FRAC = 0.02
#: The recent window's power ratio counts once this much of the planned energy is in the
#: window and this much of the flight is flown [1] (assumption: as the SOC ratio's window).
WINDOW_MIN_FRAC, WINDOW_FROM_FRAC = 0.01, 0.15
#: The estimator's resistance factor rising by more than this fraction over
#: :data:`SETTLING_S` means a sag is still being learnt [1] (assumption: the EKF's factor
#: moves by a few % over 20 s on a healthy pack; a 2–4× sag moves it by tens of %).
SETTLING_RISE = 0.10
#: Over how long the rise is measured [s] (assumption: the short RC branch's time constant,
#: 17.5 s on the default pack).
SETTLING_S = 20.0
#: The largest fade a capacity factor is turned into [1] (a pack that kept 5 % is beyond
#: any forecast).
MAX_FADE_FRAC = 0.95


@dataclass(frozen=True, slots=True)
class ForecastInputs:
    """What the in-flight forecast runs with: the power factor (× the planned motor power),
    the pack (faded when the SOC falls faster than the power explains), the resistance factor
    and where the power factor came from (``"power"``: the measured energy; ``"sag bound"``:
    the measured energy while a sag is being learnt, the resistance factor at least the sag
    bound; ``"consumption"``: the SOC ratio, without a current or a bound)."""

    power_factor: float
    pack: PackParams
    resistance_factor: float
    source: str
    branches_v: tuple[float, float] | None = None


@dataclass
class FlightMeter:
    """The measured battery energy of one flight against its plan, and the estimator's
    resistance factor over the last :data:`SETTLING_S` (module docstring).

    ``planned_battery_j``: the plan's battery energy of the whole delivery on the nominal
    model (the profile's motor energies / the converter efficiency) [J]; ``window_s``: the
    recent window [s] (the executor's, as for the SOC ratio); ``sag``: the flight's sag bound
    on the vehicle's pack model (None: the SOC ratio while a sag is being learnt).
    """

    planned_battery_j: float
    window_s: float
    measured_j: float = 0.0
    frac: float = 0.0
    last_t: float | None = None
    have_current: bool = False
    _energy: deque[tuple[float, float, float]] = field(default_factory=deque)
    _rf: deque[tuple[float, float]] = field(default_factory=deque)
    sag: SagBound | None = None
    #: (frozen by :meth:`freeze`: the flight left its plan, the power ratio then)
    frozen: tuple[bool, float | None] = (False, None)

    def freeze(self) -> None:
        """Keep the power ratio as it is now: the flight has left its planned route (an RTL),
        so its planned energy fraction no longer says what the vehicle should have spent. The
        resistance factor's history and the sag bound go on with the samples."""
        self.frozen = (True, self.power_ratio())

    def add(
        self,
        t: float,
        voltage_v: float | None,
        current_a: float | None,
        frac: float,
        live_resistance_factor: float | None,
        soc_eff: float | None = None,
    ) -> None:
        """One loop of the flight at time ``t`` [s]: the newest battery sample (held since
        ``last_t``: a gap is counted with its last sample, as the charge count does), the
        planned energy fraction flown ``frac`` [1], the estimator's resistance factor and its
        live ``soc_eff`` [1] (for the sag bound)."""
        if (
            voltage_v is not None
            and current_a is not None
            and math.isfinite(voltage_v)
            and math.isfinite(current_a)
        ):
            if self.last_t is not None:
                dt = max(float(t) - self.last_t, 0.0)
                self.measured_j += max(float(voltage_v) * float(current_a), 0.0) * dt
            self.have_current = True
        self.last_t = float(t)
        if self.sag is not None:
            self.sag.add(t, voltage_v, current_a, soc_eff)
        self.frac = float(frac)
        energy = self._energy
        energy.append((float(t), self.measured_j, self.frac))
        while len(energy) > 2 and energy[0][0] < t - self.window_s:
            energy.popleft()
        rf = live_resistance_factor
        if rf is not None and math.isfinite(rf):
            hist = self._rf
            hist.append((float(t), float(rf)))
            while len(hist) >= 2 and hist[1][0] <= t - SETTLING_S:
                hist.popleft()

    def power_ratio(self) -> float | None:
        """Measured / planned battery energy so far on the nominal model (whole flight and
        the recent window, the larger; ≥ 1), or None (no current, too little flown); once
        frozen, the ratio then."""
        if self.frozen[0]:
            return self.frozen[1]
        if not self.have_current or self.planned_battery_j <= 0.0:
            return None
        f = self.frac
        if f <= MIN_ENERGY_FRAC:
            return None
        ratio = max(1.0, self.measured_j / (f * self.planned_battery_j))
        _t, e_old, f_old = self._energy[0]
        if f - f_old > WINDOW_MIN_FRAC and f > WINDOW_FROM_FRAC:
            ratio = max(ratio, (self.measured_j - e_old) / ((f - f_old) * self.planned_battery_j))
        return ratio if math.isfinite(ratio) else None

    def settling(self) -> bool:
        """The estimator's resistance factor rose by more than :data:`SETTLING_RISE` over the
        last :data:`SETTLING_S` (from the flight's first value, earlier in the flight)."""
        hist = self._rf
        if not hist:
            return False
        return hist[-1][1] > (1.0 + SETTLING_RISE) * max(hist[0][1], 1.0)

    def inputs(
        self,
        pack: PackParams,
        multiplier: float,
        consumption_scale: float,
        resistance_factor: float,
        soc_eff: float,
        voltage_v: float | None,
        current_a: float | None,
    ) -> ForecastInputs:
        """The forecast's inputs (module docstring) for a route of ``pack`` planned with the
        learned ``multiplier``, the flight's SOC ratio ``consumption_scale``, the resistance
        factor the estimator has seen and the newest sample at the live ``soc_eff``."""
        rf = max(float(resistance_factor), 1.0)
        g = sample_resistance_multiple(pack, soc_eff, voltage_v, current_a)
        if g is not None:
            rf = max(rf, g)
        ratio = self.power_ratio()
        mult = float(multiplier)
        bound = None
        if ratio is not None and self.settling():
            bound = None if self.sag is None else self.sag.multiple(soc_eff)
            if bound is None:  # no bound while a sag is being learnt: the SOC ratio
                ratio = None
        if ratio is None:
            return ForecastInputs(mult * max(consumption_scale, 1.0), pack, rf, "consumption")
        power = max(1.0, ratio / mult)
        capacity = max(1.0, float(consumption_scale) / power)
        faded = faded_pack(pack, capacity)
        if bound is not None and self.sag is not None:  # a bound comes from self.sag
            branches = self.sag.branch_voltages(bound)
            return ForecastInputs(mult * power, faded, max(rf, bound), "sag bound", branches)
        return ForecastInputs(mult * power, faded, rf, "power")


def faded_pack(pack: PackParams, capacity_factor: float) -> PackParams:
    """``pack`` holding 1/``capacity_factor`` of its charge (its own fade included; at most
    :data:`MAX_FADE_FRAC` faded): the SOC falls that much faster for the same current."""
    f = float(capacity_factor)
    if not f > 1.0:
        return pack
    kept = (1.0 - pack.capacity_fade_frac) / f
    return dataclasses.replace(pack, capacity_fade_frac=min(1.0 - kept, MAX_FADE_FRAC))


def sample_resistance_multiple(
    pack: PackParams, soc_eff: float, voltage_v: float | None, current_a: float | None
) -> float | None:
    """The common multiple of the model's resistances that gives the sample's voltage under
    load with both RC branches at their steady state: ``(OCV(s) − V) / (I·(R_s + R_TS + R_TL))``
    at the live ``soc_eff`` [1]; None for a sample the anchor does not take either
    (:func:`~planner.safety.voltage_anchor.loaded_sample`: none, not finite, no positive
    voltage, less than 0.5 C). A branch not yet built up makes the pack's true multiple
    larger, never smaller."""
    sample = loaded_sample(pack, voltage_v, current_a)
    if sample is None:
        return None
    v, i = sample
    s = min(max(float(soc_eff), 0.0), 1.0)
    r_ts, r_tl = rc_resistances(pack, s)
    r = float(pack.r_series_ohm(s)) + r_ts + r_tl
    g = (float(pack.voc_v(s)) - v) / (i * r)
    return g if math.isfinite(g) else None
