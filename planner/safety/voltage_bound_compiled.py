"""The rested voltage bound on SOC tables in one compiled call (the ``fast`` extra: numba).

A re-plan computes the bound of :func:`planner.safety.voltage_bound_tables.bound_on_tables`
for each of its new rows: a walk along the route's pieces with four table look-ups and a
quadratic per piece, about 100 µs of Python steps. :func:`bound` runs the same walk as one
numba kernel (:mod:`planner.safety._bound_kernels`: the same IEEE operations in the same
order, no ``fastmath``), so the bound is the same number to the last bit
(``tests/planner/safety/test_voltage_bound_compiled.py`` compares both with ``==``). Without
numba, with ``SOCPLAN_NO_NUMBA=1``, or for a rate-capacity model the kernel does not know,
:func:`bound` says so and the Python walk runs. Pure computation.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from types import ModuleType
from typing import Any, cast

import numpy as np

from planner.battery.parameters import (
    KimQiaoRateCapacity,
    PackParams,
    SocTable,
    UsableCapacityTable,
)
from planner.battery.parameters.cell import RESISTANCE_FLOOR_OHM
from planner.safety.voltage_ranges import BOUND_SLACK_V, Piece, VoltageBound
from planner.schedule.numba_once import compiled_once

__all__ = ["NOT_COMPILED", "bound", "kernels"]

#: :func:`bound`'s answer when the compiled walk cannot run (the Python walk must).
NOT_COMPILED: Any = object()


def _build() -> ModuleType:
    from planner.safety import _bound_kernels as kern

    x = np.array([0.0, 1.0])
    y = np.array([1.0, 2.0])
    kern.walk(np.array([1.0]), np.array([1.0]), 0.5, 0.5, 1.0, 0.1, 1e-3, 10.0, 1.0, 0.0, 1e-6,
              1.0, 1.0, 1e-6, x, y, x, y, x, y, x, y, 2, 0.5, 1.0, x, y, 1.0, 3600.0)  # fmt: skip
    return kern


_load = compiled_once("planner.safety.voltage_bound_compiled", _build)


def kernels() -> ModuleType | None:
    """The compiled walk's module, or None (numba missing or disabled)."""
    return _load()


_EMPTY = np.zeros(1)
#: Per cell (kept beside its arrays, so that a reused id cannot match): its four tables as
#: arrays and its unavailable-charge model as the kernel's arguments (None: not compiled).
_CELLS: dict[int, tuple[object, tuple[Any, ...] | None]] = {}
_CELLS_MAX = 16
_LOCK = threading.Lock()


def _cell_args(pack: PackParams) -> tuple[Any, ...] | None:
    cell = pack.cell
    with _LOCK:
        hit = _CELLS.get(id(cell))
    if hit is not None and hit[0] is cell:
        return hit[1]
    tables: list[np.ndarray] = []
    for curve in (cell.voc_v, cell.r_series_ohm, cell.r_ts_ohm, cell.r_tl_ohm):
        t = cast(SocTable, curve)  # the caller checked
        tables += [np.array(t.soc, dtype=np.float64), np.array(t.values, dtype=np.float64)]
    rc = cell.rate_capacity
    args: tuple[Any, ...] | None
    if rc is None:
        args = (*tables, 0, 0.0, 0.0, _EMPTY, _EMPTY)
    elif isinstance(rc, KimQiaoRateCapacity):
        args = (*tables, 1, float(rc.c), float(rc.k_per_s), _EMPTY, _EMPTY)
    elif isinstance(rc, UsableCapacityTable):
        cx = np.array(rc.c_rate, dtype=np.float64)
        cy = np.array(rc.usable_frac, dtype=np.float64)
        args = (*tables, 2, 0.0, 0.0, cx, cy)
    else:
        args = None
    with _LOCK:
        if len(_CELLS) >= _CELLS_MAX:
            _CELLS.clear()
        _CELLS[id(cell)] = (cell, args)
    return args


def bound(
    pack: PackParams,
    pieces: Sequence[Piece],
    s0: float,
    b: float,
    multiplier: float,
    target_v: float,
    probe_s: float,
) -> VoltageBound | Any | None:
    """``bound_on_tables(pack, pieces, s0, multiplier, target_v, probe_s)`` (its cell's curves
    all SOC tables; ``b``: ``s0`` clamped to the RC floor) from the compiled walk, or
    :data:`NOT_COMPILED`."""
    kern = kernels()
    if kern is None:
        return NOT_COMPILED
    cell_args = _cell_args(pack)
    if cell_args is None:
        return NOT_COMPILED
    power = np.array([float(p.power_w) for p in pieces], dtype=np.float64)
    duration = np.array([float(p.duration_s) for p in pieces], dtype=np.float64)
    r_scale = pack.n_series / pack.n_parallel * (1.0 + pack.resistance_growth_frac)
    ok, v_low, where, s_lo = kern.walk(
        power, duration, float(s0), float(b), float(multiplier), float(target_v),
        float(probe_s), float(pack.capacity_as), float(r_scale), float(pack.cell.rc_soc_floor),
        RESISTANCE_FLOOR_OHM, 1.0 / float(pack.converter_efficiency), float(pack.n_series),
        BOUND_SLACK_V, *cell_args, float(pack.capacity_ah), float(pack.capacity_as),
    )  # fmt: skip
    if not ok:
        return None
    return VoltageBound(float(v_low), str(pieces[int(where)].name), float(s_lo))
