"""Validity of a planned task: its peak per-cell C-rate against the cell model's envelope.

A bound, not a simulation (cheap enough for every row of every re-plan): for each of the
seven segments of the delivery (seed eq 11) the battery current is the steady-state current
that delivers ``m·P_seg/η`` from the pack at the task's *lowest* SOC (its predicted end),
through the full DC resistance ``R_series + R_TS + R_TL`` (the RC elements fully charged):

    I = 2P / (E + sqrt(E² − 4·R·P)),   E = Voc(s_end),  R = R_0 + R_TS + R_TL at s_end

A lower voltage and a larger resistance than the flight meets at any instant, so ``I`` bounds
the simulated peak from above (tests/planner/safety/test_validity.py checks it against the
simulation: never below, at most ≈ 15 % above on the default model). Power the pack cannot
deliver at all (``P > E²/4R``) is reported as out of range.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import numpy as np

from planner.battery.ecm import current_from_power
from planner.battery.envelope import Validity, check_peak
from planner.drone.profile import segment_table
from planner.drone.task_segments import remembered_segment_row
from planner.safety import voltage_pieces
from planner.safety.pack_scalar import c_rate_bounds
from planner.safety.row_memo import RowMemo
from planner.safety.voltage_pieces import PlainPieces, pieces_of_table, plain_pieces

__all__ = ["peak_cell_c_rate_bound", "peak_cell_c_rate_bounds", "task_validities", "task_validity"]


def peak_cell_c_rate_bounds(
    model: Any,
    payload_kg: Sequence[float] | np.ndarray,
    distance_m: Sequence[float] | np.ndarray,
    speed_mps: Sequence[float] | np.ndarray,
    soc_low: Sequence[float] | np.ndarray,
    power_multiplier: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(upper bounds of the peak per-cell C-rate [1/h], deliverable) of N deliveries at once.

    ``model`` is a :class:`planner.table.DroneModel` (airframe, pack, mission); the inputs
    broadcast to N. One call for a whole plan: the cost is that of a single task.
    """
    pack = model.pack
    p_batt = (
        _peak_motor_power_w(model, payload_kg, distance_m, speed_mps)
        * float(power_multiplier)
        / pack.converter_efficiency
    )
    s = np.clip(np.broadcast_to(np.asarray(soc_low, dtype=np.float64), p_batt.shape), 0.0, 1.0)
    r_ts, _, r_tl, _ = pack.rc(s)
    r = np.asarray(pack.r_series_ohm(s)) + np.asarray(r_ts) + np.asarray(r_tl)
    current, ok = current_from_power(p_batt, np.asarray(pack.voc_v(s)), r)
    c_rate = np.asarray(current) / (pack.n_parallel * pack.cell.capacity_ah)
    return c_rate, np.asarray(ok, dtype=bool)


#: The highest segment power of each delivery, by (payload, distance, speed) per model.
PEAK_POWER_MEMO = RowMemo()


def _peak_motor_power_w(
    model: Any,
    payload_kg: Sequence[float] | np.ndarray,
    distance_m: Sequence[float] | np.ndarray,
    speed_mps: Sequence[float] | np.ndarray,
) -> np.ndarray:
    """The highest motor power over the segments with a duration of each delivery (the
    inputs broadcast to N), from one :func:`segment_table` of the rows not remembered in
    :data:`PEAK_POWER_MEMO`. [W]"""
    if (
        isinstance(payload_kg, list)
        and isinstance(distance_m, list)
        and isinstance(speed_mps, list)
        and len(payload_kg) == len(distance_m) == len(speed_mps)
        and all(type(x) is float for x in (*payload_kg, *distance_m, *speed_mps))
    ):  # the plans' rows (task_validities): lists of floats, no broadcasting to do
        flat = list(zip(payload_kg, distance_m, speed_mps, strict=True))

        def rows_of(rows: list[int]) -> list[float]:
            w, d, v = (np.asarray([flat[i][c] for i in rows], dtype=np.float64) for c in range(3))
            return _peak_rows(model, w, d, v, [flat[i] for i in rows]).tolist()  # type: ignore[no-any-return]

        found = PEAK_POWER_MEMO.rows(model, flat, rows_of)
        assert found is not None
        return np.asarray(found, dtype=np.float64)
    try:
        w, d, v = np.broadcast_arrays(
            np.asarray(payload_kg, dtype=np.float64),
            np.asarray(distance_m, dtype=np.float64),
            np.asarray(speed_mps, dtype=np.float64),
        )
    except (TypeError, ValueError):  # segment_table names the field and the reason
        return _peak_rows(model, payload_kg, distance_m, speed_mps)  # type: ignore[arg-type]
    if w.ndim != 1:  # only the plans' rows are remembered
        return _peak_rows(model, w.ravel(), d.ravel(), v.ravel())
    keys = list(zip(w.tolist(), d.tolist(), v.tolist(), strict=True))

    def compute(rows: list[int]) -> list[float]:
        found = _peak_rows(model, w[rows], d[rows], v[rows], [keys[i] for i in rows])
        return found.tolist()  # type: ignore[no-any-return]

    found = PEAK_POWER_MEMO.rows(model, keys, compute)
    assert found is not None
    return np.asarray(found, dtype=np.float64)


def _peak_rows(
    model: Any,
    w: np.ndarray,
    d: np.ndarray,
    v: np.ndarray,
    keys: list[tuple[float, float, float]] | None = None,
) -> np.ndarray:
    """The highest segment power of each row [W]; with ``keys`` (the rows' ``(payload,
    distance, speed)``) the same table's profile pieces go to the voltage forecast's memo
    (:data:`planner.safety.voltage_pieces.PIECES_MEMO`): a row whose validity is computed is
    one whose voltage is forecast next, and one :func:`segment_table` serves both. The plans'
    rows are read from :func:`remembered_segment_row` instead (:func:`_peak_of_rows`)."""
    if keys is not None:
        found = _peak_of_rows(model, keys)
        if found is not None:
            return found
    durations, powers, omegas, _ = segment_table(
        model.airframe, w, d, v, model.mission, beyond_limit=True
    )
    if keys is not None and voltage_pieces.PIECES_MEMO.enabled:
        limit = float(model.airframe.omega_max_rad_s)
        pieces = pieces_of_table(durations, powers, omegas, limit)
        voltage_pieces.PIECES_MEMO.put(model, keys, pieces)
    p_seg = np.where(durations > 0.0, powers, 0.0)
    return np.asarray(np.nanmax(p_seg, axis=1), dtype=np.float64)


def _peak_of_rows(model: Any, keys: list[tuple[float, float, float]]) -> np.ndarray | None:
    """:func:`_peak_rows` of the plans' rows (``keys``: their payload, distance and speed)
    from :func:`remembered_segment_row`, which their unavailable-charge split has asked
    already: the same numbers as the table's rows
    (:func:`planner.drone.task_segments.task_segment_row`), without the table. None when a
    row is infeasible (a segment beyond the rotor limit: the table computes its powers)."""
    af, mission = model.airframe, model.mission
    rows = []
    for w, d, v in keys:
        row = remembered_segment_row(af, w, d, v, mission)
        if row is None:
            return None
        rows.append(row)
    peaks: list[float] = []
    pieces: list[PlainPieces | None] = []  # as pieces_of_table gives them
    for durations, powers in rows:
        # np.nanmax(np.where(durations > 0, powers, 0)) of the row (its powers are finite)
        peaks.append(max(p if t > 0.0 else 0.0 for p, t in zip(powers, durations, strict=True)))
        pieces.append(plain_pieces(powers, durations))
    if voltage_pieces.PIECES_MEMO.enabled:
        voltage_pieces.PIECES_MEMO.put(model, keys, pieces)
    return np.asarray(peaks, dtype=np.float64)


def peak_cell_c_rate_bound(
    model: Any,
    payload_kg: float,
    distance_m: float,
    speed_mps: float,
    soc_low: float,
    power_multiplier: float = 1.0,
) -> tuple[float, bool]:
    """(upper bound of the peak per-cell C-rate [1/h], deliverable) of one delivery."""
    c, ok = peak_cell_c_rate_bounds(
        model, [payload_kg], [distance_m], [speed_mps], [soc_low], power_multiplier
    )
    return float(c[0]), bool(ok[0])


#: Validities remembered per model, by their exact inputs (a pure function of them): a plan's
#: sortie rows repeat rows of its main chain and single-task checks, and a re-plan of the same
#: tasks from the same SOC asks the same rows again. Models kept, entries per model.
_MEMO_MODELS = 4
_MEMO_SIZE = 4096
_MEMO: OrderedDict[int, tuple[Any, OrderedDict[tuple[float, ...], Validity]]] = OrderedDict()
_MEMO_LOCK = threading.Lock()


def _memo_for(model: Any) -> OrderedDict[tuple[float, ...], Validity]:
    with _MEMO_LOCK:
        hit = _MEMO.get(id(model))
        if hit is not None and hit[0] is model:
            _MEMO.move_to_end(id(model))
            return hit[1]
        memo: OrderedDict[tuple[float, ...], Validity] = OrderedDict()
        _MEMO[id(model)] = (model, memo)
        while len(_MEMO) > _MEMO_MODELS:
            _MEMO.popitem(last=False)
        return memo


def task_validities(
    model: Any,
    payload_kg: Sequence[float],
    distance_m: Sequence[float],
    speed_mps: Sequence[float],
    soc_low: Sequence[float],
    power_multiplier: float = 1.0,
) -> list[Validity]:
    """:class:`~planner.battery.envelope.Validity` of N deliveries (module docstring), one
    vectorised bound for all the rows not computed before (remembered per model by their
    exact inputs). A calibrated airframe's own envelope
    (:class:`planner.drone.validity.AirframeValidity`: the payloads, speeds and, when it has
    one, the distances its logs covered) is checked first and its reason wins."""
    n = len(payload_kg)
    if n == 0:
        return []
    memo = _memo_for(model)
    keys = [
        (float(w), float(d), float(v), float(s), float(power_multiplier))
        for w, d, v, s in zip(payload_kg, distance_m, speed_mps, soc_low, strict=True)
    ]
    with _MEMO_LOCK:
        found: list[Validity | None] = [memo.get(k) for k in keys]
    todo = [i for i in range(n) if found[i] is None]
    if todo:
        fresh = _validities(
            model,
            [keys[i][0] for i in todo],
            [keys[i][1] for i in todo],
            [keys[i][2] for i in todo],
            [keys[i][3] for i in todo],
            power_multiplier,
        )
        with _MEMO_LOCK:
            for i, v in zip(todo, fresh, strict=True):
                found[i] = memo[keys[i]] = v
            while len(memo) > _MEMO_SIZE:
                memo.popitem(last=False)
    return [v for v in found if v is not None]


def _validities(
    model: Any,
    payload_kg: Sequence[float],
    distance_m: Sequence[float],
    speed_mps: Sequence[float],
    soc_low: Sequence[float],
    power_multiplier: float,
) -> list[Validity]:
    n = len(payload_kg)
    cell = model.pack.cell
    c_max = None if cell.envelope is None else cell.envelope.c_rate_max
    c_rate, ok = _row_bounds(model, payload_kg, distance_m, speed_mps, soc_low, power_multiplier)
    af = model.airframe
    af_validity = getattr(af, "validity", None)
    out = []
    for i in range(n):
        c = float(c_rate[i])  # (a Python float either way)
        why = None
        if af_validity is not None:
            why = af_validity.task_violation(
                float(af.empty_mass_kg),
                float(payload_kg[i]),
                float(speed_mps[i]),
                float(distance_m[i]),
            )
        if why is not None:
            out.append(Validity(False, c, c_max, why))
        elif not ok[i]:
            out.append(
                Validity(
                    False,
                    c,
                    c_max,
                    f"the pack cannot deliver the peak power at SOC {float(soc_low[i]):.3f} "
                    f"(consumption ×{power_multiplier:.2f})",
                )
            )
        else:
            out.append(check_peak(cell.envelope, cell.name, c, min_soc=float(soc_low[i])))
    return out


#: Up to this many rows the pack part of the bound is computed in plain floats
#: (:mod:`planner.safety.pack_scalar`: the same numbers; numpy costs more on a few rows).
SCALAR_ROWS = 16


def _row_bounds(
    model: Any,
    payload_kg: Sequence[float],
    distance_m: Sequence[float],
    speed_mps: Sequence[float],
    soc_low: Sequence[float],
    power_multiplier: float,
) -> tuple[Sequence[float], Sequence[bool]]:
    """:func:`peak_cell_c_rate_bounds` of the rows of :func:`task_validities` (lists of
    floats), in plain floats when there are few and the pack's curves allow it."""
    if len(payload_kg) <= SCALAR_ROWS:
        pack = model.pack
        p_motor = _peak_motor_power_w(model, payload_kg, distance_m, speed_mps).tolist()
        mult, eta = float(power_multiplier), pack.converter_efficiency
        found = c_rate_bounds(pack, [p * mult / eta for p in p_motor], soc_low)
        if found is not None:
            return found
    c, ok = peak_cell_c_rate_bounds(
        model, payload_kg, distance_m, speed_mps, soc_low, power_multiplier
    )
    return c.tolist(), ok.tolist()


def task_validity(
    model: Any,
    payload_kg: float,
    distance_m: float,
    speed_mps: float,
    soc_low: float,
    power_multiplier: float = 1.0,
) -> Validity:
    """:func:`task_validities` of one delivery."""
    return task_validities(
        model, [payload_kg], [distance_m], [speed_mps], [soc_low], power_multiplier
    )[0]
