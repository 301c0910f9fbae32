"""The largest resistance multiple a sag being learnt can have, from the measured current and
voltage (session 13).

A sag that strikes in flight (a cell going bad, a connector heating) multiplies the pack's
resistances. Its series part shows at once; its RC branches build up over their time
constants (17.5 s and 237 s on the default pack), so for minutes the voltage under load goes
on falling at a constant power. Up to session 12 the in-flight forecast could not tell how far:

* the sample's multiple with both branches at their steady state
  (:func:`planner.safety.flight_meter.sample_resistance_multiple`) is too low while they build;
* the estimator's resistance factor lags the pack;

so while the estimator was still learning, the forecast took the flight's SOC consumption
ratio as its power factor. After a sag that ratio is inflated (×2.8–4.6: the estimator reads
the drop as lost charge), and the fault matrix landed hundreds of flights in the field that
would have been safe flown on (``docs/safety.md``, "Fault matrix").

:class:`SagBound` bounds the sag's multiple from above instead. The pack model's resistance
growth multiplies every resistance by one factor ``m`` and divides the capacitances by it, so
the time constants stay the cell's (:class:`planner.battery.parameters.PackParams`). With the
pack at that model from a moment ``t_on`` on, and the model's own (``m = 1``) before it, the
voltage under load of a sample is

    OCV(s) − V = m·R_s·I + Σ_b (A_b + m·B_b)

where ``A_b`` is branch ``b``'s voltage built before ``t_on`` (then decaying) and ``B_b`` what
the current since ``t_on`` builds on the model's own branch; both are run here on the measured
currents, from rest at the first sample (a branch is never below what it builds from rest).
Hence

    m ≤ (OCV(s) − V − Σ_b A_b) / (R_s·I + Σ_b B_b).

The bound holds for any ``t_on`` no earlier than the sag struck: counting part of the sag's
time as before it (in ``A`` at ``m = 1``) only makes ``A`` larger and ``B`` smaller than the
truth's by equal amounts of build-up, so the bound larger. ``t_on`` is the first sample whose
multiple on the branches so far (``B = 0``) exceeds ``1 + ONSET_RISE``: a sag makes it jump by
its series part at once, a current change does not move it (the branches follow the measured
current), and a bound taken at a later ``t_on`` is still a bound. Before any such sample the
bound takes ``t_on`` at the newest sample (everything in ``A``): the whole excess drop is put
on the series resistance.

The OCV is read at the higher of the live SOC_eff and the charge count from the flight's first
estimate on the nominal capacity: during a sag the estimator reads part of the drop as lost
charge, and a lower SOC would make the bound smaller.

Limits (also in ``docs/safety.md``): one step of the multiple per flight (a second step after
``t_on`` is bounded only once its own series part exceeds what the first left); the sensor's
noise enters one sample's bound as it is. Pure computation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from planner.battery.parameters import PackParams
from planner.safety.voltage_anchor import loaded_sample

__all__ = ["ONSET_RISE", "SagBound"]

#: The multiple on the branches so far that marks a sag's onset [1] (assumption: the sensor's
#: noise moves one sample's multiple by about 0.02 at flight currents — 5 mV per cell and 1 %
#: of the current on the default 3S pack —; a 1.2× sag moves it by about 0.12 at once).
ONSET_RISE = 0.10


@dataclass
class _Branch:
    """One RC branch of the model (resistance [Ω], time constant [s]) and its two voltages."""

    r_ohm: float
    tau_s: float
    before_v: float = 0.0  # A_b: built before the onset (at the model's resistances)
    since_v: float = 0.0  # B_b: built since the onset, on the model's own branch

    def step(self, current_a: float, dt_s: float, after_onset: bool) -> None:
        e = math.exp(-dt_s / self.tau_s) if self.tau_s > 0.0 else 0.0
        drive = self.r_ohm * current_a * (1.0 - e)
        if after_onset:
            self.before_v *= e
            self.since_v = self.since_v * e + drive
        else:
            self.before_v = self.before_v * e + drive


@dataclass
class SagBound:
    """The two RC branches of ``pack`` run on one flight's measured currents, and the
    multiple bound of the module docstring.

    Feed :meth:`add` every sample (held between samples, as the charge count); ask
    :meth:`multiple` for the bound at the newest sample."""

    pack: PackParams
    onset_t: float | None = None
    first_soc: float | None = None
    charge_as: float = 0.0
    last_t: float | None = None
    last: tuple[float, float] | None = None  # the newest loaded sample (V, A)
    _branches: list[_Branch] = field(default_factory=list)
    _held_a: float | None = None

    def add(
        self, t: float, voltage_v: float | None, current_a: float | None, soc_eff: float | None
    ) -> None:
        """One sample at ``t`` [s]: pack voltage [V] and current [A] (> 0 discharging; None
        or not finite: held from before) at the live ``soc_eff`` [1]."""
        i = current_a if current_a is not None and math.isfinite(current_a) else self._held_a
        self._held_a = i
        s = None
        if soc_eff is not None and math.isfinite(soc_eff):
            s = min(max(float(soc_eff), 0.0), 1.0)
        if s is not None and self.first_soc is None:
            self.first_soc = s
        if not self._branches and s is not None:
            self._branches = self._model_branches(s)
        if self.last_t is not None and i is not None:
            dt = max(float(t) - self.last_t, 0.0)
            self.charge_as += max(float(i), 0.0) * dt
            for b in self._branches:
                b.step(max(float(i), 0.0), dt, self.onset_t is not None)
        self.last_t = float(t)
        sample = loaded_sample(self.pack, voltage_v, current_a)
        self.last = sample
        if sample is None or s is None or self.onset_t is not None or not self._branches:
            return
        v, cur = sample
        ocv = float(self.pack.voc_v(s))
        r_s = float(self.pack.r_series_ohm(s))
        so_far = r_s * cur + sum(b.before_v for b in self._branches)
        if so_far > 0.0 and (ocv - v) / so_far > 1.0 + ONSET_RISE:
            self.onset_t = float(t)

    def multiple(self, soc_eff: float) -> float | None:
        """The largest multiple of the model's resistances the newest sample allows (module
        docstring) [1]; None without a loaded sample or before any current was counted."""
        if self.last is None or not self._branches:
            return None
        v, i = self.last
        s = min(max(float(soc_eff), 0.0), 1.0)
        if self.first_soc is not None:
            nominal_as = 3600.0 * float(self.pack.nominal_capacity_ah)
            counted = self.first_soc - self.charge_as / nominal_as
            s = max(s, min(max(counted, 0.0), 1.0))
        ocv = float(self.pack.voc_v(s))
        r_s = float(self.pack.r_series_ohm(s))
        # before an onset every branch's since_v is 0: everything built is in before_v
        built = sum(b.before_v for b in self._branches)
        since = sum(b.since_v for b in self._branches)
        m = (ocv - v - built) / (r_s * i + since)
        return m if math.isfinite(m) else None

    def branch_voltages(self, multiple: float) -> tuple[float, float] | None:
        """The two branches' voltages now at the sag multiple ``multiple`` (``A_b + m·B_b``,
        which with the bound's ``m`` explain the newest sample's whole drop) [V]; None before
        the first sample."""
        if len(self._branches) != 2:
            return None
        m = float(multiple)
        ts, tl = self._branches  # since_v is 0 before an onset
        return ts.before_v + m * ts.since_v, tl.before_v + m * tl.since_v

    def _model_branches(self, soc: float) -> list[_Branch]:
        r_ts, c_ts, r_tl, c_tl = (float(np.asarray(x).reshape(-1)[0]) for x in self.pack.rc(soc))
        return [_Branch(r_ts, r_ts * c_ts), _Branch(r_tl, r_tl * c_tl)]
