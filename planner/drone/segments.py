"""The seven segments' durations, powers and rotor speeds of validated rows (the body of
:func:`planner.drone.profile.segment_table`).

:func:`segment_rows` computes every column of every row with numpy (eq 4–10, the calibrated
vertical model, the transition overhead, the dwell). A plan asks this for a few new rows at a
time, where the ~40 array operations cost far more than their arithmetic; of the seven
segments only the two cruises depend on the speed and the distance. Up to :data:`_FAST_ROWS`
rows, the five payload-only columns of each row are taken from a one-row computation kept per
airframe, mission and payload (:func:`_fixed_columns`), and the cruise columns are computed as
the full computation does (the same operations on each element, so the same numbers:
``tests/planner/drone/test_task_segments.py``). Pure computation.
"""

from __future__ import annotations

import threading

import numpy as np

from planner.drone.airframe import Airframe
from planner.drone.delivery import DeliveryMission
from planner.drone.power import _omega_h, _omega_v, _poly, _vertical_power
from planner.types import BoolArray, FloatArray

__all__ = ["segment_rows"]

_Rows = tuple[FloatArray, FloatArray, FloatArray, BoolArray]


def segment_rows(
    af: Airframe,
    payload: FloatArray,
    distance: FloatArray,
    speed: FloatArray,
    mission: DeliveryMission,
    beyond_limit: bool,
) -> _Rows:
    """:func:`planner.drone.profile.segment_table` of validated rows (1-D float arrays of one
    length: payload ≥ 0 [kg], distance ≥ 0 [m], speed > 0 [m/s], finite)."""
    if 0 < payload.shape[0] <= _FAST_ROWS:
        return _segments_fixed(af, payload, distance, speed, mission, beyond_limit)
    return _segments(af, payload, distance, speed, mission, beyond_limit)


#: Up to this many rows :func:`segment_table` takes the five payload-only columns of each row
#: from :func:`_fixed_columns` (a plan's new rows; a table build's grids take the full path).
_FAST_ROWS = 64
_CRUISE = (1, 5)  # the columns that depend on the speed and distance: cruise out, cruise back
#: (airframe id, mission id, payload) → (airframe, mission, (3, 7) durations, powers beyond
#: the limit, rotor speeds at distance 0); each entry with its objects (a reused ``id`` never
#: matches); cleared when full
_FIXED_COLUMNS: dict[tuple[int, int, float], tuple[Airframe, DeliveryMission, FloatArray]] = {}
_FIXED_MAX = 1024
_FIXED_LOCK = threading.Lock()


def _fixed_columns(af: Airframe, mission: DeliveryMission, w: float) -> FloatArray:
    """One payload's row of :func:`_segments` at distance 0 (beyond the limit): the take-offs,
    landings and dwell depend on the payload alone."""
    key = (id(af), id(mission), w)
    hit = _FIXED_COLUMNS.get(key)
    if hit is not None and hit[0] is af and hit[1] is mission:
        return hit[2]
    d, p, o, _ = _segments(af, np.array([w]), np.zeros(1), np.ones(1), mission, True)
    rows = np.stack([d[0], p[0], o[0]])
    rows.flags.writeable = False
    with _FIXED_LOCK:
        if len(_FIXED_COLUMNS) >= _FIXED_MAX:
            _FIXED_COLUMNS.clear()
        _FIXED_COLUMNS[key] = (af, mission, rows)
    return rows


def _segments_fixed(
    af: Airframe,
    payload: FloatArray,
    distance: FloatArray,
    speed: FloatArray,
    mission: DeliveryMission,
    beyond_limit: bool,
) -> _Rows:
    """:func:`_segments` with each row's payload-only columns from :func:`_fixed_columns` and
    the two cruise columns computed (the same operations on each element, so the same
    numbers: ``tests/planner/drone/test_task_segments.py``)."""
    n = payload.shape[0]
    table = np.stack([_fixed_columns(af, mission, w) for w in payload.tolist()], axis=1)
    durations, powers, omegas = table[0], table[1], table[2]  # (N, 7) each, a new array
    t_h = distance / speed
    loads = np.empty((n, 2))
    loads[:, 0] = payload
    loads[:, 1] = 0.0
    om = _omega_h(af, loads, speed[:, None])  # cruise loaded, cruise empty
    cruise = af.n_rotors * _poly(af, om)
    for k, col in enumerate(_CRUISE):
        durations[:, col] = t_h
        omegas[:, col] = om[:, k]
        powers[:, col] = cruise[:, k]
    return _limited(af, durations, powers, omegas, beyond_limit)


def _segments(
    af: Airframe,
    payload: FloatArray,
    distance: FloatArray,
    speed: FloatArray,
    mission: DeliveryMission,
    beyond_limit: bool,
) -> _Rows:
    """:func:`segment_table` on validated rows (1-D arrays of one length)."""
    n = payload.shape[0]
    zero = np.zeros(n)
    vv = mission.vertical_speed_mps
    t_v = np.full(n, mission.vertical_time_s)
    t_h = distance / speed
    om_up_l = _omega_v(af, payload, np.full(n, vv))
    om_cr_l = _omega_h(af, payload, speed)
    om_up_e = _omega_v(af, zero, np.full(n, vv))
    om_cr_e = _omega_h(af, zero, speed)
    om_hover_l = _omega_h(af, payload, zero)
    # Eq (8) depends on v_v², so landing needs the same ω as take-off (the paper's quirk).
    om_dwell = om_hover_l if mission.dwell_hover else zero
    omegas = np.stack([om_up_l, om_cr_l, om_up_l, om_dwell, om_up_e, om_cr_e, om_up_e], axis=1)
    durations = np.stack([t_v, t_h, t_v, np.full(n, mission.dwell_s), t_v, t_h, t_v], axis=1)
    powers = af.n_rotors * _poly(af, omegas)
    if af.climb_w_per_n_mps is not None:
        # Calibrated vertical model: climbing and descending cost differently.
        up, down = np.full(n, vv), np.full(n, -vv)
        powers[:, 0] = _vertical_power(af, payload, up, beyond_limit=True)
        powers[:, 2] = _vertical_power(af, payload, down, beyond_limit=True)
        powers[:, 4] = _vertical_power(af, zero, up, beyond_limit=True)
        powers[:, 6] = _vertical_power(af, zero, down, beyond_limit=True)
    if af.transition_overhead_s:
        # Each take-off and landing also spends transition_overhead_s at hover power: the
        # segment lasts longer and carries the time-weighted mean power.
        t_oh = af.transition_overhead_s
        hover_l = af.n_rotors * _poly(af, om_hover_l)
        hover_e = af.n_rotors * _poly(af, _omega_h(af, zero, zero))
        for col, p_h in ((0, hover_l), (2, hover_l), (4, hover_e), (6, hover_e)):
            total = durations[:, col] + t_oh
            powers[:, col] = (powers[:, col] * durations[:, col] + p_h * t_oh) / total
            durations[:, col] = total
    if not mission.dwell_hover:
        powers[:, 3] = mission.dwell_power_w
    return _limited(af, durations, powers, omegas, beyond_limit)


def _limited(
    af: Airframe,
    durations: FloatArray,
    powers: FloatArray,
    omegas: FloatArray,
    beyond_limit: bool,
) -> _Rows:
    """The rows with their feasibility: a row is feasible when no segment of it turns the
    rotors beyond ``omega_max_rad_s``; without ``beyond_limit`` such a segment's power is NaN."""
    over = omegas > af.omega_max_rad_s
    # A zero-length segment (d = 0, or no dwell) cannot make a task infeasible.
    over &= durations > 0
    feasible = ~np.any(over, axis=1)
    if not beyond_limit:
        powers = np.where(over, np.nan, powers)
    return durations, powers, omegas, feasible
