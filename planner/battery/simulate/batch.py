"""The batch simulation's entry points: N profiles × T steps at once (see
:mod:`planner.battery.simulate`); they check the inputs and pick the loop."""

from __future__ import annotations

from typing import Literal

import numpy as np

from planner.battery.parameters import PackParams
from planner.battery.simulate.general import run_general
from planner.battery.simulate.grid import run_ends
from planner.battery.simulate.inputs import (
    as_profiles,
    check_dt,
    check_lengths,
    check_pack,
    initial_state,
)
from planner.battery.simulate.state import DEFAULT_GRID_POINTS, BatteryState, SimResult
from planner.errors import ParameterError
from planner.types import FloatArray, IntArray

Engine = Literal["auto", "general"]


def _simulate(
    pack: PackParams,
    name: str,
    values: object,
    dt_s: object,
    initial: object,
    *,
    by_power: bool,
    rate_capacity: bool,
    frequency_loss: bool,
    lengths: object,
    traces: bool,
    grid_points: int | None,
    engine: Engine,
) -> SimResult:
    """Checks the inputs, then runs the end-state loop (:mod:`~.grid`) where it applies (no
    traces, even steps, no load-frequency table) or the general loop; both give the same
    numbers to the last bit (tested)."""
    pack = check_pack(pack)
    if engine not in ("auto", "general"):
        raise ParameterError(f"engine must be 'auto' or 'general', got {engine!r}")
    drive = as_profiles(name, values)
    n, t = drive.shape
    dts = check_dt(dt_s, t)
    state0 = initial_state(initial, n)
    own = check_lengths(lengths, n, t)
    if grid_points is not None and grid_points < 3:
        raise ParameterError(f"grid_points must be ≥ 3 or None, got {grid_points}")
    ftable = pack.cell.frequency_loss if frequency_loss else None
    if engine == "auto" and not traces and ftable is None and bool(np.all(dts == dts[0])):
        return _ends_result(
            pack, drive, float(dts[0]), state0, own, by_power, rate_capacity, grid_points
        )
    return run_general(
        pack,
        drive,
        dts,
        state0,
        by_power=by_power,
        rate_capacity=rate_capacity,
        frequency_loss=frequency_loss,
        lengths=own,
        traces=traces,
        grid_points=grid_points,
    )


def _ends_result(
    pack: PackParams,
    drive: FloatArray,
    dt: float,
    state0: BatteryState,
    lengths: IntArray,
    by_power: bool,
    rate_capacity: bool,
    grid_points: int | None,
) -> SimResult:
    """:func:`~.grid.run_ends` with S = 1, as the general loop's ``traces=False`` result."""
    s0 = (state0.soc, state0.c_unavail_as, state0.v_ts_v, state0.v_tl_v)
    r = run_ends(
        pack,
        drive,
        dt,
        tuple(a[np.newaxis, :] for a in s0),  # type: ignore[arg-type]
        lengths,
        by_power=by_power,
        rate_capacity=rate_capacity,
        grid_points=grid_points,
    )
    se0, se_end = r.soc_eff0[0], r.soc_eff[0]
    return SimResult(
        time_s=np.array([0.0, drive.shape[1] * dt]),
        soc=np.stack([state0.soc, r.soc[0]], axis=1),
        soc_eff=np.stack([se0, se_end], axis=1),
        voltage_v=r.voltage_v[0][:, np.newaxis],
        current_a=r.current_a[0][:, np.newaxis],
        hit_cutoff=r.hit_cutoff[0],
        cutoff_time_s=r.cutoff_time_s[0],
        undeliverable=r.undeliverable[0],
        final_state=BatteryState(
            soc=r.soc[0], c_unavail_as=r.c_unavail_as[0], v_ts_v=r.v_ts_v[0], v_tl_v=r.v_tl_v[0]
        ),
        delta_soc=se0 - se_end,
        end_index=np.ones(drive.shape[0], dtype=np.int64),
        load_frequency_hz=None,
    )


def simulate_power(
    pack: PackParams,
    power_w: FloatArray | object,
    dt_s: float | FloatArray,
    initial: float | FloatArray | BatteryState = 1.0,
    *,
    rate_capacity: bool = True,
    frequency_loss: bool = True,
    lengths: IntArray | object | None = None,
    traces: bool = True,
    grid_points: int | None = DEFAULT_GRID_POINTS,
    engine: Engine = "auto",
) -> SimResult:
    """Simulate N motor-side power profiles at once.

    Parameters
    ----------
    pack : the battery pack
    power_w : motor-side power, shape (T,) or (N, T); > 0 discharges, < 0 regenerates [W]
    dt_s : step length [s]: a number, or one length per step, shape (T,) (uneven steps, e.g.
        a flight log: each step is integrated exactly with its own length; no resampling)
    initial : SOC (scalar or (N,)) of a rested battery, or a :class:`BatteryState` [-]
    rate_capacity : apply the cell's rate-capacity term (if it has one)
    frequency_loss : apply the cell's load-frequency table (if it has one)
    lengths : (N,) own length of each profile in steps (≤ T); steps after it are not
        simulated (the state is frozen there), so zero padding costs no ΔSOC and
        ``delta_soc`` / ``final_state`` / ``soc_eff[i, end_index[i]]`` are at each profile's
        own end. Default: all T.
    traces : keep the full (N, T+1) traces (False: only initial and final columns)
    grid_points : SOC grid of the parameter lookup table; None evaluates the exact curves
    engine : "auto" takes the end-state loop when it applies (``traces=False``, even steps,
        no load-frequency table), "general" always the general loop (the reference; same
        numbers to the last bit)

    Returns
    -------
    SimResult

    Raises
    ------
    ParameterError
        Naming the argument: non-finite power, bad shapes, dt_s ≤ 0, SOC outside [0, 1].

    Examples
    --------
    >>> from planner.battery.presets import get_pack
    >>> r = simulate_power(get_pack("chen2006_cell"), [1.0] * 3600, 1.0, 0.99,
    ...                    rate_capacity=False, frequency_loss=False)
    >>> round(float(r.soc[0, -1]), 4)
    0.6911
    """
    return _simulate(
        pack,
        "power_w",
        power_w,
        dt_s,
        initial,
        by_power=True,
        rate_capacity=rate_capacity,
        frequency_loss=frequency_loss,
        lengths=lengths,
        traces=traces,
        grid_points=grid_points,
        engine=engine,
    )


def simulate_current(
    pack: PackParams,
    current_a: FloatArray | object,
    dt_s: float | FloatArray,
    initial: float | FloatArray | BatteryState = 1.0,
    *,
    rate_capacity: bool = True,
    frequency_loss: bool = True,
    lengths: IntArray | object | None = None,
    traces: bool = True,
    grid_points: int | None = DEFAULT_GRID_POINTS,
    engine: Engine = "auto",
) -> SimResult:
    """Simulate N battery current profiles at once (> 0 discharges) [A].

    Same as :func:`simulate_power` except that the current is given; the stop conditions are
    the cut-off voltage and an empty battery (``SOC_eff ≤ 0``) while discharging.
    """
    return _simulate(
        pack,
        "current_a",
        current_a,
        dt_s,
        initial,
        by_power=False,
        rate_capacity=rate_capacity,
        frequency_loss=frequency_loss,
        lengths=lengths,
        traces=traces,
        grid_points=grid_points,
        engine=engine,
    )
