"""A route as pieces of constant motor power (the input of the voltage forecast, issue 13).

:class:`Piece`: a profile segment's name, motor power and duration; :func:`pieces_of` cuts one
:func:`planner.drone.profile.delivery_profile` into pieces, :func:`route_pieces` many
deliveries at once (one :func:`planner.drone.profile.segment_table`). :data:`SEGMENT_WORDS`:
the segment names in words for reasons and events. Re-exported by
:mod:`planner.safety.voltage`. Pure computation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.drone.profile import SEGMENT_NAMES, segment_table
from planner.safety.row_memo import RowMemo

__all__ = [
    "PIECES_MEMO",
    "SEGMENT_WORDS",
    "Piece",
    "PlainPieces",
    "as_pieces",
    "pieces_of",
    "pieces_of_table",
    "plain_pieces",
    "route_pieces",
]


#: Profile segment names in words (for reasons and events).
SEGMENT_WORDS = {
    "takeoff_loaded": "the climb at base",
    "cruise_out": "the cruise out",
    "land_loaded": "the descent at the destination",
    "dwell": "the dwell",
    "takeoff_empty": "the climb at the destination",
    "cruise_back": "the cruise back",
    "land_empty": "the descent at base",
    "rtl_climb": "the climb back to cruise height (RTL, with the parcel)",
    "rtl_cruise": "the cruise back with the parcel (RTL)",
    "rtl_descent": "the descent at base with the parcel (RTL)",
}


@dataclass(frozen=True, slots=True)
class Piece:
    """A constant motor power over a time: ``name`` (the profile segment), ``power_w`` [W],
    ``duration_s`` [s]."""

    name: str
    power_w: float
    duration_s: float


def pieces_of(segments: Sequence[object]) -> list[Piece]:
    """The pieces of a :func:`planner.drone.profile.delivery_profile`'s segments (those
    with a duration)."""
    out = []
    for s in segments:
        d = float(getattr(s, "duration_s"))  # noqa: B009
        if d > 0.0:
            out.append(Piece(str(getattr(s, "name")), float(getattr(s, "power_w")), d))  # noqa: B009
    return out


#: The pieces of each delivery, by (payload, distance, speed) per model, each row's as plain
#: tuples ``(name, power_w, duration_s)`` (:data:`PlainPieces`): the garbage collector stops
#: tracking a tuple of strings and floats, not a :class:`Piece`, and a full collection walked
#: the memo's ~20 000 pieces (6 of its 15 ms after 1300 plans of new tasks, session 15).
PIECES_MEMO = RowMemo()

#: One delivery's pieces as :data:`PIECES_MEMO` keeps them.
PlainPieces = tuple[tuple[str, float, float], ...]


def plain_pieces(powers: Sequence[float], durations: Sequence[float]) -> PlainPieces:
    """One profile row's pieces as :data:`PIECES_MEMO` keeps them: each segment with a
    duration, by name (``powers`` [W] and ``durations`` [s] of the seven segments)."""
    return tuple(
        (name, p, d) for name, p, d in zip(SEGMENT_NAMES, powers, durations, strict=True) if d > 0.0
    )


def as_pieces(plain: PlainPieces | None) -> tuple[Piece, ...] | None:
    """The :class:`Piece` objects of a row of :data:`PIECES_MEMO` (None stays None)."""
    return None if plain is None else tuple(Piece(n, p, d) for n, p, d in plain)


def route_pieces(
    model: object,
    payloads_kg: Sequence[float],
    distances_m: Sequence[float],
    speeds_mps: Sequence[float],
) -> list[tuple[Piece, ...] | None]:
    """The pieces of many deliveries at once (one :func:`planner.drone.profile.segment_table`
    for all the rows not remembered in :data:`PIECES_MEMO`; the same numbers as
    :func:`pieces_of` of each :func:`delivery_profile`, tested): None for a row with no
    profile (a segment beyond the airframe's rotor speed), and all None when the model has
    no airframe or an input is invalid (each row is then profiled on its own by
    :func:`planner.safety.voltage.route_voltage`)."""
    n = len(payloads_kg)
    try:
        keys = [
            (float(w), float(d), float(v))
            for w, d, v in zip(payloads_kg, distances_m, speeds_mps, strict=True)
        ]
    except (TypeError, ValueError):
        return [None] * n
    found = PIECES_MEMO.rows(
        model, keys, lambda rows: _route_pieces(model, [keys[i] for i in rows])
    )
    return [None] * n if found is None else [as_pieces(row) for row in found]


def _route_pieces(
    model: object, keys: Sequence[tuple[float, float, float]]
) -> list[PlainPieces | None] | None:
    try:
        af = getattr(model, "airframe")  # noqa: B009
        durations, powers, omegas, _feasible = segment_table(
            af, np.asarray([k[0] for k in keys], dtype=np.float64),
            np.asarray([k[1] for k in keys], dtype=np.float64),
            np.asarray([k[2] for k in keys], dtype=np.float64),
            getattr(model, "mission"),  # noqa: B009
        )  # fmt: skip
        limit = float(af.omega_max_rad_s)
    except (AttributeError, TypeError, ValueError):
        return None
    return pieces_of_table(durations, powers, omegas, limit)


def pieces_of_table(
    durations: np.ndarray, powers: np.ndarray, omegas: np.ndarray, limit: float
) -> list[PlainPieces | None]:
    """The pieces of each row of a :func:`segment_table` as :data:`PIECES_MEMO` keeps them
    (``limit``: the airframe's highest rotor speed; None for a row with a segment beyond it).
    The powers of the other rows are the same with or without ``beyond_limit``, so either table
    gives the same pieces."""
    over = np.asarray(((omegas > limit) & (durations > 0.0)).any(axis=1)).tolist()
    dur, pw = durations.tolist(), powers.tolist()
    return [None if over[r] else plain_pieces(pw[r], dur[r]) for r in range(len(over))]
