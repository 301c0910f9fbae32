"""The voltage under load along a route, against the cut-off (issue 13: a sag, a heavy airframe).

A SOC-based rule cannot see a cut-off coming: a pack whose series resistance has grown ×4, or
an airframe that needs 3× the modelled power, reaches the cut-off voltage with a third of its
charge left. This module runs the planner's own ECM (:func:`planner.battery.simulate_power`)
on the rest of a route with what the vehicle has shown:

* the motor power of each piece of the route times the consumption multiplier (the learned
  one, times the in-flight measured/planned ratio): the current scales with it;
* the pack's resistances (series and RC) times the resistance factor the estimator has seen
  (never below 1: a pack is not assumed better than its model);
* from the start SOC minus ``k·σ`` (the decision's: the minimum voltage "with k·σ").

and reports the minimum terminal voltage ``OCV(SOC) − I·R − V_TS − V_TL`` along it. The rule:
the route is **voltage-safe** only if the simulation reaches no cut-off and

    V_min ≥ V_cutoff + :data:`VOLTAGE_MARGIN_V`.

Steps: each piece (constant motor power) is cut into steps of at most :data:`MAX_STEP_S`
(each integrated exactly by the ECM for its own length, the current solved from the power at
the step's start) with a probe step of :data:`PROBE_STEP_S` at the end of every piece, so the
voltage at each piece's end — where a constant-power piece has its lowest voltage — is seen.

Start state: a rested pack (pre-task) or, in flight, the estimate's charge and unavailable
charge with the RC branches at their steady state for the first piece's current (their
largest value under that load; assumption: conservative, the estimator's RC states are not
reported). While a sag is being learnt, the branches the sag bound runs on the measured
currents instead (``branches_v``; :mod:`planner.safety.sag_bound`). Pure computation.

The anchor (what the vehicle's own voltage under load says) is in
:mod:`planner.safety.voltage_anchor`, the route's pieces in :mod:`planner.safety.voltage_pieces`;
both are re-exported here.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planner.battery.ecm import battery_power_w, current_from_power
from planner.battery.parameters import PackParams
from planner.battery.simulate import BatteryState, simulate_power
from planner.drone.profile import delivery_profile
from planner.errors import InfeasibleError, ParameterError
from planner.safety.voltage_anchor import (
    ANCHOR_MAX_CREDIT_PER_CELL_V,
    ANCHOR_MIN_C_RATE,
    MIN_RESISTANCE_MULTIPLE,
    LoadAnchor,
    load_anchor,
    measured_min_voltage,
)
from planner.safety.voltage_anchor import rc_resistances as _rc_resistances
from planner.safety.voltage_bound import rested_voltage_bound, rested_voltage_upper
from planner.safety.voltage_pieces import SEGMENT_WORDS, Piece, pieces_of, route_pieces

__all__ = [
    "ANCHOR_MAX_CREDIT_PER_CELL_V",
    "ANCHOR_MIN_C_RATE",
    "MAX_STEP_S",
    "MIN_RESISTANCE_MULTIPLE",
    "PROBE_STEP_S",
    "SEGMENT_WORDS",
    "VOLTAGE_MARGIN_V",
    "LoadAnchor",
    "Piece",
    "VoltageForecast",
    "described",
    "forecast_voltage",
    "load_anchor",
    "measured_min_voltage",
    "pieces_of",
    "route_pieces",
    "route_voltage",
    "scaled_pack",
]

#: Margin above the pack's cut-off the minimum voltage under load must keep [V] (assumption:
#: 0.2 V on a 3S pack, 67 mV per cell — the ECM's voltage error on its fitted range is
#: 10 mV per cell (``planner.battery.estimator.VOLTAGE_SIGMA_PER_CELL_V``), and the
#: autopilot's own battery failsafe triggers above the cell cut-off).
VOLTAGE_MARGIN_V = 0.2
#: Longest simulation step inside a constant-power piece [s] (assumption: the SOC moves by
#: less than 1 % in it at 3× the default model's power; the test against a 1 s simulation
#: allows 30 mV).
MAX_STEP_S = 10.0
#: Length of the probe step at the end of each piece [s] (the voltage at the piece's end).
PROBE_STEP_S = 1e-3


def scaled_pack(pack: PackParams, resistance_factor: float) -> PackParams:
    """``pack`` with every resistance ×``max(resistance_factor, 1)`` (on top of its own
    growth, as ``sitl_mock`` applies a sudden sag)."""
    f = max(float(resistance_factor), 1.0)
    if f == 1.0:
        return pack
    growth = (1.0 + pack.resistance_growth_frac) * f - 1.0
    return dataclasses.replace(pack, resistance_growth_frac=growth)


@dataclass(frozen=True, slots=True)
class VoltageForecast:
    """The minimum voltage under load along a route.

    Attributes
    ----------
    min_voltage_v : lowest terminal voltage while drawing power [V]
    where : the piece in which it occurs (a profile segment name)
    cutoff_v : the pack's cut-off [V]
    margin_v : the margin required above it [V]
    hit_cutoff : the simulation stopped at cut-off (or undeliverable power) before the end
    soc_end : SOC_eff at the route's end (at the stop when it hit cut-off) [1]
    multiplier, resistance_factor : the power and resistance factors used [1]
    soc_start : the SOC_eff the simulation started from [1]
    anchor_delta_v : the correction the vehicle's voltage under load gave (0: none) [V]
    bound : ``"lower"``: ``min_voltage_v`` is the closed-form lower bound of
        :mod:`planner.safety.voltage_bound` (the ECM was not run: the bound already clears
        the cut-off plus the margin) and ``soc_end`` the lowest SOC_eff it allows;
        ``"upper"``: ``min_voltage_v`` is an upper bound already below the cut-off plus the
        margin (or the cut-off, ``hit_cutoff``, when the bound shows the pack cannot carry
        the route) and ``soc_end`` the highest SOC_eff it allows; ``""``: the ECM's forecast
    """

    min_voltage_v: float
    where: str
    cutoff_v: float
    margin_v: float
    hit_cutoff: bool
    soc_end: float
    multiplier: float
    resistance_factor: float
    soc_start: float
    anchor_delta_v: float = 0.0
    bound: str = ""

    @property
    def headroom_v(self) -> float:
        """``V_min − (V_cutoff + margin)`` [V] (−inf after a cut-off)."""
        if self.hit_cutoff:
            return -math.inf
        return self.min_voltage_v - self.cutoff_v - self.margin_v

    @property
    def ok(self) -> bool:
        """No cut-off and ``V_min ≥ V_cutoff + margin``."""
        return not self.hit_cutoff and self.headroom_v >= 0.0

    def describe(self) -> str:
        """The numbers in words."""
        factors = (
            f"power ×{self.multiplier:.2f}, R ×{self.resistance_factor:.2f} nominal, "
            f"from SOC {self.soc_start:.3f}"
        )
        if self.anchor_delta_v > 0.0:
            factors = (
                f"extrapolated from the vehicle's own voltage under load, "
                f"{self.anchor_delta_v:.2f} V above anything the model gives at its current, "
                f"from SOC {self.soc_start:.3f}"
            )
        elif self.anchor_delta_v < 0.0:
            factors += (
                f"; the vehicle's voltage under load {-self.anchor_delta_v:.2f} V below the "
                "model's lowest"
            )
        where = SEGMENT_WORDS.get(self.where, self.where)
        limit = f"cut-off {self.cutoff_v:.2f} V + {self.margin_v:.2f} V margin"
        if self.hit_cutoff:
            how = " (closed-form bound)" if self.bound else ""
            return f"predicted to reach the cut-off under load{how} in {where} ({limit}; {factors})"
        if self.bound == "lower":  # printed rounded down
            low = math.floor(self.min_voltage_v * 100.0) / 100.0
            return f"≥ {low:.2f} V under load (closed-form bound) in {where}, {limit} ({factors})"
        if self.bound == "upper":  # printed rounded up
            high = math.ceil(self.min_voltage_v * 100.0) / 100.0
            return f"≤ {high:.2f} V under load (closed-form bound) in {where}, {limit} ({factors})"
        return f"predicted {self.min_voltage_v:.2f} V under load in {where}, {limit} ({factors})"


def route_voltage(
    model: object,
    task: object,
    speed_mps: float,
    soc_eff: float,
    multiplier: float,
    resistance_factor: float,
    margin_v: float = VOLTAGE_MARGIN_V,
    *,
    screen: bool = True,
    pieces: Sequence[Piece] | Callable[[], Sequence[Piece] | None] | None = None,
) -> VoltageForecast | None:
    """:func:`forecast_voltage` of a whole delivery (``task``: ``payload_kg``,
    ``distance_m``) at ``speed_mps`` on ``model`` (a :class:`planner.table.DroneModel`: its
    airframe, mission and pack) from a rested pack at ``soc_eff``; None when the model has no
    profile for it (no airframe, an infeasible speed: the table then has no GO either).
    ``screen``: try the closed-form bound first (``forecast_voltage``'s ``screen``);
    ``pieces``: the delivery's profile already cut into pieces (:func:`route_pieces`), or a
    function returning them (called only when the forecast is not remembered), else computed
    here."""
    owner = _REMEMBERED.get(id(model))
    if owner is None or owner[0] is not model:
        if len(_REMEMBERED) >= _REMEMBER_MODELS:
            _REMEMBERED.clear()
        owner = _REMEMBERED[id(model)] = (model, {})
    memo = owner[1]
    key = (float(getattr(task, "payload_kg", math.nan)),
           float(getattr(task, "distance_m", math.nan)), float(speed_mps), float(soc_eff),
           float(multiplier), float(resistance_factor), float(margin_v), bool(screen))  # fmt: skip
    if key in memo:
        return memo[key]
    found = _route_voltage(model, task, speed_mps, soc_eff, multiplier, resistance_factor,
                           margin_v, screen, pieces)  # fmt: skip
    if len(memo) >= _REMEMBER_MAX:
        memo.clear()
    memo[key] = found
    return found


#: Forecasts of whole deliveries by their exact inputs (a plan's search and a re-plan ask the
#: same rows again), per model (kept with its answers, so that a reused id cannot match; one
#: dict per model rather than the model in every entry: a tuple holding the model is an object
#: the garbage collector walks, one of floats is not).
_REMEMBERED: dict[int, tuple[object, dict[tuple[float, ...], VoltageForecast | None]]] = {}
_REMEMBER_MAX = 4096
_REMEMBER_MODELS = 4
_DESCRIBED: dict[int, tuple[VoltageForecast, str]] = {}


def described(forecast: VoltageForecast) -> str:
    """``forecast.describe()``, made once per forecast object (a remembered forecast is
    described again by every plan that asks it; the object is kept with its text so that a
    reused id cannot match)."""
    hit = _DESCRIBED.get(id(forecast))
    if hit is not None and hit[0] is forecast:
        return hit[1]
    text = forecast.describe()
    if len(_DESCRIBED) >= _REMEMBER_MAX:
        _DESCRIBED.clear()
    _DESCRIBED[id(forecast)] = (forecast, text)
    return text


def _route_voltage(
    model: object,
    task: object,
    speed_mps: float,
    soc_eff: float,
    multiplier: float,
    resistance_factor: float,
    margin_v: float,
    screen: bool,
    pieces: Sequence[Piece] | Callable[[], Sequence[Piece] | None] | None,
) -> VoltageForecast | None:
    if callable(pieces):
        pieces = pieces()
    try:
        if pieces is None:
            prof = delivery_profile(
                getattr(model, "airframe"), float(getattr(task, "payload_kg")),  # noqa: B009
                float(getattr(task, "distance_m")), float(speed_mps),  # noqa: B009
                getattr(model, "mission"),  # noqa: B009
            )  # fmt: skip
            pieces = pieces_of(prof.segments)
        pack = getattr(model, "pack")  # noqa: B009
    except (AttributeError, TypeError, ValueError, InfeasibleError):
        return None
    return forecast_voltage(
        pack, pieces, soc_eff, multiplier=multiplier,
        resistance_factor=resistance_factor, margin_v=margin_v, screen=screen,
    )  # fmt: skip


def _grid(pieces: Sequence[Piece], max_step_s: float) -> tuple[np.ndarray, np.ndarray, list[str]]:
    powers: list[float] = []
    dts: list[float] = []
    names: list[str] = []
    for p in pieces:
        n = max(1, math.ceil(p.duration_s / max_step_s - 1e-9))
        dt = p.duration_s / n
        powers += [p.power_w] * n + [p.power_w]
        dts += [dt] * n + [PROBE_STEP_S]
        names += [p.name] * (n + 1)
    return np.asarray(powers), np.asarray(dts), names


def forecast_voltage(
    pack: PackParams,
    pieces: Sequence[Piece],
    soc_eff: float,
    *,
    multiplier: float = 1.0,
    resistance_factor: float = 1.0,
    unavailable_soc: float = 0.0,
    loaded: bool = False,
    margin_v: float = VOLTAGE_MARGIN_V,
    max_step_s: float = MAX_STEP_S,
    anchor: LoadAnchor | None = None,
    screen: bool = False,
    branches_v: tuple[float, float] | None = None,
) -> VoltageForecast:
    """Simulate ``pieces`` (motor power × ``multiplier``) on ``pack`` with its resistances ×
    ``resistance_factor`` from ``soc_eff`` and report the minimum voltage (module docstring).

    Parameters
    ----------
    pack : the vehicle's pack model
    pieces : the route still to fly, in order
    soc_eff : start SOC_eff (already lowered by k·σ where the caller wants it) [1]
    multiplier : motor-power factor (learned multiplier × in-flight scale) [1]
    resistance_factor : the resistance the estimator has seen, × nominal (< 1 taken as 1) [1]
    unavailable_soc : unavailable charge at the start (estimate's ``soc − soc_eff``) [1]
    loaded : in flight: the RC branches start at their steady state for the first piece
        (False: a rested pack, RC at 0)
    margin_v : required margin above the cut-off [V]
    max_step_s : longest step inside a piece [s]
    anchor : in flight, what the vehicle's voltage under load showed (:func:`load_anchor`):
        every step's voltage is corrected by it (:class:`LoadAnchor`); None: the model alone
    branches_v : in flight, the two RC branches' voltages at the start [V] (the sag bound's,
        :meth:`planner.safety.sag_bound.SagBound.branch_voltages`) instead of their steady
        state for the first piece (``loaded`` only)
    screen : first try the closed-form bounds of :mod:`planner.safety.voltage_bound` where
        they apply (a rested pack, no unavailable charge, no anchor, a margin ≥ 0): when the
        lower bound clears the cut-off plus the margin, or the upper bound is already below
        it, the ECM is not run and the forecast says the bound (``bound``); the decision is
        the one the ECM gives (tested)
    """
    for name, v in (("soc_eff", soc_eff), ("multiplier", multiplier),
                    ("resistance_factor", resistance_factor), ("margin_v", margin_v),
                    ("unavailable_soc", unavailable_soc)):  # fmt: skip
        if not math.isfinite(float(v)):
            raise ParameterError(f"{name} must be finite, got {v!r}")
    if multiplier <= 0.0:
        raise ParameterError(f"multiplier must be > 0, got {multiplier!r}")
    rf = max(float(resistance_factor), 1.0)
    p = scaled_pack(pack, rf)
    cutoff = float(p.v_cutoff_v)
    s0 = min(max(float(soc_eff), 0.0), 1.0)
    pieces = [q for q in pieces if q.duration_s > 0.0]
    if not pieces:
        return VoltageForecast(math.inf, "nothing left", cutoff, margin_v, False, s0,
                               float(multiplier), rf, s0)  # fmt: skip
    if screen and not loaded and anchor is None and unavailable_soc <= 0.0 and margin_v >= 0.0:
        b = rested_voltage_bound(
            p, pieces, s0, float(multiplier), cutoff + float(margin_v), PROBE_STEP_S
        )
        if b is not None:
            return VoltageForecast(b.min_voltage_v, b.where, cutoff, float(margin_v), False,
                                   b.soc_low, float(multiplier), rf, s0, bound="lower")  # fmt: skip
        u = rested_voltage_upper(p, pieces, s0, float(multiplier))
        if u is not None and u.min_voltage_v < cutoff + float(margin_v):
            hit = u.min_voltage_v < cutoff  # the ECM stops there (or cannot deliver the power)
            return VoltageForecast(cutoff if hit else u.min_voltage_v,
                                   u.where, cutoff, float(margin_v), hit, u.soc_low,
                                   float(multiplier), rf, s0, bound="upper")  # fmt: skip
    power, dt, names = _grid(pieces, max_step_s)
    power = power * float(multiplier)
    unavail = min(max(float(unavailable_soc), 0.0), 1.0 - s0)
    state = _start_state(p, s0, unavail, power[0] if loaded else 0.0,
                         branches_v if loaded else None)  # fmt: skip
    if anchor is not None and anchor.delta_v > 0.0:
        # the vehicle's voltage is above anything the model gives at its current: the model's
        # drop is not this vehicle's; extrapolate from the vehicle's own sample instead
        v_m, where_m, s_end = measured_min_voltage(p, pieces, s0, anchor)
        return VoltageForecast(
            min_voltage_v=v_m if v_m >= cutoff else cutoff,
            where=where_m, cutoff_v=cutoff, margin_v=float(margin_v), hit_cutoff=v_m < cutoff,
            soc_end=s_end, multiplier=float(multiplier), resistance_factor=rf, soc_start=s0,
            anchor_delta_v=float(anchor.delta_v),
        )  # fmt: skip
    r = simulate_power(p, power[None, :], dt, state, frequency_loss=False, grid_points=None)
    drawing = r.current_a[0] > 0.0
    volts = np.where(drawing, r.voltage_v[0], np.inf)
    if anchor is not None and anchor.delta_v < 0.0:  # sags more than its model: charge it
        ratio = np.maximum(r.current_a[0] / anchor.current_a, 1.0)
        volts = np.where(drawing, volts + anchor.delta_v * ratio, np.inf)
    j = int(np.argmin(volts))
    hit = bool(r.hit_cutoff[0]) or bool(drawing.any() and volts.min() < cutoff)
    if bool(r.hit_cutoff[0]):  # the step where it stopped
        j = int(np.flatnonzero(r.current_a[0] == 0.0)[0]) if not drawing.all() else j
    v_min = float(volts.min()) if drawing.any() else math.inf
    if hit:  # it reached the cut-off (or could not deliver the power at all)
        v_min = min(v_min, cutoff)
    return VoltageForecast(
        min_voltage_v=v_min,
        where=names[min(j, len(names) - 1)],
        cutoff_v=cutoff,
        margin_v=float(margin_v),
        hit_cutoff=hit,
        soc_end=float(r.soc_eff[0, int(r.end_index[0])]),
        multiplier=float(multiplier),
        resistance_factor=rf,
        soc_start=s0,
        anchor_delta_v=0.0 if anchor is None else float(anchor.delta_v),
    )


def _start_state(
    pack: PackParams, soc_eff: float, unavail: float, motor_w: float,
    branches_v: tuple[float, float] | None = None,
) -> BatteryState:  # fmt: skip
    q = float(pack.capacity_as)
    soc = min(soc_eff + unavail, 1.0)
    if branches_v is not None:  # the RC branches given (in flight, the sag bound's)
        v_ts, v_tl = (np.array([max(float(v), 0.0)]) for v in branches_v)
        return BatteryState(np.array([soc]), np.array([unavail * q]), v_ts, v_tl)
    if motor_w <= 0.0:
        return BatteryState(np.array([soc]), np.array([unavail * q]), np.zeros(1), np.zeros(1))
    r_ts, r_tl = _rc_resistances(pack, soc_eff)
    r_s = float(pack.r_series_ohm(soc_eff))
    voc = float(pack.voc_v(soc_eff))
    p_batt = float(battery_power_w(motor_w, pack.converter_efficiency))
    # steady state: V = Voc − I·(R_s + R_TS + R_TL), P = V·I (the smaller root)
    i, _ok = current_from_power(p_batt, voc, r_s + r_ts + r_tl)
    i_a = float(i)
    return BatteryState(
        np.array([soc]), np.array([unavail * q]), np.array([i_a * r_ts]), np.array([i_a * r_tl])
    )
