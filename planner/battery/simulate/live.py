"""One step for live use (sitl_mock, the estimator): the same update as the batch loop."""

from __future__ import annotations

import numpy as np

from planner.battery.ecm import battery_power_w, current_from_power
from planner.battery.parameters import (
    KimQiaoRateCapacity,
    PackParams,
    UsableCapacityTable,
)
from planner.battery.simulate.exact import exact_params
from planner.battery.simulate.inputs import check_pack
from planner.battery.simulate.state import BatteryState, StepResult
from planner.errors import ParameterError
from planner.types import FloatArray


def _as_vector(name: str, value: object, n: int) -> FloatArray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number or an array of numbers") from None
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ParameterError(f"{name} must be a scalar or shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} must be finite, got {a}")
    return a


def _step(
    pack: PackParams,
    state: BatteryState,
    drive: FloatArray,
    dt: FloatArray,
    *,
    by_power: bool,
    rate_capacity: bool,
    load_frequency_hz: FloatArray,
) -> StepResult:
    cell = pack.cell
    inv_q = 1.0 / pack.capacity_as
    floss: FloatArray | float = 0.0
    if cell.frequency_loss is not None:
        floss = cell.frequency_loss.loss(load_frequency_hz)
    se = state.soc - state.c_unavail_as * inv_q - floss
    voc, r0, d_ts, g_ts, d_tl, g_tl = exact_params(pack, se, dt)
    e = voc - state.v_ts_v - state.v_tl_v
    if by_power:
        i, ok = current_from_power(battery_power_w(drive, pack.converter_efficiency), e, r0)
    else:
        i, ok = drive, np.ones(state.n, dtype=bool)
    v = e - i * r0
    stop = (((v < pack.v_cutoff_v) | (se <= 0.0)) & (i >= 0.0)) | ~ok
    i = np.where(stop, 0.0, i)
    new_vts = np.where(stop, state.v_ts_v, state.v_ts_v * d_ts + i * g_ts)
    new_vtl = np.where(stop, state.v_tl_v, state.v_tl_v * d_tl + i * g_tl)
    new_soc = np.clip(state.soc - i * dt * inv_q, 0.0, 1.0)
    rc_model = cell.rate_capacity if rate_capacity else None
    if isinstance(rc_model, KimQiaoRateCapacity):
        decay, gain = rc_model.step_coefficients(dt)
        new_cu = state.c_unavail_as * decay + gain * np.maximum(i, 0.0)
    elif isinstance(rc_model, UsableCapacityTable):
        new_cu = rc_model.lost_frac(i / pack.capacity_ah) * pack.capacity_as
    else:
        new_cu = state.c_unavail_as
    new_cu = np.where(stop, state.c_unavail_as, new_cu)
    new_state = BatteryState(soc=new_soc, c_unavail_as=new_cu, v_ts_v=new_vts, v_tl_v=new_vtl)
    return StepResult(
        state=new_state,
        voltage_v=np.asarray(v),
        current_a=np.asarray(i),
        soc_eff=np.asarray(new_soc - new_cu * inv_q - floss),
        cutoff=np.asarray(stop),
    )


def _checked_step(
    pack: object,
    state: object,
    name: str,
    drive: object,
    dt_s: object,
    by_power: bool,
    rate_capacity: bool,
    load_frequency_hz: object,
) -> StepResult:
    """Input checks shared by :func:`step_power` and :func:`step_current`, then the step."""
    pack = check_pack(pack)
    if not isinstance(state, BatteryState):
        raise ParameterError(f"state must be a BatteryState, got {type(state).__name__}")
    n = state.n
    x = _as_vector(name, drive, n)
    dt = _as_vector("dt_s", dt_s, n)
    if np.any(dt <= 0.0):
        raise ParameterError(f"dt_s must be > 0, got {dt}")
    f = _as_vector("load_frequency_hz", load_frequency_hz, n)
    return _step(
        pack, state, x, dt, by_power=by_power, rate_capacity=rate_capacity, load_frequency_hz=f
    )


def step_power(
    pack: PackParams,
    state: BatteryState,
    power_w: float | FloatArray,
    dt_s: float | FloatArray,
    *,
    rate_capacity: bool = True,
    load_frequency_hz: float | FloatArray = 0.0,
) -> StepResult:
    """Advance N batteries by one step of motor-side power (variable ``dt_s`` allowed).

    Uses the exact curves (no lookup table). Where the battery is at cut-off (voltage, empty,
    or power it cannot deliver) the state is left unchanged, the current is 0 and ``cutoff`` is
    True. ``load_frequency_hz`` feeds the cell's frequency-loss table, if it has one (see
    :class:`planner.battery.frequency.LoadFrequencyEstimator` for a live estimate).

    Parameters
    ----------
    pack : the pack
    state : the state before the step
    power_w : motor-side power, scalar or (N,) [W]
    dt_s : step length, > 0, scalar or (N,) [s]
    rate_capacity : apply the cell's rate-capacity term
    load_frequency_hz : load frequency, scalar or (N,) [Hz]
    """
    return _checked_step(
        pack, state, "power_w", power_w, dt_s, True, rate_capacity, load_frequency_hz
    )


def step_current(
    pack: PackParams,
    state: BatteryState,
    current_a: float | FloatArray,
    dt_s: float | FloatArray,
    *,
    rate_capacity: bool = True,
    load_frequency_hz: float | FloatArray = 0.0,
) -> StepResult:
    """Like :func:`step_power` with the battery current given (> 0 discharges) [A]."""
    return _checked_step(
        pack, state, "current_a", current_a, dt_s, False, rate_capacity, load_frequency_hz
    )
