"""Batch simulation of the ECM: N profiles × T steps at once, and one step for live use.

Per step of length ``dt`` (inputs constant over the step, discharge current > 0):

1. ``SOC_eff = SOC − C_unavail/Q − loss_f(f_load)`` (seed Fig. 3);
2. ``Voc, R_series`` at ``clip(SOC_eff, 0, 1)``; RC elements at ``clip(SOC_eff, rc_soc_floor, 1)``;
3. current: given, or from power with ``V·I = P_batt`` solved exactly
   (:func:`planner.battery.ecm.current_from_power`), ``P_batt = P/η`` (``P·η`` when charging);
4. ``V = Voc − I·R_series − V_TS − V_TL``; the profile stops (and is frozen: state, SOC and
   voltage held, current 0) when ``V < V_cutoff`` or ``SOC_eff ≤ 0`` while discharging, or when
   the power cannot be delivered (``P_batt > E²/4R``);
5. otherwise ``SOC −= I·dt/Q`` (clipped at 1 when charging), exact RC update, rate-capacity
   update (Kim & Qiao, or the usable-capacity table's loss at this step's current), and the
   level-change counter of the load-frequency estimate.

For speed, the SOC-dependent parameters are read from a lookup table over SOC built once per
call (``grid_points`` points, linear interpolation; the exact curves are evaluated at the grid
points). ``grid_points=None`` evaluates the exact curves at every step instead.

Two loops carry this step with the same floating-point operations in the same order (so the
same numbers to the last bit, tested): the end-state loop (:mod:`~planner.battery.simulate.grid`,
S start states × M profiles, only the end of each run kept), taken whenever no traces are
asked for, the steps are even and the cell has no load-frequency table; and the general loop
(:mod:`~planner.battery.simulate.general`: traces, uneven steps, the load-frequency history),
also the reference (``engine="general"``). With numba installed (extra ``fast``), the table
build runs the end-state loop compiled (:mod:`~planner.battery.simulate.compiled`).

Modules: :mod:`~planner.battery.simulate.batch` (:func:`simulate_power`,
:func:`simulate_current`: input checks and the choice of loop),
:mod:`~planner.battery.simulate.live` (:func:`step_power`, :func:`step_current`),
:mod:`~planner.battery.simulate.state` (:class:`BatteryState`, :class:`SimResult`,
:class:`StepResult`),
:mod:`~planner.battery.simulate.exact` (the parameter lookup table and the exact per-step
evaluation), :mod:`~planner.battery.simulate.inputs` (input checks). Every public name is
re-exported here.
"""

from __future__ import annotations

from planner.battery.simulate.batch import (
    simulate_current,
    simulate_power,
)
from planner.battery.simulate.exact import (
    parameter_table,
)
from planner.battery.simulate.live import (
    step_current,
    step_power,
)
from planner.battery.simulate.state import (
    DEFAULT_GRID_POINTS,
    BatteryState,
    SimResult,
    StepResult,
)

__all__ = [
    "DEFAULT_GRID_POINTS",
    "BatteryState",
    "SimResult",
    "StepResult",
    "parameter_table",
    "simulate_current",
    "simulate_power",
    "step_current",
    "step_power",
]
