"""A battery unlike its model, and incidents in flight (issue 13, item 4).

**Battery anomaly.** The estimator (:mod:`planner.battery.estimator`, the executor's variant)
tracks a factor ``g`` on the pack's resistances and the capacity as extra states of its EKF
(a joint EKF). :func:`battery_anomaly` turns them into a finding when they leave the model by
more than a threshold *and* by more than ``n_sigma`` of their own uncertainty: "battery behaves
unlike its model: R 4.0× nominal". The executor makes that a NO-GO until the operator
acknowledges it; :func:`latch_anomaly` decides which finding is latched and named when several
are seen (the cause, :data:`CAUSE_ORDER`: a raised R before a low capacity).

**Incident.** :class:`IncidentDetector` reads telemetry in flight and reports, once:

* ``cutoff`` — the pack voltage at or below the cut-off while armed;
* ``disarmed_in_air`` — disarmed more than ``in_air_m`` above home (the motors stopped);
* ``collapse`` — the altitude falling faster than ``collapse_rate_mps`` while armed and not in
  a commanded descent, with the voltage within ``low_voltage_frac`` of the cut-off;
* ``link_lost_low`` — no telemetry for ``link_timeout_s`` after the last sample showed the
  voltage within ``low_voltage_frac`` of the cut-off.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "BatteryAnomaly",
    "Incident",
    "IncidentDetector",
    "battery_anomaly",
    "capacity_from_flight",
    "latch_anomaly",
    "resistance_from_step",
]

#: Resistance factor beyond which the battery is "unlike its model" [1] (assumption: ageing
#: to end of life roughly doubles the resistance; 1.5× is well past normal spread).
R_FACTOR_LIMIT = 1.5
#: Capacity fraction below which the battery is "unlike its model" [1] (assumption: 85 %).
CAPACITY_FRAC_LIMIT = 0.85
#: Required distance from nominal in the estimate's own σ [1] (assumption: 3σ).
N_SIGMA = 3.0
#: An acknowledged anomaly is raised again only if the factor moves this much further
#: (relative; assumption: 25 %).
REARM_FRAC = 0.25
#: Which finding names the cause when several are seen, first first. A raised resistance also
#: makes the discharge look larger: the part of the sag the estimator has not yet put on R
#: reads as charge drawn, so the capacity from the rested drop and the estimator's capacity
#: state fall with it (the fault matrix: after a 2× sag the capacity read 0.2–0.8× nominal
#: with R at 1.5–2.0×). A capacity fade leaves the resistance at nominal (0.91–0.99× after a
#: 50 % fade). So R, when seen, is the cause; a low capacity beside it is reported with it.
CAUSE_ORDER = ("resistance", "capacity")


@dataclass(frozen=True, slots=True)
class BatteryAnomaly:
    """A battery that behaves unlike its model.

    Attributes
    ----------
    kind : ``"resistance"`` or ``"capacity"``
    factor : estimated / nominal [1]
    sigma : σ of the factor [1]
    message : in words
    """

    kind: str
    factor: float
    sigma: float
    message: str


def battery_anomaly(
    resistance_factor: float,
    resistance_sigma: float,
    capacity_ah: float,
    capacity_sigma_ah: float,
    nominal_capacity_ah: float,
    *,
    r_factor_limit: float = R_FACTOR_LIMIT,
    capacity_frac_limit: float = CAPACITY_FRAC_LIMIT,
    n_sigma: float = N_SIGMA,
) -> list[BatteryAnomaly]:
    """Findings from the estimator's resistance factor and capacity (empty: as modelled)."""
    out: list[BatteryAnomaly] = []
    g, sg = float(resistance_factor), float(resistance_sigma)
    if math.isfinite(g) and g > r_factor_limit and (g - 1.0) > n_sigma * sg:
        out.append(
            BatteryAnomaly(
                "resistance",
                g,
                sg,
                f"battery behaves unlike its model: R {g:.1f}× nominal (± {sg:.2f})",
            )
        )
    q, sq, q0 = float(capacity_ah), float(capacity_sigma_ah), float(nominal_capacity_ah)
    if math.isfinite(q) and q0 > 0.0:
        f, sf = q / q0, sq / q0
        if f < capacity_frac_limit and (1.0 - f) > n_sigma * sf:
            out.append(
                BatteryAnomaly(
                    "capacity",
                    f,
                    sf,
                    f"battery behaves unlike its model: capacity {f:.2f}× nominal "
                    f"({q:.2f} of {q0:.2f} A·h, ± {sq:.2f})",
                )
            )
    return out


def _rank(kind: Any) -> int:
    return CAUSE_ORDER.index(kind) if kind in CAUSE_ORDER else len(CAUSE_ORDER)


def latch_anomaly(
    latched: Mapping[str, Any] | None,
    found: Sequence[BatteryAnomaly],
    *,
    rearm_frac: float = REARM_FRAC,
) -> dict[str, Any] | None:
    """The anomaly document to latch after a check, or None to keep what is latched.

    ``found``: this check's findings (the first of each kind counts: the caller puts the
    flight's own capacity before the estimator's). The cause is the finding of the highest
    :data:`CAUSE_ORDER` rank; the others of this check go into ``also`` and the message.

    * Nothing latched → latch the cause.
    * Latched and not acknowledged → kept, unless this check names a cause ranked above it
      (a capacity latched first, then R seen: the latch names R).
    * Latched and acknowledged → latch the cause again unless it is the acknowledged kind and
      its factor is within ``rearm_frac`` of the acknowledged factor (then a capacity seen
      beside that R is the R's, not a new finding).

    Returns ``{"kind", "factor", "sigma", "message", "acknowledged": False, "also": [{"kind",
    "factor", "sigma"}]}``.
    """
    if not found:
        return None
    ordered = sorted(found, key=lambda a: _rank(a.kind))
    cause = ordered[0]
    also: list[BatteryAnomaly] = []
    for a in ordered[1:]:
        if a.kind != cause.kind and all(b.kind != a.kind for b in also):
            also.append(a)
    if latched:
        kind = latched.get("kind")
        if not latched.get("acknowledged"):
            if _rank(cause.kind) >= _rank(kind):
                return None
        elif kind == cause.kind:
            ref = float(latched.get("acknowledged_factor") or latched.get("factor") or cause.factor)
            if abs(cause.factor - ref) <= rearm_frac * ref:
                return None
    message = cause.message
    if also:
        message += "; " + ", ".join(_also_text(a) for a in also)
    return {
        "kind": cause.kind,
        "factor": cause.factor,
        "sigma": cause.sigma,
        "message": message,
        "acknowledged": False,
        "also": [{"kind": a.kind, "factor": a.factor, "sigma": a.sigma} for a in also],
    }


def _also_text(a: BatteryAnomaly) -> str:
    if a.kind == "capacity":
        return (
            f"the capacity also reads {a.factor:.2f}× nominal (a sag not yet put on R reads "
            "as charge drawn)"
        )
    return f"{a.kind} also {a.factor:.2f}× nominal"


#: A current change between two samples of at least this many C is a step that shows the
#: resistance [1/h] (assumption: 1 C, 5.5 A on the default pack; two samples' voltage noise is
#: then ≤ 1/4 of the step's drop at nominal R). A landing from a descent is 2–3 C.
STEP_MIN_C_RATE = 1.0
#: Longest sample interval for such a step [s] (assumption: the RC polarisation that builds in
#: it stays small beside the series resistance: 0.4 mΩ of 24 in 1 s on the default pack).
STEP_MAX_DT_S = 2.5


def resistance_from_step(
    dv_v: Any,
    di_a: Any,
    dt_s: Any,
    r_series_ohm: Any,
    rc: Any,
    voltage_sigma_v: float,
) -> tuple[Any, Any]:
    """The resistance factor a current step shows, and its σ [1] (NaN where no step).

    Between two samples ``ΔI`` apart (``|ΔI| ≥ STEP_MIN_C_RATE``·C is checked by the caller),
    the voltage changes by ``ΔV = −ΔI·R_step`` with, for the step held over the interval
    ``dt``, ``R_step = g·(R0 + Σ r_k·(1 − e^(−dt/τ_k)))`` (the OCV moves by a negligible
    ``ΔI·dt/Q`` in a second). So ``g = −ΔV / (ΔI·R_model)``: the sag read straight off the
    voltage, apart from the estimator's joint states (which can read a sag as lost SOC). σ:
    the two samples' voltage noise, ``√2·σ_V/|ΔI|``, and half the RC part (the step may fall
    anywhere in the interval), over ``R_model``. Floats or numpy arrays.

    Parameters
    ----------
    dv_v, di_a : voltage and current change from the previous sample [V], [A]
    dt_s : interval [s]
    r_series_ohm : the model's series resistance at the SOC [Ω]
    rc : the model's ``(R_TS, C_TS, R_TL, C_TL)`` at the SOC [Ω, F, Ω, F]
    voltage_sigma_v : σ of one voltage sample [V]
    """
    dv, di, dt = (np.asarray(x, dtype=float) for x in (dv_v, di_a, dt_s))
    r_ts, c_ts, r_tl, c_tl = (np.asarray(x, dtype=float) for x in rc)
    rc_part = r_ts * (1.0 - np.exp(-dt / (r_ts * c_ts))) + r_tl * (
        1.0 - np.exp(-dt / (r_tl * c_tl))
    )
    r_model = np.asarray(r_series_ohm, dtype=float) + rc_part
    with np.errstate(divide="ignore", invalid="ignore"):
        ok = (np.abs(di) > 0.0) & (r_model > 0.0)
        g = np.where(ok, -dv / np.where(ok, di, 1.0) / np.where(ok, r_model, 1.0), np.nan)
        sg = np.where(
            ok,
            np.hypot(
                math.sqrt(2.0) * voltage_sigma_v / np.abs(np.where(ok, di, 1.0)), 0.5 * rc_part
            )
            / np.where(ok, r_model, 1.0),
            np.nan,
        )
    if g.ndim == 0:
        return float(g), float(sg)
    return g, sg


def capacity_from_flight(
    charge_ah: float, measured_delta_soc: float, measured_sigma: float
) -> tuple[float, float]:
    """The capacity one flight shows: charge drawn over the rested ΔSOC it caused, and its σ
    (from the ΔSOC's) [A·h]. A fade the coulomb count cannot see shows here after one flight
    (the EKF's capacity state needs many)."""
    d = max(float(measured_delta_soc), 1e-3)
    q = float(charge_ah) / d
    return q, q * float(measured_sigma) / d


@dataclass(frozen=True, slots=True)
class Incident:
    """Something that ended a flight.

    Attributes
    ----------
    kind : ``"cutoff"``, ``"collapse"`` or ``"link_lost_low"``
    time_s : when (the detector's clock) [s]
    message : in words, with the numbers
    """

    kind: str
    time_s: float
    message: str


class IncidentDetector:
    """In-flight incident detection (module docstring). Pure: feed it samples.

    Parameters
    ----------
    v_cutoff_v : pack cut-off [V]
    low_voltage_frac : "near cut-off" means ``V ≤ (1 + frac)·V_cut`` [1] (assumption: 5 %)
    collapse_rate_mps : descent rate that is a fall, not a landing [m/s] (assumption: 2×
        the 3 m/s commanded vertical speed of the seed's mission, i.e. 6 m/s)
    link_timeout_s : telemetry silence that counts as a lost link [s]
    in_air_m : above this height a disarm is an incident, not a landing [m] (assumption)
    """

    def __init__(
        self,
        v_cutoff_v: float,
        *,
        low_voltage_frac: float = 0.05,
        collapse_rate_mps: float = 6.0,
        link_timeout_s: float = 5.0,
        in_air_m: float = 3.0,
    ) -> None:
        self.v_cutoff_v = float(v_cutoff_v)
        self.low_voltage_frac = float(low_voltage_frac)
        self.collapse_rate_mps = float(collapse_rate_mps)
        self.link_timeout_s = float(link_timeout_s)
        self._last_t: float | None = None
        self._last_alt: float | None = None
        self._last_v: float | None = None
        self._last_armed = False
        self.in_air_m = float(in_air_m)
        self.incident: Incident | None = None

    def _low(self, v: float | None) -> bool:
        return v is not None and v <= (1.0 + self.low_voltage_frac) * self.v_cutoff_v

    def sample(
        self,
        time_s: float,
        *,
        armed: bool,
        voltage_v: float | None,
        altitude_m: float | None,
        descending_commanded: bool = False,
    ) -> Incident | None:
        """One telemetry sample; returns the incident when this sample reveals it."""
        if self.incident is not None:
            return None
        found: Incident | None = None
        if armed and voltage_v is not None and voltage_v <= self.v_cutoff_v:
            where = "" if altitude_m is None else f" at {altitude_m:.1f} m"
            found = Incident(
                "cutoff",
                time_s,
                f"battery at cut-off in flight: {voltage_v:.2f} V ≤ {self.v_cutoff_v:.2f} V{where}",
            )
        elif (
            not armed and self._last_armed and altitude_m is not None and altitude_m > self.in_air_m
        ):
            found = Incident(
                "disarmed_in_air",
                time_s,
                f"vehicle disarmed at {altitude_m:.1f} m above home"
                + (f" with the battery at {voltage_v:.2f} V" if voltage_v is not None else ""),
            )
        elif (
            armed
            and not descending_commanded
            and altitude_m is not None
            and self._last_alt is not None
            and self._last_t is not None
            and time_s > self._last_t
        ):
            rate = (self._last_alt - altitude_m) / (time_s - self._last_t)
            if rate > self.collapse_rate_mps and (self._low(voltage_v) or self._low(self._last_v)):
                found = Incident(
                    "collapse",
                    time_s,
                    f"vehicle falling at {rate:.1f} m/s while armed at {altitude_m:.1f} m with "
                    f"the battery near cut-off ({voltage_v} V)",
                )
        if found is None:
            self._last_t, self._last_alt = time_s, altitude_m
            self._last_armed = armed
            if voltage_v is not None:
                self._last_v = voltage_v
            return None
        self.incident = found
        return found

    def silence(self, time_s: float) -> Incident | None:
        """Call when no sample arrived; reports a lost link if the battery was low."""
        if self.incident is not None or self._last_t is None:
            return None
        gap = time_s - self._last_t
        if gap >= self.link_timeout_s and self._low(self._last_v):
            self.incident = Incident(
                "link_lost_low",
                time_s,
                f"telemetry lost for {gap:.1f} s with the battery near cut-off "
                f"({self._last_v:.2f} V, cut-off {self.v_cutoff_v:.2f} V)",
            )
            return self.incident
        return None
