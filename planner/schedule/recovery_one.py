"""The unavailable-charge split of a task at one speed, in Python floats (same numbers).

:func:`planner.schedule.recovery.unavailable_rows` computes the split of a task at a block of
speeds with some 40 numpy calls on arrays of a few elements; on this kind of machine each call
costs microseconds, far more than its arithmetic. A plan of new tasks asks about 15 splits, each
at a speed not asked before. :func:`unavailable_row_one` does the same floating-point operations
in the same order on Python floats, for one speed:

- ``+ − × ÷``, ``floor``, ``min`` and ``sqrt`` round as numpy's do, and numpy's sum and
  cumulative sum of a 7-segment row add left to right;
- the exponentials are not recomputed: every argument of the closed form's ``exp`` and
  ``expm1`` is ``log r`` times a whole number of steps, so they are read from a table of numpy's
  own ``exp(log r · k)`` and ``expm1(log r · k)``, made on a contiguous array as the block's
  are (:func:`_exp_tables`; numpy gives the same bits element by element for arrays of any
  length);
- the rotor speed's two ``**`` stay numpy calls
  (:func:`planner.drone.task_segments.task_segment_row`, remembered: the row's validity bound
  and voltage forecast read the same row).

A row with a negative segment power (a calibrated descent) is sampled step by step, as
:func:`unavailable_rows` does, by calling it. ``tests/planner/test_recovery_one.py`` compares
every field with ``==`` against :func:`unavailable_rows`. Pure computation.
"""

from __future__ import annotations

import math
import threading
from array import array

import numpy as np

from planner.battery import KimQiaoRateCapacity
from planner.drone.profile import _STEP_SLACK
from planner.drone.task_segments import remembered_segment_row
from planner.schedule.recovery import _step_coefficients, unavailable_rows
from planner.table import DroneModel

__all__ = ["unavailable_row_one"]

#: Decay rates whose tables are kept (each a pure function of ``log r``; cleared when full)
_TABLES_MAX = 4
#: Longest table: steps of one flight (2¹⁸ steps: 73 h at dt 1 s; beyond it, the block's numpy
#: path answers); a table of K steps holds 2 × 8·K bytes, so at most 16 MB in all [-]
_STEPS_MAX = 1 << 18
#: log r → (exp(log r · k) for k = −1 … K−1 (index k + 1), expm1(log r · k) for k = 0 … K−1),
#: as arrays of doubles (8 bytes an entry, no objects for the garbage collector)
_TABLES: dict[float, tuple[array[float], array[float]]] = {}
_LOCK = threading.Lock()

_Row = tuple[float, float, float, float]


def _exp_tables(log_r: float, steps: int) -> tuple[array[float], array[float]]:
    """numpy's ``exp(log_r · k)`` (k = −1 … K−1) and ``expm1(log_r · k)`` (k = 0 … K−1), K >
    ``steps`` (grown by doubling: the same bits per element at any length)."""
    hit = _TABLES.get(log_r)
    if hit is not None and len(hit[1]) > steps:
        return hit
    size = 1024
    while size <= steps:
        size *= 2
    k = np.arange(-1, size, dtype=np.float64)
    exp = array("d", np.exp(log_r * k).tobytes())  # the same bits
    expm1 = array("d", np.expm1(log_r * k[1:]).tobytes())
    hit = (exp, expm1)
    with _LOCK:
        if len(_TABLES) >= _TABLES_MAX:
            _TABLES.clear()
        _TABLES[log_r] = hit
    return hit


def unavailable_row_one(
    model: DroneModel, payload_kg: float, distance_m: float, speed_mps: float, *, relax_s: float
) -> _Row | None:
    """:func:`unavailable_rows` of one speed: the :class:`TaskSplit` fields, None where the
    profile is infeasible (payload [kg], one-way distance [m], speed [m/s], finite; ``relax_s``
    [s] as there)."""
    w, d, v = float(payload_kg), float(distance_m), float(speed_mps)
    if not (math.isfinite(w) and math.isfinite(d) and math.isfinite(v)):
        return _block(model, w, d, v, relax_s)
    if not (w >= 0 and d >= 0 and v > 0):
        return _block(model, w, d, v, relax_s)
    row = remembered_segment_row(model.airframe, w, d, v, model.mission)
    if row is None:
        return None
    durations, powers = row
    if min(powers) < 0:  # a calibrated descent can recuperate: sampled step by step
        return _block(model, w, d, v, relax_s)
    dt = model.dt_s
    total_s = durations[0]
    for x in durations[1:]:
        total_s += x
    steps = max(math.ceil(total_s / dt * (1.0 - _STEP_SLACK)), 1)
    duration = float(steps * dt)
    rc = model.pack.cell.rate_capacity
    kq = rc if model.rate_capacity and isinstance(rc, KimQiaoRateCapacity) else None
    if kq is None:
        return (0.0, duration, 0.0, 0.0)
    decay, gain = _step_coefficients(kq, dt)
    n = float(steps)
    bound = 0.0
    xs = [0.0]
    for x in durations:
        bound += x
        xs.append(min(bound / dt, n))
    log_r = math.log(decay)
    if log_r == 0.0:
        fs = xs
    else:
        if steps >= _STEPS_MAX:
            return _block(model, w, d, v, relax_s)
        exp, expm1 = _exp_tables(log_r, steps)
        scale = math.expm1(log_r)
        fs = []
        for x in xs:
            m = math.floor(x)
            whole = exp[steps - m + 1] * expm1[m] / scale
            fs.append(whole + (x - m) * exp[steps - m])
    weighted = powers[0] * (fs[1] - fs[0])
    total = powers[0] * (xs[1] - xs[0])
    for j in range(1, 7):
        weighted += powers[j] * (fs[j + 1] - fs[j])
        total += powers[j] * (xs[j + 1] - xs[j])
    if not total > 0:
        return (0.0, duration, 0.0, 0.0)
    ratio = gain / dt * weighted / total
    return (ratio / (1.0 + ratio), duration, kq.k_per_s, relax_s)


def _block(model: DroneModel, w: float, d: float, v: float, relax_s: float) -> _Row | None:
    """The block's numpy path for this speed alone (rows it handles otherwise)."""
    return unavailable_rows(model, w, d, np.array([v]), relax_s=relax_s)[0]
