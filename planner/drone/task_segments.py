"""The seven segments of one task at many cruise speeds, for less than :func:`segment_table`.

The planner asks one task's delivery profile at a block of nearby cruise speeds (the charge
a task leaves unavailable, :mod:`planner.schedule.recovery`). Of the seven segments only the
two cruises depend on the speed and the distance; the take-offs, landings and dwell depend on
the payload alone. :func:`task_segments` takes those five columns from a one-row
:func:`segment_table` of the payload, kept per airframe and mission, and computes the two
cruise columns as :func:`segment_table` does (the same numpy operations on arrays, element by
element), so its durations, powers and feasibility are :func:`segment_table`'s to the last bit
(``tests/planner/drone/test_task_segments.py``). Pure computation.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from planner.drone.airframe import Airframe
from planner.drone.delivery import DeliveryMission
from planner.drone.power import _omega_h, _poly
from planner.drone.profile import segment_table
from planner.types import BoolArray, FloatArray

__all__ = ["task_segments"]

#: Payloads whose fixed columns are kept (≈ 0.2 kB each; cleared when full), each entry with
#: its airframe and mission objects (an ``id`` reused by another object never matches).
_FIXED_MAX = 1024
_CRUISE = (1, 5)  # cruise out (loaded), cruise back (empty)
_Fixed = tuple[Airframe, DeliveryMission, FloatArray, FloatArray, bool]
_FIXED: dict[tuple[int, int, float], _Fixed] = {}
_LOCK = threading.Lock()


def _fixed(af: Airframe, mission: DeliveryMission, w: float) -> _Fixed:
    """The payload's row of :func:`segment_table` (durations, powers, all five non-cruise
    segments within ω_max), computed at zero distance (the cruise columns are not used)."""
    key = (id(af), id(mission), w)
    hit = _FIXED.get(key)
    if hit is not None and hit[0] is af and hit[1] is mission:
        return hit
    durations, powers, _, feasible = segment_table(
        af, np.array([w]), np.array([0.0]), np.array([1.0]), mission
    )
    hit = (af, mission, durations[0].copy(), powers[0].copy(), bool(feasible[0]))
    with _LOCK:
        if len(_FIXED) >= _FIXED_MAX:
            _FIXED.clear()
        _FIXED[key] = hit
    return hit


def task_segments(
    af: Airframe,
    payload_kg: float,
    distance_m: float,
    speeds_mps: FloatArray,
    mission: DeliveryMission,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """:func:`segment_table`'s ``(durations_s, powers_w, feasible)`` of one task (payload
    [kg], one-way distance [m]) at the cruise speeds ``speeds_mps`` [m/s], shapes (N, 7),
    (N, 7), (N,). Invalid input raises :func:`segment_table`'s ``ParameterError``."""
    speed = np.asarray(speeds_mps, dtype=np.float64).ravel()
    w, d = float(payload_kg), float(distance_m)
    valid = math.isfinite(w) and math.isfinite(d) and w >= 0 and d >= 0
    if not (valid and bool(np.isfinite(speed).all()) and bool((speed > 0).all())):
        durations, powers, _, feasible = segment_table(af, w, d, speed, mission)  # raises
        return durations, powers, feasible
    _, _, d_row, p_row, fixed_ok = _fixed(af, mission, w)
    n = speed.shape[0]
    t_h = np.full(n, d) / speed
    om = np.empty((n, 2))
    om[:, 0] = _omega_h(af, np.full(n, w), speed)
    om[:, 1] = _omega_h(af, np.zeros(n), speed)
    cruise = af.n_rotors * _poly(af, om)
    over = (om > af.omega_max_rad_s) & (t_h > 0)[:, None]
    durations = np.empty((n, 7))
    durations[:] = d_row
    powers = np.empty((n, 7))
    powers[:] = p_row
    for k, col in enumerate(_CRUISE):
        durations[:, col] = t_h
        powers[:, col] = np.where(over[:, k], np.nan, cruise[:, k])
    ok: BoolArray = np.asarray(~over.any(axis=1) if fixed_ok else np.zeros(n, dtype=bool))
    return durations, powers, ok
