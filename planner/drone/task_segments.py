"""The seven segments of one task at many cruise speeds, for less than :func:`segment_table`.

The planner asks one task's delivery profile at a block of nearby cruise speeds (the charge
a task leaves unavailable, :mod:`planner.schedule.recovery`). Of the seven segments only the
two cruises depend on the speed and the distance; the take-offs, landings and dwell depend on
the payload alone. :func:`task_segments` takes those five columns from a one-row
:func:`segment_table` of the payload, kept per airframe and mission, and computes the two
cruise columns as :func:`segment_table` does (the same numpy operations on arrays, element by
element), so its durations, powers and feasibility are :func:`segment_table`'s to the last bit
(``tests/planner/drone/test_task_segments.py``). :func:`task_segment_row` is the same row at
one speed in Python floats: only the two ``**`` of the rotor speed stay numpy calls (numpy's
``pow`` differs from ``math.pow`` in the last bit for some arguments; on an array of any length
it gives the same bits element by element). Pure computation.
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

__all__ = ["remembered_segment_row", "task_segment_row", "task_segments"]

#: Payloads whose fixed columns are kept (≈ 0.2 kB each; cleared when full), each entry with
#: its airframe and mission objects (an ``id`` reused by another object never matches).
_FIXED_MAX = 1024
_CRUISE = (1, 5)  # cruise out (loaded), cruise back (empty)
_Fixed = tuple[Airframe, DeliveryMission, FloatArray, FloatArray, bool, list[float], list[float]]
_FIXED: dict[tuple[int, int, float], _Fixed] = {}
_LOCK = threading.Lock()
#: Rows of :func:`remembered_segment_row` (≈ 0.3 kB each; cleared when full), per airframe
#: and mission (kept with their objects, so that a reused ``id`` cannot match), as tuples of
#: floats, which the garbage collector stops tracking: a plan's new row is asked by its
#: unavailable-charge split and then by its validity bound and voltage forecast.
_ROWS_MAX = 4096
_Row = tuple[tuple[float, ...], tuple[float, ...]] | None
_ROWS: dict[
    tuple[int, int],
    tuple[Airframe, DeliveryMission, dict[tuple[float, float, float], _Row]],
] = {}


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
    d_row, p_row = durations[0].copy(), powers[0].copy()
    hit = (af, mission, d_row, p_row, bool(feasible[0]), d_row.tolist(), p_row.tolist())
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
    _, _, d_row, p_row, fixed_ok, _, _ = _fixed(af, mission, w)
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


def task_segment_row(
    af: Airframe, payload_kg: float, distance_m: float, speed_mps: float, mission: DeliveryMission
) -> tuple[list[float], list[float]] | None:
    """:func:`task_segments` at one speed: the row's ``(durations_s, powers_w)`` as lists of
    7 floats, None when the task is infeasible at that speed (payload [kg], one-way distance
    [m], cruise speed [m/s], each finite and ≥ 0, the speed > 0). The same floating-point
    operations as :func:`segment_table`'s in the same order (``_omega_h``, ``_poly``): Python
    floats round ``+ − × ÷`` and ``sqrt`` as numpy does; the ``**`` are numpy's, on arrays."""
    w, d, v = float(payload_kg), float(distance_m), float(speed_mps)
    _, _, _, _, fixed_ok, d_row, p_row = _fixed(af, mission, w)
    if not fixed_ok:
        return None
    t_h = d / v
    rho = af.air_density_kg_m3
    drag = rho**2 * af.cd_af_m2**2 * float((np.array([v]) ** 4)[0])
    g = af.gravity_m_s2
    loaded, empty = (af.empty_mass_kg + w) * g, (af.empty_mass_kg + 0.0) * g
    sums = np.array([4.0 * (loaded * loaded) + drag, 4.0 * (empty * empty) + drag])
    roots = (sums**0.25).tolist()
    den = math.sqrt(af.rotor_radius_m**2 * rho * af.disk_area_m2 * af.thrust_coefficient)
    durations, powers = list(d_row), list(p_row)
    for col, root in zip(_CRUISE, roots, strict=True):
        om = root / den
        if om > af.omega_max_rad_s and t_h > 0:
            return None
        r = 0.0
        for c in reversed(af.power_poly_w):  # Horner, as _poly
            r = r * om + c
        durations[col] = t_h
        powers[col] = af.n_rotors * r
    return durations, powers


def remembered_segment_row(
    af: Airframe, payload_kg: float, distance_m: float, speed_mps: float, mission: DeliveryMission
) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
    """:func:`task_segment_row` as tuples, remembered by its exact inputs (a pure function of
    them)."""
    owner = _ROWS.get((id(af), id(mission)))
    if owner is None or owner[0] is not af or owner[1] is not mission:
        with _LOCK:
            if len(_ROWS) >= 4:
                _ROWS.clear()
            owner = _ROWS[(id(af), id(mission))] = (af, mission, {})
    rows = owner[2]
    key = (float(payload_kg), float(distance_m), float(speed_mps))
    if key in rows:
        return rows[key]
    found = task_segment_row(af, payload_kg, distance_m, speed_mps, mission)
    row = None if found is None else (tuple(found[0]), tuple(found[1]))
    with _LOCK:
        if len(rows) >= _ROWS_MAX:
            rows.clear()
        rows[key] = row
    return row
